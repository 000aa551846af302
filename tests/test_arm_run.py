"""`teleop-mj arm run`: a pair of arms from MJCF into a folder, with no code (teleop_mj.arm_run, docs/robots.md).

Short runs (<= 0.3 s simulated, about 1 ms a step): the folder's contents, its metrics against what the same run
gives in memory, its signals in the recording, the one-line errors (exit 2) and the lever's folder rules, one tiny
video."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from teleop_mj import arm_run
from teleop_mj.cli import main
from teleop_mj.physics import arm

ROOT = Path(__file__).resolve().parents[1]
DURATION = 0.3


def user_pair(tmp: Path, edit=lambda s: s) -> Path:
    """The docs' own example pair (docs/robots.md, "A user's pair, with no code"), optionally edited."""
    xml = re.search(r"```xml\n(.*?)```", (ROOT / "docs" / "robots.md").read_text(encoding="utf-8"), re.S).group(1)
    path = tmp / "my_pair.xml"
    path.write_text(edit(xml), encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def arm2_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("arm") / "run"
    code = main(["arm", "run", "--model", "arm2", "--duration", str(DURATION), "--out", str(out), "--no-video",
                 "--quiet"])
    return code, out, json.loads((out / "summary.json").read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def arm2_memory():
    setup = arm_run.Setup(arm.ASSETS / "arm2.xml", "arm2", "endob", DURATION)
    pair, log, _ = arm_run.simulate(setup)
    return pair, log


def test_the_folder_holds_the_summary_signals_figures_and_recording(arm2_run):
    code, out, s = arm2_run
    assert code == 0
    assert sorted(p.name for p in out.iterdir()) == ["figures", "recording.rrd", "signals.npz", "summary.json"]
    assert sorted(p.name for p in (out / "figures").iterdir()) == sorted(s["artifacts"]["figures"])
    assert {"positions.png", "position_error.png", "force_error.png", "torques.png", "dls.png"} <= set(
        s["artifacts"]["figures"])
    assert all((out / "figures" / f).stat().st_size > 10_000 for f in s["artifacts"]["figures"])
    assert not any(p.name.startswith(".") for p in out.parent.iterdir())  # no staging or lock left behind
    assert s["status"] == "ok" and s["controller"] == "endob"
    assert s["pair"]["axes"] == "xz" and s["pair"]["n_m"] == 2 and s["pair"]["n_s"] == 2
    assert s["parameters"]["alpha"] == 0.2 and s["parameters"]["beta"] == 0.04
    assert s["parameters"]["observer_r"] == 3 and len(s["parameters"]["L_P"]) == 3
    assert s["simulated_s"] == pytest.approx(DURATION)
    m = s["metrics"]
    assert set(m["windows"]) == {"all", "lifted", "free", "contact"}
    assert set(m["windows"]["all"]["rms_e_P_axis"]) == {"x", "z"}
    assert set(m["dls"]) == {"master", "slave"} and m["dls"]["slave"]["cond_min"] > 0


def test_metrics_and_signals_are_the_in_memory_runs(arm2_run, arm2_memory):
    _, out, s = arm2_run
    pair, log = arm2_memory
    saved = np.load(out / "signals.npz")
    for name, v in log.items():  # the same run, bit for bit
        assert np.array_equal(saved[name], v), name
    assert "".join(saved["axes"]) == "xz"
    # the metrics recomputed here from the log, not through arm_run.metrics
    t, e_P, e_F = log["t"], log["e_P"], log["e_F"]
    contact = log["contact"].astype(bool)
    masks = {"all": np.ones(len(t), bool), "lifted": log["s_e"] > 1e-3, "free": (t > 0.1) & ~contact,
             "contact": (t > 0.1) & contact}
    for name, w in masks.items():
        got = s["metrics"]["windows"][name]
        assert got["duration_s"] == pytest.approx(w.sum() * 1e-3, abs=1e-12)
        if not w.any():
            assert "rms_e_P" not in got
            continue
        assert got["rms_e_P"] == pytest.approx(np.sqrt(np.mean(np.sum(e_P[w] ** 2, axis=1))), rel=1e-12)
        assert got["rms_e_F"] == pytest.approx(np.sqrt(np.mean(np.sum(e_F[w] ** 2, axis=1))), rel=1e-12)
        assert got["max_e_F_axis"]["z"] == pytest.approx(np.abs(e_F[w][:, 1]).max(), rel=1e-12)
        for i, a in enumerate("xz"):
            assert got["rms_e_P_axis"][a] == pytest.approx(np.sqrt(np.mean(e_P[w][:, i] ** 2)), rel=1e-12)
    assert masks["contact"].any()  # the slave's tool starts under the body: this window is measured
    assert s["metrics"]["saturated_fraction"] == pytest.approx(log["saturated"].mean())
    assert s["metrics"]["dls"]["slave"]["lam2_max"] == log["lam2_s"].max()
    assert s["metrics"]["lift_max_m"] == log["s_e"].max()


def test_the_recording_holds_per_axis_and_per_joint_signals_and_the_geometry(arm2_run, arm2_memory):
    from rerun.chunk import RrdReader

    from teleop_mj.outputs.recording import read_scalars

    _, out, _ = arm2_run
    pair, log = arm2_memory
    sig = read_scalars(out / "recording.rrd", "signals/")
    for i, a in enumerate("xz"):
        t, v = sig[f"signals/task/e_P/{a}"]
        assert np.allclose(t, log["t"], atol=1e-9) and np.array_equal(v, log["e_P"][:, i])
    assert np.allclose(sig["signals/task/e_F/norm"][1], np.linalg.norm(log["e_F"], axis=1), rtol=1e-15)
    for j in (1, 2):
        assert np.array_equal(sig[f"signals/joint/slave/tau/slave_joint{j}"][1], log["tau_s"][:, j - 1])
        assert f"signals/joint/master/q/master_joint{j}" in sig
    entities = {c.entity_path for c in RrdReader(str(out / "recording.rrd")).stream()}
    scene = {e for e in entities if e.startswith("/scene/")}
    assert len(scene) >= 10  # the links, the hand, the body, the floor
    assert [b.kind for b in RrdReader(str(out / "recording.rrd")).blueprints()] == ["blueprint"]  # its layout


def test_a_users_pair_runs_with_no_code(tmp_path):
    path = user_pair(tmp_path)
    out = tmp_path / "mine"
    assert main(["arm", "run", "--model", str(path), "--duration", "0.2", "--out", str(out), "--no-video",
                 "--no-rerun", "--no-figures", "--quiet", "--controller", "baseline"]) == 0
    s = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert s["status"] == "ok" and s["pair"]["name"] == "my_pair" and s["pair"]["axes"] == "z"
    assert s["controller"] == "baseline" and s["parameters"]["L_P"] == [] and s["artifacts"] == {}
    assert sorted(p.name for p in out.iterdir()) == ["signals.npz", "summary.json"]


@pytest.mark.parametrize("model, says", [
    ("nowhere.xml", "nowhere.xml: no such file"),
    ("arm3", "--model arm3: no such file, nor a shipped pair (arm2, touch_ur5e)"),
    ("BROKEN", "no actuator slave_motor1: add <motor name=\"slave_motor1\""),
])
def test_bad_models_give_the_loaders_one_line_and_exit_2(tmp_path, capsys, model, says):
    if model == "BROKEN":
        model = str(user_pair(tmp_path, lambda s: re.sub(r'\s*<motor name="slave_motor1"[^>]*/>', "", s)))
    out = tmp_path / "never"
    assert main(["arm", "run", "--model", model, "--out", str(out), "--duration", "0.1"]) == 2
    err = capsys.readouterr().err
    assert says in err and err.startswith("teleop-mj: error: ") and err.count("\n") == 1
    assert "Traceback" not in err and "docs/robots.md" in err
    assert not out.exists()


@pytest.mark.parametrize("args, says", [
    (["--controller", "pd"], "--controller 'pd': choose one of endob, ndob, baseline"),
    (["--duration", "-1"], "--duration -1.0: must be a positive number"),
    (["--alpha", "0"], "--alpha 0.0: must be > 0"),
    (["--width", "100"], "--width 100: give a positive multiple of 16"),
])
def test_bad_options_exit_2_in_one_line(tmp_path, capsys, args, says):
    out = tmp_path / "never"
    assert main(["arm", "run", "--model", "arm2", "--out", str(out), *args]) == 2
    err = capsys.readouterr().err
    assert says in err and err.count("\n") == 1 and not out.exists()


def test_an_existing_folder_is_never_overwritten(tmp_path, capsys):
    out = tmp_path / "taken"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    argv = ["arm", "run", "--model", "arm2", "--duration", "0.05", "--out", str(out), "--no-video", "--no-rerun",
            "--no-figures", "--quiet"]
    assert main(argv) == 2
    assert "exists and is not empty" in capsys.readouterr().err
    assert main(argv + ["--force"]) == 2  # --force replaces only earlier results
    assert "holds no teleop_mj results" in capsys.readouterr().err
    assert [p.name for p in out.iterdir()] == ["notes.txt"] and (out / "notes.txt").read_text() == "mine"


def test_a_tiny_video_frames_both_arms(tmp_path):
    from teleop_mj.errors import VideoError
    from teleop_mj.outputs.video import select_backend

    try:
        select_backend()
    except VideoError as exc:
        pytest.skip(f"no OpenGL backend: {exc}")
    import imageio.v2 as imageio

    out = tmp_path / "video"
    assert main(["arm", "run", "--model", str(user_pair(tmp_path)), "--duration", "0.08", "--out", str(out),
                 "--no-rerun", "--no-figures", "--quiet", "--width", "320", "--height", "240"]) == 0
    s = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    v = s["artifacts"]["video"]
    assert v["camera"] == "free (frames both arms)" and v["frames"] == 3  # t = 0, 0.04, 0.08 at 25 fps
    frames = [f for f in imageio.get_reader(out / "video.mp4")]
    assert len(frames) == 3 and frames[0].shape == (240, 320, 3)
    # the master's chain (drawn blue: the docs' pair has no geoms on its arms) is in the picture
    f = frames[0].astype(int)
    assert np.sum((f[..., 2] > 150) & (f[..., 0] < 100) & (f[..., 2] - f[..., 0] > 80)) > 20


def test_the_folder_has_the_documented_demos_numbers(arm2_run):
    """docs/robots.md's table comes from scripts/arm2_demo.py: the command runs the very same loop."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("arm2_demo", ROOT / "scripts" / "arm2_demo.py")
    demo = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(demo)
    r = demo.run(arm.ASSETS / "arm2.xml", "endob", DURATION, 10, 0.2, 0.04, 0.2)
    w = arm2_run[2]["metrics"]["windows"]["contact"]
    assert r["contact_rms_e_F_N"] == w["rms_e_F"] and r["contact_rms_e_P_m"] == w["rms_e_P"]
    assert r["saturated_fraction"] == arm2_run[2]["metrics"]["saturated_fraction"]


def test_a_sigterm_ends_the_run_and_leaves_nothing(tmp_path, capsys):
    import signal
    import threading

    from teleop_mj.errors import request_stop

    out = tmp_path / "stopped"
    timer = threading.Timer(2.0, request_stop, args=(signal.SIGTERM,))  # what the CLI's SIGTERM handler does
    timer.start()
    try:
        code = main(["arm", "run", "--model", "arm2", "--duration", "20", "--out", str(out), "--no-video", "--quiet"])
    finally:
        timer.cancel()
    assert code == 143 and "interrupted by SIGTERM" in capsys.readouterr().err
    assert not out.exists() and not any(p.name.startswith(".") for p in tmp_path.iterdir())


def test_the_scales_and_path_override_the_presets(tmp_path):
    out = tmp_path / "scaled"
    assert main(["arm", "run", "--model", "touch_ur5e", "--duration", "0.05", "--out", str(out), "--no-video",
                 "--no-rerun", "--no-figures", "--quiet", "--beta", "0.2"]) == 0
    p = json.loads((out / "summary.json").read_text(encoding="utf-8"))["parameters"]
    assert (p["alpha"], p["beta"], p["hand_path_amplitude_m"]) == (0.25, 0.2, -0.02)  # touch_ur5e's but beta


def test_a_missing_model_or_subcommand_is_one_line(capsys):
    assert main(["arm", "run"]) == 2
    assert "required: --model (see `teleop-mj arm run --help`)" in capsys.readouterr().err
    assert main(["arm"]) == 2
    assert "(see `teleop-mj arm --help`)" in capsys.readouterr().err


def test_a_run_that_diverges_is_saved_with_its_status_and_exit_4(tmp_path, capsys, monkeypatch):
    real = arm_run.simulate

    def diverging(setup):  # the real loop, stopped as simulate stops at a non-finite state
        pair, log, wall = real(setup)
        cut = {k: v[:30].copy() for k, v in log.items()}
        cut["e_P"][-1] = np.nan
        return pair, cut, wall

    monkeypatch.setattr(arm_run, "simulate", diverging)
    out = tmp_path / "diverged"
    assert main(["arm", "run", "--model", "arm2", "--duration", "0.05", "--out", str(out), "--no-video",
                 "--no-rerun", "--quiet"]) == 4
    assert "near t = 0.029 s (of 0.05 s); partial results saved" in capsys.readouterr().err
    s = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert s["status"] == "diverged" and s["simulated_s"] == pytest.approx(0.03)
    assert s["metrics"]["windows"]["all"]["rms_e_P"] is None  # NaN is written as null
    assert len(np.load(out / "signals.npz")["t"]) == 30


def test_the_cli_parser_stays_light():
    """The CLI builds its parser before it imports MuJoCo (a broken MUJOCO_GL breaks `import mujoco`, and the CLI
    handles that after parsing): `arm run`'s options must not import MuJoCo."""
    import subprocess
    import sys

    probe = "import sys, teleop_mj.cli as c; c.build_parser(); print('mujoco' in sys.modules)"
    p = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert p.returncode == 0 and p.stdout.strip() == "False", p.stderr


def test_a_broken_mujoco_gl_costs_the_video_only(tmp_path):
    """MUJOCO_GL that breaks `import mujoco`: the CLI drops it; the run is made, its video skipped with the reason."""
    import os
    import subprocess
    import sys

    out = tmp_path / "nogl"
    env = dict(os.environ, MUJOCO_GL="bogus", PYTHONPATH=str(ROOT))
    p = subprocess.run([sys.executable, "-m", "teleop_mj", "arm", "run", "--model", "arm2", "--duration", "0.02",
                        "--out", str(out), "--no-rerun", "--no-figures", "--quiet"], capture_output=True, text=True,
                       timeout=300, env=env, cwd=tmp_path)
    assert p.returncode == 0 and "warning: no video: MUJOCO_GL=bogus does not work" in p.stderr, p.stderr
    s = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert "MUJOCO_GL=bogus" in s["artifacts"]["video"]["skipped"] and not (out / "video.mp4").exists()
