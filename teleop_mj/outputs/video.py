"""Off-screen MP4 video of recorded runs (H.264 through imageio-ffmpeg), rendered by MuJoCo.

Frames are drawn from the *recorded* states of a Result (qpos of the logged sample at or before
each frame time k/fps, then mj_kinematics + mj_camlight and one render); nothing is re-simulated.
One ``mujoco.Renderer`` of exactly the frame (tile) size is reused for all frames; frames are
piped to ffmpeg, which encodes in its own process while the next frame renders.

Two looks (``quality``). On a CPU renderer (Mesa's llvmpipe) the scene's effects, not the encoder,
set the speed: ``full`` is assets/scene.xml as written (shadow map of the key light, floor
reflection, 4x multisampling); ``fast`` (the default) turns off shadows and reflections in the
MjvScene and multisampling in the model's visual settings, at render time, and keeps the lights,
skybox, haze and colours. Multisampling is the largest cost on llvmpipe (4 samples a pixel), then
the shadow pass. Measured in one run by scripts/bench.py, the whole fast path (render + overlay +
encode) makes ~4x the frames per second of full (the render alone ~6x). What fast loses: the
shadows' depth cue (the lifted body's shadow on the floor), the floor's faint reflection, a
brighter floor (the shadow pass lights it more) and smooth edges.

OpenGL backend (MuJoCo 4): ``mujoco.rendering.classic.gl_context`` reads MUJOCO_GL once, when
``import mujoco`` runs, and binds ``GLContext`` to that backend (unset -> GLFW, which needs a
display). Setting MUJOCO_GL later changes nothing, and an unusable value can break ``import mujoco``
itself (MUJOCO_GL=osmesa without libOSMesa raises AttributeError from PyOpenGL; an unknown value
raises RuntimeError). PyOpenGL also fixes its platform (PYOPENGL_PLATFORM) at its first import, so
EGL and OSMesa cannot both be tried in one process. Hence ``select_backend`` probes each candidate
in a fresh subprocess, then sets MUJOCO_GL for this process (and its children) and, if mujoco was
already imported with another backend, binds MuJoCo's ``GLContext`` to the chosen one.
"""

from __future__ import annotations

import ctypes.util
import functools
import importlib
import importlib.util
import math
import numbers
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import mujoco
import numpy as np

from teleop_mj.errors import VideoError
from teleop_mj.physics.plant import JOINTS, scene_path

MAX_FPS = 240.0
CRF = 20  # x264 constant rate factor (quality setting): 18 ~ visually lossless, 23 = x264 default
X264_PRESET = "fast"
OVERLAY_PX = 17  # overlay font size at a 480 px tall tile, scaled with the tile

_INSTALL_HINT = "install Debian's libegl1 / libosmesa6 (apt-get install libosmesa6) or set MUJOCO_GL"
_PROBE_TIMEOUT_S = 120.0
# renders one 16x16 frame of a lit red sphere with whatever MUJOCO_GL the environment holds
_PROBE = """
import mujoco
m = mujoco.MjModel.from_xml_string(
    "<mujoco><worldbody><light pos='0 0 3'/><geom type='sphere' size='0.5' rgba='1 0 0 1'/></worldbody></mujoco>")
d = mujoco.MjData(m)
mujoco.mj_forward(m, d)
with mujoco.Renderer(m, 16, 16) as r:
    r.update_scene(d)
    img = r.render()
assert img.shape == (16, 16, 3) and int(img.max()) > 0, "rendered a black frame"
print("ok")
"""
_LIBRARY = {"egl": "EGL", "osmesa": "OSMesa"}  # what PyOpenGL loads for these platforms

_backend_cache: dict[str, str | VideoError] = {}  # MUJOCO_GL as found -> backend or the failure


# ----------------------------------------------------------------------------- backend


def _auto_candidates() -> tuple[str, ...]:
    if sys.platform.startswith("linux"):
        return ("egl", "osmesa")
    return ("cgl",) if sys.platform == "darwin" else ("glfw",)


def _backend_module(backend: str) -> str:
    """The mujoco module whose GLContext MuJoCo itself would bind for MUJOCO_GL=backend."""
    if sys.platform.startswith("linux") and backend in ("egl", "osmesa"):
        return f"mujoco.{backend}"
    if sys.platform == "darwin" and backend != "glfw":
        return "mujoco.cgl"
    return "mujoco.glfw"


def _last_line(text: str) -> str:
    lines = [ln.strip() for ln in text.strip().splitlines() if ln.strip()]
    return lines[-1] if lines else "no output"


def _probe(backend: str) -> str | None:
    """None if MUJOCO_GL=backend renders a frame in a fresh Python process, else why not."""
    if (backend in ("glfw", "glx", "enable", "enabled", "on", "true", "1") and sys.platform.startswith("linux")
            and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))):
        return "GLFW needs a display and DISPLAY is unset"
    env = dict(os.environ, MUJOCO_GL=backend)
    try:
        p = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True,
                           timeout=_PROBE_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        return f"probe timed out after {_PROBE_TIMEOUT_S:.0f} s"
    except OSError as e:
        return f"cannot start {sys.executable}: {e}"
    if p.returncode == 0 and p.stdout.strip().endswith("ok"):
        return None
    why = f"probe killed by signal {-p.returncode}" if p.returncode < 0 else _last_line(p.stderr or p.stdout)
    lib = _LIBRARY.get(backend)
    if lib and sys.platform.startswith("linux") and ctypes.util.find_library(lib) is None:
        why = f"lib{lib}.so not found; {why}"  # e.g. osmesa without libosmesa6: PyOpenGL's AttributeError
    return why


def _activate(backend: str) -> None:
    """Make this process render with ``backend`` (MUJOCO_GL for children; MuJoCo's GLContext here)."""
    os.environ["MUJOCO_GL"] = backend
    from mujoco.rendering.classic import gl_context

    module = _backend_module(backend)
    current = getattr(gl_context, "GLContext", None)
    if getattr(current, "__module__", None) == module:
        return  # mujoco was imported with this backend already
    try:
        cls = importlib.import_module(module).GLContext
    except Exception as e:  # e.g. PyOpenGL already imported for another platform
        raise VideoError(f"MUJOCO_GL={backend} works in a fresh process but not in this one (mujoco was imported"
                         f" with MUJOCO_GL={getattr(gl_context, '_MUJOCO_GL', '?')!r}): {type(e).__name__}: {e};"
                         f" set MUJOCO_GL={backend} before starting Python") from e
    gl_context.GLContext = cls  # what mujoco.Renderer instantiates
    mujoco.GLContext = cls
    if "mujoco.gl_context" in sys.modules:  # the backwards-compatible alias module
        sys.modules["mujoco.gl_context"].GLContext = cls


def select_backend() -> str:
    """The OpenGL backend for off-screen rendering: MUJOCO_GL if set (only that), else egl, then osmesa.

    Each candidate is probed in a subprocess (see the module docstring); the first that renders is
    activated for this process and os.environ["MUJOCO_GL"] is set to it. The answer (or the failure)
    is cached per value of MUJOCO_GL. Raises VideoError when none works.
    """
    key = os.environ.get("MUJOCO_GL", "").strip().lower()
    cached = _backend_cache.get(key)
    if isinstance(cached, VideoError):
        raise cached
    if cached is not None:
        return cached
    candidates = (key,) if key else _auto_candidates()
    failures = []
    for backend in candidates:
        why = _probe(backend)
        if why is None:
            try:
                _activate(backend)
            except VideoError as e:
                _backend_cache[key] = e
                raise
            _backend_cache[key] = _backend_cache[backend] = backend
            return backend
        failures.append((backend, why))
    first, *rest = failures
    parts = [f"MUJOCO_GL={first[0]}{' (as set)' if key else ''} failed ({first[1]})"]
    parts += [f"{b} failed ({why})" for b, why in rest]
    hint = _INSTALL_HINT if not key else f"{_INSTALL_HINT.rsplit(' or ', 1)[0]} or unset MUJOCO_GL (then egl, osmesa are tried)"
    err = VideoError(f"no OpenGL backend: {', '.join(parts)}: {hint}")
    _backend_cache[key] = err
    raise err


# ----------------------------------------------------------------------------- looks


@dataclass(frozen=True)
class Look:
    """What a video's frames are drawn with; the rest is the scene file's (lights, skybox, colours)."""

    shadows: bool
    reflections: bool
    offsamples: int | None  # multisampling of the offscreen buffer; None: the model's (4 in scene.xml)
    what: str


QUALITIES = {
    "fast": Look(shadows=False, reflections=False, offsamples=0,
                 what="no shadows, reflections or anti-aliasing, ~4x quicker"),
    "full": Look(shadows=True, reflections=True, offsamples=None,
                 what="the scene's shadows, reflections and 4x anti-aliasing"),
}
DEFAULT_QUALITY = "fast"


def check_quality(quality) -> Look:
    """The Look of a --quality value; ValueError (one line, naming the choices) for any other value."""
    if isinstance(quality, str) and quality in QUALITIES:
        return QUALITIES[quality]
    choices = " or ".join(f"{k} ({v.what})" for k, v in QUALITIES.items())
    raise ValueError(f"quality {quality!r} is not one of {', '.join(QUALITIES)}: use {choices}")


def _apply_look_to_model(model, look: Look) -> None:
    # read by MjrContext when the Renderer is made: set it before
    if look.offsamples is not None:
        model.vis.quality.offsamples = look.offsamples


def _apply_look_to_scene(scene, look: Look) -> None:
    scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = look.shadows
    scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = look.reflections


# ----------------------------------------------------------------------------- options


def _load_model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(scene_path()))


def _camera_names(model) -> list[str]:
    return [model.camera(i).name for i in range(model.ncam)]


def _dimension(name: str, value, limit: int) -> None:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name} {value!r} is not an integer: use e.g. {640 if name == 'width' else 480}")
    suggestion = max(16, min(int(value), limit) // 16 * 16)
    if value <= 0:
        raise ValueError(f"{name} {value} is not positive: use e.g. {640 if name == 'width' else 480}")
    if value % 16:
        raise ValueError(f"{name} {value} is not a multiple of 16 (H.264 macroblocks): use e.g. {suggestion}")
    if value > limit:
        raise ValueError(f"{name} {value} is larger than the offscreen buffer's {limit} (<visual><global"
                         f" off{name}> in {scene_path().name}): use at most {suggestion}")


def check_video_options(*, width: int, height: int, fps: float, camera: str, quality: str = DEFAULT_QUALITY,
                        model=None) -> None:
    """Raise ValueError (one line, saying what to use instead) for options render_video cannot honour.

    width, height: positive multiples of 16, at most the model's offscreen buffer
    (<visual><global offwidth/offheight>, 1920x1088 in assets/scene.xml); fps in (0, 240];
    camera: one of the model's named cameras; quality: fast or full (QUALITIES).
    """
    check_quality(quality)
    model = model if model is not None else _load_model()
    _dimension("width", width, int(model.vis.global_.offwidth))
    _dimension("height", height, int(model.vis.global_.offheight))
    if isinstance(fps, bool) or not isinstance(fps, numbers.Real) or not 0 < fps <= MAX_FPS:
        raise ValueError(f"fps {fps!r} is not in (0, {MAX_FPS:g}]: use e.g. 30")
    names = _camera_names(model)
    if camera not in names:
        raise ValueError(f"unknown camera {camera!r}: the model's cameras are {', '.join(names)}")


# ----------------------------------------------------------------------------- overlay


@functools.lru_cache(maxsize=8)
def _font(size: int):
    from PIL import ImageFont

    paths = [Path("/usr/share/fonts/truetype/dejavu/DejaVuSansMono.ttf")]
    spec = importlib.util.find_spec("matplotlib")  # matplotlib ships DejaVu Sans Mono; not imported
    for loc in (spec.submodule_search_locations or []) if spec else []:
        paths.append(Path(loc) / "mpl-data" / "fonts" / "ttf" / "DejaVuSansMono.ttf")
    for p in paths:
        if p.is_file():
            try:
                return ImageFont.truetype(str(p), size)
            except OSError:
                pass
    try:
        return ImageFont.load_default(size=size)  # Pillow >= 10.1
    except TypeError:
        return ImageFont.load_default()


FRAME_SIGNALS = ("t", "q_m", "s_h", "q_s", "s_e", "f_h", "f_e", "e_P")  # what a frame shows
RX_AGES = ("rx_age_m", "rx_age_s")


def overlay_lines(label: str | None, result, idx: np.ndarray) -> list[list[str]]:
    t, f_h, f_e = (np.round(result[k][idx], 2) + 0.0 for k in ("t", "f_h", "f_e"))  # + 0.0: no "-0.00"
    e_P = result["e_P"][idx] + 0.0
    head = [label] if label else []
    lines = [head + [f"t   {ti:10.2f} s", f"f_h {fh:10.2f} N", f"f_e {fe:10.2f} N", f"e_P {ep:10.2e} m"]
             for ti, fh, fe, ep in zip(t.tolist(), f_h.tolist(), f_e.tolist(), e_P.tolist())]
    if getattr(result, "network", ()):  # two sites: the delay of the data each site acts on (ms), as it was at that frame
        ages = [np.nan_to_num(result[k][idx], nan=0.0) * 1e3 for k in ("rx_age_m", "rx_age_s")]
        for frame, am, as_ in zip(lines, ages[0].tolist(), ages[1].tolist()):
            frame.append(f"delay m<-s {am:5.0f} ms")
            frame.append(f"delay s<-m {as_:5.0f} ms")
    return lines


class Overlay:
    """Text lines on a semi-transparent dark box in the top-left corner of a tile."""

    def __init__(self, lines: list[list[str]], tile_w: int, tile_h: int):
        self.font = _font(max(9, round(OVERLAY_PX * min(tile_w / 640, tile_h / 480))))
        asc, desc = self.font.getmetrics()
        self.line_h = asc + desc + 1
        self.pad = max(3, self.line_h // 3)
        text_w = max(self.font.getlength(s) for frame in lines for s in frame)
        n = max(len(frame) for frame in lines)
        self.w = min(tile_w, int(math.ceil(text_w)) + 2 * self.pad)
        self.h = min(tile_h, n * self.line_h + 2 * self.pad)
        self.x0 = self.y0 = min(8, tile_w // 40)

    def draw(self, tile: np.ndarray, lines: list[str]) -> None:
        from PIL import Image, ImageDraw

        y0, x0 = self.y0, self.x0
        region = tile[y0:y0 + self.h, x0:x0 + self.w]
        box = (region.astype(np.uint16) * 90 >> 8).astype(np.uint8)  # ~65 % black
        img = Image.fromarray(box)
        draw = ImageDraw.Draw(img)
        for i, s in enumerate(lines):
            draw.text((self.pad, self.pad + i * self.line_h), s, font=self.font, fill=(255, 255, 255))
        region[...] = np.asarray(img)


# ----------------------------------------------------------------------------- rendering


def _tile_size(n: int, width: int, height: int, max_width: int) -> tuple[int, int]:
    """Tile size for n tiles side by side: width x height, or scaled down so n * tile width <= max_width
    with both sides multiples of 16."""
    if n * width <= max_width:
        return width, height
    w = max(16, max_width // n // 16 * 16)
    h = max(16, int(math.floor(height * w / width / 16 + 0.5)) * 16)
    return w, h


class Scene:
    """One model + data + Renderer of a tile size, drawing recorded qpos rows from a camera."""

    def __init__(self, camera: str, width: int, height: int, model=None, quality: str = DEFAULT_QUALITY):
        self.model = m = model if model is not None else _load_model()
        look = check_quality(quality)
        # an offscreen buffer of exactly the tile: on a CPU (llvmpipe) a 1920x1088 buffer
        # (the scene's default) renders a 640x480 frame ~1.6x slower
        m.vis.global_.offwidth, m.vis.global_.offheight = width, height
        _apply_look_to_model(m, look)
        self.data = mujoco.MjData(m)
        self.adr = [int(m.jnt_qposadr[m.joint(j).id]) for j in JOINTS]
        self.camera = int(m.camera(camera).id)
        try:
            self.renderer = mujoco.Renderer(m, height, width)
        except Exception as e:
            raise VideoError(f"cannot create a {width}x{height} MuJoCo renderer with MUJOCO_GL="
                             f"{os.environ.get('MUJOCO_GL', '')}: {type(e).__name__}: {e}") from e
        _apply_look_to_scene(self.renderer.scene, look)  # mjv_updateScene leaves the flags alone

    def render(self, qpos: np.ndarray, out: np.ndarray) -> None:
        m, d = self.model, self.data
        d.qpos[self.adr] = qpos
        mujoco.mj_kinematics(m, d)
        mujoco.mj_camlight(m, d)
        self.renderer.update_scene(d, camera=self.camera)
        self.renderer.render(out=out)

    def close(self) -> None:
        self.renderer.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _frame_times(results, fps: float) -> np.ndarray:
    # the simulated time: the scenario's duration, or less for a run that stopped early (diverged)
    # none if no run logged a sample (a controller that failed at its first step): there is nothing to show
    shown = [r for r in results if r.samples]
    if not shown:
        return np.zeros(0)
    duration = max(min(float(r.scenario.sim.duration), r.steps * r.scenario.sim.dt) for r in shown)
    return np.arange(max(1, int(round(duration * fps)))) / fps


def _frames(entries: list[tuple[str | None, object]], times: np.ndarray, *, camera: str, tile_w: int,
            tile_h: int, overlay: bool, model=None, quality: str = DEFAULT_QUALITY):
    """Yield one (tile_h, n * tile_w, 3) uint8 frame per time (the same array, overwritten). The tile of a
    run that logged no sample stays dark, its overlay saying so."""
    # each run's samples at the frames, read block by block (a stored run's memory stays flat)
    shown = [r.take(r.sample_at(times), FRAME_SIGNALS + (RX_AGES if r.network else ())) if r.samples else None
             for _, r in entries]
    every = np.arange(len(times))
    qpos = [None if r is None else r.qpos() for r in shown]
    lines = [[([label] if label else []) + ["no sample logged"]] * len(times) if r is None
             else overlay_lines(label, r, every) for (label, _), r in zip(entries, shown)] if overlay else None
    boxes = [Overlay(ls, tile_w, tile_h) for ls in lines] if overlay else None
    frame = np.zeros((tile_h, len(entries) * tile_w, 3), np.uint8)
    tiles = [frame[:, j * tile_w:(j + 1) * tile_w] for j in range(len(entries))]
    with Scene(camera, tile_w, tile_h, model, quality) as scene:
        for k in range(len(times)):
            for j, tile in enumerate(tiles):
                if qpos[j] is not None:
                    scene.render(qpos[j][k], tile)
                if overlay:
                    boxes[j].draw(tile, lines[j][k])
            yield frame


def render_frames(result, times, *, camera: str = "rig", width: int = 640, height: int = 480,
                  overlay: bool = True, label: str | None = None, quality: str = DEFAULT_QUALITY) -> np.ndarray:
    """(n, height, width, 3) uint8 frames of ``result`` at ``times`` (s), e.g. for PNG snapshots."""
    model = _load_model()
    check_video_options(width=width, height=height, fps=30.0, camera=camera, quality=quality, model=model)
    select_backend()
    times = np.atleast_1d(np.asarray(times, dtype=float))
    label = result.controller if label is None else label
    return np.stack([f.copy() for f in _frames([(label, result)], times, camera=camera, tile_w=width,
                                               tile_h=height, overlay=overlay, model=model, quality=quality)])


def _encode(entries, path: Path, *, camera: str, tile_w: int, tile_h: int, fps: float, overlay: bool,
            model, quality: str, progress: Callable[[float], None] | None) -> dict:
    import imageio.v2 as imageio

    backend = select_backend()
    times = _frame_times([r for _, r in entries], fps)
    if not len(times):  # no file rather than an MP4 of no frames, which players refuse
        return {"frames": 0, "width": len(entries) * tile_w, "height": tile_h, "fps": float(fps), "camera": camera,
                "quality": quality, "backend": backend, "render_s": 0.0, "render_fps": None}
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    part = path.with_name(f".{path.name}.part.mp4")  # imageio picks the plugin by extension
    wall0 = time.perf_counter()
    n = 0
    try:
        writer = imageio.get_writer(part, format="FFMPEG", mode="I", fps=float(fps), codec="libx264",
                                    pixelformat="yuv420p", quality=None, macro_block_size=16,
                                    ffmpeg_log_level="error",
                                    output_params=["-crf", str(CRF), "-preset", X264_PRESET,
                                                   "-movflags", "+faststart", "-f", "mp4"])
        frames = _frames(entries, times, camera=camera, tile_w=tile_w, tile_h=tile_h, overlay=overlay, model=model,
                         quality=quality)
        try:
            tick = max(1, len(times) // 100)
            for frame in frames:
                writer.append_data(frame)
                n += 1
                if progress is not None and n % tick == 0:
                    progress(n / len(times))
        finally:
            frames.close()  # closes the Renderer
            writer.close()
        os.replace(part, path)
    finally:
        if part.exists():
            part.unlink()
    wall = time.perf_counter() - wall0
    return {"frames": n, "width": len(entries) * tile_w, "height": tile_h, "fps": float(fps), "camera": camera,
            "quality": quality, "backend": backend, "render_s": wall, "render_fps": n / wall if wall > 0 else math.inf}


def render_video(result, path: Path, *, camera: str = "rig", width: int = 640, height: int = 480,
                 fps: float = 30.0, overlay: bool = True, quality: str = DEFAULT_QUALITY,
                 progress: Callable[[float], None] | None = None) -> dict:
    """Write an H.264 MP4 of ``result``: round(duration * fps) frames at t = k / fps, with an overlay of
    t, f_h, f_e, e_P (and the controller), in the look ``quality`` (QUALITIES). Returns {"frames",
    "width", "height", "fps", "camera", "quality", "backend", "render_s" (wall time of render +
    encode), "render_fps"}."""
    model = _load_model()
    check_video_options(width=width, height=height, fps=fps, camera=camera, quality=quality, model=model)
    return _encode([(result.controller, result)], path, camera=camera, tile_w=width, tile_h=height, fps=fps,
                   overlay=overlay, model=model, quality=quality, progress=progress)


def render_side_by_side(results: dict, path: Path, *, camera: str = "rig", width: int = 640, height: int = 480,
                        fps: float = 30.0, quality: str = DEFAULT_QUALITY,
                        progress: Callable[[float], None] | None = None) -> dict:
    """One MP4 with the runs of ``results`` ({label: Result}, e.g. one per controller) side by side,
    each tile width x height (scaled down, multiples of 16, so the total width fits the model's
    offscreen width, 1920) and labelled in its overlay. Frames span the longest run."""
    if not results:
        raise ValueError("render_side_by_side needs at least one result")
    model = _load_model()
    check_video_options(width=width, height=height, fps=fps, camera=camera, quality=quality, model=model)
    tile_w, tile_h = _tile_size(len(results), width, height, int(model.vis.global_.offwidth))
    return _encode(list(results.items()), path, camera=camera, tile_w=tile_w, tile_h=tile_h, fps=fps,
                   overlay=True, model=model, quality=quality, progress=progress)
