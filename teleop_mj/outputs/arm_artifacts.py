"""What a run of a pair of arms (teleop_mj.arm_run) leaves beside its summary: figures per axis, a Rerun recording
with the arms' geometry, a video that frames both arms. Each is drawn from the run's logged signals (the dict of
arrays teleop_mj.physics.arm.simulate returns) and the pair; nothing is re-simulated.

The scene's pose at a logged row is rebuilt from the rest keyframe: the arms' joints (q_m, q_s), the lifted body's
slide (s_e) and the hand's slides. The hand's own position is not logged: it is drawn at the master's end-effector
(x_h = x_m), which it grips (they differ by f_h / K_h, under 0.1 mm at the lift's forces). Any other joint of a
user's scene stays at its rest pose.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path

import mujoco
import numpy as np

from teleop_mj.physics import arm

FLOOR = 1e-14  # log axes plot max(|e|, FLOOR), as the lever's figures
DPI = 110
SHADE = dict(color="0.85", alpha=0.6, lw=0)
COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink")
SCENE_HZ = 30.0  # the recording's geometry poses per simulated second
MAX_FPS = 240.0


# ------------------------------------------------------------------ poses
def qpos_rows(pair: arm.Pair, log: dict, rows: np.ndarray | None = None) -> np.ndarray:
    """(len(rows), nq) qpos of the scene at the logged rows (all by default): see the module's docstring."""
    m = pair.model
    rows = np.arange(len(log["t"])) if rows is None else np.asarray(rows)
    q = np.tile(m.key_qpos[pair.rest], (len(rows), 1))
    q[:, pair.master.qpos] = log["q_m"][rows]
    q[:, pair.slave.qpos] = log["q_s"][rows]
    if pair.body_dof >= 0:
        q[:, int(m.jnt_qposadr[m.dof_jntid[pair.body_dof]])] = log["s_e"][rows]
    q[:, pair.hand_qpos] += log["x_m"][rows]  # the hand grips the master's end-effector (its x is not logged)
    return q


def _fresh_model(pair: arm.Pair) -> mujoco.MjModel:
    # the run's plant model had its masses perturbed; a drawing needs the file's own
    return mujoco.MjModel.from_xml_path(str(pair.path))


def _shade(ax, t, mask) -> None:
    if mask is None or not mask.any():
        return
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(int), [0]])))
    for a, b in zip(edges[::2], edges[1::2]):
        ax.axvspan(t[a], t[min(b, len(t)) - 1], **SHADE)


# ------------------------------------------------------------------ figures
def write_figures(folder: Path, pair: arm.Pair, log: dict, alpha: float, beta: float) -> list[str]:
    """Per-axis figures (a norm panel, then one panel per task axis or joint) into ``folder``; their file names.

    positions.png (x_m and alpha x_s per axis, the body's lift), position_error.png and force_error.png (|e_P|,
    |e_F| and each axis, log scale), forces.png (f_h and -beta f_e per axis), torques.png (per joint, both sides,
    with the motors' limits), disturbance.png (the observers' estimates per axis), dls.png (the damping used and
    J's conditioning per side). Shaded: the lifted window (a lifted body) or the environment's contact."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    t = log["t"]
    if not len(t):
        return []
    axes = pair.axes
    mask = log["s_e"] > 1e-3 if pair.body_dof >= 0 else log["contact"].astype(bool)
    shade_what = "lifted (s_e > 1 mm)" if pair.body_dof >= 0 else "environment contact"
    written = []

    def figure(name, title, panels, ncols=1):
        """panels: list of (title, ylabel, [(label, y, style)], log)."""
        nrows = math.ceil(len(panels) / ncols)
        fig = Figure(figsize=(9.0 if ncols == 1 else 12.0, 1.0 + 1.9 * nrows))
        FigureCanvasAgg(fig)
        grid = fig.subplots(nrows, ncols, sharex=True, squeeze=False)
        for i, ax in enumerate(grid.flat):
            if i >= len(panels):
                ax.set_visible(False)
                continue
            ptitle, ylabel, curves, log_scale = panels[i]
            _shade(ax, t, mask)
            for j, (label, y, style) in enumerate(curves):
                y = np.maximum(np.abs(y), FLOOR) if log_scale else y
                colour = "0.4" if label in ("limit", "") else COLOURS[j % len(COLOURS)]
                ax.plot(t, y, style, color=colour, lw=1.0, label=label or None)
            if log_scale:
                ax.set_yscale("log")
            ax.set_title(ptitle, fontsize=10, loc="left")
            ax.set_ylabel(ylabel)
            ax.grid(True, alpha=0.3)
            if len(curves) > 1:
                ax.legend(loc="best", fontsize=8)
        for ax in grid[-1]:
            ax.set_xlabel("t [s]")
        fig.suptitle(f"{title}  (shaded: {shade_what})", fontsize=11)
        fig.tight_layout()
        fig.savefig(folder / name, dpi=DPI)
        written.append(name)

    def norm(v):
        return np.linalg.norm(v, axis=1)

    pos = [(f"axis {a}", "m", [("x_m", log["x_m"][:, i], "-"), ("alpha x_s", alpha * log["x_s"][:, i], "--")],
            False) for i, a in enumerate(axes)]
    if pair.body_dof >= 0:
        pos.append(("the body's lift s_e", "m", [("s_e", log["s_e"], "-")], False))
    figure("positions.png", "Task positions: master and scaled slave", pos)
    for sig, unit, what in (("e_P", "m", "Position error e_P = x_m - alpha x_s"),
                            ("e_F", "N", "Force error e_F = f_h + beta f_e")):
        panels = [(f"|{sig}| (norm over {axes})", unit, [(f"|{sig}|", norm(log[sig]), "-")], True)]
        panels += [(f"axis {a}: |{sig},{a}|", unit, [(f"{sig},{a}", log[sig][:, i], "-")], True)
                   for i, a in enumerate(axes)]
        figure("position_error.png" if sig == "e_P" else "force_error.png", what, panels)
    forces = [("norms |f_h| and beta |f_e|", "N", [("|f_h|", norm(log["f_h"]), "-"), ("beta |f_e|", beta * norm(log["f_e"]), "--")],
               False)]
    forces += [(f"axis {a}", "N", [("f_h", log["f_h"][:, i], "-"), ("-beta f_e", -beta * log["f_e"][:, i], "--")],
                False) for i, a in enumerate(axes)]
    figure("forces.png", "Forces at the end-effectors: hand and scaled environment", forces)
    names = _joint_names(pair)
    torque = []
    for s, side in (("m", pair.master), ("s", pair.slave)):
        for i in range(side.n):
            tau = log[f"tau_{s}"][:, i]
            curves = [(f"tau_{s}", tau, "-"), ("limit", np.full_like(tau, side.hi[i]), ":"),
                      ("", np.full_like(tau, side.lo[i]), ":")]
            torque.append((f"{names[s][i]}", "N m", curves, False))
    # master joints in the left column, slave joints in the right one
    n = max(pair.master.n, pair.slave.n)
    grid = []
    for i in range(n):
        grid.append(torque[i] if i < pair.master.n else ("", "", [], False))
        grid.append(torque[pair.master.n + i] if i < pair.slave.n else ("", "", [], False))
    figure("torques.png", "Joint torques (left: master, right: slave)", grid, ncols=2)
    dist = []
    for i, a in enumerate(axes):
        dist.append((f"d_P_hat, axis {a}", "m/s^2", [("d_P_hat", log["d_P_hat"][:, i], "-")], False))
        dist.append((f"d_F_hat, axis {a}", "N/s", [("d_F_hat", log["d_F_hat"][:, i], "-")], False))
    figure("disturbance.png", "The observers' estimates per axis", dist, ncols=2)
    figure("dls.png", "Damped least squares: lambda^2 used and kappa of J", [
        ("lambda^2 (0: no damping)", "-", [("master", log["lam2_m"], "-"), ("slave", log["lam2_s"], "--")], False),
        ("kappa = sigma_min(J) / sigma_rms(J) (damped below 0.05)", "-",
         [("master", log["cond_m"], "-"), ("slave", log["cond_s"], "--")], False)])
    return written


def _joint_names(pair: arm.Pair) -> dict[str, list[str]]:
    m = pair.model
    return {s: [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, int(j)) for j in side.joints]
            for s, side in (("m", pair.master), ("s", pair.slave))}


# ------------------------------------------------------------------ Rerun
def _colour(m: mujoco.MjModel, g: int) -> list[int]:
    mat = int(m.geom_matid[g])
    rgba = np.array(m.mat_rgba[mat] if mat >= 0 else m.geom_rgba[g], dtype=float)
    return [int(round(c)) for c in np.clip(rgba, 0, 1) * 255]


def geom_shape(m: mujoco.MjModel, g: int):
    """A rerun archetype drawing geom g in its own frame, or None (height fields, SDFs, invisible geoms)."""
    import rerun as rr

    T = mujoco.mjtGeom
    typ, size, col = int(m.geom_type[g]), m.geom_size[g], [_colour(m, g)]
    if col[0][3] == 0:
        return None
    solid = dict(colors=col, fill_mode="solid")
    if typ == T.mjGEOM_PLANE:
        hx, hy = (float(s) if s > 0 else 2.0 for s in size[:2])
        return rr.Boxes3D(half_sizes=[[hx, hy, 0.001]], centers=[[0, 0, -0.001]], **solid)
    if typ == T.mjGEOM_BOX:
        return rr.Boxes3D(half_sizes=[size], **solid)
    if typ == T.mjGEOM_SPHERE:
        return rr.Ellipsoids3D(half_sizes=[[size[0]] * 3], **solid)
    if typ == T.mjGEOM_ELLIPSOID:
        return rr.Ellipsoids3D(half_sizes=[size], **solid)
    if typ == T.mjGEOM_CAPSULE:  # MuJoCo: centred; rerun: from the origin along +z
        return rr.Capsules3D(lengths=[2 * size[1]], radii=[size[0]], translations=[[0, 0, -size[1]]], colors=col)
    if typ == T.mjGEOM_CYLINDER:
        return rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]], **solid)
    if typ == T.mjGEOM_MESH:
        k = int(m.geom_dataid[g])
        v0, nv, f0, nf = m.mesh_vertadr[k], m.mesh_vertnum[k], m.mesh_faceadr[k], m.mesh_facenum[k]
        return rr.Mesh3D(vertex_positions=m.mesh_vert[v0:v0 + nv], triangle_indices=m.mesh_face[f0:f0 + nf],
                         albedo_factor=col[0])
    return None


def _entity(m: mujoco.MjModel, g: int) -> str:
    name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g)
    return f"scene/{name}" if name and name.replace("_", "").isalnum() else f"scene/geom_{g}"


def blueprint(pair: arm.Pair):
    """The recording's layout: the 3D scene and the events on the left; on the right tabs of time series, one
    per signal group (e_P and e_F per axis with their norm, positions, forces, joint torques and positions, the
    damping report)."""
    import rerun.blueprint as rrb

    def series(name, *paths):
        return rrb.TimeSeriesView(name=name, origin="/", contents=[f"{p}/**" for p in paths])

    return rrb.Blueprint(rrb.Horizontal(
        rrb.Vertical(rrb.Spatial3DView(name="arms", origin="scene"), rrb.TextDocumentView(name="info", origin="info"),
                     row_shares=[4, 1]),
        rrb.Vertical(
            series("e_P [m]", "signals/task/e_P"), series("e_F [N]", "signals/task/e_F"),
            rrb.Tabs(series("x_m, x_s [m]", "signals/task/x_m", "signals/task/x_s"),
                     series("f_h, f_e [N]", "signals/task/f_h", "signals/task/f_e"),
                     series("d_P_hat, d_F_hat", "signals/task/d_P_hat", "signals/task/d_F_hat"),
                     series("joint torques", "signals/joint/master/tau", "signals/joint/slave/tau"),
                     series("joint positions", "signals/joint/master/q", "signals/joint/slave/q"),
                     series("damping (DLS)", "signals/dls"), series("lift s_e [m]", "signals/body"))),
        column_shares=[1, 1]), collapse_panels=True)


def write_recording(path: Path, pair: arm.Pair, log: dict, *, title: str, controller: str) -> dict:
    """recording.rrd (timeline sim_time): the scene's geoms (scene/<geom>, poses at SCENE_HZ), the per-axis
    signals signals/task/<signal>/<axis> (and .../norm for e_P, e_F), the per-joint ones
    signals/joint/<master|slave>/<q|tau>/<joint>, the body's lift, the damping report signals/dls/..."""
    import rerun as rr

    from teleop_mj.outputs.recording import TIMELINE, mat_to_quat_xyzw

    rec = rr.RecordingStream("teleop_mj")
    rec.save(str(path), default_blueprint=blueprint(pair))
    t = np.asarray(log["t"], dtype=float)
    times = [rr.TimeColumn(TIMELINE, duration=t)]

    def scalars(entity, v, name=None):
        rec.log(entity, rr.SeriesLines(names=[name or entity.rsplit("/", 1)[-1]]), static=True)
        rec.send_columns(entity, indexes=times, columns=rr.Scalars.columns(scalars=np.asarray(v, dtype=float)))

    n_signals = 0
    for sig in ("e_P", "e_F", "x_m", "x_s", "f_h", "f_e", "d_P_hat", "d_F_hat"):
        for i, a in enumerate(pair.axes):
            scalars(f"signals/task/{sig}/{a}", log[sig][:, i], f"{sig},{a}")
            n_signals += 1
        if sig in ("e_P", "e_F"):
            scalars(f"signals/task/{sig}/norm", np.linalg.norm(log[sig], axis=1), f"|{sig}|")
            n_signals += 1
    names = _joint_names(pair)
    for s, side in (("m", "master"), ("s", "slave")):
        for i, j in enumerate(names[s]):
            scalars(f"signals/joint/{side}/q/{j}", log[f"q_{s}"][:, i])
            scalars(f"signals/joint/{side}/tau/{j}", log[f"tau_{s}"][:, i])
            n_signals += 2
        scalars(f"signals/dls/lam2_{side}", log[f"lam2_{s}"])
        scalars(f"signals/dls/kappa_{side}", log[f"cond_{s}"])
        n_signals += 2
    if pair.body_dof >= 0:
        scalars("signals/body/s_e", log["s_e"])
        n_signals += 1

    m = _fresh_model(pair)
    d = mujoco.MjData(m)
    rec.log("scene", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    mujoco.mj_resetDataKeyframe(m, d, pair.rest)
    mujoco.mj_kinematics(m, d)
    welded = m.body_weldid[m.geom_bodyid] == 0
    moving, shown = [], 0
    for g in range(m.ngeom):
        shape = geom_shape(m, g)
        if shape is None:
            continue
        shown += 1
        rec.log(_entity(m, g), shape, static=True)
        if welded[g]:
            rec.log(_entity(m, g), rr.Transform3D(translation=d.geom_xpos[g].copy(),
                                                  quaternion=mat_to_quat_xyzw(d.geom_xmat[g])), static=True)
        else:
            moving.append(g)
    dt_log = float(t[1] - t[0]) if len(t) > 1 else 1.0
    rows = np.arange(0, len(t), max(1, int(round(1.0 / (SCENE_HZ * dt_log)))))
    pos = np.empty((len(rows), len(moving), 3))
    mat = np.empty((len(rows), len(moving), 9))
    for k, q in enumerate(qpos_rows(pair, log, rows)):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        pos[k] = d.geom_xpos[moving]
        mat[k] = d.geom_xmat[moving]
    quat = mat_to_quat_xyzw(mat)
    scene_times = [rr.TimeColumn(TIMELINE, duration=t[rows])]
    for j, g in enumerate(moving):
        rec.send_columns(_entity(m, g), indexes=scene_times,
                         columns=rr.Transform3D.columns(translation=pos[:, j], quaternion=quat[:, j]))
    rec.log("info", rr.TextDocument(f"# {title} / {controller}\n\nAxes {pair.axes}; master {pair.master.n} joints,"
                                    f" slave {pair.slave.n}; {t[-1] if len(t) else 0:.3g} s simulated.",
                                    media_type="text/markdown"), static=True)
    rec.flush()
    rec.disconnect()
    return {"file": "recording.rrd", "signals": n_signals, "geoms": shown, "moving_geoms": len(moving),
            "scene_frames": int(len(rows))}


# ------------------------------------------------------------------ video
def _camera_names(m: mujoco.MjModel) -> list[str]:
    return [m.camera(i).name for i in range(m.ncam)]


def check_video(model_path: Path, *, camera: str | None, fps: float, width: int, height: int) -> None:
    """ValueError (one line) for options the video cannot honour; VideoError when no OpenGL backend works."""
    from teleop_mj.outputs.video import select_backend

    for name, v in (("--width", width), ("--height", height)):
        if v <= 0 or v % 16:
            raise ValueError(f"{name} {v}: give a positive multiple of 16 (H.264 macroblocks), e.g. "
                             f"{640 if name == '--width' else 480}")
    if not (math.isfinite(fps) and 0 < fps <= MAX_FPS):
        raise ValueError(f"--fps {fps}: must be in (0, {MAX_FPS:g}]")
    if camera is not None:
        names = _camera_names(mujoco.MjModel.from_xml_path(str(model_path)))
        if camera not in names:
            raise ValueError(f"--camera {camera!r}: the model's cameras are {', '.join(names) or 'none'}; leave"
                             " --camera out for one that frames both arms")
    select_backend()


def framing(pair: arm.Pair, m: mujoco.MjModel, qpos: np.ndarray) -> mujoco.MjvCamera:
    """A free camera from the front (-y), a little above, that holds every body of both arms, the hand and the
    environment's body at every pose of ``qpos`` (the lever's rig camera's view of its scene)."""
    d = mujoco.MjData(m)
    chain = set()
    for side in (pair.master, pair.slave):
        chain.update(int(m.jnt_bodyid[j]) for j in side.joints)
        chain.add(side.body)
    chain.update(b for b in (pair.hand_body, pair.body_body) if b > 0)
    bodies = sorted(chain)
    pts = []
    for q in qpos[:: max(1, len(qpos) // 50)]:
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        pts.append(d.xpos[bodies].copy())
        pts.append(d.site_xpos[[pair.master.site, pair.slave.site, pair.body_site]].copy())
    pts = np.concatenate(pts)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = (lo + hi) / 2
    radius = max(0.5 * float(np.linalg.norm(hi - lo)), 0.1) + 0.1  # a margin for the links' own thickness
    fovy = math.radians(float(m.vis.global_.fovy))
    cam.distance = radius / math.sin(fovy / 2)
    cam.azimuth, cam.elevation = 90.0, -15.0
    return cam


CHAIN_RGBA = {"master": (0.15, 0.42, 0.85, 1.0), "slave": (0.95, 0.5, 0.1, 1.0)}  # the shipped pairs' colours
CHAIN_WIDTH = 0.012  # m: the drawn chain's radius


def draw_chains(scene: mujoco.MjvScene, pair: arm.Pair, d: mujoco.MjData) -> None:
    """Add each arm's kinematic chain to ``scene`` (thin capsules joint anchor to joint anchor to the end-effector
    site, a sphere at the hand): a user's pair drawn with inertials only, no geoms, still shows its arms."""
    def add(kind, size, a, b, rgba):
        if scene.ngeom >= scene.maxgeom:
            return
        g = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(g, int(kind), np.zeros(3), np.zeros(3), np.eye(3).ravel(), np.asarray(rgba, np.float32))
        if b is None:
            g.size[:] = size
            g.pos[:] = a
        else:
            mujoco.mjv_connector(g, int(kind), size, a, b)
        scene.ngeom += 1

    for name, side in (("master", pair.master), ("slave", pair.slave)):
        pts = [d.xanchor[int(j)].copy() for j in side.joints] + [d.site_xpos[side.site].copy()]
        for a, b in zip(pts[:-1], pts[1:]):
            if np.linalg.norm(b - a) > 1e-6:
                add(mujoco.mjtGeom.mjGEOM_CAPSULE, CHAIN_WIDTH, a, b, CHAIN_RGBA[name])
    add(mujoco.mjtGeom.mjGEOM_SPHERE, [2 * CHAIN_WIDTH] * 3, d.site_xpos[pair.hand_site].copy(), None,
        (0.9, 0.75, 0.6, 1.0))


def render_video(path: Path, pair: arm.Pair, log: dict, *, camera: str | None = None, fps: float = 25.0,
                 width: int = 640, height: int = 480, label: str = "") -> dict:
    """video.mp4 (H.264): one frame every 1 / fps of simulated time, from the model's camera ``camera``, its
    `rig` when it has one, else a free camera framing both arms (``framing``); each arm's chain drawn over it
    (``draw_chains``); an overlay of the run's label, t, |e_P|, |e_F|, |f_e|.
    No shadows, reflections or anti-aliasing (the lever's `fast` look: ~4x quicker on a CPU)."""
    import imageio.v2 as imageio

    from teleop_mj.outputs.video import Overlay, select_backend

    backend = select_backend()
    t = log["t"]
    if not len(t):
        return {"frames": 0}
    m = _fresh_model(pair)
    m.vis.global_.offwidth, m.vis.global_.offheight = width, height
    m.vis.quality.offsamples = 0
    if m.nlight == 0:  # a user's scene without lights: a brighter headlight than MuJoCo's default
        m.vis.headlight.ambient[:] = 0.4
        m.vis.headlight.diffuse[:] = 0.6
    times = np.arange(max(1, int(round(float(t[-1]) * fps)) + 1)) / fps
    rows = np.minimum(np.searchsorted(t, times + 1e-12, side="right") - 1, len(t) - 1).clip(0)
    qpos = qpos_rows(pair, log, rows)
    cam_name = camera if camera is not None else ("rig" if "rig" in _camera_names(m) else None)
    cam = int(m.camera(cam_name).id) if cam_name else framing(pair, m, qpos)
    norm = {s: np.linalg.norm(log[s][rows], axis=1) for s in ("e_P", "e_F", "f_e")}
    lines = [([label] if label else []) + [f"t     {t[r]:8.2f} s", f"|e_P| {norm['e_P'][k]:8.2e} m",
                                           f"|e_F| {norm['e_F'][k]:8.2e} N", f"|f_e| {norm['f_e'][k]:8.2f} N"]
             for k, r in enumerate(rows)]
    box = Overlay(lines, width, height)
    d = mujoco.MjData(m)
    path = Path(path)
    part = path.with_name(f".{path.name}.part.mp4")
    wall0 = time.perf_counter()
    frame = np.zeros((height, width, 3), np.uint8)
    try:
        writer = imageio.get_writer(part, format="FFMPEG", mode="I", fps=float(fps), codec="libx264",
                                    pixelformat="yuv420p", quality=None, macro_block_size=16,
                                    ffmpeg_log_level="error", output_params=["-crf", "20", "-preset", "fast",
                                                                             "-movflags", "+faststart", "-f", "mp4"])
        try:
            with mujoco.Renderer(m, height, width) as renderer:
                renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
                renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
                for k, q in enumerate(qpos):
                    d.qpos[:] = q
                    mujoco.mj_kinematics(m, d)
                    mujoco.mj_camlight(m, d)
                    renderer.update_scene(d, camera=cam)
                    draw_chains(renderer.scene, pair, d)
                    renderer.render(out=frame)
                    box.draw(frame, lines[k])
                    writer.append_data(frame)
        finally:
            writer.close()
        os.replace(part, path)
    finally:
        if part.exists():
            part.unlink()
    wall = time.perf_counter() - wall0
    return {"file": "video.mp4", "frames": len(qpos), "fps": float(fps), "width": width, "height": height,
            "camera": cam_name or "free (frames both arms)", "backend": backend, "render_s": wall}
