"""Rerun recordings (.rrd) of runs: signals, the moving 3D rig, events and a saved layout.

``write_recording(result, path)`` writes one run, ``write_compare_recording(results, path)``
several controllers overlaid. Both use their own recording stream (application id
``teleop_mj``), never the global one, so several recordings in one process don't interfere.

Entity layout (timeline ``sim_time``: a duration timeline, seconds since the start of the run):

* ``signals/position/{s_h,s_h_ref,s_m,s_s,s_e}``, ``signals/force/{f_h,f_e}``,
  ``signals/error/{e_P,e_F}``, ``signals/control/{u_P,u_F,tau_m,tau_s}``,
  ``signals/disturbance/{d_P,d_P_hat,d_F,d_F_hat}``: ``rr.Scalars``, every ``stride``-th control
  step (stride = ceil(control rate / log_hz), so at most ``log_hz``), sent column-wise; each with
  a static ``rr.SeriesLines`` (name, colour).
* ``scene/<geom>``: one entity per MuJoCo geom, named after it: its shape (static; boxes,
  capsules, spheres/ellipsoids, cylinders, meshes, the plane as a thin box) in its MuJoCo colour,
  and its pose (``rr.Transform3D`` translation + quaternion, world from geom) every
  ``scene_hz`` (default 60 Hz) of sim time, or once as static for geoms welded to the world.
* ``events``: ``rr.TextLog`` of lift-off / touch-down (s_e crossing 1 mm, teleop_mj.metrics),
  contact made / lost (``contact_h``, ``contact_e``) and saturation on / off (``saturated``).
* ``info``: a static ``rr.TextDocument`` (markdown) naming scenario, controller and seed.

The compare recording holds the same ``signals/...`` and ``events`` under
``compare/<controller>/`` for every controller, plus the 3D scene of the first controller under
``scene/``. Both files carry a blueprint: 3D view + events on the left, one time-series view per
group of the paper's figures on the right.

The file is written through rerun's native layer (``rerun_bindings``) with the Arrow columns built
here, in rerun 0.41's data model (archetype and component names, Arrow types: ``_COMPONENTS``),
because importing the ``rerun`` package costs ~0.45 s of CPU (580 modules), over a quarter of a
whole 10 s run without the recording; tests/test_recording.py checks every column against rerun's own
archetypes. Arrays are built from buffers: ``pa.array`` on anything would import pandas (0.25 s).
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import sys
import time
import uuid
from pathlib import Path

import mujoco
import numpy as np
import pyarrow as pa

# rerun's Rust logger prints its own lines for a viewer that drops out; the run reports that once, as a
# warning naming the URL (a user's RUST_LOG still wins)
os.environ.setdefault("RUST_LOG", "off")
import rerun_bindings as bindings  # noqa: E402

from teleop_mj import metrics
from teleop_mj.physics.plant import JOINTS, scene_path

APPLICATION_ID = "teleop_mj"
TIMELINE = "sim_time"
DEFAULT_LOG_HZ = 1000.0
DEFAULT_SCENE_HZ = 60.0
VIEWER_PORT = 9876

# signal groups -> entity paths signals/<group>/<name>
SIGNAL_GROUPS: dict[str, tuple[str, ...]] = {
    "position": ("s_h", "s_h_ref", "s_m", "s_s", "s_e"),
    "force": ("f_h", "f_e"),
    "error": ("e_P", "e_F"),
    "control": ("u_P", "u_F", "tau_m", "tau_s"),
    "disturbance": ("d_P", "d_P_hat", "d_F", "d_F_hat"),
}
SIGNAL_PATHS: dict[str, str] = {name: f"signals/{group}/{name}" for group, names in SIGNAL_GROUPS.items()
                                for name in names}

# time-series panels, grouped as in the paper's figures: (title, signals)
PANELS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("Positions [m]", ("s_h", "s_h_ref", "s_m", "s_s", "s_e")),
    ("Position error e_P [m]", ("e_P",)),
    ("Forces [N]", ("f_h", "f_e")),
    ("Force error e_F [N]", ("e_F",)),
    ("Virtual control u_P [m/s²]", ("u_P",)),
    ("Virtual control u_F [N/s]", ("u_F",)),
    ("Torques [N m]", ("tau_m", "tau_s")),
    ("Disturbance d_P and estimate", ("d_P", "d_P_hat")),
    ("Disturbance d_F and estimate", ("d_F", "d_F_hat")),
)

_COLORS: dict[str, tuple[int, int, int]] = {
    "s_h": (31, 119, 180), "s_h_ref": (40, 40, 40), "s_m": (44, 160, 44), "s_s": (255, 127, 14),
    "s_e": (214, 39, 40), "f_h": (31, 119, 180), "f_e": (255, 127, 14), "e_P": (148, 103, 189),
    "e_F": (148, 103, 189), "u_P": (23, 190, 207), "u_F": (23, 190, 207), "tau_m": (31, 119, 180),
    "tau_s": (255, 127, 14), "d_P": (40, 40, 40), "d_P_hat": (214, 39, 40), "d_F": (40, 40, 40),
    "d_F_hat": (214, 39, 40),
}
# one hue per controller in the compare recording (signals of one panel differ in shade)
_CONTROLLER_COLORS = ((31, 119, 180), (214, 39, 40), (44, 160, 44), (148, 103, 189), (255, 127, 14),
                      (140, 86, 75), (227, 119, 194), (127, 127, 127))

# event flags: signal -> (what it is, text when it turns on, text when it turns off, level)
_FLAG_EVENTS = {
    "contact_h": ("hand / master tip", "made", "lost", "INFO"),
    "contact_e": ("slave tip / body", "made", "lost", "INFO"),
    "saturated": ("torque saturation", "on", "off", "WARN"),
}

# network events (two-site runs): a loss burst is this many consecutive lost packets or more; passivity-controller
# activity closer than LOG_MERGE_S apart is one episode; at most MAX_NETWORK_EVENTS of each kind are logged
LOSS_BURST = 3
LOG_MERGE_S = 0.01
MAX_NETWORK_EVENTS = 200

_PLANE_HALF = 5.0  # m, half-extent drawn for an infinite MuJoCo plane (size 0)
_PLANE_THICK = 0.001  # m, half-thickness of the box a plane is drawn as (top face at z = 0)


# ---------------------------------------------------------------------------------------------
# public API


def write_recording(result, path: Path, *, log_hz: float = DEFAULT_LOG_HZ, spawn: bool = False,
                    connect: str | None = None, scene_hz: float = DEFAULT_SCENE_HZ) -> dict:
    """Write ``result`` (a teleop_mj.result.Result) to the Rerun file ``path`` (e.g. DIR/recording.rrd).

    Signals are decimated to at most ``log_hz`` (> 0), the 3D rig's poses to at most ``scene_hz``.
    ``spawn=True`` also opens a live Rerun Viewer, ``connect="rerun+http://HOST:PORT/proxy"`` also
    streams to a running one; the file is written either way. Returns a summary dict (path,
    bytes, wall_s, stride, samples per signal, scene frames, geoms, events, sinks).
    """
    stride = _stride(result.sample_dt, log_hz)
    scene_stride = _stride(result.sample_dt, scene_hz, what="scene_hz")
    path = _rrd_path(path)
    wall0 = time.perf_counter()
    idx = np.arange(0, result.samples, stride)

    model = _load_model()
    rec = _new_stream(f"{result.scenario.name} / {result.controller}")
    blueprint = _blueprint(_single_panels(result), scene_name=f"Lift robot ({result.controller})",
                           events=["events/**"], model=model)
    with _Sinks(rec, path, spawn=spawn, connect=connect) as sinks:
        _send_blueprint(rec, blueprint)
        _log_signals(rec, result, idx, prefix="")
        _log_network(rec, result, idx)
        scene = _log_scene(rec, model, result, scene_stride)
        events = _log_events(rec, result, "events")
        rec.log("info", "TextDocument", text=_info_markdown(result, events), media_type="text/markdown",
                static=True)
    wall = time.perf_counter() - wall0
    return {"path": str(path), "bytes": path.stat().st_size, "wall_s": wall,
            "sim_wall_s": result.wall_s, "wall_ratio": wall / result.wall_s if result.wall_s else None,
            "log_hz": log_hz, "stride": stride, "signal_hz": 1.0 / (stride * result.sample_dt),
            "samples": len(idx), "signals": list(SIGNAL_PATHS.values()), **scene,
            "events": len(events), "sinks": sinks.names}


def write_compare_recording(results: dict, path: Path, *, log_hz: float = DEFAULT_LOG_HZ,
                            spawn: bool = False, connect: str | None = None,
                            scene_hz: float = DEFAULT_SCENE_HZ) -> dict:
    """One recording of several runs (``{controller: Result}``), signals under ``compare/<controller>/``.

    Every signal group gets one time-series view holding all controllers; the 3D scene is the first
    controller's (under ``scene/``); events per controller under ``compare/<controller>/events``.
    """
    if not results:
        raise ValueError("write_compare_recording: no results given")
    for r in results.values():
        _stride(r.sample_dt, log_hz)
        _stride(r.sample_dt, scene_hz, what="scene_hz")
    path = _rrd_path(path)
    wall0 = time.perf_counter()
    names = {c: escape_entity_path_part(str(c)) for c in results}
    # the 3D scene of the first run that logged a sample (one that failed at its first step shows nothing)
    first = next((c for c, r in results.items() if r.samples), next(iter(results)))
    scenario = next(iter(results.values())).scenario.name

    model = _load_model()
    rec = _new_stream(f"{scenario} / compare {', '.join(map(str, results))}")
    panels = _compare_panels(list(names.values()))
    blueprint = _blueprint(panels, scene_name=f"Lift robot ({first})",
                           events=[f"compare/{n}/events/**" for n in names.values()], model=model)
    out: dict = {"path": str(path), "log_hz": log_hz, "controllers": {}}
    with _Sinks(rec, path, spawn=spawn, connect=connect) as sinks:
        _send_blueprint(rec, blueprint)
        for k, (controller, result) in enumerate(results.items()):
            stride = _stride(result.sample_dt, log_hz)
            idx = np.arange(0, result.samples, stride)
            hue = _CONTROLLER_COLORS[k % len(_CONTROLLER_COLORS)]
            _log_signals(rec, result, idx, prefix=f"compare/{names[controller]}/", label=str(controller),
                         hue=hue)
            ev = _log_events(rec, result, f"compare/{names[controller]}/events", label=str(controller))
            out["controllers"][str(controller)] = {"stride": stride, "samples": len(idx), "events": len(ev),
                                                   "sim_wall_s": result.wall_s}
        scene = _log_scene(rec, model, results[first],
                           _stride(results[first].sample_dt, scene_hz, what="scene_hz"))
        rec.log("info", "TextDocument", text=_compare_markdown(results, first), media_type="text/markdown",
                static=True)
    out.update(scene_controller=str(first), **scene, sinks=sinks.names, wall_s=time.perf_counter() - wall0,
               bytes=path.stat().st_size)
    return out


def read_scalars(path, prefix: str = "signals/") -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """{entity path: (sim_time [s], values)} of the Scalars entities under ``prefix`` of an .rrd.

    Read back with rerun's chunk reader (rerun.chunk.RrdReader; rerun.dataframe is gone in 0.41).
    Entity paths without the leading "/", e.g. "signals/error/e_P".
    """
    from rerun.chunk import RrdReader

    prefix = "/" + prefix.lstrip("/")
    parts: dict[str, list] = {}
    for chunk in RrdReader(str(path)).stream():
        if chunk.is_static or not chunk.entity_path.startswith(prefix):
            continue
        rb = chunk.to_record_batch()
        if "Scalars:scalars" not in rb.schema.names or TIMELINE not in rb.schema.names:
            continue
        parts.setdefault(chunk.entity_path[1:], []).append(
            (rb.column(TIMELINE).cast(pa.int64()).to_numpy(), rb.column("Scalars:scalars").flatten().to_numpy()))
    out = {}
    for entity, chunks in parts.items():
        t = np.concatenate([c[0] for c in chunks])
        v = np.concatenate([c[1] for c in chunks])
        order = np.argsort(t, kind="stable")
        out[entity] = (t[order] * 1e-9, v[order])
    return out


# ---------------------------------------------------------------------------------------------
# rerun 0.41's data model as Arrow: (archetype, field) -> (component type, Arrow type)


def _fixed(value_type: pa.DataType, n: int) -> pa.DataType:
    return pa.list_(pa.field("item", value_type, nullable=False), n)


_F32, _F64, _U8, _U32, _STR = pa.float32(), pa.float64(), pa.uint8(), pa.uint32(), pa.utf8()
_V3 = _fixed(_F32, 3)
_SHAPE = {"colors": ("Color", _U32), "fill_mode": ("FillMode", _U8)}
_COMPONENTS: dict[str, dict[str, tuple[str, pa.DataType]]] = {
    "Scalars": {"scalars": ("Scalar", _F64)},
    "SeriesLines": {"names": ("Name", _STR), "colors": ("Color", _U32), "widths": ("StrokeWidth", _F32)},
    "Transform3D": {"translation": ("Translation3D", _V3), "quaternion": ("RotationQuat", _fixed(_F32, 4))},
    "Boxes3D": {"half_sizes": ("HalfSize3D", _V3), "centers": ("Translation3D", _V3), **_SHAPE},
    "Ellipsoids3D": {"half_sizes": ("HalfSize3D", _V3), **_SHAPE},
    "Capsules3D": {"lengths": ("Length", _F32), "radii": ("Radius", _F32), "translations": ("Translation3D", _V3),
                   **_SHAPE},
    "Cylinders3D": {"lengths": ("Length", _F32), "radii": ("Radius", _F32), **_SHAPE},
    "Mesh3D": {"vertex_positions": ("Position3D", _V3), "triangle_indices": ("TriangleIndices", _fixed(_U32, 3)),
               "albedo_factor": ("AlbedoFactor", _U32)},
    "ViewCoordinates": {"xyz": ("ViewCoordinates", _fixed(_U8, 3))},
    "TextLog": {"text": ("Text", _STR), "level": ("TextLogLevel", _STR)},
    "TextDocument": {"text": ("Text", _STR), "media_type": ("MediaType", _STR)},
    # blueprint archetypes (rerun.blueprint.archetypes; "bp." marks rerun.blueprint.components)
    "ContainerBlueprint": {"container_kind": ("bp.ContainerKind", _U8), "contents": ("bp.IncludedContent", _STR),
                           "col_shares": ("bp.ColumnShare", _F32), "row_shares": ("bp.RowShare", _F32),
                           "grid_columns": ("bp.GridColumns", _U32)},
    "ViewBlueprint": {"class_identifier": ("bp.ViewClass", _STR), "display_name": ("Name", _STR),
                      "space_origin": ("bp.ViewOrigin", _STR)},
    "ViewContents": {"query": ("bp.QueryExpression", _STR)},
    "ViewportBlueprint": {"root_container": ("bp.RootContainer", _fixed(_U8, 16))},
    "PanelBlueprint": {"state": ("bp.PanelState", _U8)},
    "TimePanelBlueprint": {"timeline": ("bp.TimelineName", _STR)},
    "EyeControls3D": {"eye_up": ("Vector3D", _V3), "look_target": ("Position3D", _V3), "position": ("Position3D", _V3)},
}
_BLUEPRINT_ARCHETYPES = ("ContainerBlueprint", "ViewBlueprint", "ViewContents", "ViewportBlueprint", "PanelBlueprint",
                         "TimePanelBlueprint", "EyeControls3D")
_NUMPY = {_F32: np.float32, _F64: np.float64, _U8: np.uint8, _U32: np.uint32}
FILL_SOLID = 3  # rerun.components.FillMode.Solid
RIGHT_HAND_Z_UP = (3, 5, 1)  # rerun.ViewCoordinates.RIGHT_HAND_Z_UP: x right, y forward, z up
CONTAINER_KIND = {"tabs": 1, "horizontal": 2, "vertical": 3, "grid": 4}
PANEL_COLLAPSED = 2


def _descriptor(archetype: str, field: str):
    ctype = _COMPONENTS[archetype][field][0]
    ns = "rerun.blueprint" if archetype in _BLUEPRINT_ARCHETYPES else "rerun"
    ctype = f"rerun.blueprint.components.{ctype[3:]}" if ctype.startswith("bp.") else f"rerun.components.{ctype}"
    return bindings.ComponentDescriptor(f"{archetype}:{field}", archetype=f"{ns}.archetypes.{archetype}",
                                        component_type=ctype)


def _from_numpy(x: np.ndarray, typ: pa.DataType) -> pa.Array:
    x = np.ascontiguousarray(x)
    return pa.Array.from_buffers(typ, len(x), [None, pa.py_buffer(x)])


def _strings(items) -> pa.Array:
    data = [str(v).encode("utf-8") for v in items]
    offsets = np.zeros(len(data) + 1, dtype=np.int32)
    offsets[1:] = np.cumsum([len(b) for b in data])
    return pa.Array.from_buffers(_STR, len(data), [None, pa.py_buffer(offsets), pa.py_buffer(b"".join(data))])


def _batch(archetype: str, field: str, values) -> pa.Array:
    """The Arrow batch of one component: strings, numbers, colours (r, g, b[, a]) or fixed-size vectors."""
    ctype, typ = _COMPONENTS[archetype][field]
    if typ == _STR:
        return _strings([values] if isinstance(values, str) else values)
    if ctype in ("Color", "AlbedoFactor"):  # rerun packs colours as 0xRRGGBBAA, alpha 255 when not given
        rgba = np.array([list(c) + [255] * (4 - len(c)) for c in values], dtype=np.uint32).reshape(-1, 4)
        return _from_numpy((rgba[:, 0] << 24) | (rgba[:, 1] << 16) | (rgba[:, 2] << 8) | rgba[:, 3], _U32)
    if pa.types.is_fixed_size_list(typ):
        n, item = typ.list_size, typ.value_type
        flat = np.asarray(values, dtype=_NUMPY[item]).reshape(-1)
        if flat.size % n:
            raise ValueError(f"{archetype}:{field}: {flat.size} numbers are not vectors of {n}")
        return pa.FixedSizeListArray.from_arrays(_from_numpy(flat, item), type=typ)
    return _from_numpy(np.asarray(values, dtype=_NUMPY[typ]).reshape(-1), typ)


def escape_entity_path_part(part: str) -> str:
    """``part`` as one entity-path part (rerun's own escaping: slashes, spaces, ...)."""
    return bindings.escape_entity_path_part(part)


# ---------------------------------------------------------------------------------------------
# streams and sinks


class _Stream:
    """A recording (or blueprint) stream of rerun's native layer, fed with Arrow columns."""

    def __init__(self, native):
        self.native = native

    def log(self, entity: str, archetype: str, *, static: bool = False, **fields) -> None:
        """One row of ``archetype`` (each field a batch of values), as rr.log does."""
        bindings.log_arrow_msg(entity, components={_descriptor(archetype, f): _batch(archetype, f, v)
                                                   for f, v in fields.items()},
                               static_=static, recording=self.native)

    def send_columns(self, entity: str, times: pa.Array, archetype: str, **fields) -> None:
        """One row per time (each field one value per row), as rr.send_columns with Archetype.columns."""
        n = len(times)
        offsets = _from_numpy(np.arange(n + 1, dtype=np.int32), pa.int32())
        components = {}
        for f, v in fields.items():
            batch = _batch(archetype, f, v)
            if len(batch) != n:
                raise ValueError(f"{entity} {archetype}:{f}: {len(batch)} values for {n} times")
            components[_descriptor(archetype, f)] = pa.ListArray.from_arrays(offsets, batch)
        bindings.send_arrow_chunk(entity, timelines={TIMELINE: times}, components=components,
                                  recording=self.native)


def _new_stream(name: str) -> _Stream:
    native = bindings.new_recording(application_id=APPLICATION_ID, recording_id=str(uuid.uuid4()),
                                    make_default=False, make_thread_default=False, default_enabled=True,
                                    send_properties=True, batcher_config=None)
    if not bindings.is_enabled(native):
        raise RuntimeError("Rerun logging is disabled (environment variable RERUN=off?): no recording written")
    bindings.send_recording_name(name, recording=native)  # buffered until the sinks are set, then sent to all
    return _Stream(native)


def _rrd_path(path) -> Path:
    path = Path(path)
    if path.is_dir():
        path = path / "recording.rrd"
    path.parent.mkdir(parents=True, exist_ok=True)
    return path


def _viewer_executable() -> str | None:
    """The ``rerun`` viewer next to this interpreter when it is not on PATH (an un-activated venv)."""
    if shutil.which("rerun"):
        return None
    for cand in (Path(sys.executable).parent / "rerun", Path(sys.executable).parent / "rerun.exe"):
        if cand.exists():
            return str(cand)
    return None


class _Sinks:
    """File sink always, plus a spawned viewer and/or a remote one, all at once (rr set_sinks).

    On exit: flush and close every sink. A live sink that cannot be reached raises ConnectionError
    after the file has been written completely.
    """

    def __init__(self, rec: _Stream, path: Path, *, spawn: bool, connect: str | None):
        self.rec, self.path, self.names = rec, path, [f"file:{path}"]
        sinks = [bindings.FileSink(str(path))]
        urls = []
        if spawn:
            try:  # what rr.spawn(connect=False) does
                bindings.spawn(port=VIEWER_PORT, memory_limit="75%", server_memory_limit="1GiB",
                               executable_name="rerun", executable_path=_viewer_executable(),
                               extra_env=[("RERUN_APP_ONLY", "true")])
            except Exception as e:
                raise RuntimeError(f"could not spawn a Rerun Viewer (needs the `rerun` executable of "
                                   f"rerun-sdk and a display): {e}") from e
            urls.append(f"rerun+http://127.0.0.1:{VIEWER_PORT}/proxy")
        if connect:
            urls.append(connect)
        for url in dict.fromkeys(urls):  # spawn + connect to the same viewer: one sink
            try:
                sinks.append(bindings.GrpcSink(url))
            except Exception as e:
                raise ValueError(f"invalid Rerun Viewer URL {url!r} (expected rerun+http://HOST:PORT/proxy): "
                                 f"{e}") from e
            self.names.append(f"grpc:{url}")
        self.live = len(sinks) > 1
        bindings.set_sinks(sinks, recording=rec.native)

    def __enter__(self) -> "_Sinks":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        error = None
        try:
            bindings.flush(timeout_sec=5.0 if self.live else 1e38, recording=self.rec.native)
        except Exception as e:  # a live viewer that isn't there
            error = e
        finally:
            bindings.disconnect(recording=self.rec.native)  # closes the file (writes its footer) and the gRPC connections
        if error is not None and exc_type is None:
            raise ConnectionError(f"recording saved to {self.path.name}, but streaming to "
                                  f"{', '.join(self.names[1:])} failed: {error}") from error


# ---------------------------------------------------------------------------------------------
# signals and events


def _stride(control_dt: float, hz: float, *, what: str = "log_hz") -> int:
    try:
        ok = math.isfinite(float(hz)) and float(hz) > 0
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ValueError(f"{what} must be a finite number > 0, got {hz!r}")
    hz = float(hz)
    if not control_dt > 0:
        raise ValueError(f"control_dt must be > 0, got {control_dt!r}")
    # rate / hz, rounded so that 1e4 Hz / 1e3 Hz is 10 and not 10.000000000000002 -> 11
    return max(1, math.ceil(round(1.0 / (control_dt * hz), 9)))


def _time_column(t: np.ndarray) -> pa.Array:
    """sim_time values [s] as a duration[ns] column, rounded (a truncating cast makes 0.0003 s 299999 ns)."""
    return _from_numpy(np.rint(np.asarray(t, dtype=np.float64) * 1e9).astype(np.int64), pa.duration("ns"))


def _shade(hue: tuple[int, int, int], k: int, n: int) -> tuple[int, int, int]:
    """k-th of n shades of hue, from the hue itself towards black (k = 0 is the pure hue)."""
    f = 1.0 - 0.55 * k / max(1, n - 1)
    return tuple(int(round(c * f)) for c in hue)


PIECE = 1 << 16  # samples sent at a time: a long run's recording is built, and sent, piece by piece
DRAIN_S = 5.0  # s the sinks get to drain between pieces


def _pieces(result, idx: np.ndarray, names, rec=None):
    """The samples idx of ``names`` (Result.take, in memory) PIECE at a time: memory stays flat. With ``rec``,
    its sinks drain what was sent before the next piece (rerun queues what its writer has not written yet)."""
    for a in range(0, len(idx), PIECE):
        if rec is not None and a:
            with contextlib.suppress(Exception):  # a live viewer that lags or is gone: _Sinks reports it at the end
                bindings.flush(timeout_sec=DRAIN_S, recording=rec.native)
        yield result.take(idx[a:a + PIECE], names)


def _log_signals(rec, result, idx: np.ndarray, *, prefix: str, label: str | None = None, hue=None) -> None:
    for names in SIGNAL_GROUPS.values():
        for k, name in enumerate(names):
            color = _COLORS[name] if hue is None else _shade(hue, k, len(names))
            rec.log(prefix + SIGNAL_PATHS[name], "SeriesLines", names=f"{label} {name}" if label else name,
                    colors=[color], widths=1.5, static=True)
    for view in _pieces(result, idx, ("t", *(name for names in SIGNAL_GROUPS.values() for name in names)), rec):
        times = _time_column(view.t)
        for names in SIGNAL_GROUPS.values():
            for name in names:
                rec.send_columns(prefix + SIGNAL_PATHS[name], times, "Scalars",
                                 scalars=np.asarray(view[name], dtype=np.float64))


def run_events(result) -> list[tuple[float, str, str]]:
    """(sim time, text, level) of lift-off, touch-down, contact and saturation transitions, by time.

    A flag already on at the first sample counts as turning on there.
    """
    events = []
    for name, (what, on, off, level) in _FLAG_EVENTS.items():
        for at, _, up in changes(result, name, 0.5):
            events.append((at, f"{name} {on if up else off} ({what})", level))
    m = metrics.compute(result)
    for i, (up, down) in enumerate(zip(m.get("lift_offs_s", []), m.get("touch_downs_s", [])), 1):
        hop = f" #{i}" if m["lifts"] > 1 else ""
        events.append((float(up), f"lift-off{hop} (s_e above 1 mm)", "INFO"))
        if down is not None:
            events.append((float(down), f"touch-down{hop} (s_e below 1 mm)", "INFO"))
    events += network_events(result)
    events.sort(key=lambda e: e[0])
    return events


def _log_events(rec, result, entity: str, *, label: str | None = None) -> list[tuple[float, str, str]]:
    events = run_events(result)
    if events:
        ts, texts, levels = zip(*events)
        if label:
            texts = [f"[{label}] {s}" for s in texts]
        rec.send_columns(entity, _time_column(np.array(ts)), "TextLog", text=list(texts), level=list(levels))
    return events


def _sim_span(result) -> str:
    # a controller that failed at its first step logged nothing
    return f"{result.value('t', 0):.4f} to {result.value('t', -1):.4f} s" if result.samples else "no sample logged"


def _info_markdown(result, events) -> str:
    lines = [f"# {result.scenario.name} / {result.controller}", "",
             f"* sim time: {_sim_span(result)}, control step {result.sample_dt:g} s, seed {result.seed}",
             f"* simulation wall time: {result.wall_s:.2f} s", "", "## Events", ""]
    lines += [f"* {ts:.4f} s: {text}" for ts, text, _ in events] or ["* none"]
    return "\n".join(lines)


def _compare_markdown(results: dict, first) -> str:
    lines = [f"# {next(iter(results.values())).scenario.name}: {', '.join(map(str, results))}", "",
             f"3D scene: {first}", ""]
    lines += [f"* {c}: sim {_sim_span(r)}, {r.wall_s:.2f} s wall, seed {r.seed}" for c, r in results.items()]
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------
# 3D scene


def _load_model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(scene_path()))


def geom_name(model: mujoco.MjModel, g: int) -> str:
    """Entity name of geom g: its MuJoCo name (escaped for entity paths), or geom_<id>."""
    name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g)
    return escape_entity_path_part(name) if name else f"geom_{g}"


def _geom_color(model: mujoco.MjModel, g: int) -> list[int]:
    mat = model.geom_matid[g]
    if mat >= 0:
        rgba = np.array(model.mat_rgba[mat], dtype=np.float64)
        if (np.asarray(model.mat_texid[mat]) >= 0).any() and np.allclose(rgba, 1.0):
            rgba = np.array([0.78, 0.79, 0.81, 1.0])  # textured (the checker floor): its mean grey
    else:
        rgba = np.array(model.geom_rgba[g], dtype=np.float64)
    return [int(round(c)) for c in np.clip(rgba, 0.0, 1.0) * 255]


def geom_archetype(model: mujoco.MjModel, g: int) -> tuple[str, dict] | None:
    """(rerun archetype, its fields) drawing geom g in its own frame, or None (height fields, SDFs)."""
    T = mujoco.mjtGeom
    typ, size, color = model.geom_type[g], model.geom_size[g], [_geom_color(model, g)]
    shape = {"colors": color, "fill_mode": [FILL_SOLID]}
    if typ == T.mjGEOM_PLANE:
        hx, hy = (float(s) if s > 0 else _PLANE_HALF for s in size[:2])
        return "Boxes3D", {"half_sizes": [[hx, hy, _PLANE_THICK]], "centers": [[0, 0, -_PLANE_THICK]], **shape}
    if typ == T.mjGEOM_BOX:
        return "Boxes3D", {"half_sizes": [size], **shape}
    if typ == T.mjGEOM_SPHERE:
        return "Ellipsoids3D", {"half_sizes": [[size[0]] * 3], **shape}
    if typ == T.mjGEOM_ELLIPSOID:
        return "Ellipsoids3D", {"half_sizes": [size], **shape}
    if typ == T.mjGEOM_CAPSULE:  # MuJoCo: centred on the origin; rerun: from (0,0,0) to (0,0,length)
        return "Capsules3D", {"lengths": [2 * size[1]], "radii": [size[0]], "translations": [[0, 0, -size[1]]],
                              **shape}
    if typ == T.mjGEOM_CYLINDER:
        return "Cylinders3D", {"lengths": [2 * size[1]], "radii": [size[0]], **shape}
    if typ == T.mjGEOM_MESH:
        m = model.geom_dataid[g]
        v0, nv = model.mesh_vertadr[m], model.mesh_vertnum[m]
        f0, nf = model.mesh_faceadr[m], model.mesh_facenum[m]
        return "Mesh3D", {"vertex_positions": model.mesh_vert[v0:v0 + nv],
                          "triangle_indices": model.mesh_face[f0:f0 + nf], "albedo_factor": color}
    return None


def mat_to_quat_xyzw(R: np.ndarray) -> np.ndarray:
    """Unit quaternions (x, y, z, w), w >= 0, of rotation matrices R (..., 3, 3) or row-major (..., 9)."""
    R = np.asarray(R, dtype=np.float64)
    if R.shape[-1] == 9:
        R = R.reshape(R.shape[:-1] + (3, 3))
    m00, m01, m02 = R[..., 0, 0], R[..., 0, 1], R[..., 0, 2]
    m10, m11, m12 = R[..., 1, 0], R[..., 1, 1], R[..., 1, 2]
    m20, m21, m22 = R[..., 2, 0], R[..., 2, 1], R[..., 2, 2]
    # Shepperd: 4|q_i|^2 for each component, take the largest to divide by
    q4 = np.stack([1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22, 1 + m00 + m11 + m22], -1)
    k = np.argmax(q4, axis=-1)
    s = 2.0 * np.sqrt(np.maximum(np.take_along_axis(q4, k[..., None], -1)[..., 0], 1e-300))
    cand = np.stack([
        np.stack([s / 4, (m01 + m10) / s, (m02 + m20) / s, (m21 - m12) / s], -1),
        np.stack([(m01 + m10) / s, s / 4, (m12 + m21) / s, (m02 - m20) / s], -1),
        np.stack([(m02 + m20) / s, (m12 + m21) / s, s / 4, (m10 - m01) / s], -1),
        np.stack([(m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s, s / 4], -1),
    ], -2)
    q = np.take_along_axis(cand, k[..., None, None], -2)[..., 0, :]
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., 3:4] < 0, -q, q)


def _log_scene(rec, model: mujoco.MjModel, result, stride: int) -> dict:
    data = mujoco.MjData(model)
    adr = [model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j)] for j in JOINTS]
    idx = np.arange(0, result.samples, stride)

    rec.log("scene", "ViewCoordinates", xyz=[RIGHT_HAND_Z_UP], static=True)
    mujoco.mj_kinematics(model, data)  # rest pose: poses of the static geoms
    welded = model.body_weldid[model.geom_bodyid] == 0
    moving, skipped = [], []
    for g in range(model.ngeom):
        arch = geom_archetype(model, g)
        if arch is None:
            skipped.append(geom_name(model, g))
            continue
        entity = f"scene/{geom_name(model, g)}"
        rec.log(entity, arch[0], static=True, **arch[1])
        if welded[g]:
            rec.log(entity, "Transform3D", translation=data.geom_xpos[g].copy(),
                    quaternion=mat_to_quat_xyzw(data.geom_xmat[g]), static=True)
        else:
            moving.append(g)

    for view in _pieces(result, idx, ("t", "q_m", "s_h", "q_s", "s_e"), rec):
        qpos = view.qpos()
        pos = np.empty((len(qpos), len(moving), 3))
        mat = np.empty((len(qpos), len(moving), 9))
        for k, q in enumerate(qpos):
            data.qpos[adr] = q
            mujoco.mj_kinematics(model, data)
            pos[k] = data.geom_xpos[moving]
            mat[k] = data.geom_xmat[moving]
        quat = mat_to_quat_xyzw(mat)
        times = _time_column(view.t)
        for j, g in enumerate(moving):
            rec.send_columns(f"scene/{geom_name(model, g)}", times, "Transform3D", translation=pos[:, j],
                             quaternion=quat[:, j])
    return {"scene_frames": len(idx), "scene_hz": 1.0 / (stride * result.sample_dt),
            "geoms": model.ngeom - len(skipped), "moving_geoms": len(moving), "skipped_geoms": skipped}


# ---------------------------------------------------------------------------------------------
# blueprints


def _single_panels(result=None) -> list[tuple[str, list[str]]]:
    panels = [(title, [SIGNAL_PATHS[s] for s in sigs]) for title, sigs in PANELS]
    if result is not None and result.network:
        panels += network_panels(result)
    return panels


def network_panels(result) -> list[tuple[str, list[str]]]:
    """Panels of a two-site run's network: the remote values as received, the data's age, the energies."""
    names = set(result.network)
    out = [("Received at the master / slave", [f"network/{n}" for n in result.network if n.endswith("_rx")
                                               and not n.startswith("contact") and not n.startswith("E_in")]),
           ("Age of the data held [s]", ["network/rx_age_m", "network/rx_age_s"])]
    energy = [f"network/{n}" for n in ("E_net", "E_in_m", "E_out_m", "E_in_s", "E_out_s") if n in names]
    if energy:
        out.append(("Channel energy [J]", energy))
    damping = [f"network/{n}" for n in ("damping_m", "damping_s") if n in names]
    if damping:
        out.append(("Passivity controllers' damping", damping))
    return out


def _log_network(rec, result, idx: np.ndarray, *, prefix: str = "") -> None:
    """Every network signal of a two-site run as a scalar series under network/<name>."""
    for name in result.network:
        rec.log(f"{prefix}network/{name}", "SeriesLines", names=name, widths=1.5, static=True)
    for view in _pieces(result, idx, ("t", *result.network), rec):
        times = _time_column(view.t)
        for name in result.network:
            rec.send_columns(f"{prefix}network/{name}", times, "Scalars",
                             scalars=np.asarray(view[name], dtype=np.float64))


def network_events(result) -> list[tuple[float, str, str]]:
    """(time, text, level) of loss bursts and of the passivity controllers' episodes of action, each kind
    capped at MAX_NETWORK_EVENTS (a note says how many were left out)."""
    if not result.network:
        return []
    out = []
    for name, where in (("lost_ms", "master -> slave"), ("lost_sm", "slave -> master")):
        runs, t = _runs_of(result, name, 0.5)
        bursts = [(a, b) for a, b in runs if b - a >= LOSS_BURST]
        for a, b in bursts[:MAX_NETWORK_EVENTS]:
            out.append((float(t[a]), f"loss burst {where}: {b - a} packets in a row", "WARN"))
        if len(bursts) > MAX_NETWORK_EVENTS:
            out.append((float(t[bursts[MAX_NETWORK_EVENTS][0]]), f"{len(bursts) - MAX_NETWORK_EVENTS} more loss bursts"
                        f" {where} not shown", "WARN"))
    merge = max(1, int(round(LOG_MERGE_S / result.sample_dt)))
    for name, where in (("damping_m", "master"), ("damping_s", "slave")):
        if name not in result.signals:
            continue
        runs, t = _runs_of(result, name, 0.0)
        episodes = _merged(runs, merge)
        for a, b in episodes[:MAX_NETWORK_EVENTS]:
            out.append((float(t[a]), f"passivity controller at the {where} acts for {(b - a) * result.sample_dt:.4g} s",
                        "WARN"))
        if len(episodes) > MAX_NETWORK_EVENTS:
            out.append((float(t[episodes[MAX_NETWORK_EVENTS][0]]), f"{len(episodes) - MAX_NETWORK_EVENTS} more episodes"
                        f" of the {where}'s passivity controller not shown", "WARN"))
    return out


def changes(result, name: str, level: float) -> list[tuple[float, int, bool]]:
    """(time, sample, on) where ``result[name] > level`` changes, read block by block; a flag already on at the
    first sample turns on there."""
    out, before, at = [], False, 0
    for b in result.blocks(("t", name)):
        x = np.asarray(b[name]) > level
        if not len(x):
            continue
        prev = np.concatenate([[before], x[:-1]])
        out += [(float(b["t"][i]), at + int(i), bool(x[i])) for i in np.flatnonzero(x != prev)]
        before, at = bool(x[-1]), at + len(x)
    return out


class _Times:
    """t at the samples that start or end a run (``t[i]``), looked up from the changes that found them."""

    def __init__(self, result, found):
        self.result, self.at = result, {i: at for at, i, _ in found}

    def __getitem__(self, i: int) -> float:
        return self.at[i] if i in self.at else self.result.value("t", i)


def _runs_of(result, name: str, level: float) -> tuple[list[tuple[int, int]], _Times]:
    """_runs of ``result[name] > level`` (block by block), and the times at their ends."""
    found = changes(result, name, level)
    starts = [i for _, i, up in found if up]
    ends = [i for _, i, up in found if not up] + ([result.samples] if found and found[-1][2] else [])
    return list(zip(starts, ends)), _Times(result, found)


def _runs(x: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) index ranges where x is True."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], x.astype(np.int8), [0]])))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist()))


def _merged(runs: list[tuple[int, int]], gap: int) -> list[tuple[int, int]]:
    out: list[list[int]] = []
    for a, b in runs:
        if out and a - out[-1][1] < gap:
            out[-1][1] = b
        else:
            out.append([a, b])
    return [(a, b) for a, b in out]


def _compare_panels(controllers: list[str]) -> list[tuple[str, list[str]]]:
    return [(title, [f"compare/{c}/{SIGNAL_PATHS[s]}" for c in controllers for s in sigs]) for title, sigs in PANELS]


def _eye(model: mujoco.MjModel | None) -> dict | None:
    """The 3D view's eye (EyeControls3D fields) at the MJCF's "rig" camera (front view of the whole rig)."""
    if model is None or mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "rig") < 0:
        return None
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    mujoco.mj_camlight(model, data)  # camera poses: mj_kinematics leaves cam_xpos / cam_xmat at zero
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "rig")
    pos, rot = data.cam_xpos[cam].copy(), data.cam_xmat[cam].reshape(3, 3)
    look = -rot[:, 2]  # MuJoCo cameras look along their -z
    dist = float(np.linalg.norm(pos - model.stat.center))
    return {"position": [pos], "look_target": [pos + dist * look], "eye_up": [[0, 0, 1]]}


def _view(cls: str, name: str, origin: str, contents: list[str] | None = None, eye: dict | None = None) -> dict:
    """A view of the blueprint: its class ("TimeSeries", "3D", "TextLog", "TextDocument"), name, origin and
    query (rerun's default when none: everything under the origin)."""
    return {"view": cls, "name": name, "origin": origin, "query": contents or ["$origin/**"], "eye": eye,
            "id": uuid.uuid4()}


def _container(kind: str, *children: dict, **fields) -> dict:
    """A container (tabs, horizontal, vertical, grid) of views and containers; fields: col_shares, row_shares,
    grid_columns."""
    return {"container": kind, "children": children, "fields": fields, "id": uuid.uuid4()}


def _blueprint(panels: list[tuple[str, list[str]]], *, scene_name: str, events: list[str],
               model: mujoco.MjModel | None = None) -> dict:
    """3D view + events/info tabs on the left, a grid of the time-series panels on the right (3 columns)."""
    plots = [_view("TimeSeries", title, "/", contents) for title, contents in panels]
    left = _container("vertical", _view("3D", scene_name, "scene", eye=_eye(model)),
                      _container("tabs", _view("TextLog", "Events", "/", events), _view("TextDocument", "Info", "info")),
                      row_shares=[3, 1])
    return _container("horizontal", left, _container("grid", *plots, grid_columns=[3]), col_shares=[2, 3])


def _path(node: dict) -> str:
    return f"{'view' if 'view' in node else 'container'}/{node['id']}"


def _log_layout(bp: _Stream, node: dict) -> None:
    if "view" in node:
        path = _path(node)
        bp.log(path, "ViewBlueprint", class_identifier=node["view"], display_name=node["name"],
               space_origin=node["origin"])
        bp.log(f"{path}/ViewContents", "ViewContents", query=node["query"])
        if node["eye"]:
            bp.log(f"{path}/EyeControls3D", "EyeControls3D", **node["eye"])
        return
    for child in node["children"]:
        _log_layout(bp, child)
    bp.log(_path(node), "ContainerBlueprint", container_kind=[CONTAINER_KIND[node["container"]]],
           contents=[_path(c) for c in node["children"]], **node["fields"])


def _send_blueprint(rec: _Stream, root: dict) -> None:
    """The layout as the recording's active and default blueprint (what rec.send_blueprint(rrb.Blueprint(
    root, rrb.TimePanel(timeline=TIMELINE), rrb.BlueprintPanel(state="collapsed"),
    rrb.SelectionPanel(state="collapsed")), make_active=True, make_default=True) sends)."""
    bp = _Stream(bindings.new_blueprint(application_id=APPLICATION_ID, make_default=False, make_thread_default=False,
                                        default_enabled=True))
    bindings.set_time_sequence("blueprint", 0, recording=bp.native)
    _log_layout(bp, root)
    bp.log("viewport", "ViewportBlueprint", root_container=[np.frombuffer(root["id"].bytes, dtype=np.uint8)])
    bp.log("time_panel", "TimePanelBlueprint", timeline=[TIMELINE])
    for panel in ("blueprint_panel", "selection_panel"):
        bp.log(panel, "PanelBlueprint", state=[PANEL_COLLAPSED])
    bindings.send_blueprint(bindings.memory_recording(bp.native), True, True, recording=rec.native)


# ---------------------------------------------------------------------------------------------
# live: signals sent while a run goes on (teleop_mj.live's sites)


class LiveStream:
    """Scalars streamed to a running Rerun viewer while a run goes on: one recording that several processes
    share when they give the same ``recording_id`` (the two live sites of a session, each under its own
    entity prefix). ``send`` queues columns (rerun's own thread sends them); ``close`` flushes."""

    def __init__(self, url: str, *, name: str, recording_id: str, colors: dict[str, tuple[int, int, int]]):
        native = bindings.new_recording(application_id=APPLICATION_ID, recording_id=recording_id,
                                        make_default=False, make_thread_default=False, default_enabled=True,
                                        send_properties=True, batcher_config=None)
        self.rec, self.url, self.started = _Stream(native), url, set()
        bindings.send_recording_name(name, recording=native)
        try:
            bindings.set_sinks([bindings.GrpcSink(url)], recording=native)
        except Exception as e:
            raise ValueError(f"invalid Rerun Viewer URL {url!r} (expected rerun+http://HOST:PORT/proxy): {e}") from e
        self.colors = colors

    def send(self, t: np.ndarray, columns: dict[str, np.ndarray]) -> None:
        """One sample per time ``t`` [s] of every entity in ``columns`` (entity path -> values)."""
        times = _time_column(t)
        for entity, values in columns.items():
            if entity not in self.started:
                name = entity.rsplit("/", 1)[-1]
                self.rec.log(entity, "SeriesLines", names=entity.split("/", 1)[0] + " " + name,
                             colors=[self.colors.get(name, (127, 127, 127))], widths=1.5, static=True)
                self.started.add(entity)
            self.rec.send_columns(entity, times, "Scalars", scalars=np.asarray(values, dtype=np.float64))

    def close(self) -> str:
        """Flush and disconnect; "" or why the viewer did not take everything."""
        try:
            bindings.flush(timeout_sec=5.0, recording=self.rec.native)
            return ""
        except Exception as e:
            return f"streaming to {self.url} failed: {e}"
        finally:
            bindings.disconnect(recording=self.rec.native)
