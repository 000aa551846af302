"""The CLI's artifacts: figures, Rerun recording and video for run and compare; their bad input."""

import json
import os
import signal
import subprocess
import sys

import imageio.v3 as iio
import pytest

from teleop_mj.cli import main
from teleop_mj.outputs.figures import FIGURES
from teleop_mj.outputs.video import select_backend
from teleop_mj.errors import VideoError, clear_stop, request_stop

SMALL_VIDEO = ["--fps", "10", "--width", "320", "--height", "240"]


def _has_gl() -> bool:
    try:
        select_backend()
        return True
    except VideoError:
        return False


needs_gl = pytest.mark.skipif(not _has_gl(), reason="no OpenGL backend on this machine")


def one_line_error(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@needs_gl
def test_run_writes_every_artifact(tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["run", "--duration", "0.5", "--out", str(out), "--quiet", *SMALL_VIDEO]) == 0
    assert sorted(p.name for p in (out / "figures").iterdir()) == sorted(FIGURES)
    assert (out / "recording.rrd").stat().st_size > 10_000
    frames = iio.imread(out / "video.mp4")
    assert frames.shape == (5, 240, 320, 3)
    art = json.loads((out / "summary.json").read_text())["artifacts"]
    assert art["figures"] == [f"figures/{f}" for f in FIGURES]
    assert art["rerun"]["file"] == "recording.rrd" and art["rerun"]["samples"] == 500
    assert art["video"]["frames"] == 5 and art["video"]["backend"] in ("egl", "osmesa")


@needs_gl
def test_compare_writes_overlaid_artifacts(tmp_path, capsys):
    out = tmp_path / "c"
    assert main(["compare", "--controllers", "endob,baseline", "--duration", "0.3", "--out", str(out), "--quiet",
                 *SMALL_VIDEO]) == 0
    for folder in (out, out / "endob", out / "baseline"):
        assert sorted(p.name for p in (folder / "figures").iterdir()) == sorted(FIGURES), folder
        assert (folder / "recording.rrd").exists() and (folder / "video.mp4").exists()
    side = iio.imread(out / "video.mp4")
    assert side.shape == (3, 240, 640, 3)  # two 320 px tiles
    comp = json.loads((out / "comparison.json").read_text())
    assert comp["artifacts"]["video"]["width"] == 640 and len(comp["artifacts"]["figures"]) == 6


@pytest.mark.parametrize("argv, message", [
    (["--camera", "top"], "unknown camera 'top'"),
    (["--width", "650"], "width 650 is not a multiple of 16"),
    (["--height", "2000"], "height 2000 is larger than"),
    (["--fps", "500"], "fps 500"),
    (["--log-hz", "0"], "--log-hz '0': must be a positive finite number"),
    (["--video", "--no-video"], "--video and --no-video contradict each other"),
])
def test_bad_artifact_options_exit_2_before_running(tmp_path, capsys, argv, message):
    out = tmp_path / "r"
    assert main(["run", "--out", str(out), *argv]) == 2
    assert message in one_line_error(capsys.readouterr().err)
    assert not out.exists() and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("where", ["file", "proc"])
def test_unwritable_out_exits_2(tmp_path, capsys, where):
    if where == "file":
        (tmp_path / "f").write_text("x")
        out = tmp_path / "f" / "sub" / "r"
    else:
        out = "/proc/teleop_mj_run"
    assert main(["run", "--out", str(out), "--duration", "0.1", "--no-video", "--no-rerun", "--no-figures"]) == 2
    assert "cannot write" in one_line_error(capsys.readouterr().err)


def _run_with_gl(tmp_path, gl, *extra):
    env = dict(os.environ, MUJOCO_GL=gl)
    out = tmp_path / "r"
    proc = subprocess.run([sys.executable, "-m", "teleop_mj", "run", "--duration", "0.2", "--no-rerun", "--no-figures",
                           "--out", str(out), "--quiet", *extra], env=env, capture_output=True, text=True, timeout=120)
    return proc, out


def test_an_unusable_mujoco_gl_costs_only_the_video(tmp_path):
    proc, out = _run_with_gl(tmp_path, "banana")
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.count("warning: no video") == 1 and "MUJOCO_GL=banana" in proc.stderr
    art = json.loads((out / "summary.json").read_text())["artifacts"]
    assert "MUJOCO_GL=banana" in art["video"]["skipped"] and not (out / "video.mp4").exists()


def test_required_video_without_backend_exits_3(tmp_path):
    proc, out = _run_with_gl(tmp_path, "banana", "--video")
    assert proc.returncode == 3
    assert "--video: MUJOCO_GL=banana does not work" in one_line_error(proc.stderr)
    assert not out.exists()


def _stop_rendering_after(monkeypatch, frames: int, how: str):
    """The renderer stops after ``frames`` frames: Ctrl-C (a KeyboardInterrupt anywhere) or a
    SIGTERM's stop request (seen at the next frame's check)."""
    from teleop_mj.outputs import video

    real = video._frames

    def frames_then_stop(*a, **kw):
        gen = real(*a, **kw)
        try:
            for n, frame in enumerate(gen):
                if n == frames:
                    if how == "SIGINT":
                        raise KeyboardInterrupt
                    request_stop(signal.SIGTERM)
                yield frame
        finally:
            gen.close()

    monkeypatch.setattr(video, "_frames", frames_then_stop)


@needs_gl
@pytest.mark.parametrize("how, code", [("SIGINT", 130), ("SIGTERM", 143)])
def test_a_stop_during_the_video_keeps_the_run_and_shows_it(tmp_path, capsys, monkeypatch, how, code):
    out = tmp_path / "r"
    _stop_rendering_after(monkeypatch, 2, how)
    try:
        assert main(["run", "--duration", "1", "--out", str(out), "--no-rerun", *SMALL_VIDEO]) == code
    finally:
        clear_stop()
    stdout, err = capsys.readouterr()
    assert "| e_P_max_after_1s |" in stdout or "| e_P_max_steady |" in stdout  # the table
    assert f"results: {out}" in stdout
    assert f"interrupted by {how} while making the video: the finished run is saved without it" in err
    assert "Traceback" not in err
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "ok" and s["samples"] == 10_000
    assert s["artifacts"]["interrupted"] == how
    v = s["artifacts"]["video"]
    assert v["interrupted"] == how and v["file"] is None and 0 < v["rendered_fraction"] < 1
    assert s["artifacts"]["figures"] == [f"figures/{f}" for f in FIGURES]  # made before the video
    assert not list(out.glob("*.mp4")) and not list(out.glob(".*"))
