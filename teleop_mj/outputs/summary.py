"""A run's folder as files: timeseries.npz, summary.json (what the run was and measured), its artifacts.

Below teleop_mj.result, so that ``Result.save`` writes the same folder as the command line
(teleop_mj.runner) without importing the engines.
"""

from __future__ import annotations

import platform
from importlib import metadata
from pathlib import Path

import mujoco
import numpy as np

from teleop_mj import metrics
from teleop_mj.errors import Interrupted
from teleop_mj.outputs.artifacts import NONE, Artifacts, write_run_artifacts
from teleop_mj.outputs.folders import write_json
from teleop_mj.version import __version__


def versions() -> dict[str, str]:
    """The versions a result depends on; numba and rerun-sdk read from their metadata (no import)."""
    out = {"teleop_mj": __version__, "mujoco": mujoco.__version__, "numpy": np.__version__,
           "python": platform.python_version()}
    for dist in ("numba", "rerun-sdk"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = None
    return out


def summarize(result, *, command: str) -> dict:
    sim = result.scenario.sim
    simulated = result.steps * sim.dt
    m = metrics.compute(result)
    return {
        "command": command,
        "status": result.status,
        "message": result.message,
        "stop_signal": result.stop_signal,
        "scenario": result.scenario.name,
        "controller": result.controller,
        "seed": result.seed,
        "duration_s": sim.duration,
        "simulated_s": simulated,
        "dt_s": sim.dt,
        "control_dt_s": result.control_dt,
        "steps": result.steps,
        "samples": int(len(result.t)),
        "l_m": result.l_m,
        "l_s": result.l_s,
        "s_e0": result.s_e0,
        "wall_s": result.wall_s,
        "realtime_factor": simulated / result.wall_s if result.wall_s > 0 else None,
        "engine": result.engine,
        "diagram": getattr(result, "diagram", None),  # the run's blocks, ports and wires (teleop_mj.control.diagram)
        "mujoco_warnings": result.mujoco_warnings,
        "channel": _channel(result),
        "metrics": m,
        "warnings": result.health,  # teleop_mj.health, as the API's Result.health
        "versions": versions(),
        "parameters": result.scenario.to_dict(),
    }


def _channel(result) -> dict | None:
    """The realised network of a two-site run: the scenario's channel and, per direction, delays and losses."""
    if not result.network:
        return None
    ch = result.scenario.channel
    out = {"delay_s": ch.delay, "delay_back_s": ch.back, "jitter_s": ch.jitter, "loss": ch.loss,
           "rate_hz": ch.rate_hz or 1.0 / result.control_dt}
    for direction, stats in result.channel.items():
        out[direction] = stats
    return out


def write_run(folder: Path, result, *, command: str, art: Artifacts = NONE) -> dict:
    """Write a finished (or stopped) run into ``folder``: timeseries, summary, artifacts, summary again.

    The summary is written before the artifacts (a stop while rendering keeps the run) and again
    after, with what they made. A run that was interrupted makes none: the user wants out. A stop
    while the artifacts are made ends them, not the run: the summary records which artifact was
    interrupted (``artifacts.interrupted`` = the signal's name, ``artifacts.<name>.interrupted``)
    and is returned as usual; the caller decides the exit code.
    """
    result.save_npz(folder / "timeseries.npz")
    summary = summarize(result, command=command)
    summary["artifacts"] = {}
    write_json(folder / "summary.json", summary)
    if result.status == "interrupted":
        summary["artifacts"] = {"skipped": "the run was interrupted"}
    else:
        made: dict = {}
        try:
            write_run_artifacts(folder, result, art, made=made)
        except (KeyboardInterrupt, Interrupted) as exc:
            made["interrupted"] = getattr(exc, "signal_name", "SIGINT")
        summary["artifacts"] = made
    write_json(folder / "summary.json", summary)
    return summary
