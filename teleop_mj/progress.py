"""A progress bar on stderr, for terminals only (the CLI decides when to show one); what the user sees
while numba compiles (``compiling``)."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import sys
import threading
import time
import warnings
from pathlib import Path


class Progress:
    """``bar(frac)`` redraws ``label [#####.....]  42.0%  eta 3.1 s``; frac = 1 ends the line."""

    def __init__(self, label: str):
        self.label = label
        self.t0 = time.perf_counter()

    def __call__(self, frac: float) -> None:
        width = 30
        done = int(frac * width)
        elapsed = time.perf_counter() - self.t0
        eta = elapsed * (1 - frac) / frac if frac > 0 else 0.0
        sys.stderr.write(f"\r{self.label:<16} [{'#' * done}{'.' * (width - done)}] {frac * 100:5.1f}%  eta {eta:5.1f} s")
        if frac >= 1.0:
            sys.stderr.write("\n")
        sys.stderr.flush()


def wanted(quiet: bool) -> bool:
    return not quiet and sys.stderr.isatty()


# ------------------------------------------------------------------ while numba compiles
# A load from numba's cache takes ~0.4 s (1.5-1.9 s on a 2-core machine at a load average of 9): a block still
# running after NOTICE_AFTER is a compile.
NOTICE_AFTER = 2.0  # s
# the compiled engine's cold compile when nothing was recorded yet: CPU s beyond a warm run, README "The first run"
FIRST_COMPILE_S = 20.0
RECORD = "teleop_mj-jit.json"  # beside the caches: per compiled thing, the key and seconds of its last compile
_notices = {"on": True, "said": False}  # said: a notice was written in this process (the CLI says so once)


def set_notices(on: bool) -> None:
    """Whether ``compiling`` says so on stderr (the CLI's --quiet and pool workers turn it off)."""
    _notices["on"] = bool(on)


class CompileStopped(KeyboardInterrupt):
    """SIGINT or SIGTERM while numba compiled: raised at once (not a stop request the run checks later),
    a KeyboardInterrupt so that no ``except Exception`` inside numba turns it into a compile error."""

    def __init__(self, signal_name: str, what: str):
        super().__init__(f"interrupted by {signal_name} while numba compiled {what}")
        self.signal_name, self.what = signal_name, what


def _record(path: Path) -> dict:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        return data if isinstance(data, dict) else {}
    except (OSError, ValueError):
        return {}


def notice(what: str, key: str, cache: Path, record: dict) -> str:
    """The one line said while ``what`` compiles: what, why (compared with the last compile recorded in
    ``record``: {what: {"key", "compile_s"}}) and about how long."""
    last = record.get(what) if isinstance(record.get(what), dict) else {}
    earlier = [p for p in cache.parent.glob("teleop_mj-jit-*") if p != cache]  # other sources' caches, if kept
    if not last and earlier:
        why = f"its sources changed since numba's cache in {cache.parent} was made"
    elif not last:
        why = f"its first run after an install (numba's cache {cache.parent} holds none of it)"
    elif last.get("key") != key:
        why = "its sources changed since the last compile (an edit, or a new version)"
    else:
        why = f"numba's cache {cache} does not hold it (cleared, or made by another numba or CPU)"
    took = last.get("compile_s")
    if isinstance(took, (int, float)) and took > 0:
        how = f"about {took:.0f} s (the last compile here took {took:.0f} s)"
    else:
        how = f"about {FIRST_COMPILE_S:.0f} s on an idle core (measured for the README)"
    return (f"teleop-mj: numba is compiling {what}, {why}: {how}, once (with anything else this run compiles);"
            f" later runs load it from the cache (~0.4 s) (Ctrl-C stops it)")


def _numba(category) -> bool:
    return getattr(category, "__module__", "").split(".")[0] in ("numba", "llvmlite")


@contextlib.contextmanager
def compiling(what: str, *, key: str, cache: Path):
    """Around every place numba compiles (or loads from its cache) teleop_mj's code:

    * after NOTICE_AFTER s (a compile, not a load) one line on stderr (``notice``); the time of a compile
      is recorded in ``cache.parent / RECORD`` for the next notice's estimate;
    * numba's own warnings (its pedantic NumbaIRAssumptionWarning asks the user to report a bug) are
      dropped; any other warning is shown as usual after the block;
    * SIGINT, and SIGTERM where it is a stop request (the CLI's, a pool worker's), raise CompileStopped at
      once: a compile is minutes of C and Python with no safe point to check, and nothing of the run
      exists yet. numba writes each cache file to a temporary name and renames it: an interrupted
      compile leaves the cache valid (the next run loads what was finished and compiles the rest).
    """
    from teleop_mj import errors

    if errors.stop_requested():  # a stop that came before: do not start minutes of work
        raise CompileStopped(errors.stop_requested(), what)
    t0 = time.perf_counter()
    said = threading.Event()

    def say() -> None:
        if _notices["on"] and not _notices["said"]:  # once a process: a run that compiles a block and the loop
            sys.stderr.write(notice(what, key, cache, _record(cache.parent / RECORD)) + "\n")
            sys.stderr.flush()
            _notices["said"] = True
        said.set()

    stopping: dict = {}  # the signal that asked to stop, once one did
    done = threading.Event()

    def stop(signum, frame) -> None:
        stopping.setdefault("sig", signum)
        if not done.is_set():
            raise CompileStopped(signal.Signals(signum).name, what)

    def kick() -> None:
        """A raise can land where Python drops it (a __del__, a weakref callback inside numba): signal the main
        thread again until one lands (or the block ends)."""
        while not done.wait(0.05):
            if "sig" in stopping:
                signal.pthread_kill(threading.main_thread().ident, stopping["sig"])

    def unraisable(u) -> None:  # a dropped CompileStopped is not an error to show: the next kick raises it again
        if not isinstance(u.exc_value, CompileStopped):
            hook(u)

    old, hook = {}, sys.unraisablehook
    kicker = threading.Thread(target=kick, name="teleop_mj-compile-stop", daemon=True)
    if threading.current_thread() is threading.main_thread():
        for sig, stops in ((signal.SIGINT, (signal.default_int_handler, errors.request_stop)),
                           (signal.SIGTERM, (errors.request_stop,))):
            if signal.getsignal(sig) in stops:
                old[sig] = signal.signal(sig, stop)
    timer = threading.Timer(NOTICE_AFTER, say)
    timer.daemon = True
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            if old:
                sys.unraisablehook = unraisable
                kicker.start()
            timer.start()
            yield
    finally:
        done.set()  # from here a signal only records itself: the handlers go back unhurried
        timer.cancel()
        if kicker.is_alive():
            kicker.join()
        for sig, handler in old.items():
            signal.signal(sig, handler)
        if old:
            sys.unraisablehook = hook
    if "sig" in stopping:  # every raise was dropped and the compile finished: stop now
        raise CompileStopped(signal.Signals(stopping["sig"]).name, what)
    for w in caught:
        if not _numba(w.category):
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno, source=w.source)
    if said.is_set():  # it compiled: its time is the next notice's estimate
        path = cache.parent / RECORD
        data = _record(path)
        data[what] = {"key": key, "compile_s": round(time.perf_counter() - t0, 1)}
        with contextlib.suppress(OSError):
            tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
            tmp.write_text(json.dumps(data, indent=1), encoding="utf-8")
            os.replace(tmp, path)
