"""A run's folder as files: timeseries.chunks, summary.json (what the run was and measured), its artifacts.

``save`` writes a Result into a folder the way the command line does (teleop_mj.runner), without importing
the engines; it is handed the result (teleop_mj.result is below outputs and never imports it).
"""

from __future__ import annotations

import platform
import time
from importlib import metadata
from pathlib import Path

import mujoco
import numpy as np

from teleop_mj import metrics
from teleop_mj.errors import Interrupted
from teleop_mj.outputs.artifacts import NONE, Artifacts, write_run_artifacts
from teleop_mj.outputs.folders import OutputError, Staging, write_json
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


def jit_load_s(engine: dict) -> float | None:
    """Seconds the run spent compiling or loading numba's code in its process (the compiled engine's callback and
    a compiled plugin): 0 when it was already loaded, None on an engine that compiles nothing."""
    if engine.get("name") != "compiled":
        return None
    return float(engine.get("compile_s", 0.0)) + float(engine.get("plugin_compile_s", 0.0))


def summarize(result, *, command: str, started: float | None = None) -> dict:
    """summary.json's content. ``started``: when the command began (time.time()), for ``command_wall_s``."""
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
        "samples": result.samples,
        "l_m": result.l_m,
        "l_s": result.l_s,
        "s_e0": result.s_e0,
        "sim_wall_s": result.wall_s,  # the simulation loop alone (realtime_factor = simulated_s / sim_wall_s)
        "jit_load_s": jit_load_s(result.engine),  # compiling or loading numba's code, before the loop
        # the whole command so far: start-up, JIT, simulation, files and artifacts (None: not from a command)
        "command_wall_s": None if started is None else time.time() - started,
        "realtime_factor": simulated / result.wall_s if result.wall_s > 0 else None,
        "engine": result.engine,
        "diagram": getattr(result, "diagram", None),  # the run's blocks, ports and wires (teleop_mj.control.diagram)
        "mujoco_warnings": result.mujoco_warnings,
        "channel": _channel(result),
        "metrics": m,
        "units": metrics.units(m),
        "warnings": result.check_health(m),  # teleop_mj.health, as the API's Result.health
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


def written_figures(folder: Path) -> list[str]:
    """The complete PNGs in ``folder``/figures (a file ends with PNG's IEND chunk once savefig finished it):
    what an interrupted artifact step leaves that summary.json still lists."""
    out = []
    for path in sorted((Path(folder) / "figures").glob("*.png")):
        try:
            with path.open("rb") as f:
                f.seek(max(0, path.stat().st_size - 12))
                whole = f.read()[4:8] == b"IEND"
        except OSError:
            whole = False
        if whole:
            out.append(f"figures/{path.name}")
    return out


def note_written(folder: Path, made: dict) -> None:
    """An interrupted figures step in ``made`` (write_run's, compare's artifacts) lists the figures it finished."""
    fig = made.get("figures")
    if isinstance(fig, dict) and "interrupted" in fig:
        fig["written"] = written_figures(folder)


def write_run(folder: Path, result, *, command: str, art: Artifacts = NONE, started: float | None = None) -> dict:
    """Write a finished (or stopped) run into ``folder``: timeseries, summary, artifacts, summary again.

    The summary is written before the artifacts (a stop while rendering keeps the run) and again
    after, with what they made. A run that was interrupted makes none: the user wants out. A stop
    while the artifacts are made ends them, not the run: the summary records which artifact was
    interrupted (``artifacts.interrupted`` = the signal's name, ``artifacts.<name>.interrupted``)
    and is returned as usual; the caller decides the exit code.
    """
    result.save_signals(folder)  # a streamed run's file is there already
    summary = summarize(result, command=command, started=started)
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
            note_written(folder, made)
        summary["artifacts"] = made
    if started is not None:
        summary["command_wall_s"] = time.time() - started
    write_json(folder / "summary.json", summary)
    return summary


def save(result, folder, *, overwrite: bool = False, command: str = "teleop_mj.api") -> dict:
    """Write ``result``'s timeseries.chunks and summary.json into ``folder``; returns the summary.

    ``folder`` is created (with its parents), or may be an empty folder. A folder that holds files is
    refused (ValueError) unless ``overwrite=True``, and even then it is replaced only if it holds an
    earlier teleop_mj result (a summary.json, comparison.json or transparency.json), never anything
    else: the CLI's ``--force``. The files are written beside or inside it first and replace the old
    ones only once complete, so a failed save leaves the earlier result as it was.
    Load it back with ``Result.load(folder)``.
    """
    folder = Path(folder)
    where = f"save({str(folder)!r})"
    if folder.is_dir() and any(folder.iterdir()) and not overwrite:
        raise OutputError(f"{where}: the folder exists and is not empty: give a new folder, or overwrite=True"
                          " to replace the result saved there")
    try:
        with Staging(folder, force=overwrite) as tmp:
            return write_run(tmp, result, command=command)
    except OutputError as exc:  # the CLI's wording: say it in the API's
        raise OutputError(f"{where}: " + str(exc).removeprefix("--out ").replace("--force", "overwrite=True")) from None
