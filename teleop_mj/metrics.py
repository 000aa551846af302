"""Metrics of a run (summary.json), from a Result's signals.

Windows:
* ``after_1s``: t >= 1 s (the paper's plots compare converged errors).
* ``steady``: t >= 1 s leaving out |t - turn| < 0.3 s around each turn of the desired path
  (t_turn, 3 t_turn, ...), for the "paper" scenario where the body never lifts.
* ``lifted``: from each lift-off + 0.4 s to its touch-down - 0.4 s, leaving out the turns.
  Lift-off and touch-down are s_e crossing 1 mm: MuJoCo's floor is soft, the body rises by its
  tiny sink depth before it truly lifts.
``e_P_settle_s``, ``e_F_settle_s``: how fast the start transient converges, the time from which
|e_P| < 5e-8 m (|e_F| < 1e-4 N, the paper's bounds) holds until lift-off (or the first turn).
e_P is the controller's error (its kinematics, nominal.kinematics), e_P_tip the physical one between
the plant's tips (teleop_mj.result); both get max and RMS per window.
A run of several operator cycles (``operator.cycles``) also gets per-cycle metrics.
Every hop: ``lift_offs_s``, ``touch_downs_s`` (``lifts`` their count; ``lift_off_s``, ``touch_down_s``
the first). ``saturated_fraction``: control steps with an applied torque at teleop.tau_max. Metrics a
controller cannot have (the estimates' errors without an observer) are None (n/a).
"""

from __future__ import annotations

import math

import numpy as np

from teleop_mj.network import metrics as network_metrics

LIFT_THRESHOLD = 1e-3  # m
E_P_BOUND, E_F_BOUND = 5e-8, 1e-4  # m, N: the paper's convergence bounds (Sect. 4.2)
WINDOW_MARGIN = 0.4  # s
TURN_EXCLUSION = 0.3  # s


# The unit of every metric (summary.json's ``units``, the CLI's table): the one table; "-" for counts and
# fractions. tests/test_summary.py fails on a metric computed here without one.
UNITS = {
    "lift_off_s": "s", "touch_down_s": "s", "lifts": "-", "lift_offs_s": "s", "touch_downs_s": "s",
    "lifted_window_s": "s", "e_P_settle_s": "s", "e_F_settle_s": "s", "s_e_max_m": "m", "f_e_max_N": "N",
    "f_h_min_N": "N", "tau_m_absmax": "N m", "tau_s_absmax": "N m", "tau_m_total_variation": "N m",
    "tau_s_total_variation": "N m", "saturated_fraction": "-",
    # per operator cycle (``cycles``: a list of these)
    "cycles": "-", "cycle": "-", "start_s": "s",
    # teleop_mj.network.metrics: the two sites' network
    "rx_age_max_m_s": "s", "rx_age_max_s_s": "s", "lost_ms": "-", "lost_sm": "-", "E_net_min_J": "J",
    "E_net_final_J": "J", "E_step_max_J": "J", "tdpa_active_fraction_m": "-", "tdpa_active_fraction_s": "-",
    "tdpa_capped_fraction_m": "-", "tdpa_capped_fraction_s": "-",
}
# metrics computed per window (``<name>_<window>``)
WINDOWED_UNITS = {"e_P_max": "m", "e_P_rms": "m", "e_P_tip_max": "m", "e_P_tip_rms": "m", "e_F_max": "N",
                  "e_F_rms": "N", "d_P_est_rms": "m/s^2", "d_F_est_rms": "N/s"}
WINDOWS = ("after_1s", "steady", "lifted")


def unit(name: str) -> str | None:
    """The unit of the metric ``name`` (UNITS, or a windowed metric's), None for a name it does not know."""
    if name in UNITS:
        return UNITS[name]
    for w in WINDOWS:
        if name.endswith(f"_{w}"):
            return WINDOWED_UNITS.get(name[: -len(w) - 1])
    return None


def units(m: dict) -> dict[str, str | None]:
    """{name: unit} of every metric in ``m`` and in its per-cycle entries (None: a metric without a unit)."""
    names = dict.fromkeys(m)
    for c in m.get("cycles") or ():
        names.update(dict.fromkeys(c))
    return {k: unit(k) for k in names}


def lifts(t: np.ndarray, s_e: np.ndarray) -> list[tuple[float, float | None]]:
    """(lift-off, touch-down) times of every lift; touch-down None if the run ends lifted."""
    up = s_e > LIFT_THRESHOLD
    edges = np.flatnonzero(np.diff(up.astype(np.int8)))
    events = [(i + 1, up[i + 1]) for i in edges]
    if up.size and up[0]:
        events.insert(0, (0, True))
    out, start = [], None
    for i, rising in events:
        if rising:
            start = float(t[i])
        elif start is not None:
            out.append((start, float(t[i])))
            start = None
    if start is not None:
        out.append((start, None))
    return out


def turns(result) -> np.ndarray:
    """Times [s] at which the operator's desired path turns back down (t_turn, 3 t_turn, ...)."""
    op = result.scenario.operator
    return op.t_turn * (1 + 2 * np.arange(op.cycles))


def _away_from_turns(t: np.ndarray, turns: np.ndarray) -> np.ndarray:
    keep = np.ones_like(t, dtype=bool)
    for turn in turns:
        keep &= np.abs(t - turn) >= TURN_EXCLUSION
    return keep


def windows(result) -> dict[str, np.ndarray]:
    t = result.t
    away = _away_from_turns(t, turns(result))
    lifted = np.zeros_like(t, dtype=bool)
    for lift_off, touch_down in lifts(t, result["s_e"]):
        end = touch_down if touch_down is not None else t[-1] + WINDOW_MARGIN
        lifted |= (t >= lift_off + WINDOW_MARGIN) & (t <= end - WINDOW_MARGIN)
    return {"after_1s": t >= 1.0, "steady": (t >= 1.0) & away, "lifted": lifted & away}


def _reduce(f, x: np.ndarray) -> float | None:
    """f(x) as a float; None for a run that logged no sample (a controller that failed at its first step)."""
    return float(f(x)) if x.size else None


def _max_rms(x: np.ndarray, mask: np.ndarray) -> tuple[float | None, float | None]:
    if not mask.any():
        return None, None
    v = np.abs(x[mask])
    return float(v.max()), float(math.sqrt(np.mean(v * v)))


def compute(result) -> dict:
    t = result.t
    events = lifts(t, result["s_e"])
    w = windows(result)
    both = (result["contact_h"] > 0) & (result["contact_e"] > 0)
    m: dict = {"lift_off_s": events[0][0] if events else None, "touch_down_s": events[0][1] if events else None,
               "lifts": len(events)}
    m.update(hops(events))
    for wname, mask in w.items():
        m.update(_errors(result, mask, both, wname))
    m["lifted_window_s"] = float(w["lifted"].sum() * result.sample_dt)
    end = events[0][0] if events else turns(result)[0] - TURN_EXCLUSION
    m["e_P_settle_s"] = _settle(t, result["e_P"], E_P_BOUND, end)
    m["e_F_settle_s"] = _settle(t, result["e_F"], E_F_BOUND, end)
    m["s_e_max_m"] = _reduce(np.max, result["s_e"])
    m["f_e_max_N"] = _reduce(np.max, result["f_e"])
    m["f_h_min_N"] = _reduce(np.min, result["f_h"])
    for tau in ("tau_m", "tau_s"):
        m[f"{tau}_absmax"] = _reduce(np.max, np.abs(result[tau]))
        m[f"{tau}_total_variation"] = _reduce(lambda x: np.abs(np.diff(x)).sum(), result[tau])
    m["saturated_fraction"] = _reduce(np.mean, result["saturated"])
    m.update(result.loop_stats)  # every control step's, where the log is decimated
    m.update(network_metrics.compute(result))
    m.update(unreadable(result, m))
    if result.scenario.operator.cycles > 1:
        m["cycles"] = _per_cycle(result, w, both)
    return m


# ---- issue 15: every hop, and n/a for what a controller cannot have (kept apart from the metrics above)


def hops(events: list[tuple[float, float | None]]) -> dict:
    """Every lift: ``lift_offs_s`` and ``touch_downs_s`` (None where the run ends lifted), in order;
    ``lifts`` is their length, ``lift_off_s`` / ``touch_down_s`` the first hop's."""
    return {"lift_offs_s": [e[0] for e in events], "touch_downs_s": [e[1] for e in events]}


def unreadable(result, m: dict) -> dict:
    """n/a (None) for the disturbance estimates' errors of a controller that logged no estimate (its d_hat
    is 0 throughout: baseline, the classic architectures, a user's controller without d_P_hat / d_F_hat)."""
    out = {}
    for d in ("d_P", "d_F"):
        if not np.any(result[f"{d}_hat"] != 0.0):
            out.update({k: None for k in m if k.startswith(f"{d}_est_rms_")})
    return out


def _settle(t: np.ndarray, e: np.ndarray, bound: float, end: float) -> float | None:
    """Settling time of the start transient: from then on |e| < bound until ``end`` (lift-off, or the
    path's first turn); None if |e| is not below the bound at ``end``."""
    span = t < end
    if not span.any():
        return None
    above = np.flatnonzero(np.abs(e[span]) >= bound)
    if above.size == 0:
        return float(t[0])
    last = above[-1]
    return float(t[last + 1]) if last + 1 < span.sum() else None


def _errors(result, mask: np.ndarray, both: np.ndarray, wname: str) -> dict:
    m = {}
    for sig in ("e_P", "e_P_tip", "e_F"):
        m[f"{sig}_max_{wname}"], m[f"{sig}_rms_{wname}"] = _max_rms(result[sig], mask)
    m[f"d_P_est_rms_{wname}"] = _max_rms(result["d_P_hat"] - result["d_P"], mask)[1]
    m[f"d_F_est_rms_{wname}"] = _max_rms(result["d_F_hat"] - result["d_F"], mask & both)[1]
    return m


def _per_cycle(result, w: dict, both: np.ndarray) -> list[dict]:
    """Lift-off, touch-down, lift and lifted-window errors of each operator cycle."""
    t, period = result.t, 2 * result.scenario.operator.t_turn
    out = []
    for i in range(result.scenario.operator.cycles):
        span = (t >= i * period) & (t < (i + 1) * period)
        if not span.any():
            break
        t0 = i * period
        mine = [ev for ev in lifts(t, result["s_e"]) if t0 <= ev[0] < t0 + period]
        c = {"cycle": i + 1, "start_s": t0,
             "lift_off_s": mine[0][0] if mine else None, "touch_down_s": mine[0][1] if mine else None,
             "lifts": len(mine), **hops(mine),
             "s_e_max_m": float(result["s_e"][span].max()), "f_e_max_N": float(result["f_e"][span].max()),
             "saturated_fraction": float(result["saturated"][span].mean())}
        for sig in ("e_P", "e_P_tip", "e_F"):
            c[f"{sig}_max_lifted"], c[f"{sig}_rms_lifted"] = _max_rms(result[sig], w["lifted"] & span)
        out.append(c)
    return out
