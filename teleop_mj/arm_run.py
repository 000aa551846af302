"""`teleop-mj arm run`: one run of a master/slave pair of arms (docs/robots.md) into a folder, with no code.

The pair is a user's MJCF file named by the convention of docs/robots.md, or a shipped one by name (``arm2``,
``touch_ur5e``: the files of assets/). The run is teleop_mj.physics.arm.simulate, the groundwork loop of the
paper's centralised method on arms (Python, about 1 ms a step), with Sect. 4.1's perturbations carried over as
scripts/arm2_demo.py does: every link of the master (1 + 0.1 cos(pi t)) and of the slave (1 + 0.2 cos(pi t))
times as heavy and as inert, tau_ext = 0.1 sin(2 pi t) N m on every joint, the contacts' true K, D of
params.Contact. The folder follows the lever's rules (teleop_mj.outputs.folders: staged, never overwriting,
summary.json last):

    summary.json     parameters, status, metrics per axis and of the norm, the damped-least-squares report
    signals.npz      every logged signal (numpy; one row per logged step, see SIGNALS)
    figures/         per-axis figures (teleop_mj.outputs.arm_artifacts)
    recording.rrd    Rerun: the arms' geometry moving, per-joint and per-axis signals
    video.mp4        both arms from the model's `rig` camera, or from a camera that frames them

What the lever's runs have and this does not (yet): the two engines (bit for bit), compare, sweep, margin,
transparency, the Gymnasium env, a stop that saves a partial run (Ctrl-C or SIGTERM ends a run with nothing saved:
the staging folder is removed).
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from teleop_mj import params
from teleop_mj.errors import check_stop
from teleop_mj.usage import BadInput, Parser

# light at import (the CLI builds its parser before MuJoCo is imported, see cli._import_mujoco): MuJoCo, the
# pair, the laws and the outputs are imported where they are used
ASSETS = Path(__file__).resolve().parents[1] / "assets"
DOC = "docs/robots.md"

LIFTED = 1e-3  # the lifted window: s_e above 1 mm (as the lever's metrics.windows and scripts/arm2_demo.py)
SETTLED = 0.1  # the free and contact windows start after the first 0.1 s (the observers' transient)
CONTROLLERS = ("endob", "ndob", "baseline")
K_NULL, K_POST = 2.0, 20.0  # the null-space term's damping and posture stiffness (docs/robots.md, sect. 3)
# signals.npz: name -> what one row holds (k: task axes, n_m / n_s: the sides' joints)
SIGNALS = {"t": "s", "e_P": "k, m", "e_F": "k, N", "x_m": "k, m", "x_s": "k, m", "f_h": "k, N", "f_e": "k, N",
           "d_P_hat": "k, m/s^2", "d_F_hat": "k, N/s", "tau_m": "n_m, N m or N", "tau_s": "n_s, N m or N",
           "q_m": "n_m, rad or m", "q_s": "n_s, rad or m", "contact": "bool, the environment's contact",
           "saturated": "bool, a motor at its limit", "s_e": "m, body_slide (0 without one)",
           "lam2_m": "damping lambda^2, master", "lam2_s": "damping lambda^2, slave",
           "cond_m": "kappa of J, master", "cond_s": "kappa of J, slave"}


@dataclass(frozen=True)
class Preset:
    """A shipped pair: its file in assets/ and the scales and hand path its runs use by default."""
    file: str
    alpha: float
    beta: float
    amp: float
    what: str


LIFT = params.Teleop(), params.Operator()
PRESETS = {
    "arm2": Preset("arm2.xml", LIFT[0].alpha, LIFT[0].beta, LIFT[1].s_ref_amp,
                   "two-link master and slave in a vertical plane; the slave lifts a 40 kg body"),
    # the master's 0.6 N m joints cannot render more than ~3 N: scaled down (docs/robots.md, sect. 4)
    "touch_ur5e": Preset("touch_ur5e.xml", 0.25, 0.1, -0.02,
                         "3-DOF Touch-class master, 6-DOF UR5e-class slave pressing a table"),
}


@dataclass(frozen=True)
class Setup:
    """Everything a run is: the pair's file, the controller, the scales, the hand path, the length."""
    model: Path
    name: str
    controller: str = "endob"
    duration: float = 10.0
    alpha: float = LIFT[0].alpha
    beta: float = LIFT[0].beta
    amp: float = LIFT[1].s_ref_amp
    log_every: int = 10


def resolve_model(value: str) -> tuple[Path, str, Preset | None]:
    """(file, name, preset) of --model: a shipped name or a path. Raises ArmModelError (one line)."""
    from teleop_mj.physics import arm

    if value in PRESETS:
        p = PRESETS[value]
        return ASSETS / p.file, value, p
    path = Path(value)
    if not path.exists() and not path.suffix:
        raise arm.ArmModelError(f"--model {value}: no such file, nor a shipped pair ({', '.join(PRESETS)}):"
                                f" give an MJCF file named by {DOC} or one of the names")
    arm.load_pair(path)  # the loader's one-line error for a missing file or a broken convention
    return path, path.stem, None


def gains(controller: str, ob: params.Observer = params.Observer()) -> tuple[list[float], list[float]]:
    """(L_P, L_F) of a controller: ENDOB of order r, NDOB (r = 1), or no observer (the baseline, TSM alone)."""
    from teleop_mj.control.observer import binomial_gains

    if controller == "endob":
        return binomial_gains(ob.r, ob.o_P), binomial_gains(ob.r, ob.o_F)
    if controller == "ndob":
        return [ob.o_P], [ob.o_F]
    if controller == "baseline":
        return [], []
    raise ValueError(f"--controller {controller!r}: choose one of {', '.join(CONTROLLERS)}")


def perturbation(pair: arm.Pair, da_m: float, da_s: float):
    """perturb(t, model): every link's mass and inertia times (1 + da cos(pi t)), as the lever's a(t)."""
    base = {}
    for side, da in ((pair.master, da_m), (pair.slave, da_s)):
        for j in side.joints:
            b = int(pair.model.jnt_bodyid[j])
            base[b] = (float(pair.model.body_mass[b]), pair.model.body_inertia[b].copy(), da)

    def perturb(t, model):
        check_stop()  # called every step by simulate: a SIGTERM (request_stop) ends the run here
        c = math.cos(math.pi * t)
        for b, (mass, inertia, da) in base.items():
            model.body_mass[b] = mass * (1.0 + da * c)
            model.body_inertia[b] = inertia * (1.0 + da * c)
    return perturb


def parameters(setup: Setup) -> dict:
    """What the run is, for summary.json (and the keyword arguments of simulate)."""
    tsm, nom, op, ob, con, pl = (params.TSM(), params.Nominal(), params.Operator(), params.Observer(),
                                 params.Contact(), params.Plant())
    L_P, L_F = gains(setup.controller, ob)
    return {"alpha": setup.alpha, "beta": setup.beta, "hand_path_amplitude_m": setup.amp, "t_turn_s": op.t_turn,
            "cycles": op.cycles, "L_P": L_P, "L_F": L_F, "observer_r": ob.r if L_P else 0, "o_P": ob.o_P,
            "o_F": ob.o_F, "tsm": dataclasses.asdict(tsm), "D_hn": nom.D_hn, "D_en": nom.D_en, "k_null": K_NULL,
            "k_post": K_POST, "contact": dataclasses.asdict(con), "da_m": pl.da_m, "da_s": pl.da_s,
            "tau_ext": pl.tau_ext, "hand": {"M_h": op.M_h, "k_h": op.k_h, "b_h": op.b_h, "lambda_h": op.lambda_h},
            "log_every": setup.log_every}


def simulate(setup: Setup) -> tuple[arm.Pair, dict, float]:
    """(pair, signals, wall seconds) of one run in memory: what `teleop-mj arm run` writes."""
    from teleop_mj.laws import task_space as ts
    from teleop_mj.laws.operator import Hand, Path as OpPath
    from teleop_mj.physics import arm

    pair = arm.load_pair(setup.model)
    p = parameters(setup)
    con = params.Contact()
    law = ts.constants(params.TSM(), alpha=setup.alpha, beta=setup.beta, D_hn=p["D_hn"], D_en=p["D_en"], k=pair.k,
                       k_null=K_NULL, k_post=K_POST)
    h = p["hand"]
    t0 = time.perf_counter()
    log = arm.simulate(setup.model, law, L_P=p["L_P"], L_F=p["L_F"],
                       hand=Hand(h["M_h"], h["k_h"], h["b_h"], h["lambda_h"] - 1.0),
                       path_params=OpPath(setup.amp, p["t_turn_s"], p["cycles"]), duration=setup.duration,
                       K_h=con.K_h, D_h=con.D_h, K_e=con.K_e, D_e=con.D_e, plant_model=pair.model,
                       tau_ext=p["tau_ext"], log_every=setup.log_every,
                       perturb=perturbation(pair, p["da_m"], p["da_s"]))
    return pair, log, time.perf_counter() - t0


def steps_of(pair: arm.Pair, setup: Setup) -> int:
    return int(round(setup.duration / float(pair.model.opt.timestep)))


def status_of(pair: arm.Pair, setup: Setup, log: dict) -> tuple[str, str]:
    """("ok" or "diverged", one line): the log is complete and finite, or where it stopped."""
    want = int(math.ceil(steps_of(pair, setup) / setup.log_every))
    finite = all(np.all(np.isfinite(v)) for v in log.values())
    if len(log["t"]) == want and finite:
        return "ok", "finished"
    t = float(log["t"][-1]) if len(log["t"]) else 0.0
    return "diverged", f"the state became non-finite near t = {t:.4g} s (of {setup.duration:g} s)"


def windows(pair: arm.Pair, log: dict) -> dict[str, np.ndarray]:
    """Masks over the logged rows: all; lifted (s_e > 1 mm, only with a body_slide); free and contact (the
    environment's contact off / on, after the first 0.1 s)."""
    t, contact = log["t"], log["contact"].astype(bool)
    out = {"all": np.ones(len(t), bool)}
    if pair.body_dof >= 0:
        out["lifted"] = log["s_e"] > LIFTED
    settled = t > SETTLED
    out["free"] = settled & ~contact
    out["contact"] = settled & contact
    return out


def rms(v: np.ndarray) -> float:
    """RMS over rows of |v| (rows of k-vectors) or of v (a column)."""
    v = np.asarray(v, dtype=float)
    return float(np.sqrt(np.mean(v**2 if v.ndim == 1 else np.sum(v**2, axis=1))))


def metrics(pair: arm.Pair, log: dict, dt_log: float) -> dict:
    """The run's metrics: per window, RMS and max of |e_P| and |e_F| (the norm over the task axes) and of each
    axis; the lift; saturation; the damped least squares' report (lambda^2 used, kappa of J) per side."""
    out: dict = {"windows": {}}
    for name, w in windows(pair, log).items():
        entry: dict = {"duration_s": float(w.sum() * dt_log)}
        if w.any():
            entry["t_s"] = [float(log["t"][w][0]), float(log["t"][w][-1])]
            for sig in ("e_P", "e_F"):
                v = log[sig][w]
                entry[f"rms_{sig}"] = rms(v)
                entry[f"max_{sig}"] = float(np.max(np.linalg.norm(v, axis=1)))
                entry[f"rms_{sig}_axis"] = {a: rms(v[:, i]) for i, a in enumerate(pair.axes)}
                entry[f"max_{sig}_axis"] = {a: float(np.max(np.abs(v[:, i]))) for i, a in enumerate(pair.axes)}
        out["windows"][name] = entry
    lifted = out["windows"].get("lifted")
    out["lifts"] = bool(lifted and lifted["duration_s"] > 0) if pair.body_dof >= 0 else None
    out["lift_max_m"] = float(log["s_e"].max()) if pair.body_dof >= 0 and len(log["s_e"]) else None
    out["f_e_max_N"] = float(np.max(np.linalg.norm(log["f_e"], axis=1))) if len(log["t"]) else None
    out["saturated_fraction"] = float(log["saturated"].mean()) if len(log["t"]) else None
    for side, s in (("master", "m"), ("slave", "s")):
        tau = log[f"tau_{s}"]
        out[f"tau_{s}_absmax"] = np.max(np.abs(tau), axis=0).tolist() if len(tau) else None
    out["dls"] = {side: {"lam2_max": float(log[f"lam2_{s}"].max()), "damped_fraction": float(np.mean(
        log[f"lam2_{s}"] > 0)), "cond_min": float(log[f"cond_{s}"].min())} if len(log["t"]) else None
        for side, s in (("master", "m"), ("slave", "s"))}
    return out


def describe_pair(pair: arm.Pair, name: str) -> dict:
    m = pair.model

    def joints(side):
        import mujoco

        return [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, int(j)) for j in side.joints]
    return {"name": name, "file": str(pair.path), "axes": pair.axes, "k": pair.k, "n_m": pair.master.n,
            "n_s": pair.slave.n, "master_joints": joints(pair.master), "slave_joints": joints(pair.slave),
            "torque_limits_m": pair.master.hi.tolist(), "torque_limits_s": pair.slave.hi.tolist(),
            "lifted_body": pair.body_dof >= 0, "dt_s": float(m.opt.timestep)}


def write_signals(path: Path, pair: arm.Pair, log: dict) -> None:
    np.savez_compressed(path, axes=np.array(list(pair.axes)), **{k: np.asarray(v) for k, v in log.items()})


def run(setup: Setup, *, out: Path, force: bool = False, command: str = "teleop_mj.arm_run",
        figures: bool = True, rerun: bool = True, video: dict | None = None, started: float | None = None,
        say=None, video_skipped: str = "") -> dict:
    """One run into ``out`` (the lever's folder rules); ``video``: the video's options, None for no video
    (``video_skipped``: why, when it was asked for). Returns summary.json's content."""
    from teleop_mj.outputs import arm_artifacts
    from teleop_mj.outputs.folders import Staging, check_out, write_json
    from teleop_mj.outputs.summary import versions

    check_out(out, force=force)
    with Staging(out, force=force) as tmp:
        if say:
            say(f"simulating {setup.duration:g} s of {setup.name} with {setup.controller} (Python loop,"
                " about 1 ms a step)")
        pair, log, wall = simulate(setup)
        status, message = status_of(pair, setup, log)
        dt = float(pair.model.opt.timestep)
        write_signals(tmp / "signals.npz", pair, log)
        summary = {"command": command, "status": status, "message": message, "pair": describe_pair(pair, setup.name),
                   "controller": setup.controller, "duration_s": setup.duration,
                   "simulated_s": float(len(log["t"]) * setup.log_every * dt), "log_dt_s": setup.log_every * dt,
                   "parameters": parameters(setup),
                   "metrics": metrics(pair, log, setup.log_every * dt), "sim_wall_s": wall,
                   "us_per_step": 1e6 * wall / max(1, steps_of(pair, setup)), "signals": SIGNALS,
                   "engine": "physics.arm.simulate (Python groundwork loop)", "versions": versions()}
        made: dict = {"video": {"skipped": video_skipped}} if video_skipped else {}
        if figures:
            made["figures"] = arm_artifacts.write_figures(tmp / "figures", pair, log, setup.alpha, setup.beta)
        if rerun:
            made["recording"] = arm_artifacts.write_recording(tmp / "recording.rrd", pair, log, title=setup.name,
                                                              controller=setup.controller)
        if video is not None:
            if say:
                say("rendering video.mp4")
            made["video"] = arm_artifacts.render_video(tmp / "video.mp4", pair, log, **video,
                                                       label=f"{setup.name} / {setup.controller}")
        summary["artifacts"] = made
        if started is not None:
            summary["command_wall_s"] = time.time() - started
        write_json(tmp / "summary.json", summary)  # last: a folder without it never looks complete
    return summary


# ------------------------------------------------------------------ the command line
class SubParser(Parser):
    """The shared one-line parser, its hint naming the whole command (`teleop-mj arm run --help`)."""

    def error(self, message: str):
        raise BadInput(f"{message} (see `{self.prog} --help`)")


def add_parser(sub) -> None:
    """`teleop-mj arm run ...` on the CLI's subparsers."""
    a = sub.add_parser("arm", help="a master/slave pair of arms from MJCF (docs/robots.md)")
    asub = a.add_subparsers(dest="arm_command", metavar="run", required=True, parser_class=SubParser)
    r = asub.add_parser("run", help="run a pair (a file named by docs/robots.md, or arm2 / touch_ur5e) into a"
                        " folder: summary.json, signals.npz, figures/, recording.rrd, video.mp4")
    r.add_argument("--model", required=True, metavar="FILE|NAME",
                   help=f"an MJCF pair named by docs/robots.md, or a shipped one: {', '.join(PRESETS)}")
    r.add_argument("--duration", type=float, default=10.0, metavar="S", help="simulated seconds (default 10)")
    r.add_argument("--controller", default="endob", metavar="NAME",
                   help=f"{', '.join(CONTROLLERS)} (ENDOB + TSM, NDOB + TSM, TSM alone; default endob)")
    r.add_argument("--alpha", type=float, help="motion scale e_P = x_m - alpha x_s (default: the preset's, else"
                   f" the lift's {LIFT[0].alpha})")
    r.add_argument("--beta", type=float, help="force scale e_F = f_h + beta f_e (default: the preset's, else the"
                   f" lift's {LIFT[0].beta})")
    r.add_argument("--amp", type=float, help="the hand path's amplitude on the vertical axis in m, negative: down"
                   f" (default: the preset's, else the lift's {LIFT[1].s_ref_amp})")
    r.add_argument("--out", type=Path, metavar="DIR",
                   help="output folder (default runs/arm-<model>-<controller>-<time>/)")
    r.add_argument("--force", action="store_true", help="replace a folder of earlier results")
    r.add_argument("--no-video", action="store_true", help="do not render video.mp4")
    r.add_argument("--no-rerun", action="store_true", help="do not write recording.rrd")
    r.add_argument("--no-figures", action="store_true", help="do not draw figures/")
    r.add_argument("--camera", help="MJCF camera of the video (default: the model's `rig`, else one framing both arms)")
    r.add_argument("--fps", type=float, default=25.0, help="video frames per simulated second (default 25)")
    r.add_argument("--width", type=int, default=640, help="video width, a multiple of 16 (default 640)")
    r.add_argument("--height", type=int, default=480, help="video height, a multiple of 16 (default 480)")
    r.add_argument("--quiet", action="store_true", help="no progress lines, no summary")


def _checked(args) -> Setup:
    """The run's Setup from the arguments; ValueError (one line) for anything wrong, before any folder exists."""
    path, name, preset = resolve_model(args.model)
    if not (math.isfinite(args.duration) and args.duration > 0):
        raise ValueError(f"--duration {args.duration}: must be a positive number of seconds")
    gains(args.controller)
    # given, else the preset's, else the lift's (Setup's defaults)
    pick = {k: getattr(args, k) if getattr(args, k) is not None else getattr(preset or Setup, k)
            for k in ("alpha", "beta", "amp")}
    for k in ("alpha", "beta"):
        if not (math.isfinite(pick[k]) and pick[k] > 0):
            raise ValueError(f"--{k} {pick[k]}: must be > 0")
    if not math.isfinite(pick["amp"]):
        raise ValueError(f"--amp {pick['amp']}: must be a finite number of metres")
    return Setup(path, name, args.controller, float(args.duration), **pick)


def command(args, argv) -> int:
    """`teleop-mj arm run`: exit 0 (ok), 2 (bad input: the one line is raised as ValueError), 4 (diverged)."""
    from datetime import datetime
    import shlex

    from teleop_mj.errors import VideoError
    from teleop_mj.outputs import arm_artifacts
    from teleop_mj.outputs.folders import check_out
    from teleop_mj.usage import EXIT_DIVERGED, EXIT_OK

    setup = _checked(args)
    out = args.out or Path("runs") / f"arm-{setup.name}-{setup.controller}-{datetime.now().strftime('%Y%m%d-%H%M%S')}"
    check_out(out, force=args.force)
    video, skipped = None, ""
    if not args.no_video:
        video = {"camera": args.camera, "fps": args.fps, "width": args.width, "height": args.height}
        try:
            if getattr(args, "gl_error", ""):  # the user's MUJOCO_GL broke `import mujoco` (the CLI dropped it)
                raise VideoError(args.gl_error)
            arm_artifacts.check_video(setup.model, **video)
        except VideoError as exc:  # the run is worth having without its video (the lever's rule)
            print(f"teleop-mj: warning: no video: {exc}", file=sys.stderr)
            video, skipped = None, str(exc)
    say = None if args.quiet else (lambda s: print(f"teleop-mj: {s}", file=sys.stderr, flush=True))
    summary = run(setup, out=out, force=args.force, command="teleop-mj " + " ".join(shlex.quote(a) for a in argv),
                  figures=not args.no_figures, rerun=not args.no_rerun, video=video, say=say, started=time.time(),
                  video_skipped=skipped)
    if not args.quiet:
        print(table(summary))
        print(f"results: {out}")
    if summary["status"] != "ok":
        print(f"teleop-mj: arm run: {summary['message']}; partial results saved", file=sys.stderr)
        return EXIT_DIVERGED
    return EXIT_OK


def table(summary: dict) -> str:
    """A short markdown table of the norm's metrics per window."""
    def f(v):
        return "n/a" if v is None else f"{v:.4g}"
    m = summary["metrics"]
    lines = ["| window | s | RMS \\|e_P\\| [m] | RMS \\|e_F\\| [N] |", "|---|---|---|---|"]
    for name, w in m["windows"].items():
        lines.append(f"| {name} | {w['duration_s']:.3g} | {f(w.get('rms_e_P'))} | {f(w.get('rms_e_F'))} |")
    dls = m["dls"]
    lines.append(f"\nstatus {summary['status']}, lift max {f(m['lift_max_m'])} m, saturated"
                 f" {f(m['saturated_fraction'])}, lambda^2 max {f(dls['master'] and dls['master']['lam2_max'])}"
                 f" / {f(dls['slave'] and dls['slave']['lam2_max'])} (master / slave)")
    return "\n".join(lines)
