"""GROUNDWORK: the paper's centralised method on the arm2 pair (or any pair of docs/robots.md) on a small loop of
its own (teleop_mj.physics.arm.simulate), until the engines take arms through the diagram of issue 19. The lever's
runs do not use any of this.

The true plant is the pair's MJCF with Sect. 4.1's perturbations carried over: every link of the master
(1 + 0.1 cos(pi t)) times as heavy and as inert, of the slave (1 + 0.2 cos(pi t)); tau_ext = 0.1 sin(2 pi t) N m
on every joint; the contacts' true K, D of params.Contact against the nominal ones. The operator follows the
paper's path on the vertical axis (the "lift" scenario: alpha = 0.2, beta = 0.04).

Reports, per method: status, the body's lift, task-space RMS |e_P| and |e_F| in the lifted window (s_e > 1 mm),
the damping used, saturation; the baseline's RMS against ENDOB's; and the loop's speed against a bare
mj_step(nstep) of the same model.

    python scripts/arm2_demo.py [--duration 10] [--methods endob baseline] [--model assets/arm2.xml] [--json F]
    python scripts/arm2_demo.py --model assets/touch_ur5e.xml --alpha 0.25 --beta 0.1 --amp -0.03
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from teleop_mj import arm_run, params  # noqa: E402
from teleop_mj.laws import task_space as ts  # noqa: E402
from teleop_mj.laws.operator import Hand, Path as OpPath  # noqa: E402
from teleop_mj.physics import arm  # noqa: E402

LIFTED = 1e-3  # the lifted window: s_e above 1 mm (the floor contact is soft; docs/robots.md)


def gains(method: str, ob: params.Observer):
    """(L_P, L_F) of endob, ndob, baseline: the ones `teleop-mj arm run` uses."""
    if method not in arm_run.CONTROLLERS:
        raise SystemExit(f"arm2_demo: unknown method {method!r}: choose endob, ndob or baseline")
    return arm_run.gains(method, ob)


perturbation = arm_run.perturbation  # Sect. 4.1's mass perturbation carried over, as `teleop-mj arm run`


def rms_norm(v):
    return float(np.sqrt(np.mean(np.sum(v**2, axis=1))))


def run(model: Path, method: str, duration: float, log_every: int, alpha: float, beta: float, amp: float):
    pair = arm.load_pair(model)
    tsm, nom, op, ob, con, pl = (params.TSM(), params.Nominal(), params.Operator(), params.Observer(),
                                 params.Contact(), params.Plant())
    law = ts.constants(tsm, alpha=alpha, beta=beta, D_hn=nom.D_hn, D_en=nom.D_en, k=pair.k, k_null=2.0,
                       k_post=20.0)
    L_P, L_F = gains(method, ob)
    t0 = time.perf_counter()
    r = arm.simulate(model, law, L_P=L_P, L_F=L_F, hand=Hand(op.M_h, op.k_h, op.b_h, op.lambda_h - 1.0),
                     path_params=OpPath(amp, op.t_turn, op.cycles), duration=duration, K_h=con.K_h,
                     D_h=con.D_h, K_e=con.K_e, D_e=con.D_e, plant_model=pair.model, tau_ext=pl.tau_ext,
                     log_every=log_every, perturb=perturbation(pair, pl.da_m, pl.da_s))
    wall = time.perf_counter() - t0
    steps = int(round(duration / pair.model.opt.timestep))
    finite = len(r["t"]) == int(math.ceil(steps / log_every)) and all(np.all(np.isfinite(v)) for v in r.values())
    lifted = r["s_e"] > LIFTED
    out = {"method": method, "status": "ok" if finite else "diverged", "wall_s": wall, "steps": steps,
           "us_per_step": 1e6 * wall / steps, "lift_max_m": float(r["s_e"].max()),
           "lifted_s": float(lifted.sum() * log_every * pair.model.opt.timestep),
           "lam2_max": {"master": float(r["lam2_m"].max()), "slave": float(r["lam2_s"].max())},
           "cond_min": {"master": float(r["cond_m"].min()), "slave": float(r["cond_s"].min())},
           "saturated_fraction": float(r["saturated"].mean())}
    if lifted.any():
        out["rms_e_P_m"] = rms_norm(r["e_P"][lifted])
        out["rms_e_F_N"] = rms_norm(r["e_F"][lifted])
        out["lift_window_s"] = [float(r["t"][lifted][0]), float(r["t"][lifted][-1])]
    # free motion and contact (after the first 0.1 s): e_P in the one, e_F in the other
    settled = r["t"] > 0.1
    for name, w in (("free", settled & ~r["contact"]), ("contact", settled & r["contact"])):
        out[f"{name}_s"] = float(w.sum() * log_every * pair.model.opt.timestep)
        if w.any():
            out[f"{name}_rms_e_P_m"] = rms_norm(r["e_P"][w])
            out[f"{name}_rms_e_F_N"] = rms_norm(r["e_F"][w])
    out["max_f_e_N"] = float(np.abs(r["f_e"]).max())
    return out


def bare_step_us(model: Path, duration: float) -> float:
    """A bare mj_step(nstep) of the same model from its rest pose, per step [us]."""
    pair = arm.load_pair(model)
    m = pair.model
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, pair.rest)
    n = int(round(min(duration, 2.0) / m.opt.timestep))
    t0 = time.perf_counter()
    mujoco.mj_step(m, d, nstep=n)
    return 1e6 * (time.perf_counter() - t0) / n


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--methods", nargs="+", default=["endob", "baseline"])
    ap.add_argument("--model", type=Path, default=ROOT / "assets" / "arm2.xml")
    ap.add_argument("--log-every", type=int, default=10)
    ap.add_argument("--alpha", type=float, default=params.Teleop().alpha, help="motion scale (default: the lift's)")
    ap.add_argument("--beta", type=float, default=params.Teleop().beta, help="force scale (default: the lift's)")
    ap.add_argument("--amp", type=float, default=params.Operator().s_ref_amp,
                    help="the hand path's amplitude on the vertical axis [m] (negative: down)")
    ap.add_argument("--json", type=Path)
    a = ap.parse_args(argv)
    for name in ("duration", "alpha", "beta"):
        if not getattr(a, name) > 0:
            print(f"arm2_demo: --{name} {getattr(a, name)}: must be > 0", file=sys.stderr)
            return 2
    try:
        arm.load_pair(a.model)
        for m in a.methods:
            gains(m, params.Observer())
    except (arm.ArmModelError, SystemExit) as e:
        print(str(e), file=sys.stderr)
        return 2
    results = [run(a.model, m, a.duration, a.log_every, a.alpha, a.beta, a.amp) for m in a.methods]
    bare = bare_step_us(a.model, a.duration)
    report = {"model": str(a.model), "duration_s": a.duration, "bare_mj_step_us": bare, "runs": results}
    for r in results:
        r["speed_ratio"] = r["us_per_step"] / bare
        line = (f"{r['method']:9s} {r['status']:8s} lift {1e3 * r['lift_max_m']:7.2f} mm, lifted {r['lifted_s']:.2f} s,"
                f" RMS |e_P| {r.get('rms_e_P_m', float('nan')):.3e} m,"
                f" RMS |e_F| {r.get('rms_e_F_N', float('nan')):.3e} N,"
                f" lam2 max {max(r['lam2_max'].values()):.2g}, cond min {min(r['cond_min'].values()):.3f},"
                f" saturated {100 * r['saturated_fraction']:.2f} %; free {r['free_s']:.2f} s RMS |e_P|"
                f" {r.get('free_rms_e_P_m', float('nan')):.3e} m, contact {r['contact_s']:.2f} s RMS |e_F|"
                f" {r.get('contact_rms_e_F_N', float('nan')):.3e} N, max |f_e| {r['max_f_e_N']:.1f} N;"
                f" {r['us_per_step']:.0f} us/step"
                f" ({r['speed_ratio']:.0f}x a bare mj_step)")
        print(line)
    by = {r["method"]: r for r in results}
    if "endob" in by and "baseline" in by and "rms_e_P_m" in by["endob"] and "rms_e_P_m" in by["baseline"]:
        report["baseline_over_endob_e_P"] = by["baseline"]["rms_e_P_m"] / by["endob"]["rms_e_P_m"]
        print(f"baseline / ENDOB RMS |e_P|: {report['baseline_over_endob_e_P']:.3g}")
    print(f"bare mj_step(nstep): {bare:.2f} us/step")
    if a.json:
        a.json.write_text(json.dumps(report, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
