"""Speed of teleop_mj, as ratios measured in one run on the same model.

    python scripts/bench.py [--repeats 3] [--controller endob] [--json out.json]

Measures (best of --repeats, to shrug off a shared machine's noise):
* bare:        a bare ``mj_step`` loop on the plant's model (body on the floor, levers at rest);
* plant:       the plant alone per step (armature, contact law, plant terms, mj_step1/2), zero torques;
* closed loop: one step of the full 10 s lift run (plant + controller + logging), from simulate();
and prints closed-loop / bare and the real-time factor of the 10 s run.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import mujoco

from teleop_mj.plant import LiftPlant
from teleop_mj.scenario import preset
from teleop_mj.sim import simulate


def per_step(fn, n: int) -> float:
    t0 = time.perf_counter()
    fn(n)
    return (time.perf_counter() - t0) / n


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--controller", default="endob")
    ap.add_argument("--scenario", default="lift")
    ap.add_argument("--json", help="also write the numbers to this file")
    args = ap.parse_args(argv)

    sc = preset(args.scenario)
    plant = LiftPlant(sc)
    m, d = plant.model, plant.data

    def bare(n):
        for _ in range(n):
            mujoco.mj_step(m, d)

    def plant_only(n):
        for _ in range(n):
            plant.advance(0.0, 0.0)

    best = {"bare_us": [], "plant_us": [], "closed_loop_us": [], "run_wall_s": []}
    for _ in range(args.repeats):
        plant.reset()
        best["bare_us"].append(per_step(bare, 50_000) * 1e6)
        plant.reset()
        best["plant_us"].append(per_step(plant_only, 20_000) * 1e6)
        r = simulate(sc, args.controller)
        best["closed_loop_us"].append(r.wall_s / r.steps * 1e6)
        best["run_wall_s"].append(r.wall_s)
    out = {k: min(v) for k, v in best.items()}
    out["closed_loop_over_bare"] = out["closed_loop_us"] / out["bare_us"]
    out["plant_over_bare"] = out["plant_us"] / out["bare_us"]
    out["realtime_factor"] = sc.sim.duration / out["run_wall_s"]
    out.update(scenario=args.scenario, controller=args.controller, dt=sc.sim.dt, duration=sc.sim.duration,
               mujoco=mujoco.__version__, python=sys.version.split()[0])
    width = max(len(k) for k in out)
    for k, v in out.items():
        print(f"{k:<{width}}  {v:.4g}" if isinstance(v, float) else f"{k:<{width}}  {v}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
