"""GROUNDWORK: the speed of the paper's centralised method on a pair of arms, compiled whole
(teleop_mj.engine.arm_compiled), against a bare mj_step(nstep) of the same model (issue 20 asks <= 1.5x).

For each model: the bare step from the rest pose, the compiled loop (the demo's run of scripts/arm2_demo.py:
ENDOB, Sect. 4.1's perturbations, the paper's hand path), and the MuJoCo calls alone that the loop makes (the
nominal model's stages and Jacobians on its own MjData, the plant's site Jacobians, mj_step2 / mj_step1): the
part no law can remove. Each is timed --repeat times, interleaved, and the fastest kept (the machine is shared).
The compiled loop is checked against the Python loop (teleop_mj.physics.arm.simulate) over --check seconds:
the same bits.

    python scripts/arm_speed.py [--duration 2] [--repeat 3] [--check 0.05]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

from arm2_demo import perturbation  # noqa: E402

from teleop_mj import params  # noqa: E402
from teleop_mj.control.observer import binomial_gains  # noqa: E402
from teleop_mj.engine import arm_compiled  # noqa: E402
from teleop_mj.laws import task_space as ts  # noqa: E402
from teleop_mj.laws.operator import Hand, Path as OpPath  # noqa: E402
from teleop_mj.physics import arm  # noqa: E402

MODELS = {"arm2": (ROOT / "assets" / "arm2.xml", 0.2, 0.04, 0.2),
          "touch_ur5e": (ROOT / "assets" / "touch_ur5e.xml", 0.25, 0.1, -0.02)}  # alpha, beta, amp: the demo's


def setup(path, alpha, beta, amp, duration):
    pair = arm.load_pair(path)
    tsm, nom, op, ob, con, pl = (params.TSM(), params.Nominal(), params.Operator(), params.Observer(),
                                 params.Contact(), params.Plant())
    law = ts.constants(tsm, alpha=alpha, beta=beta, D_hn=nom.D_hn, D_en=nom.D_en, k=pair.k, k_null=2.0, k_post=20.0)
    kw = dict(L_P=binomial_gains(ob.r, ob.o_P), L_F=binomial_gains(ob.r, ob.o_F),
              hand=Hand(op.M_h, op.k_h, op.b_h, op.lambda_h - 1.0), path_params=OpPath(amp, op.t_turn, op.cycles),
              duration=duration, K_h=con.K_h, D_h=con.D_h, K_e=con.K_e, D_e=con.D_e, tau_ext=pl.tau_ext,
              log_every=10)
    return pair, law, kw, pl


def bare_us(path, steps):
    pair = arm.load_pair(path)
    d = mujoco.MjData(pair.model)
    mujoco.mj_resetDataKeyframe(pair.model, d, pair.rest)
    t0 = time.perf_counter()
    mujoco.mj_step(pair.model, d, nstep=steps)
    return 1e6 * (time.perf_counter() - t0) / steps


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=2.0, help="simulated seconds per timing")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--check", type=float, default=0.05, help="simulated seconds of the bit check (0: none)")
    ap.add_argument("--models", nargs="*", default=list(MODELS))
    a = ap.parse_args(argv)
    if not a.duration > 0 or a.repeat < 1 or a.check < 0 or any(m not in MODELS for m in a.models):
        print(f"arm_speed: --duration > 0, --repeat >= 1, --check >= 0, --models among {' '.join(MODELS)}",
              file=sys.stderr)
        return 2
    for name in a.models:
        path, alpha, beta, amp = MODELS[name]
        pair, law, kw, pl = setup(path, alpha, beta, amp, a.duration)
        steps = int(round(a.duration / pair.model.opt.timestep))
        if a.check > 0:
            ck = dict(kw, duration=a.check)
            c = arm_compiled.simulate(path, law, da_m=pl.da_m, da_s=pl.da_s, **ck)
            p2 = arm.load_pair(path)
            r = arm.simulate(path, law, plant_model=p2.model, perturb=perturbation(p2, pl.da_m, pl.da_s), **ck)
            same = all(np.array_equal(c[n], r[n]) for n in ("e_P", "e_F", "tau_m", "tau_s", "d_P_hat", "s_e"))
            print(f"{name}: compiled loop against the Python loop over {a.check:g} s: "
                  f"{'the same bits' if same else 'DIFFERENT'} (compile {c['compile_s']:.0f} s)")
        best = {"bare": np.inf, "compiled": np.inf, "mujoco": np.inf}
        for _ in range(a.repeat):
            best["bare"] = min(best["bare"], bare_us(path, steps))
            c = arm_compiled.simulate(path, law, da_m=pl.da_m, da_s=pl.da_s, **kw)
            if c["steps"] != steps:
                print(f"{name}: the compiled run stopped after {c['steps']} of {steps} steps", file=sys.stderr)
                return 1
            best["compiled"] = min(best["compiled"], 1e6 * c["wall_s"] / steps)
            best["mujoco"] = min(best["mujoco"], arm_compiled.mujoco_floor_us(path, steps))
        b = best["bare"]
        print(f"{name}: bare mj_step {b:.2f} us/step; compiled loop {best['compiled']:.2f} us/step"
              f" ({best['compiled'] / b:.2f}x); its MuJoCo calls alone {best['mujoco']:.2f} us/step"
              f" ({best['mujoco'] / b:.2f}x); the rest (laws, couplings, log) {best['compiled'] - best['mujoco']:.2f}"
              f" us/step")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
