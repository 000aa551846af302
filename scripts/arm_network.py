"""GROUNDWORK: arm2's two sites over a delayed channel, on the loops of teleop_mj.engine.arm_network (the engines
and the command line do not take arms yet; the lever's runs use none of this).

1. The classic architectures per joint (pp, pf, 4ch, wave: joint space, the arms being alike), TDPA at both
   ports (one observer per port, power F . v over the joints), over --delay one way (default 50 ms); with
   --space task per task axis instead (any pair; motion scale --alpha).
2. The paper's method split causally (endob-applied: each site's observers fed only the torques really applied,
   the other site's travelling in its packets), over --applied-delay one way (default 1 ms).

The plant and the operator are scripts/arm2_demo.py's: Sect. 4.1's perturbations carried over (the links'
masses (1 + 0.1 cos(pi t)) and (1 + 0.2 cos(pi t)), tau_ext = 0.1 sin(2 pi t) N m on every joint, the contacts'
true K, D), the paper's hand path on the vertical axis. Reports per run: status, the body's lift, task-space
RMS |e_P| and |e_F| in the lifted window (s_e > 1 mm), and for TDPA min E_net over every step against the
bound (>= -1e-9 J, and the lever's tolerance, minus the largest energy one control period moved through the
ports), where TDPA's controllers acted, saturation.

    python scripts/arm_network.py [--duration 10] [--archs pp pf 4ch wave] [--delay 0.05] [--space joint]
                                  [--jitter 0]
                                  [--loss 0] [--applied-delay 0.001] [--no-applied] [--json F]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

from arm2_demo import LIFTED, perturbation, rms_norm  # noqa: E402

from teleop_mj import params  # noqa: E402
from teleop_mj.params import Coupling  # noqa: E402
from teleop_mj.control.observer import binomial_gains  # noqa: E402
from teleop_mj.laws import task_space as ts  # noqa: E402
from teleop_mj.laws.operator import Hand, Path as OpPath  # noqa: E402
from teleop_mj.engine import arm_network  # noqa: E402
from teleop_mj.physics import arm  # noqa: E402

BOUND = -1e-9  # J: min E_net must stay above it


def common(model: Path, duration: float, log_every: int, amp: float):
    pair = arm.load_pair(model)
    op, con, pl = params.Operator(), params.Contact(), params.Plant()
    return pair, dict(hand=Hand(op.M_h, op.k_h, op.b_h, op.lambda_h - 1.0),
                      path_params=OpPath(amp, op.t_turn, op.cycles), duration=duration, K_h=con.K_h, D_h=con.D_h,
                      K_e=con.K_e, D_e=con.D_e, tau_ext=pl.tau_ext, log_every=log_every,
                      perturb=perturbation(pair, pl.da_m, pl.da_s))


def summary(pair, r, duration, log_every):
    steps = int(round(duration / pair.model.opt.timestep))
    signals = [v for v in r.values() if isinstance(v, np.ndarray)]
    finite = len(r["t"]) == int(math.ceil(steps / log_every)) and all(np.all(np.isfinite(v)) for v in signals)
    lifted = r["s_e"] > LIFTED
    out = {"status": "ok" if finite else "diverged", "lift_max_m": float(r["s_e"].max()),
           "lifted_s": float(lifted.sum() * log_every * pair.model.opt.timestep),
           "saturated_fraction": float(np.mean(r["saturated"])), "channel": r["channel"]}
    if lifted.any():
        out["rms_e_P_m"] = rms_norm(r["e_P"][lifted])
        out["rms_e_F_N"] = rms_norm(r["e_F"][lifted])
    # the whole run after its first 0.1 s (a pair without a lifted body: touch_ur5e presses a table)
    late = r["t"] > 0.1
    out["rms_e_P_all_m"], out["rms_e_F_all_N"] = rms_norm(r["e_P"][late]), rms_norm(r["e_F"][late])
    out["max_f_e_N"] = float(np.abs(r["f_e"]).max())
    return out


def run_arch(model, arch, a):
    pair, kw = common(model, a.duration, a.log_every, a.amp)
    t0 = time.perf_counter()
    r = arm_network.simulate_sites(model, arch, Coupling(), beta=a.beta, delay=a.delay, jitter=a.jitter,
                                   loss=a.loss, seed=a.seed, tdpa=True, space=a.space, alpha=a.alpha, **kw)
    out = {"run": arch if a.space == "joint" else f"{arch} (task)", "delay_s": a.delay, "space": a.space,
           **summary(pair, r, a.duration, a.log_every),
           "wall_s": time.perf_counter() - t0, "alpha_task": r["rho"], "beta": a.beta,
           "E_net_min_J": r["E_net_min_J"], "E_step_max_J": r["E_step_max_J"],
           "tdpa_acting_fraction": {"master": float(np.mean(r["pc_m"] > 0)), "slave": float(np.mean(r["pc_s"] > 0))}}
    # TDPA's yield at an admittance slave (pp, pf) accumulates into a drift of its command from the master's
    out["drift_final"] = float(np.linalg.norm(r["drift_s"][-1]))  # rad per joint, m per task axis
    out["bound_holds"] = out["E_net_min_J"] >= BOUND
    out["bound_within_one_period"] = out["E_net_min_J"] >= -out["E_step_max_J"]
    return out


def run_applied(model, a):
    pair, kw = common(model, a.duration, a.log_every, a.amp)
    tsm, nom, ob = params.TSM(), params.Nominal(), params.Observer()
    law = ts.constants(tsm, alpha=a.alpha, beta=a.beta, D_hn=nom.D_hn, D_en=nom.D_en, k=pair.k, k_null=2.0,
                       k_post=20.0)
    t0 = time.perf_counter()
    r = arm_network.simulate_applied(model, law, L_P=binomial_gains(ob.r, ob.o_P), L_F=binomial_gains(ob.r, ob.o_F),
                                     delay=a.applied_delay, jitter=a.jitter, loss=a.loss, seed=a.seed, **kw)
    return {"run": "endob-applied", "delay_s": a.applied_delay, **summary(pair, r, a.duration, a.log_every),
            "wall_s": time.perf_counter() - t0, "alpha_task": a.alpha, "beta": a.beta}


def line(r):
    s = (f"{r['run']:13s} {1e3 * r['delay_s']:5.1f} ms  {r['status']:8s} lift {1e3 * r['lift_max_m']:6.1f} mm"
         f" (lifted {r['lifted_s']:.2f} s), RMS |e_P| {r.get('rms_e_P_m', math.nan):.3e} m,"
         f" RMS |e_F| {r.get('rms_e_F_N', math.nan):.3e} N (alpha {r['alpha_task']:.2f}, beta {r['beta']:.2f}),"
         f" saturated {100 * r['saturated_fraction']:.1f} %; after 0.1 s RMS |e_P| {r['rms_e_P_all_m']:.3e} m,"
         f" RMS |e_F| {r['rms_e_F_all_N']:.3e} N, max |f_e| {r['max_f_e_N']:.1f} N")
    if "E_net_min_J" in r:
        f = r["tdpa_acting_fraction"]
        s += (f"; min E_net {r['E_net_min_J']:.3e} J (>= -1e-9: {'yes' if r['bound_holds'] else 'NO'};"
              f" E_step_max {r['E_step_max_J']:.3e} J: {'within' if r['bound_within_one_period'] else 'OUTSIDE'}),"
              f" TDPA acting {100 * f['master']:.1f} % / {100 * f['slave']:.1f} %,"
              f" final |drift| {r['drift_final']:.3g} {'rad' if r['space'] == 'joint' else 'm'}")
    return s + f"; {r['wall_s']:.0f} s wall"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", type=Path, default=ROOT / "assets" / "arm2.xml")
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--archs", nargs="*", default=["pp", "pf", "4ch", "wave"])
    ap.add_argument("--delay", type=float, default=0.05, help="one-way delay of the architectures' runs [s]")
    ap.add_argument("--space", choices=("joint", "task"), default="joint",
                    help="the architectures per joint (alike arms, alpha = their size ratio) or per task axis"
                         " (--alpha)")
    ap.add_argument("--applied-delay", type=float, default=0.001, help="one-way delay of the endob-applied run [s]")
    ap.add_argument("--no-applied", action="store_true", help="skip the endob-applied run")
    ap.add_argument("--jitter", type=float, default=0.0, help="extra delay per packet, uniform on [0, jitter] [s]")
    ap.add_argument("--loss", type=float, default=0.0, help="probability that a packet is lost")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--alpha", type=float, default=params.Teleop().alpha,
                    help="motion scale of the paper's method and of --space task")
    ap.add_argument("--beta", type=float, default=params.Teleop().beta, help="force scale (task space)")
    ap.add_argument("--amp", type=float, default=params.Operator().s_ref_amp, help="the hand path's amplitude [m]")
    ap.add_argument("--log-every", type=int, default=10)
    ap.add_argument("--json", type=Path)
    a = ap.parse_args(argv)
    bad = [n for n in ("duration", "alpha", "beta") if not getattr(a, n) > 0]
    bad += [n for n in ("delay", "applied_delay", "jitter") if not getattr(a, n) >= 0]
    bad += ["loss"] if not 0 <= a.loss < 1 else []
    bad += [f"archs {x}" for x in a.archs if x not in ("pp", "pf", "4ch", "wave")]
    if bad:
        print(f"arm_network: bad --{', --'.join(bad).replace('_', '-')}: durations and scales > 0, delays >= 0,"
              " 0 <= loss < 1, archs among pp pf 4ch wave", file=sys.stderr)
        return 2
    try:
        arm.load_pair(a.model)
    except arm.ArmModelError as e:
        print(str(e), file=sys.stderr)
        return 2
    runs = []
    for arch in a.archs:
        runs.append(run_arch(a.model, arch, a))
        print(line(runs[-1]), flush=True)
    if not a.no_applied:
        runs.append(run_applied(a.model, a))
        print(line(runs[-1]), flush=True)
    if a.json:
        a.json.write_text(json.dumps({"model": str(a.model), "duration_s": a.duration, "jitter_s": a.jitter,
                                      "loss": a.loss, "seed": a.seed, "runs": runs}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
