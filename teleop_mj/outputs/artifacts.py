"""What a run shows besides its numbers: figures/, recording.rrd, video.mp4.

They read a finished Result and never steer the loop. Heavy libraries (matplotlib, rerun, the
renderer) are imported only when their artifact is made. Options are checked up front, before a
run starts, so a bad camera or size costs no simulation.
"""

from __future__ import annotations

import dataclasses
import math
import re
import sys
from dataclasses import dataclass
from pathlib import Path

from teleop_mj.errors import Interrupted, VideoError, check_stop, sigint_as_stop
from teleop_mj.progress import Progress


CONNECT_TIMEOUT = 3.0  # s to open a TCP connection to a --connect viewer before the run


def viewer_listens(url: str) -> None:
    """Raise ValueError naming ``url`` unless something accepts TCP connections at its host and port: checked
    before the run, so that a viewer that is not there is bad input, not a warning after minutes of simulating."""
    import socket
    from urllib.parse import urlsplit

    parts = urlsplit(url.replace("rerun+", "", 1).replace("rerun://", "http://", 1))
    host, port = parts.hostname or "127.0.0.1", parts.port or 9876
    try:
        with socket.create_connection((host, port), timeout=CONNECT_TIMEOUT):
            pass
    except OSError as exc:
        raise ValueError(f"--connect {url}: no Rerun viewer answers at {host}:{port} ({exc.strerror or exc}):"
                         " start one there (`rerun`, or `python scripts/rerun_server.py`) or drop --connect") from None


@dataclass(frozen=True)
class Artifacts:
    """Which artifacts to make, and how (the CLI's --no-* and video/recording options)."""

    figures: bool = True
    rerun: bool = True
    video: bool = True
    video_required: bool = False  # --video: no GL backend is an error (exit 3), not a warning
    video_skipped: str = ""  # why the video was switched off after the backend check
    camera: str = "rig"
    width: int = 640
    height: int = 480
    fps: float = 30.0
    quality: str = "fast"  # the video's look: fast or full (teleop_mj.outputs.video.QUALITIES)
    log_hz: float = 1000.0
    spawn: bool = False
    connect: str | None = None
    show_progress: bool = False  # a bar on stderr while the video renders

    def checked(self, gl_error: str = "") -> "Artifacts":
        """Validate the options and find a GL backend; a copy with the video off if none (unless required).

        ``gl_error``: the user's MUJOCO_GL was found unusable before MuJoCo was imported.
        Raises ValueError for bad options and VideoError when a required video cannot be made.
        """
        if not (isinstance(self.log_hz, (int, float)) and math.isfinite(self.log_hz) and self.log_hz > 0):
            raise ValueError(f"--log-hz {self.log_hz!r}: must be a positive number of samples per second")
        if (self.spawn or self.connect) and not self.rerun:
            raise ValueError("--spawn and --connect stream the Rerun recording: drop --no-rerun")
        if self.connect is not None and not re.fullmatch(r"rerun(\+https?)?://[^/\s]+(/proxy)?/?", self.connect):
            raise ValueError(f"--connect {self.connect!r}: expected a Rerun Viewer URL like"
                             " rerun+http://127.0.0.1:9876/proxy")
        if self.connect is not None:
            viewer_listens(self.connect)
        if not self.video:
            return self
        from teleop_mj.outputs import video

        video.check_video_options(width=self.width, height=self.height, fps=self.fps, camera=self.camera,
                                  quality=self.quality)
        try:
            if gl_error:
                raise VideoError(gl_error)
            video.select_backend()
        except VideoError as exc:
            if self.video_required:
                raise
            print(f"teleop-mj: warning: no video: {exc}", file=sys.stderr)
            return dataclasses.replace(self, video=False, video_skipped=str(exc))
        return self


NONE = Artifacts(figures=False, rerun=False, video=False)


def write_run_artifacts(folder: Path, result, art: Artifacts, *, made: dict | None = None) -> dict:
    """Figures, recording and video of one run into ``folder``; returns what was made (for summary.json).

    ``made`` (optional) is filled as each artifact completes, so a caller that is interrupted
    (teleop_mj.errors.Interrupted, checked between artifacts and between video frames) knows what exists.
    """
    return _write(folder, result, art, compare=False, made={} if made is None else made)


def write_compare_artifacts(folder: Path, results: dict, art: Artifacts, *, made: dict | None = None) -> dict:
    """Overlaid figures, one recording with every controller, a side-by-side video."""
    made = {} if made is None else made
    return _write(folder, results, art, compare=True, made=made) if results else made


def _write(folder: Path, what, art: Artifacts, *, compare: bool, made: dict) -> dict:
    rendered: dict = {}  # how far the video got, for the summary if it is interrupted
    steps = [("figures", "figures", art.figures, lambda: _figures(folder, what, compare), False),
             ("rerun", "recording", art.rerun, lambda: _recording(folder, art, what, compare=compare), False),
             ("video", "video", art.video, lambda: _video(folder, what, art, compare, rendered), art.video_required)]
    for key, name, wanted, make, required in steps:
        if not wanted:
            continue
        try:
            made[key] = _attempt(name, make, required=required)
        except (KeyboardInterrupt, Interrupted) as exc:
            # the one being made (or about to be) is recorded as such; the later ones are absent
            made[key] = {"interrupted": getattr(exc, "signal_name", "SIGINT"), "file": None, **rendered}
            raise
    if not art.video and art.video_skipped:
        made["video"] = {"skipped": art.video_skipped}
    return made


def _attempt(what: str, make, *, required: bool = False):
    """Make one artifact; a failure costs that artifact (a warning, noted in the summary), not the run."""
    check_stop()
    try:
        return make()
    except (KeyboardInterrupt, Interrupted):
        raise
    except Exception as exc:
        if required:
            raise VideoError(f"rendering failed: {type(exc).__name__}: {exc}") from exc
        print(f"teleop-mj: warning: no {what}: {type(exc).__name__}: {exc}", file=sys.stderr)
        return {"error": f"{type(exc).__name__}: {exc}"}


def _figures(folder: Path, what, compare: bool) -> list[str]:
    from teleop_mj.outputs import figures

    draw = figures.write_compare_figures if compare else figures.write_run_figures
    return [f"figures/{p.name}" for p in draw(what, folder / "figures")]


def _video(folder: Path, what, art: Artifacts, compare: bool, rendered: dict) -> dict:
    from teleop_mj.outputs import video

    render = video.render_side_by_side if compare else video.render_video
    bar = Progress("video") if art.show_progress else None

    def progress(frac: float) -> None:  # every 1 % of the frames: a stop request ends the video, not the run
        rendered["rendered_fraction"] = frac
        check_stop()
        if bar is not None:
            bar(frac)

    try:
        with sigint_as_stop():  # not a KeyboardInterrupt inside PyOpenGL's ctypes calls: a failed video, exit 0
            info = render(what, folder / "video.mp4", camera=art.camera, width=art.width, height=art.height,
                          fps=art.fps, quality=art.quality, progress=progress)
    except (KeyboardInterrupt, Interrupted):
        if bar is not None:
            sys.stderr.write("\n")  # end the bar's line before the table is printed
        raise
    return {"file": "video.mp4" if info["frames"] else None, **info}  # no sample logged: no frame, no file


def _recording(folder: Path, art: Artifacts, what, *, compare: bool) -> dict:
    from teleop_mj.outputs import recording

    write = recording.write_compare_recording if compare else recording.write_recording
    try:
        info = write(what, folder / "recording.rrd", log_hz=art.log_hz, spawn=art.spawn, connect=art.connect)
    except ConnectionError as exc:  # the file is complete; only the live viewer was unreachable
        print(f"teleop-mj: warning: live viewer: {exc}", file=sys.stderr)
        info = {"viewer_error": str(exc)}
    keep = ("bytes", "samples", "signal_hz", "scene_frames", "scene_hz", "wall_s", "wall_ratio",
            "viewer_error")
    return {"file": "recording.rrd", **{k: _jsonable(v) for k, v in info.items() if k in keep}}


def _jsonable(v):
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    return v if isinstance(v, (int, float, str, bool, type(None), dict)) else str(v)
