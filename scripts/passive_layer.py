"""The passivity layer on lift-100ms (docs/passivity_layer.md): the scenario with and without the layer, and the
layer's damping cap passivity.a_max and the force gain tsm.eta_2 around the preset's, in one table.

    python scripts/passive_layer.py            # the table (markdown) on stdout
    python scripts/passive_layer.py --quick    # only the preset with and without the layer

Per run (10 s, the preset's full lift cycle): lifts, max s_e, RMS e_P_tip and RMS e_F in the lifted window
(teleop_mj.metrics), min E_2port, E_step_max, and the fraction of control steps each site's passivity
controller acted (damping > 0).

E_2port [J, master scale] is computed here from the logged tip heights and forces, not from the layer's own
observers: E_2port[k] = sum over j < k of (-f_h[j] (s_m_tip[j+1] - s_m_tip[j]) - alpha beta f_e[j] (s_s_tip[j+1]
- s_s_tip[j])), 0 at the first sample. E_step_max is the largest energy one control period moves through the
two ports, max over j of |hand's term| + |body's term| (one logged sample is one control period here).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from teleop_mj.engine import simulate  # noqa: E402
from teleop_mj.scenario import PRESETS, preset  # noqa: E402

SCENARIO = "lift-100ms"
# (label, controller, overrides of the preset)
ROWS = (
    ("without the layer (endob-applied)", "endob-applied", {}),
    ("with the layer (endob-passive: the preset)", "endob-passive", {}),
    ("layer's observers only (no controller)", "teleop_mj.control.endob_passive:observers", {}),
    ("layer, a_max = 1 (a deadbeat damper)", "endob-passive", {"passivity.a_max": 1.0}),
    ("layer, a_max = 0.1", "endob-passive", {"passivity.a_max": 0.1}),
    ("layer, a_max = 0.01", "endob-passive", {"passivity.a_max": 0.01}),
    ("layer, a_max = 0.002", "endob-passive", {"passivity.a_max": 0.002}),
    ("without the layer, eta_2 = 30", "endob-applied", {"tsm.eta_2": 30.0}),
    ("layer, eta_2 = 30", "endob-passive", {"tsm.eta_2": 30.0}),
    ("layer, eta_2 = 30, a_max = 1", "endob-passive", {"tsm.eta_2": 30.0, "passivity.a_max": 1.0}),
)


def two_port(r) -> tuple[np.ndarray, float]:
    """(E_2port per sample, E_step_max) from the tip heights and forces (the module docstring)."""
    tp = r.scenario.teleop
    hand = -r["f_h"][:-1] * np.diff(r["s_m_tip"])
    body = -tp.alpha * tp.beta * r["f_e"][:-1] * np.diff(r["s_s_tip"])
    E = np.concatenate(([0.0], np.cumsum(hand + body)))
    return E, float((np.abs(hand) + np.abs(body)).max()) if hand.size else 0.0


def measure(label: str, controller: str, over: dict) -> dict:
    r = simulate(preset(SCENARIO).replace(over), controller)
    m = r.metrics()
    E, step = two_port(r)
    acted = {x: float(np.mean(r[f"damping_{x}"] > 0)) if f"damping_{x}" in r.signals else None for x in "ms"}
    return {"label": label, "controller": controller, "over": over, "status": r.status, "lifts": m.get("lifts"),
            "s_e_max_m": m.get("s_e_max_m"), "e_P_tip_rms_lifted": m.get("e_P_tip_rms_lifted"),
            "e_F_rms_lifted": m.get("e_F_rms_lifted"), "E_2port_min_J": float(E.min()), "E_step_max_J": step,
            "acted_m": acted["m"], "acted_s": acted["s"], "saturated_fraction": m.get("saturated_fraction"),
            # the dissipation each site's motor applied (booked by the layer) [J, master scale]
            "E_pc_J": [float(r[f"E_pc_{x}"][-1]) for x in "ms"] if "E_pc_m" in r.signals else None,
            # the layer's observers at the end: each port's input and output energy [J, master scale]
            "ports_J": [float(r[k][-1]) for k in ("E_in_m", "E_out_m", "E_in_s", "E_out_s")]
            if "E_in_m" in r.signals else None}


def goal(row: dict) -> str:
    """The stretch goal: one lift, min E_2port >= -E_step_max, RMS e_P_tip <= 5 mm, RMS e_F <= 2 N."""
    misses = []
    if row["lifts"] != 1:
        misses.append(f"{row['lifts']} lifts")
    if row["E_2port_min_J"] < -row["E_step_max_J"]:
        misses.append("E_2port")
    for key, bound, what in (("e_P_tip_rms_lifted", 5e-3, "e_P_tip"), ("e_F_rms_lifted", 2.0, "e_F")):
        v = row[key]
        if v is None or not math.isfinite(v) or v > bound:
            misses.append(what)
    return "met" if not misses else "no: " + ", ".join(misses)


def fmt(v, scale=1.0, digits=3) -> str:
    return "-" if v is None else f"{v * scale:.{digits}g}"


def table(rows: list[dict]) -> str:
    out = ["| run | lifts | max s_e [m] | RMS e_P_tip [mm] | RMS e_F [N] | min E_2port [J] | E_step_max [J] |"
           " PC acted (master, slave) | PC dissipated (master, slave) [J] | saturated | stretch goal |",
           "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        acted = "-" if r["acted_m"] is None else f"{r['acted_m']:.1%}, {r['acted_s']:.1%}"
        pc = "-" if r["E_pc_J"] is None else f"{r['E_pc_J'][0]:.3g}, {r['E_pc_J'][1]:.3g}"
        out.append(f"| {r['label']} | {r['lifts']} | {fmt(r['s_e_max_m'])} | {fmt(r['e_P_tip_rms_lifted'], 1e3)} |"
                   f" {fmt(r['e_F_rms_lifted'])} | {fmt(r['E_2port_min_J'])} | {fmt(r['E_step_max_J'])} | {acted} |"
                   f" {pc} | {fmt(r['saturated_fraction'], 100, 2)} % | {goal(r)} |")
    out += ["", "The layer's observers at the end of each run [J, master scale]:", "",
            "| run | hand in (E_in_m) | to the hand (E_out_m) | from the body (E_in_s) | to the body (E_out_s) |",
            "|---|---|---|---|---|"]
    out += [f"| {r['label']} | " + " | ".join(f"{v:.3g}" for v in r["ports_J"]) + " |" for r in rows if r["ports_J"]]
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="only the preset with and without the layer")
    args = ap.parse_args(argv)
    print(f"{SCENARIO}: {PRESETS[SCENARIO][0]}; preset keys {PRESETS[SCENARIO][1]}")
    rows = [measure(*row) for row in (ROWS[:2] if args.quick else ROWS)]
    print(table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
