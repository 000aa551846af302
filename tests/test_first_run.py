"""The first run after an install, as a new user meets it: numba's cache is empty (NUMBA_CACHE_DIR a new
folder), so `teleop-mj run` compiles the compiled engine. While it does, the command says so once on
stderr; no numba warning reaches the user; SIGINT and SIGTERM stop the compile (exit 130, 143) leaving no
output folder, and the cache stays valid: the next run compiles what was not finished and succeeds, the
one after loads it all. Real processes, real signals; the time to exit is measured by
scripts/compile_stop.py, not asserted here.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from teleop_mj import progress

ROOT = Path(__file__).resolve().parents[1]
NOTICE = "numba is compiling"  # the run's first compile (a controller block, or the engine's loop): said once


def _start(cache: Path, out: Path) -> subprocess.Popen:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "PYTHONPATH": str(ROOT)}
    return subprocess.Popen([sys.executable, "-m", "teleop_mj", "run", "--no-video", "--no-rerun", "--no-figures",
                             "--duration", "0.2", "--out", str(out)], env=env, cwd=out.parent,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _until_notice(proc: subprocess.Popen) -> list[str]:
    """stderr's lines up to and with the compile notice (all of them if the process ends without one)."""
    lines = []
    for line in proc.stderr:
        lines.append(line)
        if NOTICE in line:
            break
    return lines


@pytest.fixture(scope="module")
def cold(tmp_path_factory):
    """An empty numba cache and a folder for the runs' outputs, shared by the steps below in order."""
    root = tmp_path_factory.mktemp("first_run")
    (root / "cache").mkdir()
    (root / "work").mkdir()
    return root / "cache", root / "work"


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_during_the_first_compile_stops_it_and_leaves_nothing(cold, sig, code):
    cache, work = cold
    out = work / f"stopped-{sig.name}"
    proc = _start(cache, out)
    seen = _until_notice(proc)
    assert any(NOTICE in ln for ln in seen), f"no compile notice before the process ended: {''.join(seen)}"
    proc.send_signal(sig)
    rest, err = proc.communicate(timeout=120)
    stderr = "".join(seen) + err
    assert proc.returncode == code, stderr
    assert f"interrupted by {sig.name} while numba compiled " in stderr
    assert "Traceback" not in stderr
    assert sorted(p.name for p in work.iterdir() if sig.name in p.name) == []  # no folder, no staging, no lock


def test_the_first_complete_run_says_it_compiles_once_and_shows_no_numba_warning(cold):
    """After the interrupted compiles above: the cache they left is valid (this run compiles and succeeds)."""
    cache, work = cold
    out = work / "first"
    proc = _start(cache, out)
    _, err = proc.communicate(timeout=900)
    assert proc.returncode == 0, err
    notice = [ln for ln in err.splitlines() if NOTICE in ln]
    assert len(notice) == 1, err
    assert "about" in notice[0] and " s " in notice[0] and "Ctrl-C" in notice[0]  # how long, and how to stop it
    rest = [ln for ln in err.splitlines() if NOTICE not in ln]
    assert not any("numba" in ln.lower() or "warning" in ln.lower() for ln in rest), err
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "ok" and s["engine"]["name"] == "compiled" and s["engine"]["jit"] == "compiled"
    assert s["jit_load_s"] == pytest.approx(s["engine"]["compile_s"]) and s["jit_load_s"] > 1.0
    assert s["command_wall_s"] > s["jit_load_s"] + s["sim_wall_s"]  # from the process's start: imports too
    record = json.loads((cache / "teleop_mj-jit.json").read_text())["the compiled engine"]
    assert record["key"] == s["engine"]["jit_key"] and record["compile_s"] > 1.0  # the next notice's estimate


def test_the_next_run_loads_the_cache_without_a_notice(cold):
    cache, work = cold
    out = work / "second"
    proc = _start(cache, out)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert NOTICE not in err
    s = json.loads((out / "summary.json").read_text())
    assert s["engine"]["jit"] == "cached" and s["status"] == "ok"


def test_the_notice_says_why_and_how_long(tmp_path):
    cache = tmp_path / "teleop_mj-jit-abc"
    first = progress.notice("the compiled engine", "abc", cache, {})
    assert "first run after an install" in first and f"about {progress.FIRST_COMPILE_S:.0f} s" in first
    edited = progress.notice("the compiled engine", "abc", cache, {"the compiled engine": {"key": "old", "compile_s": 61.4}})
    assert "sources changed" in edited and "about 61 s (the last compile here took 61 s)" in edited
    cleared = progress.notice("the compiled engine", "abc", cache, {"the compiled engine": {"key": "abc", "compile_s": 30}})
    assert "does not hold it" in cleared and str(cache) in cleared and "about 30 s" in cleared
    other = progress.notice("the compiled plugin p.py", "abc", cache, {"the compiled engine": {"key": "x", "compile_s": 9}})
    assert "first run after an install" in other  # each compiled thing has its own record
    (tmp_path / "teleop_mj-jit-old").mkdir()  # an earlier version's cache, kept (NUMBA_CACHE_DIR is set)
    assert "sources changed" in progress.notice("the compiled engine", "abc", cache, {})


def _spin(seconds: float) -> None:
    """Python work a signal handler can interrupt (as numba's compiler is, between its C calls)."""
    import time

    end = time.monotonic() + seconds
    while time.monotonic() < end:
        sum(range(1000))


def test_a_signal_inside_the_block_raises_at_once_and_the_handlers_come_back(tmp_path):
    from teleop_mj import errors

    before = signal.getsignal(signal.SIGINT)
    with pytest.raises(progress.CompileStopped) as got:
        with progress.compiling("a test", key="k", cache=tmp_path / "c"):
            os.kill(os.getpid(), signal.SIGINT)
            _spin(5.0)
            pytest.fail("the block went on after SIGINT")
    assert got.value.signal_name == "SIGINT" and "while numba compiled a test" in str(got.value)
    assert signal.getsignal(signal.SIGINT) is before
    old = signal.signal(signal.SIGTERM, errors.request_stop)  # the CLI's: a stop request, here a raise
    try:
        with pytest.raises(progress.CompileStopped, match="SIGTERM"):
            with progress.compiling("a test", key="k", cache=tmp_path / "c"):
                os.kill(os.getpid(), signal.SIGTERM)
                _spin(5.0)
        assert signal.getsignal(signal.SIGTERM) is errors.request_stop and not errors.stop_requested()
    finally:
        signal.signal(signal.SIGTERM, old)


def test_a_raise_that_is_dropped_comes_again(tmp_path):
    """A raise can land where Python drops it (a __del__ inside numba): the signal comes again until one lands."""
    dropped = []
    with pytest.raises(progress.CompileStopped):
        with progress.compiling("a test", key="k", cache=tmp_path / "c"):
            try:
                os.kill(os.getpid(), signal.SIGINT)
                _spin(5.0)
            except progress.CompileStopped:
                dropped.append(1)  # swallowed, as an `except BaseException: pass` would
            _spin(5.0)
            pytest.fail("the block went on after its stop was dropped")
    assert dropped == [1]


def test_numba_warnings_are_dropped_and_others_shown(tmp_path):
    import warnings

    from numba.core.errors import NumbaIRAssumptionWarning

    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        with progress.compiling("a test", key="k", cache=tmp_path / "c"):
            warnings.warn(NumbaIRAssumptionWarning("variable 'x' is not in scope"))
            warnings.warn("something of the user's", UserWarning)
    assert [str(w.message) for w in seen] == ["something of the user's"]
