"""Metrics of the network in a two-site run (added to summary.json's `metrics`)."""

from __future__ import annotations

import numpy as np


def compute(result) -> dict:
    """Empty for a centralised run. Else: the largest age of the data each site held, the packets lost,
    min E_net (>= 0: the channel stayed passive as its observers saw it), and the passivity
    controllers' activity (fraction of control steps they acted, by site)."""
    s = result.signals
    if not result.network:
        return {}
    m: dict = {}
    for side in ("m", "s"):
        age = s[f"rx_age_{side}"]
        m[f"rx_age_max_{side}_s"] = float(np.nanmax(age)) if np.isfinite(age).any() else None
    m["lost_ms"] = int(s["lost_ms"].sum())
    m["lost_sm"] = int(s["lost_sm"].sum())
    empty = not s["t"].size  # a controller that failed at its first step: nothing to reduce
    if "E_net" in s:
        m["E_net_min_J"] = None if empty else float(np.min(s["E_net"]))
        m["E_net_final_J"] = None if empty else float(s["E_net"][-1])
    for side in ("m", "s"):
        name = f"damping_{side}"
        if name in s:
            m[f"tdpa_active_fraction_{side}"] = None if empty else float(np.mean(s[name] > 0))
    m.update(tdpa_caps(result))
    return m


def tdpa_caps(result) -> dict:
    """Where TDPA's controllers acted: the fraction of logged control steps a cap bound at each port
    (``capped_m``, ``capped_s``: the controller wanted more than passivity.a_max or coupling.dv_max), and
    the largest energy one control period moved through the ports, E_step_max_J = max over steps of
    |dE_in| + |dE_out| at both ports (the scale of one step's deficit); ``tdpa_carried_max_m_J`` (_s_J): the
    largest deficit a port's controller asked of its clipped motor and carried in W, ``tdpa_unapplied_fraction_m``
    (_s): the fraction of logged steps in which the clip took some of the damping.
    With sim.log_every > 1 both come from the logged rows (a sample of the steps)."""
    s = result.signals
    if not all(f"capped_{x}" in s for x in ("m", "s")):
        return {}
    on = result.scenario.passivity.tdpa  # observers alone (TDPA off) have no controller to cap: n/a
    m = {f"tdpa_capped_fraction_{x}": float(np.mean(s[f"capped_{x}"] > 0)) if on and s[f"capped_{x}"].size else None for x in ("m", "s")}
    flow = sum(np.abs(np.diff(s[name], prepend=0.0)) for name in ("E_in_m", "E_out_m", "E_in_s", "E_out_s"))
    # a decimated log's row spans log_every steps: their mean, never above the largest single step's
    m["E_step_max_J"] = float(flow.max()) / result.scenario.sim.log_every if flow.size else 0.0
    # the deficit a clipped motor left in W (teleop_mj.laws.passivity.book): its largest, and how often
    for x in ("m", "s"):
        c = s.get(f"carried_{x}")
        if c is not None:
            m[f"tdpa_carried_max_{x}_J"] = float(c.max()) if on and c.size else None
            m[f"tdpa_unapplied_fraction_{x}"] = float(np.mean(c > 0)) if on and c.size else None
    return m
