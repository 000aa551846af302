"""The compiled engine's step over a bare ``mj_step(nstep)`` in two source trees of teleop_mj, interleaved:

    python scripts/compiled_ab.py TREE_A TREE_B [--scenario paper] [--controller endob] [--tdpa] [--rounds 3]

Each round runs, for each tree in turn, a fresh process (PYTHONPATH=TREE) that times a bare
``mj_step(m, d, nstep=100000)`` on the plant's model and the 10 s run on the compiled engine (best of 3 each,
after a short run that loads the JIT cache), and prints the ratio. Interleaving puts both trees under the same
load: compare the ratios, not the microseconds. ``--tdpa``: over a 50 ms channel with 5 ms jitter and 1 % loss,
TDPA on (the issue's lossy-channel figure). Used for the block engine against the monolithic one (README).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys

CHILD = r"""
import sys, time, mujoco
import teleop_mj as tm
from teleop_mj.engine import simulate
from teleop_mj.physics.plant import LiftPlant
scenario, controller, tdpa = sys.argv[1], sys.argv[2], sys.argv[3] == "1"
over = {"channel.delay": 0.05, "channel.jitter": 0.005, "channel.loss": 0.01, "passivity.tdpa": True} if tdpa else {}
sc = tm.preset(scenario).replace({"sim.engine": "compiled", **over})
plant = LiftPlant(sc)
m, d = plant.model, plant.data
simulate(sc.replace({"sim.duration": 0.01}), controller)
bare, step = [], []
for _ in range(3):
    plant.reset()
    t0 = time.perf_counter()
    mujoco.mj_step(m, d, nstep=100_000)
    bare.append((time.perf_counter() - t0) / 100_000)
    r = simulate(sc, controller)
    step.append(r.wall_s / r.steps)
print(f"{min(step) * 1e6:.2f} {min(bare) * 1e6:.2f} {min(step) / min(bare):.3f}")
"""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("trees", nargs=2, metavar="TREE")
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--controller", default="endob")
    ap.add_argument("--tdpa", action="store_true")
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args(argv)
    ratios: dict[str, list[float]] = {t: [] for t in args.trees}
    for _ in range(args.rounds):
        for tree in args.trees:
            out = subprocess.run([sys.executable, "-c", CHILD, args.scenario, args.controller, "1" if args.tdpa else "0"],
                                 env={**os.environ, "PYTHONPATH": tree}, capture_output=True, text=True, check=True)
            step, bare, ratio = (float(x) for x in out.stdout.split()[-3:])
            ratios[tree].append(ratio)
            print(f"{tree}: {step:.2f} us/step, bare nstep {bare:.2f} us, ratio {ratio:.3f}", flush=True)
    for tree, r in ratios.items():
        print(f"{tree}: ratio min {min(r):.3f}, median {sorted(r)[len(r) // 2]:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
