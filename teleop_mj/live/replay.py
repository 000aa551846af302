"""A live session replayed offline: the one-process rig over ``channel.trace`` = the session's trace.npz,
compared signal by signal with what each site logged.

Each site simulated its own side only and took every packet at the step the trace records, so the offline
run (both sides, both halves, the links replaying those lags) computes the same floats in the same order:
``compare`` gives the largest absolute difference of every signal both have (0.0 when it is bit for bit).
Left out by definition: ``saturated`` (offline: either site's torque clipped) and, at the slave, u_P, u_F and
the estimates (the one-process run logs the master half's).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from teleop_mj.engine import simulate
from teleop_mj.scenario import Scenario

NOT_COMPARABLE = {"master": ("saturated",), "slave": ("saturated", "u_P", "u_F", "d_P_hat", "d_F_hat")}
SUFFIX = {"master": "_m", "slave": "_s"}


def replay(master: Path, slave: Path, *, engine: str = "auto"):
    """The offline run of the session whose site folders are ``master`` and ``slave``: (Result, the master's
    summary, the slave's summary)."""
    sm = json.loads((Path(master) / "summary.json").read_text(encoding="utf-8"))
    ss = json.loads((Path(slave) / "summary.json").read_text(encoding="utf-8"))
    steps = min(sm["steps"], ss["steps"])
    sc = Scenario.from_dict(sm["parameters"]).replace({
        "channel.trace": str(Path(master) / "trace.npz"), "sim.duration": steps * sm["control_dt_s"],
        "sim.engine": engine})
    return simulate(sc, sm["controller"], seed=sm["seed"]), sm, ss


def compare(result, folder: Path, side: str, *, relative: bool = False) -> dict[str, float]:
    """{signal: max |site's - offline|} over the samples both hold, for every signal both have (NaN where the
    other is not: inf); ``relative``: divided by the signal's largest |value| at the site (1 where that is 0)."""
    out = {}
    with np.load(Path(folder) / "timeseries.npz") as z:
        n = min(len(z["t"]), len(result.t))
        for name in z.files:
            if name in NOT_COMPARABLE[side]:
                continue
            offline = name + SUFFIX[side] if name in ("rx_age", "arrived") else name
            if offline not in result.signals:
                continue
            a, b = z[name][:n].astype(np.float64), result[offline][:n]
            same_nan = np.isnan(a) == np.isnan(b)
            diff = np.abs(np.where(np.isnan(a) | np.isnan(b), 0.0, a - b))
            worst = float(diff.max()) if same_nan.all() else float("inf")
            if relative:
                scale = float(np.nanmax(np.abs(a))) if np.isfinite(a).any() else 0.0
                worst /= scale if scale > 0 else 1.0
            out[name] = worst
    return out
