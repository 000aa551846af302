"""A run and a comparison as files: timeseries.chunks, summary.json, comparison.{json,md}.

The engines (teleop_mj.engine) know nothing of files; this module turns its Result into
the folder layout the README documents.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import multiprocessing
import os
import shutil
import signal
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Callable

from teleop_mj import metrics
from teleop_mj.outputs.artifacts import NONE, Artifacts, write_compare_artifacts
from teleop_mj.outputs.folders import Staging, write_json
from teleop_mj.outputs.summary import note_written, summarize, versions, write_run  # noqa: F401  (runner's API)
from teleop_mj.result import LogStream, Result
from teleop_mj.errors import Interrupted, ResultsNotPlaced, check_stop, request_stop, stop_requested
from teleop_mj.engine import simulate


def warm(scenario, controllers) -> dict:
    """Compile (or load) the compiled engine here, before any output folder or worker process exists, when a
    built-in controller of these runs on it: a stop during the compile then leaves nothing behind, and pool
    workers load the one cache instead of each compiling it at the same time (teleop_mj.progress.compiling
    says so and makes it stoppable). A user's controller (module:factory) compiles where it runs. Returns the
    compile's entries of a Result's ``engine`` (compile_s, jit, jit_key), or {} when nothing here runs compiled."""
    from teleop_mj import engine
    from teleop_mj.control.plugins import is_spec

    def compiled(c) -> bool:
        try:
            return engine.choose(scenario, c)[0] == "compiled"
        except ValueError:  # a controller these settings do not fit: its run says so (a sweep's row, run's error)
            return False

    if any(not is_spec(c) and compiled(c) for c in controllers):
        from teleop_mj.engine.compiled import callback

        return callback()[1]
    return {}


def run(scenario, controller: str, *, out: Path, force: bool, seed: int, command: str, art: Artifacts = NONE,
        progress: Callable[[float], None] | None = None, started: float | None = None) -> dict:
    """One run into ``out``; ``started``: when the command began (time.time(), summary.json's command_wall_s)."""
    summary: dict = {}
    jit = warm(scenario, [controller])
    try:
        with Staging(out, force=force) as tmp:
            # the log streams into the folder as the run goes: memory stays flat, a killed run keeps its chunks
            result = simulate(scenario, controller, seed=seed, progress=progress, stream=LogStream(tmp))
            if jit and result.engine.get("name") == "compiled":  # compiled by warm: its time, not the reuse's 0
                result.engine.update(jit)
            summary = write_run(tmp, result, command=command, art=art, started=started)
    except ResultsNotPlaced as exc:
        exc.summaries = {controller: summary} if summary else {}
        raise
    return summary


PR_SET_PDEATHSIG = 1  # linux/prctl.h
WATCH_PARENT = 0.5  # s between looks at the parent where prctl is not available


def worker_init(parent: int) -> None:
    """Initializer of a pool worker (compare's, the sweep's) whose pool lives in process ``parent``.

    Ctrl-C reaches the whole process group: workers ignore it and stop when the parent sends
    SIGTERM. SIGTERM stops a running job cleanly (it saves what it computed, see in_worker); it
    kills an idle worker (starting, between jobs, handing over a result) at once, by the default
    action: a Python handler would wait for the main thread, which may be blocked in a lock (a dead
    worker's) that never frees. A worker dies with its parent: a kill -9 of it leaves no orphan.
    """
    from teleop_mj.progress import set_notices

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    set_notices(False)  # the parent said it once (runner.warm), or the run is a user's plugin compiling on its own
    die_with(parent)


def die_with(parent: int) -> None:
    """SIGKILL this process when ``parent`` dies (the initializer of every pool teleop_mj starts; the CLI's add
    worker_init's signal handling): prctl(PR_SET_PDEATHSIG) on Linux, else a thread
    that watches os.getppid() (an orphan is re-parented)."""
    import sys

    armed = False
    if sys.platform.startswith("linux"):
        import ctypes

        try:
            armed = ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0
        except (OSError, AttributeError):
            pass
    if not armed:
        import threading

        def watch() -> None:
            while os.getppid() == parent:
                threading.Event().wait(WATCH_PARENT)
            os.kill(os.getpid(), signal.SIGKILL)

        threading.Thread(target=watch, name="teleop_mj-parent-watch", daemon=True).start()
    if os.getppid() != parent:  # the parent died before prctl took effect
        os.kill(os.getpid(), signal.SIGKILL)


def in_worker(job: Callable, *args):
    """``job(*args)`` in a pool worker: a SIGTERM meanwhile asks it to stop cleanly (see worker_init)."""
    signal.signal(signal.SIGTERM, request_stop)
    try:
        return job(*args)
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _run(args) -> tuple[str, dict]:
    scenario, controller, seed, folder, command, art, started = args
    result = simulate(scenario, controller, seed=seed, stream=LogStream(folder))
    return controller, write_run(Path(folder), result, command=command, art=art, started=started)


# metrics shown in comparison.md and in the CLI's summary table, with their units (teleop_mj.metrics.UNITS)
TABLE = tuple((k, metrics.unit(k)) for k in (
    "e_P_max_lifted", "e_P_rms_lifted", "e_P_tip_max_lifted", "e_F_max_lifted", "e_F_rms_lifted",
    "e_P_max_after_1s", "e_P_tip_max_after_1s", "e_F_max_after_1s", "e_P_settle_s", "e_F_settle_s",
    "d_P_est_rms_lifted", "d_F_est_rms_lifted", "lifts", "lift_off_s", "touch_down_s", "s_e_max_m", "f_e_max_N",
    "tau_m_absmax", "tau_s_absmax", "tau_m_total_variation", "tau_s_total_variation", "saturated_fraction"))
# shown only when a run has two sites: the network as the sites saw it
NETWORK_TABLE = tuple((k, metrics.unit(k)) for k in (
    "rx_age_max_m_s", "rx_age_max_s_s", "lost_ms", "lost_sm", "E_net_min_J", "tdpa_active_fraction_m",
    "tdpa_active_fraction_s", "tdpa_capped_fraction_m", "tdpa_capped_fraction_s"))


def fmt(v) -> str:
    if v is None:
        return "n/a"
    if isinstance(v, float):
        return f"{v:.4g}" if v != 0 else "0"
    return str(v)


def table(summaries: dict[str, dict]) -> str:
    """Markdown table: one row per metric, one column per controller."""
    names = list(summaries)
    lines = ["| metric | unit | " + " | ".join(names) + " |", "|---|---|" + "---|" * len(names)]
    lifted = any(summaries[n]["metrics"].get("lift_off_s") is not None for n in names)
    network = any("rx_age_max_m_s" in summaries[n]["metrics"] for n in names)
    for key, unit in TABLE + (NETWORK_TABLE if network else ()):
        if not lifted:  # the body never lifted (e.g. the paper scenario): the steady window instead
            key = key.replace("_lifted", "_steady")
        lines.append(f"| {key} | {unit} | " + " | ".join(fmt(summaries[n]["metrics"].get(key)) for n in names) + " |")
    lines.append("| realtime_factor | - | " + " | ".join(fmt(summaries[n]["realtime_factor"]) for n in names) + " |")
    return "\n".join(lines)


def folder_name(controller: str) -> str:
    """A controller as a folder name: a plugin spec like path/to/file.py:factory becomes file-factory."""
    if ":" not in controller:
        return controller
    where, _, attr = controller.rpartition(":")
    stem = Path(where).stem if where.endswith(".py") else where.rsplit(".", 1)[-1]
    return f"{stem}-{attr}"


def compare(scenario, controllers: list[str], *, out: Path, force: bool, seed: int, command: str,
            art: Artifacts = NONE, on_done: Callable[[str, dict], None] | None = None,
            started: float | None = None) -> dict[str, dict]:
    """One run per controller in out/<controller>/ (both cores), comparison.json and .md, and the
    overlaid artifacts (figures/, recording.rrd, the side-by-side video.mp4).

    A stop (Ctrl-C, SIGTERM) is raised again once what was saved is in place, carrying the
    summaries of the runs that saved (``exc.summaries``) for the caller to show; the runs it stopped
    (their workers got SIGTERM from here) name the signal the comparison got. ``started``: when the
    command began (time.time()), for command_wall_s.
    """
    summaries: dict[str, dict] = {}
    warm(scenario, controllers)
    try:
        stopped = _compare_in(scenario, controllers, out=out, force=force, seed=seed, command=command, art=art,
                              on_done=on_done, summaries=summaries, started=started)
    except ResultsNotPlaced as exc:
        exc.summaries = summaries
        raise
    if stopped is not None:
        stopped.summaries = summaries
        raise stopped
    return summaries


def _compare_in(scenario, controllers, *, out, force, seed, command, art, on_done, summaries: dict, started):
    """compare's work, filling ``summaries`` in controller order; returns the stop that ended it, or None."""
    with Staging(out, force=force) as tmp:
        jobs = []
        for c in controllers:
            (tmp / folder_name(c)).mkdir()
            # live viewers take the comparison's one recording, not each run's
            jobs.append((scenario, c, seed, str(tmp / folder_name(c)), command,
                         dataclasses.replace(art, spawn=False, connect=None, show_progress=False), started))
        stopped: BaseException | None = None
        workers = max(1, min(len(jobs), os.cpu_count() or 1))
        # spawn, not fork: a forked child can inherit a lock held by a thread of the parent (rerun's,
        # an encoder pipe's) and hang; spawned workers import teleop_mj afresh (~1 s)
        with ProcessPoolExecutor(max_workers=workers, initializer=worker_init, initargs=(os.getpid(),),
                                 mp_context=multiprocessing.get_context("spawn")) as pool:
            queue, running = list(jobs), set()
            while queue or running:
                try:
                    while queue and len(running) < workers and stopped is None:  # submit as workers free up
                        running.add(pool.submit(in_worker, _run, queue.pop(0)))
                    done, running = wait(running, timeout=0.2, return_when=FIRST_COMPLETED)
                    for fut in done:
                        try:
                            c, s = fut.result()
                        except (BrokenProcessPool, KeyboardInterrupt, Interrupted):
                            # a worker the stop ended before it answered (killed, or stopped in its compile)
                            if stopped is None and not stop_requested():  # a crash, or a worker stopped alone
                                raise
                            continue  # what it saved is kept below
                        summaries[c] = s
                        if on_done:
                            on_done(c, s)
                    if stopped is None:
                        check_stop()
                except (KeyboardInterrupt, Interrupted) as exc:
                    # stop cleanly: runs not started are dropped, running ones save what they computed
                    stopped, queue = exc, []
                    for proc in list(getattr(pool, "_processes", {}).values()):
                        if proc.is_alive():  # not a pid already reaped (and maybe reused)
                            with contextlib.suppress(ProcessLookupError):
                                os.kill(proc.pid, signal.SIGTERM)
        for c in controllers:
            if c not in summaries and stopped is not None:  # its answer was lost when the stop broke the pool
                with contextlib.suppress(OSError, ValueError):  # none, or torn: the run did not save
                    summaries[c] = json.loads((tmp / folder_name(c) / "summary.json").read_text(encoding="utf-8"))
            if c not in summaries:
                shutil.rmtree(tmp / folder_name(c), ignore_errors=True)
        ordered = {c: summaries.pop(c) for c in controllers if c in summaries}
        summaries.update(ordered)
        if stopped is not None:
            _stopped_by(getattr(stopped, "signal_name", "SIGINT"), summaries, tmp)
        comparison = {"command": command, "scenario": scenario.name, "seed": seed, "controllers": controllers,
                      "status": {c: s["status"] for c, s in summaries.items()},
                      "metrics": {c: s["metrics"] for c, s in summaries.items()},
                      "warnings": {c: s["warnings"] for c, s in summaries.items()},
                      "realtime_factor": {c: s["realtime_factor"] for c, s in summaries.items()}}
        write_json(tmp / "comparison.json", comparison)
        if stopped is None:
            results = {c: Result.load(tmp / folder_name(c)) for c in summaries if summaries[c]["status"] != "interrupted"}
            made: dict = {}
            try:
                write_compare_artifacts(tmp, results, art, made=made)
            except (KeyboardInterrupt, Interrupted) as exc:
                stopped = exc
                made["interrupted"] = getattr(exc, "signal_name", "SIGINT")
                note_written(tmp, made)
            comparison["artifacts"] = made
        if started is not None:
            comparison["command_wall_s"] = time.time() - started
        notes = "".join(f"- {c}: {w}\n" for c, s in summaries.items() for w in s["warnings"])
        (tmp / "comparison.md").write_text(
            f"# Comparison: scenario `{scenario.name}`\n\nCommand: `{command}`\n\n{table(summaries)}\n"
            + (f"\nWarnings:\n\n{notes}" if notes else ""), encoding="utf-8")
        write_json(tmp / "comparison.json", comparison)
    return stopped


def _stopped_by(name: str, summaries: dict, tmp: Path) -> None:
    """The runs a stop of the comparison ended were stopped by the SIGTERM it sent their workers: their
    summaries (and summary.json) name the signal the comparison got, the one the user sent."""
    for c, s in summaries.items():
        if s["status"] == "interrupted" and s.get("stop_signal") != name:
            said = str(s["message"])
            s["message"] = said.replace(str(s.get("stop_signal")), name, 1)
            s["warnings"] = [str(w).replace(said, s["message"]) for w in s.get("warnings", [])]
            s["stop_signal"] = name
            with contextlib.suppress(OSError):
                write_json(tmp / folder_name(c) / "summary.json", s)


def command_line(argv: list[str]) -> str:
    import shlex

    return "teleop-mj " + " ".join(shlex.quote(a) for a in argv) if argv else "teleop-mj"


