"""Metrics of a run (summary.json), from a Result's signals.

Windows:
* ``after_1s``: t >= 1 s (the paper's plots compare converged errors).
* ``steady``: t >= 1 s leaving out |t - 5| < 0.3 s (the turn of the desired path), for the
  "paper" scenario where the body never lifts.
* ``lifted``: from lift-off + 0.4 s to touch-down - 0.4 s, leaving out |t - 5| < 0.3 s (the
  turn of the desired path). Lift-off and touch-down are s_e crossing 1 mm: MuJoCo's floor is
  soft, the body rises by its tiny sink depth before it truly lifts.
"""

from __future__ import annotations

import math

import numpy as np

LIFT_THRESHOLD = 1e-3  # m
WINDOW_MARGIN = 0.4  # s
TURN_EXCLUSION = 0.3  # s


def _crossings(t: np.ndarray, s_e: np.ndarray) -> tuple[float | None, float | None]:
    up = np.flatnonzero(s_e > LIFT_THRESHOLD)
    if up.size == 0:
        return None, None
    i0 = up[0]
    down = np.flatnonzero(s_e[i0:] < LIFT_THRESHOLD)
    return float(t[i0]), (float(t[i0 + down[0]]) if down.size else None)


def windows(result) -> dict[str, np.ndarray]:
    t = result.t
    lift_off, touch_down = _crossings(t, result["s_e"])
    out = {"after_1s": t >= 1.0, "steady": (t >= 1.0) & (np.abs(t - 5.0) >= TURN_EXCLUSION)}
    if lift_off is not None:
        end = touch_down if touch_down is not None else t[-1] + WINDOW_MARGIN
        out["lifted"] = (t >= lift_off + WINDOW_MARGIN) & (t <= end - WINDOW_MARGIN) & (np.abs(t - 5.0) >= TURN_EXCLUSION)
    else:
        out["lifted"] = np.zeros_like(t, dtype=bool)
    return out


def _max_rms(x: np.ndarray, mask: np.ndarray) -> tuple[float | None, float | None]:
    if not mask.any():
        return None, None
    v = np.abs(x[mask])
    return float(v.max()), float(math.sqrt(np.mean(v * v)))


def compute(result) -> dict:
    t = result.t
    lift_off, touch_down = _crossings(t, result["s_e"])
    w = windows(result)
    both = (result["contact_h"] > 0) & (result["contact_e"] > 0)
    m: dict = {"lift_off_s": lift_off, "touch_down_s": touch_down}
    for wname, mask in w.items():
        for sig in ("e_P", "e_F"):
            mx, rms = _max_rms(result[sig], mask)
            m[f"{sig}_max_{wname}"] = mx
            m[f"{sig}_rms_{wname}"] = rms
        _, m[f"d_P_est_rms_{wname}"] = _max_rms(result["d_P_hat"] - result["d_P"], mask)
        _, m[f"d_F_est_rms_{wname}"] = _max_rms(result["d_F_hat"] - result["d_F"], mask & both)
    m["lifted_window_s"] = float(w["lifted"].sum() * result.sample_dt)
    m["s_e_max_m"] = float(result["s_e"].max())
    m["f_e_max_N"] = float(result["f_e"].max())
    m["f_h_min_N"] = float(result["f_h"].min())
    for tau in ("tau_m", "tau_s"):
        m[f"{tau}_absmax"] = float(np.abs(result[tau]).max())
        m[f"{tau}_total_variation"] = float(np.abs(np.diff(result[tau])).sum())
    m["saturated_fraction"] = float(result["saturated"].mean())
    return m
