"""`teleop-mj sweep`: the sweep file's checks, the points, the durable table, resuming after Ctrl-C
and kill -9, failing points as rows, kept run folders, the summary figure."""

import contextlib
import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from teleop_mj import metrics, scenario
from teleop_mj.engine import simulate
from teleop_mj.sweep import command, points, spec
from teleop_mj.sweep.table import NAME, Table, read

SHORT = '"sim.duration" = 0.3'


def write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def sweep(capsys, *argv, quiet: bool = True) -> tuple[int, str]:
    code = command.main(["sweep", *map(str, argv), *(["--quiet"] if quiet else [])])
    return code, capsys.readouterr().err


def rows_of(out: Path) -> list[dict]:
    with open(out / NAME, newline="") as f:
        return list(csv.DictReader(f))


# --- the sweep file -------------------------------------------------------------------------------

@pytest.mark.parametrize("text, named", [
    ('controlers = ["endob"]', "'controlers'"),
    ('[grid]\n"observer.o_X" = [1.0]', "'observer.o_X'"),
    ('[grid]\n"observer.o_P" = []', "[grid] 'observer.o_P'"),
    ('[random]\nn = 3\n"plant.da_m" = [0.3, 0.1]', "low 0.3 > high 0.1"),
    ('[random]\n"plant.da_m" = [0.0, 0.1]', "no n"),
    ('controllers = ["endob", "nope"]', "'nope'"),
    ('seeds = []', "seeds"),
    ('[random]\nn = 2\n"plant.da_m" = [0.5, 1.5]', "plant.da_m"),  # samples >= 1: the inertia turns negative
    ('[set]\n"teleop.beta" = "x"', "teleop.beta"),
    ('[grid]\n"observer.o_P" = [1.0]\n[figure]\nx = "plant.db_m"', "[figure] x"),
    ('[grid]\n"observer.o_P" = [1.0]\n[set]\n"observer.o_P" = 2.0', "'observer.o_P' is in [set] and in [grid]"),
])
def test_bad_sweep_files_exit_2_naming_the_key(tmp_path, capsys, text, named):
    code, err = sweep(capsys, write(tmp_path, text), "--out", tmp_path / "o")
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("teleop-mj: error: ") and named in lines[0], err
    assert not (tmp_path / "o").exists()  # refused before anything ran


def test_bad_options_exit_2(tmp_path, capsys):
    f = write(tmp_path, SHORT.join(["[set]\n", ""]))
    code, err = sweep(capsys, f, "--out", tmp_path / "o", "--executor", "ray")
    assert code == 2 and "--executor" in err and "invalid choice" in err
    code, err = sweep(capsys, f, "--out", tmp_path / "o", "--address", "tcp://127.0.0.1:8786")
    assert code == 2 and "--executor dask" in err
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "mine.txt").write_text("x")
    code, err = sweep(capsys, f, "--out", tmp_path / "full")
    assert code == 2 and "holds no sweep" in err


def test_expansion_counts_ranges_and_stable_keys(tmp_path):
    text = ('controllers = ["endob", "ndob"]\nseeds = [0, 1]\n[grid]\n"observer.o_P" = [50.0, 100.0, 200.0]\n'
            '[random]\nn = 4\n"plant.da_m" = [0.0, 0.3]\n"plant.db_m" = [-0.3, 0.0]\n')
    sw = spec.load(write(tmp_path, text))
    pts = points.expand(sw)
    assert len(pts) == 3 * 4 * 2 * 2 and [p.index for p in pts] == list(range(len(pts)))
    assert len({p.key for p in pts}) == len(pts)
    da = {dict(p.values)["plant.da_m"] for p in pts}
    db = {dict(p.values)["plant.db_m"] for p in pts}
    assert len(da) == len(db) == 4 and all(0 <= v <= 0.3 for v in da) and all(-0.3 <= v <= 0 for v in db)
    assert all(p.scenario.plant.da_m == dict(p.values)["plant.da_m"] for p in pts)
    assert [p.key for p in points.expand(spec.load(write(tmp_path, text)))] == [p.key for p in pts]
    # a larger n adds points and keeps the old ones (their keys), so a resumed sweep can grow
    grown = points.expand(spec.load(write(tmp_path, text.replace("n = 4", "n = 6"))))
    assert {p.key for p in pts} < {p.key for p in grown}
    # the key is of the settings, not of the name or the order in the file
    sc = pts[0].scenario
    assert points.point_key(sc, "endob", 0) == points.point_key(scenario.Scenario(**{**sc.__dict__, "name": "x"}),
                                                                 "endob", 0)
    assert points.point_key(sc, "endob", 0) != points.point_key(sc, "endob", 1)
    # unquoted dotted keys are TOML tables: the same sweep
    plain = text.replace('"observer.o_P"', "observer.o_P").replace('"plant.da_m"', "plant.da_m")
    assert [p.key for p in points.expand(spec.load(write(tmp_path, plain)))] == [p.key for p in pts]


# --- the table ------------------------------------------------------------------------------------

def test_table_widens_its_header_cuts_a_torn_line_and_never_duplicates(tmp_path):
    with Table(tmp_path) as t:
        t.append({"point": "a", "status": "error", "message": 'x, "y"'})
        t.append({"point": "b", "status": "ok", "message": "", "e_P": 1e-12 / 3})
        t.append({"point": "b", "status": "ok", "message": "", "e_P": 2.0})  # a second time: ignored
    with open(tmp_path / NAME, "ab") as f:
        f.write(b"c,ok,,0.1")  # the row a kill -9 cut in the middle
    header, rows = read(tmp_path)
    assert header == ["point", "status", "message", "e_P"]
    assert [r["point"] for r in rows] == ["a", "b"] and rows[0]["message"] == 'x, "y"'
    assert float(rows[1]["e_P"]) == 1e-12 / 3  # bit for bit
    with Table(tmp_path) as t:  # opening for writing truncates the torn line
        assert set(t.done) == {"a", "b"}
        with pytest.raises(ValueError, match="another sweep"):
            Table(tmp_path).__enter__()
    assert (tmp_path / NAME).read_bytes().endswith(b"\n")
    df = pd.read_csv(tmp_path / NAME)
    assert list(df["point"]) == ["a", "b"] and np.isnan(df["e_P"][0])


# --- whole sweeps ---------------------------------------------------------------------------------

def test_sweep_rows_failures_resume_keep_and_figure(tmp_path, capsys):
    # 2 grid values x 2 controllers, plus a diverging and a raising point (an extra grid key)
    f = write(tmp_path, f'controllers = ["endob", "ndob"]\n[figure]\nmetric = "f_e_max_N"\n[set]\n{SHORT}\n'
                        '[grid]\n"observer.o_P" = [50.0, 100.0]\n"plant.tau_ext" = [0.1, 1e4]\n')
    out = tmp_path / "o"
    code, err = sweep(capsys, f, "--out", out, "--workers", "2", "--keep", "metrics")
    assert code == 0, err
    rows = rows_of(out)
    assert len(rows) == 8 and [int(r["index"]) for r in rows] == list(range(8))
    bad = [r for r in rows if r["plant.tau_ext"] == "10000.0"]
    assert {r["status"] for r in bad} == {"diverged"} and all("diverged at t =" in r["message"] for r in bad)
    good = [r for r in rows if r["plant.tau_ext"] == "0.1"]
    assert {r["status"] for r in good} == {"ok"} and all(float(r["wall_s"]) > 0 for r in good)
    # a row holds what the run itself gives
    r = good[0]
    sc = scenario.load("lift").replace({"sim.duration": 0.3, "observer.o_P": float(r["observer.o_P"]),
                                        "plant.tau_ext": 0.1})
    m = metrics.compute(simulate(sc, r["controller"], seed=int(r["seed"])))
    assert float(r["f_e_max_N"]) == m["f_e_max_N"] and float(r["tau_s_total_variation"]) == m["tau_s_total_variation"]
    assert r["point"] == points.point_key(sc, r["controller"], 0)
    # pandas reads it as it is: one row per point, numbers as numbers
    df = pd.read_csv(out / NAME)
    assert len(df) == 8 and df["f_e_max_N"].dtype == float and set(df["controller"]) == {"endob", "ndob"}
    # --keep metrics: each point's summary.json, nothing else
    kept = sorted((out / "runs").iterdir())
    assert [k.name for k in kept] == sorted(r["point"] for r in rows)
    assert all(sorted(p.name for p in k.iterdir()) == ["summary.json"] for k in kept)
    assert (out / "summary.png").stat().st_size > 0
    # resumed: nothing to run, the table unchanged
    before = (out / NAME).read_bytes()
    t0 = time.perf_counter()
    code, err = sweep(capsys, f, "--out", out)
    assert code == 0 and (out / NAME).read_bytes() == before and time.perf_counter() - t0 < 5
    # a point that raises is a row too; and the sweep grows by the new points only
    f2 = write(tmp_path, f.read_text() + '"passivity.tdpa" = [false, true]\n')
    code, err = sweep(capsys, f2, "--out", out, "--workers", "2")
    assert code == 0, err
    rows2 = rows_of(out)
    assert len(rows2) == 16 and len({r["point"] for r in rows2}) == 16
    assert [int(r["index"]) for r in rows2] == list(range(16))
    # the 8 points done before are the passivity.tdpa = false ones (same settings): kept, not run again
    assert {r["point"]: r["wall_s"] for r in rows2 if r["passivity.tdpa"] == "False"} == \
        {r["point"]: r["wall_s"] for r in rows}
    raised = [r for r in rows2 if r["passivity.tdpa"] == "True"]
    assert {r["status"] for r in raised} == {"error"} and all("ValueError" in r["message"] for r in raised)


def test_summary_figure_lines_and_heat_map(tmp_path, capsys):
    from teleop_mj.sweep import figure

    base = f'controllers = ["endob", "ndob"]\n[set]\n{SHORT}\n[figure]\nmetric = "f_e_max_N"\n'
    header = ["point", "controller", "observer.o_P", "plant.da_m", "f_e_max_N"]
    rng = np.random.default_rng(0)
    rows = [{"point": str(i), "controller": c, "observer.o_P": repr(o), "plant.da_m": repr(d),
             "f_e_max_N": repr(float(rng.uniform(1, 1e3)))}
            for i, (c, o, d) in enumerate((c, o, d) for c in ("endob", "ndob") for o in (50.0, 100.0)
                                          for d in (0.0, 0.1, 0.2))]
    one = spec.load(write(tmp_path, base + '[grid]\n"observer.o_P" = [50.0, 100.0]\n', "one.toml"))
    assert one.figure == {"metric": "f_e_max_N", "x": "observer.o_P"}
    assert figure.draw(one, header, rows, tmp_path / "one.png") == ""
    two = spec.load(write(tmp_path, base + '[grid]\n"observer.o_P" = [50.0, 100.0]\n"plant.da_m" = [0.0, 0.1, 0.2]\n',
                          "two.toml"))
    assert two.figure == {"metric": "f_e_max_N", "x": "observer.o_P", "y": "plant.da_m"}
    assert figure.draw(two, header, rows, tmp_path / "two.png") == ""
    from PIL import Image
    for name in ("one.png", "two.png"):
        assert Image.open(tmp_path / name).size[0] > 400
    assert "not in the table" in figure.draw(one, header[:-1], rows, tmp_path / "x.png")


def _start(f: Path, out: Path, started: list, workers: int = 2) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    proc = subprocess.Popen([sys.executable, "-m", "teleop_mj.sweep", "sweep", str(f), "--out", str(out),
                             "--workers", str(workers), "--quiet"], env=env, start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    started.append(proc)
    return proc


# a state to reach, not a pace: the bound only ends a test whose sweep hangs or crashed
HANG = 600.0  # s


def _wait_rows(out: Path, n: int, proc: subprocess.Popen) -> int:
    deadline = time.monotonic() + HANG
    while time.monotonic() < deadline:
        if (out / NAME).exists():
            done = len(rows_of(out))
            if done >= n:
                return done
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    raise AssertionError(f"the sweep wrote fewer than {n} rows in {HANG:g} s")


def _stat(pid: int) -> tuple[str, int, int] | None:
    """(state, parent pid, start time) of a live process from /proc, or None once it is gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text[text.rindex(")") + 2:].split()
    return (fields[0], int(fields[1]), int(fields[19])) if fields[0] not in "ZX" else None  # a zombie has exited


def _children(pid: int) -> dict[int, int]:
    """{pid: start time} of the processes whose parent is ``pid``."""
    kids = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit() and (st := _stat(int(d.name))) is not None and st[1] == pid:
            kids[int(d.name)] = st[2]
    return kids


def _cmdline(pid: int) -> str:
    with contextlib.suppress(OSError):
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    return ""


MANY = f'controllers = ["endob", "ndob"]\nseeds = [0, 1, 2]\n[set]\n"sim.duration" = 0.4\n' \
       '[grid]\n"observer.o_P" = [50.0, 100.0, 150.0, 200.0]\n'  # 24 points


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT])
def test_killed_sweep_resumes_with_every_point_once(tmp_path, capsys, started, sig):
    """kill -9 (or Ctrl-C) of the whole sweep, workers too, mid-way: every finished row survives;
    the same command again completes it with every point exactly once."""
    f, out = write(tmp_path, MANY), tmp_path / "o"
    proc = _start(f, out, started)
    _wait_rows(out, 3, proc)
    os.killpg(proc.pid, sig)
    _, err = proc.communicate(timeout=HANG)  # a stop waits for the workers' last rows (STOP_GRACE at most)
    if sig == signal.SIGINT:
        assert proc.returncode == 130 and "run the same command again" in err.decode(), err
    before = {r["point"]: r for r in rows_of(out)}
    assert 3 <= len(before) < 24  # killed mid-way, and the rows written are whole
    code, err = sweep(capsys, f, "--out", out, "--workers", "2", quiet=False)
    assert code == 0, err
    assert f"{len(before)} of 24 points already" in err
    after = rows_of(out)
    keys = [r["point"] for r in after]
    assert len(keys) == 24 and len(set(keys)) == 24
    assert set(keys) == {p.key for p in points.expand(spec.load(f))}
    assert all(r["status"] == "ok" for r in after)
    assert all(before[r["point"]] == r for r in after if r["point"] in before)  # not run again


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads the process table from /proc")
def test_workers_and_resource_tracker_die_with_a_killed_sweep(tmp_path, started):
    """kill -9 of the sweep's process alone (not its group): its pool workers, mid-point, and
    multiprocessing's resource tracker exit too, instead of living on as orphans."""
    f, out = write(tmp_path, MANY), tmp_path / "o"
    proc = _start(f, out, started)
    _wait_rows(out, 1, proc)  # the workers are up and on their next points
    kids = _children(proc.pid)
    kinds = sorted("resource_tracker" if "resource_tracker" in _cmdline(k) else
                   "worker" if "spawn_main" in _cmdline(k) else _cmdline(k) for k in kids)
    assert kinds == ["resource_tracker", "worker", "worker"], kinds
    os.kill(proc.pid, signal.SIGKILL)
    assert proc.wait() == -signal.SIGKILL
    # SIGKILL of the workers comes from the kernel at once (PR_SET_PDEATHSIG); the tracker exits
    # when the last of them closes its pipe: seconds at most, even on a loaded machine
    deadline = time.monotonic() + 20
    alive = kids
    while alive and time.monotonic() < deadline:
        alive = {k: t for k, t in kids.items() if (st := _stat(k)) is not None and st[2] == t}
        time.sleep(0.05)
    assert not alive, {k: _cmdline(k) for k in alive}
    assert len(rows_of(out)) < 24  # killed mid-way


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads the process table from /proc")
def test_a_worker_without_prctl_dies_with_its_parent_too(started):
    """Where prctl(PR_SET_PDEATHSIG) is not available (not Linux), a thread watching os.getppid()
    ends the orphan."""
    worker = ("import os, sys, time; from teleop_mj.runner import worker_init; sys.platform = 'darwin';"
              " worker_init(os.getppid()); print('ready', flush=True); time.sleep(600)")
    parent = ("import subprocess, sys; p = subprocess.Popen([sys.executable, '-c', sys.argv[1]]);"
              " print(p.pid, flush=True); p.wait()")
    proc = subprocess.Popen([sys.executable, "-c", parent, worker], stdout=subprocess.PIPE, text=True,
                            start_new_session=True)
    started.append(proc)
    lines = {proc.stdout.readline().strip() for _ in range(2)}  # the worker's pid, and its "ready"
    assert "ready" in lines, lines
    pid = int((lines - {"ready"}).pop())
    assert _stat(pid) is not None
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    deadline = time.monotonic() + 20  # the watch looks every 0.5 s: seconds at most, on a loaded machine
    while _stat(pid) is not None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert _stat(pid) is None


@pytest.mark.parametrize("seconds, shown", [
    (0.0, "0s"), (0.4, "0s"), (0.5, "1s"), (59.4, "59s"), (59.5, "1m00s"), (60.0, "1m00s"), (779.6, "13m00s"),
    (839.5, "14m00s"), (839.4, "13m59s"), (3599.4, "59m59s"), (3599.6, "1h00m00s"), (7384.0, "2h03m04s"),
    (float("nan"), "--")])
def test_the_eta_rounds_once_then_splits(seconds, shown):
    """The ETA printed 13m60s: minutes and seconds were rounded apart."""
    assert command.duration(seconds) == shown
