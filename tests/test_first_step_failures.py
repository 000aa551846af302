"""A user's controller that fails at its very first control step (issue 13, section 2).

It used to crash the CLI (exit 1, "zero-size array to reduction operation maximum", no folder). Now
it is what the README promises from the second step on: status "failed", exit 4, one line naming the
controller and t = 0, and the folder saved. Every consumer of the Result (metrics, health, the
tables, figures, recording, video, save/load) takes a run of 0 samples (and of 1): what cannot be
computed reads null / n/a.
"""

import json
import re
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from teleop_mj import health, metrics, runner
from teleop_mj.cli import main
from teleop_mj.errors import VideoError
from teleop_mj.outputs.summary import save
from teleop_mj.result import SIGNALS, Result
from teleop_mj.scenario import preset
from teleop_mj.engine import simulate

SHORT = ["--duration", "0.2"]
NO_ARTIFACTS = ["--no-video", "--no-rerun", "--no-figures"]

HALVES = """
    class Half:
        def __init__(self, side, payload):
            self.side, self.PAYLOAD = side, payload
        def reset(self):
            self.saturated = 0.0
        def send(self, local):
            if self.side == "slave" and {bad!r} == "payload":
                return (1.0, 2.0, 3.0)  # PAYLOAD names one value
            return tuple(0.0 for _ in self.PAYLOAD)
        def step(self, local, remote):
            if self.side == "slave" and {bad!r} == "raise":
                raise RuntimeError("boom")
            if self.side == "slave" and {bad!r} == "attribute":
                return self.no_such_gain * local.q
            return 0.0
    def factory(scenario, *, l_m, l_s, dt):
        return Half("master", ("q_m",)), Half("slave", ("f_e",))
"""

CENTRAL = """
    class C:
        def reset(self):
            self.k = 0
        def step(self, m):
            self.k += 1
            if self.k >= {fail_at}:
                raise RuntimeError("boom")
            return (0.0, 0.0)
    def factory(scenario, *, l_m, l_s, dt):
        return C()
"""

# what each broken controller's message says after its name
WHY = {"raise": "slave step() failed: RuntimeError: boom",
       "payload": "slave send() returned 3 values, PAYLOAD names 1",
       "attribute": "slave step() failed: AttributeError: 'Half' object has no attribute 'no_such_gain'",
       "central": "step() raised RuntimeError: boom"}


def _plugin(folder, name: str, fail_at: int = 1) -> str:
    """A controller file that fails as ``name`` says (WHY), at control step ``fail_at`` (central only)."""
    body = CENTRAL.format(fail_at=fail_at) if name == "central" else HALVES.format(bad=name)
    path = folder / f"{name}_{fail_at}.py"
    path.write_text(textwrap.dedent(body))
    return f"{path}:factory"


def _has_gl() -> bool:
    from teleop_mj.outputs.video import select_backend

    try:
        select_backend()
    except VideoError:
        return False
    return True


def _check_stderr(err: str, spec: str, why: str, t: str = "0.0000") -> None:
    """One line naming the controller, the time and the cause; no traceback, no artifact that failed."""
    assert "Traceback" not in err and "internal error" not in err, err
    assert not re.search(r"warning: no (figures|recording|video)", err), err  # an artifact that crashed
    lines = [ln for ln in err.splitlines() if ln.startswith(f"teleop-mj: {spec}: ")]
    assert lines == [f"teleop-mj: {spec}: failed at t = {t} s: controller {spec!r}: {why}; partial results saved"], err


@pytest.mark.parametrize("name", list(WHY))
def test_a_controller_that_fails_at_its_first_step_saves_a_failed_run(tmp_path, capsys, name):
    spec = _plugin(tmp_path, name)
    out = tmp_path / "out"
    code = main(["run", "--controller", spec, *SHORT, *NO_ARTIFACTS, "--out", str(out)])
    stdout, err = capsys.readouterr()
    assert code == 4
    _check_stderr(err, spec, WHY[name])
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "failed" and s["samples"] == 0 and s["steps"] == 0
    assert s["message"].startswith("failed at t = 0.0000 s") and spec in s["message"]
    # nothing to reduce: null, not 0 (a run that logged nothing did not have zero torque)
    for key in ("s_e_max_m", "f_e_max_N", "tau_m_absmax", "tau_s_total_variation", "saturated_fraction",
                "e_P_rms_after_1s", "lift_off_s"):
        assert s["metrics"][key] is None, key
    assert s["metrics"]["lifts"] == 0
    if name != "central":  # two site halves: the network's metrics too
        assert s["metrics"]["rx_age_max_m_s"] is None and s["metrics"]["lost_ms"] == 0
    # the printed table says n/a where there is no number
    assert re.search(r"^\| s_e_max_m \| m \| n/a \|$", stdout, re.M), stdout
    back = Result.load(out)
    assert back.status == "failed" and all(len(back[k]) == 0 for k in SIGNALS)


@pytest.mark.skipif(not _has_gl(), reason="no OpenGL backend on this machine")
def test_every_artifact_of_a_run_with_no_sample(tmp_path, capsys):
    """Figures, recording and video of a two-site run that logged nothing: made (or, the video, said
    to have no frame), never a crash."""
    spec = _plugin(tmp_path, "raise")
    out = tmp_path / "out"
    code = main(["run", "--controller", spec, *SHORT, "--quiet", "--width", "160", "--height", "128", "--out", str(out)])
    _, err = capsys.readouterr()
    assert code == 4
    _check_stderr(err, spec, WHY["raise"])
    art = json.loads((out / "summary.json").read_text())["artifacts"]
    assert "figures/fig10_network.png" in art["figures"] and all((out / f).is_file() for f in art["figures"])
    assert art["rerun"]["file"] == "recording.rrd" and art["rerun"]["samples"] == 0 and (out / "recording.rrd").is_file()
    assert art["video"]["frames"] == 0 and art["video"]["file"] is None and not (out / "video.mp4").exists()


@pytest.mark.skipif(not _has_gl(), reason="no OpenGL backend on this machine")
def test_compare_with_a_controller_that_fails_at_its_first_step(tmp_path, capsys):
    spec = _plugin(tmp_path, "central")
    out = tmp_path / "cmp"
    code = main(["compare", "--controllers", f"endob,{spec}", *SHORT, "--width", "160", "--height", "128",
                 "--out", str(out)])
    stdout, err = capsys.readouterr()
    assert code == 4
    _check_stderr(err, spec, WHY["central"])
    c = json.loads((out / "comparison.json").read_text())
    assert c["status"] == {"endob": "ok", spec: "failed"}
    assert c["metrics"][spec]["tau_m_absmax"] is None and c["metrics"]["endob"]["tau_m_absmax"] > 0
    s = json.loads((out / "central_1-factory" / "summary.json").read_text())
    assert s["status"] == "failed" and s["samples"] == 0
    # the comparison's own artifacts: the failed run's tile is dark, the other's is drawn
    assert c["artifacts"]["video"]["frames"] == 6 and (out / "video.mp4").is_file()
    assert c["artifacts"]["rerun"]["scene_frames"] > 0  # the scene is endob's, the run that has one
    assert len(c["artifacts"]["figures"]) == 6  # no network figure: neither run has two sites
    row = re.search(r"^\| tau_m_absmax \| N m \| (\S+) \| n/a \|$", (out / "comparison.md").read_text(), re.M)
    assert row and float(row.group(1)) > 0
    assert "| tau_m_absmax | N m |" in stdout


def test_a_run_of_one_sample(tmp_path, capsys):
    """Failing at the second control step leaves one sample: maxima exist, variations are 0."""
    spec = _plugin(tmp_path, "central", fail_at=2)
    out = tmp_path / "out"
    code = main(["run", "--controller", spec, *SHORT, "--no-video", "--quiet", "--out", str(out)])
    _, err = capsys.readouterr()
    assert code == 4
    _check_stderr(err, spec, WHY["central"], t="0.0001")
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "failed" and s["samples"] == 1
    m = s["metrics"]
    assert m["tau_m_absmax"] == 0.0 and m["tau_m_total_variation"] == 0.0 and m["saturated_fraction"] == 0.0
    assert m["s_e_max_m"] == pytest.approx(0.0, abs=1e-3) and m["e_P_rms_after_1s"] is None
    assert s["artifacts"]["rerun"]["samples"] == 1 and len(s["artifacts"]["figures"]) == 6


def test_the_consumers_take_a_result_of_no_sample(tmp_path):
    """The library's side, as the API sees it: simulate, metrics, health, the table, save and load."""
    spec = _plugin(tmp_path, "central")
    sc = preset("lift").replace({"sim.duration": 0.2, "sim.log_every": 10})  # decimated: loop statistics too
    r = simulate(sc, spec)
    assert r.status == "failed" and len(r.t) == 0
    m = metrics.compute(r)
    assert m["saturated_fraction"] is None and m["tau_s_total_variation"] is None
    assert health.check(r, m) == [f"the run failed ({r.message}): its metrics cover only the part before it stopped"]
    assert "| f_e_max_N | N | n/a |" in runner.table({"x": {"metrics": m, "realtime_factor": None}})
    save(r, tmp_path / "saved")
    back = Result.load(tmp_path / "saved")
    assert back.metrics() == m and np.array_equal(back.t, r.t)


def test_as_a_process_the_exit_code_is_4_and_stderr_one_line(tmp_path):
    """What the shell sees: exit 4, the one line, the folder; nothing else on stderr (the issue saw exit 1)."""
    spec = _plugin(tmp_path, "payload")
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "teleop_mj", "run", "--controller", spec, *SHORT, *NO_ARTIFACTS,
                           "--quiet", "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 4, proc.stderr
    _check_stderr(proc.stderr, spec, WHY["payload"])
    assert len(proc.stderr.splitlines()) == 1, proc.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "failed" and s["samples"] == 0 and s["command"].startswith("teleop-mj run")


def test_debug_shows_the_traceback_of_a_controller_that_raised(tmp_path, capsys):
    """--debug: the user's own failing line is shown, for a step() that raised (the run still saves, exit 4) and
    for a factory that raised (exit 2 becomes the traceback)."""
    plugin = tmp_path / "kaboom.py"
    plugin.write_text("class C:\n    name = 'kaboom'\n    def reset(self):\n        pass\n"
                      "    def step(self, m):\n        return 1 / 0  # the user's line\n"
                      "def factory(scenario, *, l_m, l_s, dt):\n    return C()\n"
                      "def bad(scenario, *, l_m, l_s, dt):\n    return 1 / 0  # the factory's line\n")
    common = ["--duration", "0.01", "--no-video", "--no-rerun", "--no-figures", "--quiet"]
    assert main(["--debug", "run", "--controller", f"{plugin}:factory", *common, "--out", str(tmp_path / "a")]) == 4
    err = capsys.readouterr().err
    assert "return 1 / 0  # the user's line" in err and "ZeroDivisionError" in err
    assert main(["run", "--controller", f"{plugin}:factory", *common, "--out", str(tmp_path / "b")]) == 4
    assert "Traceback" not in capsys.readouterr().err  # without --debug: the one line
    with pytest.raises(ValueError) as info:
        main(["run", "--debug", "--controller", f"{plugin}:bad", *common, "--out", str(tmp_path / "c")])
    assert isinstance(info.value.__cause__, ZeroDivisionError)
