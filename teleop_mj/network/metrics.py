"""Metrics of the network in a two-site run (added to summary.json's `metrics`), read block by block
(``Result.blocks``, teleop_mj.metrics): every reduction here is exact whatever the blocks."""

from __future__ import annotations

import math

import numpy as np

BLOCK = 1 << 18  # samples read at a time (teleop_mj.metrics.BLOCK)
FLOW = ("E_in_m", "E_out_m", "E_in_s", "E_out_s")


def compute(result) -> dict:
    """Empty for a centralised run. Else: the largest age of the data each site held, the packets lost,
    min E_net (>= 0: the channel stayed passive as its observers saw it), and the passivity
    controllers' activity (fraction of control steps they acted, by site)."""
    if not result.network:
        return {}
    have = set(result.signals)
    names = [k for k in ("rx_age_m", "rx_age_s", "lost_ms", "lost_sm", "E_net", "damping_m", "damping_s",
                         "capped_m", "capped_s", "carried_m", "carried_s", *FLOW) if k in have]
    age = {"m": -math.inf, "s": -math.inf}
    finite = {"m": False, "s": False}
    lost = {"ms": 0.0, "sm": 0.0}
    acted = {k: 0 for k in names}
    e_min, e_last, n = math.inf, None, 0
    flow_max, prev = -math.inf, {k: 0.0 for k in FLOW}
    carried = {x: [-math.inf, 0] for x in ("m", "s") if f"carried_{x}" in have}  # the largest, the steps > 0
    caps = all(f"capped_{x}" in have for x in ("m", "s"))
    for b in result.blocks(names, BLOCK):
        if not len(b[names[0]]):
            continue
        n += len(b[names[0]])
        for side in ("m", "s"):
            a = b[f"rx_age_{side}"]
            if np.isfinite(a).any():
                finite[side] = True
            if not np.isnan(a).all():
                age[side] = max(age[side], float(np.nanmax(a)))
        for d in ("ms", "sm"):
            lost[d] += float(b[f"lost_{d}"].sum())
        if "E_net" in b:
            e_min, e_last = min(e_min, float(np.min(b["E_net"]))), float(b["E_net"][-1])
        for k in ("damping_m", "damping_s", "capped_m", "capped_s"):
            if k in b:
                acted[k] += int(np.count_nonzero(b[k] > 0))
        for x, c in carried.items():
            c[0], c[1] = max(c[0], float(b[f"carried_{x}"].max())), c[1] + int(np.count_nonzero(b[f"carried_{x}"] > 0))
        if caps:
            flow = sum(np.abs(np.diff(b[k], prepend=prev[k])) for k in FLOW)
            prev = {k: b[k][-1] for k in FLOW}
            flow_max = max(flow_max, float(flow.max()))
    m: dict = {}
    for side in ("m", "s"):
        m[f"rx_age_max_{side}_s"] = age[side] if finite[side] else None
    m["lost_ms"] = int(lost["ms"])
    m["lost_sm"] = int(lost["sm"])
    empty = not n  # a controller that failed at its first step: nothing to reduce
    if "E_net" in have:
        m["E_net_min_J"] = None if empty else e_min
        m["E_net_final_J"] = None if empty else e_last
    for side in ("m", "s"):
        name = f"damping_{side}"
        if name in have:
            m[f"tdpa_active_fraction_{side}"] = None if empty else acted[name] / n
    if caps:
        m.update(tdpa_caps(result, {x: acted[f"capped_{x}"] for x in ("m", "s")}, n, flow_max, carried))
    return m


def tdpa_caps(result, capped: dict, n: int, flow_max: float, carried: dict) -> dict:
    """Where TDPA's controllers acted: the fraction of logged control steps a cap bound at each port
    (``capped_m``, ``capped_s``: the controller wanted more than passivity.a_max or coupling.dv_max), and
    the largest energy one control period moved through the ports, E_step_max_J = max over steps of
    |dE_in| + |dE_out| at both ports (the scale of one step's deficit); ``tdpa_carried_max_m_J`` (_s_J): the
    largest deficit a port's controller asked of its clipped motor and carried in W, ``tdpa_unapplied_fraction_m``
    (_s): the fraction of logged steps in which the clip took some of the damping.
    With sim.log_every > 1 both come from the logged rows (a sample of the steps)."""
    on = result.scenario.passivity.tdpa  # observers alone (TDPA off) have no controller to cap: n/a
    m = {f"tdpa_capped_fraction_{x}": capped[x] / n if on and n else None for x in ("m", "s")}
    # a decimated log's row spans log_every steps: their mean, never above the largest single step's
    m["E_step_max_J"] = flow_max / result.scenario.sim.log_every if n else 0.0
    # the deficit a clipped motor left in W (teleop_mj.laws.passivity.book): its largest, and how often
    for x, (c_max, c_n) in carried.items():
        m[f"tdpa_carried_max_{x}_J"] = c_max if on and n else None
        m[f"tdpa_unapplied_fraction_{x}"] = c_n / n if on and n else None
    return m
