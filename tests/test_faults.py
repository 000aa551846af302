"""Runs that go wrong: divergence, MuJoCo warnings, interruption; they stop cleanly and keep their results."""

import contextlib
import json
import math
import os
import pty
import re
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import mujoco
import numpy as np
import pytest

from teleop_mj.cli import main
from teleop_mj.control.controller import make_controller
from teleop_mj.physics.plant import LiftPlant
from teleop_mj.scenario import preset
from teleop_mj import metrics
from teleop_mj.engine import simulate

LIFT = preset("lift")
NO_ARTIFACTS = ["--no-video", "--no-rerun", "--no-figures", "--quiet"]


@pytest.mark.parametrize("key, value, signal, cause", [
    # K_e = 1e11 on the 80 kg body: w dt = 3.5 at dt = 1e-4, beyond explicit integration's reach
    ("contact.K_e", 1e11, "f_e", "N is outside the rig's range [0, 1e+06]: the body contact force blew up"
                                 " (dt too coarse for K_e?)"),
    # K_h = 1e14 on the 0.2525 kg hand: the first step's force is already millions of newtons
    ("contact.K_h", 1e14, "f_h", "N is outside the rig's range [-1e+06, 0]: the hand contact force blew up"
                                 " (dt too coarse for K_h?)"),
])
def test_an_unstable_step_diverges_with_time_signal_and_cause(key, value, signal, cause):
    """A contact too stiff for the step: the run stops at the force that blew up and names the step as the cause
    (not the operator, who still holds the master)."""
    r = simulate(LIFT.replace({key: value, "sim.duration": 2.0}), "endob")
    assert r.status == "diverged"
    head = f"diverged at t = {r.t[-1] + r.control_dt:.4f} s: {signal} = "
    assert r.message.startswith(head), r.message
    assert r.message.endswith(cause), r.message
    assert "operator" not in r.message
    assert 0 < len(r.t) < 20000 and r.steps == len(r.t)
    assert all(np.isfinite(r[k][:-1]).all() for k in ("s_h", "s_m", "s_s", "s_e"))


def test_cli_diverged_run_exits_4_and_saves_partial_results(tmp_path, capsys):
    out = tmp_path / "r"
    code = main(["run", "--out", str(out), "--set", "contact.K_h=1e8", "--duration", "2", *NO_ARTIFACTS])
    err = capsys.readouterr().err
    assert code == 4
    assert err.count("\n") == 1 and "diverged at t = " in err and "partial results saved" in err
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "diverged" and s["message"] in err
    ts = np.load(out / "timeseries.npz")
    assert 0 < len(ts["t"]) == s["samples"] < 20000


class _Poke:
    """A controller that does something to the run at time t_at (tests only)."""

    def __init__(self, scenario, plant, t_at, action):
        self.inner = make_controller("endob", scenario, l_m=plant.l_m, l_s=plant.l_s, dt=scenario.sim.dt)
        self.name, self.t_at, self.action, self.plant = "endob", t_at, action, plant
        self.u_P = self.u_F = self.d_P_hat = self.d_F_hat = self.saturated = 0.0

    def reset(self):
        self.inner.reset()

    def step(self, m):
        if m.t >= self.t_at:
            self.action(self.plant)
        out = self.inner.step(m)
        for k in ("u_P", "u_F", "d_P_hat", "d_F_hat", "saturated"):
            setattr(self, k, getattr(self.inner, k))
        return out


def _warn(plant):
    plant.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number += 1


def _interrupt(plant):
    raise KeyboardInterrupt


@pytest.mark.parametrize("action, status, text", [
    (_warn, "diverged", "MuJoCo warning mjWARN_BADQACC"),
    (_interrupt, "interrupted", "interrupted by SIGINT at t = 0.0500 s"),
])
def test_warning_or_interrupt_stops_the_run_with_partial_results(action, status, text):
    sc = LIFT.replace({"sim.duration": 1.0})
    plant = LiftPlant(sc)
    r = simulate(sc, _Poke(sc, plant, 0.05, action), plant=plant)
    assert r.status == status and text in r.message
    assert 0.049 <= r.t[-1] <= 0.06 and len(r.t) == len(r["d_P"]) and np.isfinite(r["d_P"]).all()


def test_decimated_log_keeps_exact_disturbances():
    """log_every > 1: d_P, d_F still come from one control step's differences, equal to the full log's;
    torque variation and saturation still count every control step."""
    sc = LIFT.replace({"sim.duration": 0.5})
    full, dec = simulate(sc, "endob"), simulate(sc.replace({"sim.log_every": 7}), "endob")
    assert len(dec.t) == math.ceil(5000 / 7) and dec.sample_dt == pytest.approx(7e-4)
    for name in ("t", "s_e", "f_e", "e_P", "d_P", "d_F", "d_P_hat", "tau_s"):
        assert np.array_equal(dec[name], full[name][::7]), name
    mf, md = metrics.compute(full), metrics.compute(dec)
    for key in ("tau_m_total_variation", "tau_s_total_variation", "saturated_fraction"):
        assert md[key] == pytest.approx(mf[key], rel=1e-9), key
    assert mf["saturated_fraction"] > 0  # the start saturates: the check is not of zeros


def test_a_controller_without_the_logged_attributes_is_refused_up_front():
    class Bare:
        name = "bare"

        def reset(self):
            pass

        def step(self, m):
            return 0.0, 0.0

    with pytest.raises(TypeError, match="lacks the attributes u_P, u_F, d_P_hat, d_F_hat, saturated"):
        simulate(LIFT.replace({"sim.duration": 0.01}), Bare())


def test_the_levers_drift_once_the_operator_lets_go():
    """After the path ends (t = 10 s) the hand leaves the master: nothing holds the levers' negative
    stiffness, they drift away, and the run says so (all three methods behave alike)."""
    r = simulate(LIFT.replace({"sim.duration": 25.0, "sim.log_every": 100}), "baseline")
    assert r.status == "diverged" and 12 < r.t[-1] < 30
    assert "the operator's path ended at t = 10 s: its hand no longer holds the master" in r.message


# waits end on a state (a progress bar mid-way, a marker file); this bound only ends a test that hangs
HANG = 600.0  # s
# runs the signal must catch mid-way: 1000 s simulated (minutes even for the compiled engine), the
# operator lifting all along (alone, the levers drift away once its hand lets go), logged at 100 Hz
LONG = ["--duration", "1000", "--set", "operator.cycles=100", "--set", "sim.log_every=100"]


class OnTerminal:
    """``python -m teleop_mj ARGS`` with stderr on a pseudo-terminal, so that it draws its progress
    bars: a test waits for a bar to show a run mid-way, not for some seconds."""

    def __init__(self, argv: list, started: list):
        master, slave = pty.openpty()
        self.proc = subprocess.Popen([sys.executable, "-m", "teleop_mj", *map(str, argv)], stdin=subprocess.DEVNULL,
                                     stdout=subprocess.DEVNULL, stderr=slave, start_new_session=True)
        started.append(self.proc)
        os.close(slave)
        self.fd, self.text = master, ""

    def _read(self) -> bool:
        """Take what the process wrote (within 0.1 s); False once it closed the terminal."""
        if select.select([self.fd], [], [], 0.1)[0]:
            try:
                chunk = os.read(self.fd, 1 << 16)
            except OSError:  # EIO: the other end is closed
                chunk = b""
            if not chunk:
                return False
            self.text += chunk.decode(errors="replace")
        return True

    def wait_for_bar(self, label: str) -> None:
        """Until the progress bar ``label`` shows more than 0 % done."""
        bar = re.compile(rf"{re.escape(label)}\s+\[[#.]+\]\s+(\d+\.\d)%")
        deadline = time.monotonic() + HANG
        while not any(float(x) > 0 for x in bar.findall(self.text)):
            assert self._read() and time.monotonic() < deadline, f"no {label} bar mid-way: {self.text!r}"

    def finish(self) -> str:
        """What it wrote until it exited, with plain line ends."""
        deadline = time.monotonic() + HANG
        while self._read() and time.monotonic() < deadline:
            pass
        self.proc.wait(timeout=HANG)
        os.close(self.fd)
        return self.text.replace("\r\n", "\n")


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_signal_stops_the_cli_cleanly(tmp_path, started, sig, code):
    out = tmp_path / "r"
    term = OnTerminal(["run", *LONG, "--out", out, "--no-video", "--no-rerun", "--no-figures"], started)
    term.wait_for_bar("lift/endob")  # the simulation loop runs
    os.kill(term.proc.pid, sig)
    err = term.finish()
    assert term.proc.returncode == code, err
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "interrupted" and s["stop_signal"] == signal.Signals(sig).name
    assert s["engine"]["name"] == "compiled"
    assert 0 < s["samples"] and 0 < s["simulated_s"] < s["duration_s"]
    assert f"interrupted by {signal.Signals(sig).name}" in err and "Traceback" not in err
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_ctrl_c_while_rendering_keeps_the_finished_run(tmp_path, started):
    """The simulation is done and its summary written when the video starts: Ctrl-C keeps them."""
    out = tmp_path / "r"
    # 20 s: 600 frames to render, caught mid-way
    term = OnTerminal(["run", "--duration", "20", "--set", "operator.cycles=2", "--set", "sim.log_every=10",
                       "--out", out, "--no-rerun", "--no-figures"], started)
    term.wait_for_bar("video")
    term.proc.send_signal(signal.SIGINT)
    err = term.finish()
    assert term.proc.returncode == 130, err
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "ok" and s["samples"] == 20_000
    assert s["artifacts"]["interrupted"] == "SIGINT" and s["artifacts"]["video"]["interrupted"] == "SIGINT"
    assert not list(out.glob("*.mp4")) and "Traceback" not in err


# a plugin that wraps a built-in method and marks, in a file beside it, that its run got past t = 10 ms
MARKED = """
from pathlib import Path

from teleop_mj.control.controller import make_controller


class Marked:
    def __init__(self, inner, mark):
        self.inner, self.mark, self.name = inner, mark, inner.name
        self.u_P = self.u_F = self.d_P_hat = self.d_F_hat = self.saturated = 0.0

    def reset(self):
        self.inner.reset()

    def step(self, m):
        out = self.inner.step(m)
        for k in ("u_P", "u_F", "d_P_hat", "d_F_hat", "saturated"):
            setattr(self, k, getattr(self.inner, k))
        if m.t >= 0.01 and not self.mark.exists():
            self.mark.touch()
        return out


def marked(method):
    def factory(scenario, *, l_m, l_s, dt):
        return Marked(make_controller(method, scenario, l_m=l_m, l_s=l_s, dt=dt),
                      Path(__file__).with_name(method + ".started"))
    return factory


endob, ndob, baseline = marked("endob"), marked("ndob"), marked("baseline")
"""
METHODS = ("endob", "ndob", "baseline")


def _compare(tmp_path, started, *extra) -> tuple[subprocess.Popen, list[str]]:
    (tmp_path / "marked.py").write_text(MARKED)
    specs = [f"{tmp_path / 'marked.py'}:{m}" for m in METHODS]
    proc = subprocess.Popen([sys.executable, "-m", "teleop_mj", "compare", "--out", str(tmp_path / "c"),
                             "--controllers", ",".join(specs), *extra, *NO_ARTIFACTS],
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    started.append(proc)
    return proc, specs


def _wait_for(predicate, proc: subprocess.Popen) -> None:
    deadline = time.monotonic() + HANG
    while not predicate():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.05)


def test_sigterm_stops_a_comparison_quickly_and_keeps_what_ran(tmp_path, started):
    out = tmp_path / "c"
    proc, specs = _compare(tmp_path, started, *LONG)
    workers = min(len(METHODS), os.cpu_count() or 1)  # the comparison's pool
    _wait_for(lambda: len(list(tmp_path.glob("*.started"))) == workers, proc)  # each worker mid-run
    sent = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=HANG)
    # the stop is quick: within 10 ms of simulated time once each run sees it, then saving. Bound
    # generously for a loaded machine; a stop that waited for the runs (1000 s simulated) is far beyond it
    assert time.monotonic() - sent < 120
    assert proc.returncode == 143, err
    ran = [c for c, m in zip(specs, METHODS) if (tmp_path / f"{m}.started").exists()]
    assert len(ran) == workers  # the stop started no other run
    comp = json.loads((out / "comparison.json").read_text())
    assert list(comp["status"]) == ran and set(comp["status"].values()) == {"interrupted"}
    for c, m in zip(specs, METHODS):
        folder = out / f"marked-{m}"
        if c not in ran:  # never started: dropped
            assert not folder.exists()
            continue
        s = json.loads((folder / "summary.json").read_text())
        assert s["status"] == "interrupted" and s["stop_signal"] == "SIGTERM"
        assert 0 < s["samples"] and 0.01 <= s["simulated_s"] < s["duration_s"]
    assert "Traceback" not in err


def test_sigterm_as_a_comparison_starts_its_workers_is_an_interruption(tmp_path, started):
    """SIGTERM while the workers still start (importing teleop_mj): they die at once, which breaks the
    pool; that is the stop, not a crash: exit 143, and whatever saved is kept, nothing else."""
    out = tmp_path / "c"
    proc, specs = _compare(tmp_path, started, *LONG)
    _wait_for(lambda: len(list(tmp_path.glob(".c.partial-*/marked-*"))) == len(METHODS), proc)  # the pool starts
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=HANG)
    assert proc.returncode == 143, err
    assert "Traceback" not in err and "interrupted by SIGTERM" in err
    comp = json.loads((out / "comparison.json").read_text())
    assert set(comp["status"].values()) <= {"interrupted"}
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == sorted(
        f"marked-{m}" for c, m in zip(specs, METHODS) if c in comp["status"])
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def _alive(pid: int, start: str | None = None) -> str | None:
    """The start time of process ``pid`` while it lives (not a zombie; the same process if ``start``
    is given), from /proc; else None."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return fields[19] if fields[0] not in "ZX" and start in (None, fields[19]) else None


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads the process table from /proc")
def test_a_killed_comparison_leaves_no_worker(tmp_path, started):
    """kill -9 of the comparison's process alone: its workers, mid-run, and the resource tracker exit too."""
    proc, _ = _compare(tmp_path, started, *LONG)
    workers = min(len(METHODS), os.cpu_count() or 1)
    _wait_for(lambda: len(list(tmp_path.glob("*.started"))) == workers, proc)
    kids = {}
    for d in Path("/proc").iterdir():
        with contextlib.suppress(OSError, IndexError):
            if d.name.isdigit() and int((d / "stat").read_text().rsplit(")", 1)[1].split()[1]) == proc.pid:
                kids[int(d.name)] = _alive(int(d.name))
    assert len(kids) == workers + 1, kids  # the workers and multiprocessing's resource tracker
    os.kill(proc.pid, signal.SIGKILL)
    assert proc.wait() == -signal.SIGKILL
    deadline = time.monotonic() + 20  # the kernel kills the workers at once; the tracker follows: seconds
    while any(_alive(k, t) for k, t in kids.items()) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not [k for k, t in kids.items() if _alive(k, t)]


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads the process table from /proc")
def test_a_killed_python_session_leaves_no_compare_worker(tmp_path, started):
    """kill -9 of a Python session inside tm.compare (the library's pool, not the CLI's): its workers exit too."""
    (tmp_path / "marked.py").write_text(MARKED)
    specs = [f"{tmp_path / 'marked.py'}:{m}" for m in METHODS[:2]]
    code = ("import teleop_mj as tm\n"
            "sc = tm.preset('paper').replace({'sim.duration': 1000.0, 'operator.cycles': 100, 'sim.log_every': 100})\n"
            f"tm.compare(sc, {specs!r}, workers=2)\n")
    proc = subprocess.Popen([sys.executable, "-c", code], stderr=subprocess.PIPE, text=True, cwd=tmp_path,
                            start_new_session=True)
    started.append(proc)
    _wait_for(lambda: len(list(tmp_path.glob("*.started"))) == 2, proc)
    kids = {}
    for d in Path("/proc").iterdir():
        with contextlib.suppress(OSError, IndexError):
            if d.name.isdigit() and int((d / "stat").read_text().rsplit(")", 1)[1].split()[1]) == proc.pid:
                kids[int(d.name)] = _alive(int(d.name))
    assert len(kids) >= 2, kids  # the two workers (and multiprocessing's resource tracker)
    os.kill(proc.pid, signal.SIGKILL)
    assert proc.wait() == -signal.SIGKILL
    deadline = time.monotonic() + 20
    while any(_alive(k, t) for k, t in kids.items()) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not [k for k, t in kids.items() if _alive(k, t)]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_stopped_comparison_names_the_signal_the_user_sent(tmp_path, started, sig):
    """Ctrl-C reaches the whole process group (the workers ignore it: the comparison stops them with SIGTERM);
    the runs it stopped still say Ctrl-C (SIGINT), in stderr and summary.json alike, and no stopped run is
    reported as done ("done in 0.0 s")."""
    out = tmp_path / "c"
    proc, specs = _compare(tmp_path, started, *LONG)
    workers = min(len(METHODS), os.cpu_count() or 1)
    _wait_for(lambda: len(list(tmp_path.glob("*.started"))) == workers, proc)  # each worker mid-run
    if sig == signal.SIGINT:
        os.killpg(proc.pid, sig)  # what the terminal does on Ctrl-C
    else:
        proc.send_signal(sig)
    _, err = proc.communicate(timeout=HANG)
    name, other = sig.name, ({"SIGINT", "SIGTERM"} - {sig.name}).pop()
    assert proc.returncode == {"SIGINT": 130, "SIGTERM": 143}[name], err
    assert f"interrupted by {name}" in err and other not in err and "done in" not in err, err
    for c, m in zip(specs, METHODS):
        if (tmp_path / f"{m}.started").exists():
            s = json.loads((out / f"marked-{m}" / "summary.json").read_text())
            assert s["status"] == "interrupted" and s["stop_signal"] == name and name in s["message"], s["message"]
    assert other not in (out / "comparison.md").read_text()
