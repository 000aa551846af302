"""`teleop-mj sweep FILE.toml --out DIR`: every point of a sweep file into DIR/results.csv.

DIR holds ``results.csv`` (one row per point), ``sweep.toml`` (the sweep file as first run),
``summary.png`` (the summary figure) and, with ``--keep``, ``runs/<point>/`` (the run folders:
``metrics`` keeps summary.json, ``timeseries`` adds timeseries.npz, ``all`` adds figures/ and
recording.rrd). Running the same command again runs only the points missing from the table.
"""

from __future__ import annotations

import argparse
import math
import shutil
import sys
import time
from pathlib import Path

from teleop_mj.errors import Interrupted
from teleop_mj.sweep import executors, spec
from teleop_mj.sweep.points import KEEP, expand
from teleop_mj.sweep.table import NAME, Table, read
from teleop_mj.usage import EXIT_BAD_INPUT, EXIT_INTERRUPTED, BadInput, Parser

COPY = "sweep.toml"


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--workers {text!r}: must be an integer") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"--workers {text!r}: must be >= 1")
    return v


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("sweep", help="run every point of a sweep file (grid, random samples) into one table")
    p.add_argument("file", metavar="FILE.toml", help="the sweep file (scenario, controllers, seeds, [set], [grid],"
                   " [random], [figure])")
    p.add_argument("--out", type=Path, required=True, metavar="DIR",
                   help="results folder; the same command again resumes it")
    p.add_argument("--workers", type=_positive_int, metavar="N",
                   help="worker processes (default: every core; with --address: the cluster's own)")
    p.add_argument("--executor", choices=executors.EXECUTORS, default="local",
                   help="local: a process pool here (default); dask: a Dask cluster (--address, or a local one)")
    p.add_argument("--address", metavar="ADDR", help="Dask scheduler, e.g. tcp://127.0.0.1:8786 (with --executor dask)")
    p.add_argument("--keep", choices=KEEP, help="also keep each point's run folder in DIR/runs/")
    p.add_argument("--quiet", action="store_true", help="no progress bar, no summary lines")
    return p


def _check_out(out: Path) -> None:
    here = Path.cwd().resolve()
    full = out.resolve()
    if full == here or full in here.parents:
        raise ValueError(f"--out {out} is the current folder or one of its parents: give a new folder")
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} is a file: give a folder")
    if out.is_dir() and any(out.iterdir()) and not (out / NAME).exists() and not (out / COPY).exists():
        raise ValueError(f"--out {out} is not empty and holds no sweep ({NAME}): choose another folder")


def duration(seconds: float) -> str:
    """An ETA as ``42s``, ``13m05s`` or ``2h03m00s``: rounded once to whole seconds, then split (rounding
    the minutes and the seconds apart printed 13m60s); ``--`` when unknown (NaN)."""
    if seconds != seconds:
        return "--"
    total = math.floor(max(seconds, 0.0) + 0.5)
    h, rest = divmod(total, 3600)
    m, s = divmod(rest, 60)
    return f"{h}h{m:02d}m{s:02d}s" if h else f"{m}m{s:02d}s" if m else f"{s}s"


class Bar:
    """``sweep [#####.....]  12/40  1 failed  eta 1m20s`` on stderr; the ETA from this session's pace."""

    def __init__(self, total: int, done: int, show: bool):
        self.total, self.done, self.new, self.failed, self.show = total, done, 0, 0, show
        self.t0 = time.perf_counter()

    def __call__(self, row: dict) -> None:
        self.done += 1
        self.new += 1
        self.failed += row["status"] != "ok"
        self.draw()

    def draw(self) -> None:
        if not self.show:
            return
        width = 30
        filled = int(width * self.done / max(self.total, 1))
        elapsed = time.perf_counter() - self.t0
        eta = elapsed / self.new * (self.total - self.done) if self.new else float("nan")
        shown = duration(eta)
        failed = f"  {self.failed} failed" if self.failed else ""
        sys.stderr.write(f"\rsweep [{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total}{failed}"
                         f"  eta {shown:>6}")
        if self.done >= self.total:
            sys.stderr.write("\n")
        sys.stderr.flush()


def run(args, argv) -> int:
    from teleop_mj import runner

    sweep = spec.load(args.file)
    if args.address is not None and args.executor != "dask":
        raise ValueError("--address is the Dask scheduler's: add --executor dask, or drop --address")
    out: Path = args.out
    _check_out(out)
    points = expand(sweep, keep=args.keep, out=out.resolve(), command=runner.command_line(argv))
    workers = args.workers or executors.workers_default()
    # a scheduler named by --address is reached before the output folder is made: refused, it leaves nothing
    early = executors.connect(args.address, workers) if args.executor == "dask" and args.address else None
    try:
        return _sweep(args, sweep, points, out, workers, early)
    finally:
        if early is not None:
            executors.close(*early)


def _sweep(args, sweep, points, out: Path, workers: int, early) -> int:
    from teleop_mj.progress import wanted

    say = (lambda text: None) if args.quiet else (lambda text: print(text, file=sys.stderr))
    with Table(out) as table:
        if not (out / COPY).exists():
            shutil.copyfile(args.file, out / COPY)
        for stale in (out / "runs").glob(".*.partial-*"):  # a run folder a killed sweep left half-written
            shutil.rmtree(stale, ignore_errors=True)
        todo = [p for p in points if p.key not in table.done]
        if len(todo) < len(points):
            say(f"sweep: {len(points) - len(todo)} of {len(points)} points already in {out / NAME};"
                f" running the other {len(todo)}")
        bar = Bar(len(points), len(points) - len(todo), wanted(args.quiet))

        def on_row(row: dict) -> None:
            if row["status"] == "interrupted":  # not a result: it runs again on resume
                return
            table.append(row)
            bar(row)

        try:
            if todo:
                if args.executor == "local":  # compiled here once: the workers load the cache, not compile it each
                    from teleop_mj.runner import warm

                    warm(todo[0].scenario, sorted({p.controller for p in todo}))
                bar.draw()
                _execute(args, todo, min(workers, len(todo)), on_row, early)
        except (KeyboardInterrupt, Interrupted):
            if bar.show:
                sys.stderr.write("\n")
            print(f"teleop-mj: sweep stopped with {bar.done} of {len(points)} points in {out / NAME}:"
                  " run the same command again to resume", file=sys.stderr)
            raise
        table.compact({p.key: {"index": p.index, **dict(p.values)} for p in points})
        keys = {p.key for p in points}
        rows = [r for r in table.done.values() if r["point"] in keys]
        from teleop_mj.sweep import figure  # matplotlib: only when the figure is drawn

        why = figure.draw(sweep, table.header, rows, out / figure.NAME)
    counts: dict[str, int] = {}
    for r in rows:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    say(f"sweep: {len(rows)} points ({', '.join(f'{n} {s}' for s, n in sorted(counts.items()))}):"
        f" {out / NAME}" + (f"; {why}" if why else f", {out / figure.NAME}"))
    return 0


def _execute(args, todo: list, workers: int, on_row, early) -> None:
    if args.executor == "local":
        executors.run_local(todo, workers=workers, on_row=on_row)
        return
    if early is not None:  # the scheduler at --address, reached before anything was written
        executors.run_dask(todo, client=early[0], on_row=on_row)
        return
    client, cluster = executors.connect(None, workers)
    try:
        executors.run_dask(todo, client=client, on_row=on_row)
    finally:
        executors.close(client, cluster)


def main(argv: list[str] | None = None) -> int:
    """``python -m teleop_mj.sweep sweep FILE ...``: this command alone, with teleop-mj's exit codes
    and error handling (what ``teleop-mj sweep`` does once teleop_mj.cli dispatches to ``run``)."""
    import signal
    import threading

    from teleop_mj.errors import clear_stop, request_stop

    argv = list(sys.argv[1:] if argv is None else argv)
    clear_stop()
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, request_stop) if main_thread else None
    try:
        parser = Parser(prog="teleop-mj")
        add_parser(parser.add_subparsers(dest="command", required=True, parser_class=Parser))
        args = parser.parse_args(argv)
        return run(args, argv)
    except (BadInput, ValueError) as exc:
        print(f"teleop-mj: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except SystemExit as exc:
        return int(exc.code or 0)
    except (KeyboardInterrupt, Interrupted) as exc:
        return EXIT_INTERRUPTED.get(getattr(exc, "signal_name", "SIGINT"), 130)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


__all__ = ["add_parser", "run", "main", "read"]
