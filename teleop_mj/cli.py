"""Command line: `teleop-mj run | compare | scenarios | arm run | ...` (also `python -m teleop_mj`).

Exit codes: 0 success; 2 bad input (usage, unknown key, bad value, unreadable scenario file, an
existing non-empty --out without --force, an --out in use by another run), reported in one line
without a traceback; 3 --video was required and no OpenGL backend works; 4 the run diverged; 5 the
run finished but its results could not be moved into --out (they are kept in the staging folder
the message names); 130 / 143 interrupted by SIGINT / SIGTERM. Diverged and interrupted runs still
save what they computed, with that status in summary.json; a stop while the video renders keeps
the finished run, prints its table and folder, and marks the video interrupted.

After the table, a finished run's warnings (teleop_mj.health: saturation, a lift that never
happened, tracking far above its usual level) go to stderr, one line each, also with --quiet; a
run that stopped early gets its one stop line instead (its warnings are in summary.json).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import signal
import sys
import threading
from datetime import datetime
from pathlib import Path

from teleop_mj import engine, scenario as scenario_mod
from teleop_mj.outputs.artifacts import Artifacts
from teleop_mj.control import registry
from teleop_mj.control.controller import METHODS
from teleop_mj.errors import (Interrupted, ResultsNotPlaced, VideoError, clear_stop, request_stop, set_debug,
                              stop_requested)
from teleop_mj.outputs.folders import OutputError, check_out
from teleop_mj.progress import CompileStopped, Progress, set_notices, wanted as progress_wanted
from teleop_mj.version import __version__
from teleop_mj.usage import (EXIT_BAD_INPUT, EXIT_DIVERGED, EXIT_INTERRUPTED, EXIT_NO_VIDEO, EXIT_NOT_PLACED, EXIT_OK,
                             BadInput, Parser)

# why MUJOCO_GL as the user set it could not be used (MuJoCo was then imported without it), or ""
_gl_error = ""


def _import_mujoco() -> None:
    """Import MuJoCo; if the user's MUJOCO_GL breaks that import, drop it and remember why.

    MuJoCo binds its OpenGL backend at import: an unusable MUJOCO_GL (osmesa without libOSMesa, a
    typo) makes `import mujoco` itself fail. The simulation needs no OpenGL, so the run goes on and
    only the video is lost: a warning, or exit 3 with --video.
    """
    global _gl_error
    import os

    try:
        import mujoco  # noqa: F401
    except (ImportError, AttributeError, RuntimeError) as exc:
        gl = os.environ.pop("MUJOCO_GL", None)
        if gl is None:
            raise
        _gl_error = (f"MUJOCO_GL={gl} does not work ({type(exc).__name__}: {exc}): install its library"
                     " (e.g. apt-get install libosmesa6 for osmesa) or unset MUJOCO_GL to let teleop-mj pick EGL")
        for name in [m for m in sys.modules if m.split(".")[0] in ("mujoco", "OpenGL")]:
            del sys.modules[name]
        import mujoco  # noqa: F401,F811


def _positive_float(name: str):
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} {text!r}: must be a number") from None
        if not v > 0 or v == float("inf"):
            raise argparse.ArgumentTypeError(f"{name} {text!r}: must be a positive finite number")
        return v
    return parse


def _seed(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--seed {text!r}: must be a whole number >= 0") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"--seed {text!r}: must be a whole number >= 0 (numpy's seeds are"
                                         " non-negative)")
    return v


def _scenario_options(p: argparse.ArgumentParser, default_out: str) -> None:
    p.add_argument("--scenario", default="lift", metavar="NAME|FILE",
                   help=f"preset ({', '.join(scenario_mod.PRESETS)}) or a .toml file that starts from its"
                        " `preset = NAME` (lift if the file names none) and overrides [section] keys (default: lift)")
    p.add_argument("--duration", type=_positive_float("--duration"), metavar="S",
                   help="simulated time [s] (default 10); overrides sim.duration of the scenario and of --set")
    p.add_argument("--dt", type=_positive_float("--dt"), metavar="S",
                   help="physics step [s] (default 1e-4); overrides sim.dt of the scenario and of --set")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key, e.g. --set teleop.beta=0.05 (repeatable; see `teleop-mj scenarios`)."
                        " Precedence, last wins: preset < .toml file < --set < --duration/--dt")
    p.add_argument("--seed", type=_seed, default=0, metavar="N",
                   help="seed (>= 0) of the run's random generator (sensor noise; default 0)")
    p.add_argument("--out", type=Path, metavar="DIR", help=f"output folder (default {default_out})")
    p.add_argument("--force", action="store_true", help="replace a non-empty --out folder")
    p.add_argument("--no-video", action="store_true", help="do not render video.mp4")
    p.add_argument("--no-rerun", action="store_true", help="do not write recording.rrd")
    p.add_argument("--no-figures", action="store_true", help="do not draw figures/")
    p.add_argument("--video", action="store_true",
                   help="require the video: fail (exit 3) when no OpenGL backend works instead of warning")
    p.add_argument("--camera", default="rig", help="MJCF camera of the video (rig, closeup, master_closeup)")
    p.add_argument("--fps", type=_positive_float("--fps"), default=30.0, help="video frames per second (default 30)")
    p.add_argument("--width", type=int, default=640, help="video width in pixels, a multiple of 16 (default 640)")
    p.add_argument("--height", type=int, default=480, help="video height in pixels, a multiple of 16 (default 480)")
    p.add_argument("--quality", default="fast", help="video look: fast (no shadows, reflections or anti-aliasing;"
                   " ~4x quicker on a CPU) or full (the scene as written) (default fast)")
    p.add_argument("--log-hz", type=_positive_float("--log-hz"), default=1000.0,
                   help="Rerun signal rate: samples decimated to at most this many per second (default 1000)")
    p.add_argument("--spawn", action="store_true", help="also stream the recording to a new Rerun viewer")
    p.add_argument("--connect", metavar="URL", help="also stream the recording to a running Rerun viewer"
                   " (e.g. rerun+http://127.0.0.1:9876/proxy)")
    p.add_argument("--quiet", action="store_true", help="no progress bar, no summary table, no notice while numba"
                   " compiles")


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="teleop-mj", description="MuJoCo bilateral teleoperation lift robot: ENDOB + continuous TSM")
    parser.add_argument("--version", action="version", version=f"teleop-mj {__version__}")
    parser.add_argument("--debug", action="store_true", help="show the traceback of an error instead of one line")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    run = sub.add_parser("run", help="simulate one scenario with one controller")
    _scenario_options(run, "runs/<scenario>-<controller>-<time>/")
    run.add_argument("--controller", default=None, metavar="NAME|SPEC",
                     help="bilateral controller (default endob, or the preset's: lift-100ms runs endob-passive): a"
                          " built-in name, an installed plugin, module:factory or file.py:factory (see `teleop-mj"
                          " controllers`)")
    cmp_ = sub.add_parser("compare", help="run several controllers on one scenario and tabulate their metrics")
    _scenario_options(cmp_, "runs/<scenario>-compare-<time>/")
    cmp_.add_argument("--controllers", default=",".join(METHODS), metavar="A,B,...",
                      help=f"comma-separated controllers, built-in or your own (default {','.join(METHODS)})")
    sub.add_parser("scenarios", help="list the presets and every settable key with unit and default")
    ctl = sub.add_parser("controllers", help="list every controller with one line on what it is and how it runs"
                         " (compiled or Python), and installed plugins")
    ctl.add_argument("specs", nargs="*", metavar="SPEC", help="your own controllers (file.py:factory) to list too")
    ctl.add_argument("--diagram", metavar="NAME", help="print the diagram of a run of controller NAME (its blocks,"
                     " their ports and the wires between them) on --scenario with --set")
    ctl.add_argument("--scenario", default="lift", metavar="NAME|FILE", help="the scenario of --diagram (default lift)")
    ctl.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a scenario key")
    from teleop_mj import arm_run
    from teleop_mj.analysis import command as transparency_command
    from teleop_mj.analysis import margin as margin_command
    from teleop_mj.analysis import tradeoff as tradeoff_command
    from teleop_mj.live import command as site_command
    from teleop_mj.sweep import command as sweep_command

    arm_run.add_parser(sub)
    transparency_command.add_parser(sub)
    margin_command.add_parser(sub)
    tradeoff_command.add_parser(sub)
    sweep_command.add_parser(sub)
    site_command.add_parser(sub)
    return parser


def resolve_artifacts(args) -> Artifacts:
    if args.video and args.no_video:
        raise BadInput("--video and --no-video contradict each other: give one")
    return Artifacts(figures=not args.no_figures, rerun=not args.no_rerun, video=not args.no_video,
                     video_required=args.video, camera=args.camera, width=args.width, height=args.height,
                     fps=args.fps, quality=args.quality, log_hz=args.log_hz, spawn=args.spawn,
                     connect=args.connect).checked(_gl_error)


def resolve_scenario(args) -> scenario_mod.Scenario:
    return scenario_mod.resolve(args.scenario, args.set, duration=args.duration, dt=args.dt)


def _default_out(scenario_name: str, what: str) -> Path:
    return Path("runs") / f"{scenario_name}-{what}-{datetime.now().strftime('%Y%m%d-%H%M%S')}"


def _report(summaries: dict[str, dict], where: str, *, quiet: bool) -> None:
    """The table and the folder on stdout (unless quiet), then each run's warnings on stderr."""
    from teleop_mj import runner

    if not quiet and summaries:
        print(runner.table(summaries))
        print(f"results: {where}", flush=True)
    for c, s in summaries.items():
        if s["status"] != "ok":  # the one line of _exit_for says why it stopped; summary.json has the rest
            continue
        for w in s.get("warnings", []):
            print(f"teleop-mj: warning: {c}: {w}", file=sys.stderr)


@contextlib.contextmanager
def _shown_if_not_placed(quiet: bool):
    """Results that could not be moved into --out: show them, say where they are (exit 5)."""
    try:
        yield
    except ResultsNotPlaced as exc:
        _report(exc.summaries, f"{exc.where} (not {exc.out}: see below)", quiet=quiet)
        raise


def cmd_run(args, argv) -> int:
    from teleop_mj import runner

    sc = resolve_scenario(args)
    args.controller = args.controller or scenario_mod.default_controller(sc)
    engine.check(args.controller, sc, seed=args.seed)
    out = args.out or _default_out(sc.name, runner.folder_name(args.controller))
    check_out(out, force=args.force)
    art = dataclasses.replace(resolve_artifacts(args), show_progress=progress_wanted(args.quiet))
    show = progress_wanted(args.quiet) and sc.sim.duration >= 2.0
    progress = Progress(f"{sc.name}/{args.controller}") if show else None
    with _shown_if_not_placed(args.quiet), _internal_errors():
        summary = runner.run(sc, args.controller, out=out, force=args.force, seed=args.seed,
                             command=runner.command_line(argv), art=art, progress=progress, started=_started())
    _report({args.controller: summary}, str(out), quiet=args.quiet)
    return _exit_for([summary])


def cmd_compare(args, argv) -> int:
    from teleop_mj import runner

    sc = resolve_scenario(args)
    controllers = [c.strip() for c in args.controllers.split(",") if c.strip()]
    if not controllers:
        raise ValueError(f"--controllers {args.controllers!r}: name at least one (see `teleop-mj controllers`)")
    for c in controllers:
        engine.check(c, sc, seed=args.seed)
    if len(set(controllers)) != len(controllers):
        raise ValueError(f"--controllers {args.controllers!r}: each controller once")
    out = args.out or _default_out(sc.name, "compare")
    check_out(out, force=args.force)
    art = resolve_artifacts(args)

    def on_done(c, s):
        if not args.quiet and s["status"] != "interrupted":  # a stopped run is said once, by the stop's line
            print(f"{c}: {'done' if s['status'] == 'ok' else s['status']} in {s['sim_wall_s']:.1f} s of simulation"
                  f" ({s['command_wall_s']:.1f} s since the command started)", file=sys.stderr)

    try:
        with _shown_if_not_placed(args.quiet), _internal_errors():
            summaries = runner.compare(sc, controllers, out=out, force=args.force, seed=args.seed,
                                       command=runner.command_line(argv), art=art, on_done=on_done,
                                       started=_started())
    except (KeyboardInterrupt, Interrupted) as exc:  # what was saved is in place: show it, then stop
        _report(getattr(exc, "summaries", {}), str(out), quiet=args.quiet)
        raise
    _report(summaries, str(out), quiet=args.quiet)
    return _exit_for(list(summaries.values()))


@contextlib.contextmanager
def _internal_errors():
    """Input is checked before a run starts: a ValueError after that is a bug, not bad input (exit 2)."""
    try:
        yield
    except OutputError:  # the --out folder changed while the run went on
        raise
    except ValueError as exc:
        raise RuntimeError(f"internal error: {exc}") from exc


def _exit_for(summaries: list[dict]) -> int:
    """Report a run that did not finish (one line on stderr) and pick the exit code."""
    code = EXIT_OK
    for s in summaries:
        stopped = s.get("artifacts", {}).get("interrupted")
        if s["status"] == "ok" and stopped:
            which = [k for k, v in s["artifacts"].items() if isinstance(v, dict) and "interrupted" in v]
            print(f"teleop-mj: {s['controller']}: interrupted by {stopped} while making the"
                  f" {', '.join(which) or 'artifacts'}: the finished run is saved without"
                  f" {'it' if len(which) == 1 else 'them'} (summary.json -> artifacts)", file=sys.stderr)
            code = code or EXIT_INTERRUPTED.get(stopped, 130)
        if s["status"] == "ok":
            continue
        print(f"teleop-mj: {s['controller']}: {s['message']}; partial results saved", file=sys.stderr)
        if s["status"] in ("diverged", "failed"):
            code = code or EXIT_DIVERGED
        else:
            code = EXIT_INTERRUPTED.get(s["stop_signal"], 130)
    return code


_start = {"t": None}  # when this command began (time.time()): summary.json's command_wall_s


def _process_start() -> float:
    """time.time() at which this process started (Linux: /proc; elsewhere: now, when main begins)."""
    import os
    import time

    try:
        ticks = int(Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()[19])
        uptime = float(Path("/proc/uptime").read_text().split()[0])
        return time.time() - (uptime - ticks / os.sysconf("SC_CLK_TCK"))
    except (OSError, ValueError, IndexError):
        return time.time()


def _started() -> float | None:
    return _start["t"]


def main(argv: list[str] | None = None) -> int:
    import time

    # the process's own command (teleop-mj, python -m teleop_mj): timed from the process's start; main(argv)
    # called by a process doing other things (a test, a notebook): from now
    own = argv is None
    _start["t"] = _process_start() if own else time.time()
    argv = list(sys.argv[1:] if argv is None else argv)
    clear_stop()
    set_notices(True)
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, request_stop) if main_thread else None
    debug = "--debug" in argv  # anywhere: before or after the subcommand
    set_debug(debug)
    try:
        args = build_parser().parse_args([a for a in argv if a != "--debug"] if debug else argv)
        debug = debug or args.debug
        set_debug(debug)
        set_notices(not getattr(args, "quiet", False))
        if args.command == "scenarios":
            print(scenario_mod.describe())
            return EXIT_OK
        if args.command == "controllers":
            if args.diagram:
                sc = scenario_mod.load(args.scenario).replace(scenario_mod.parse_set(args.set), from_text=True)
                print(engine.diagram(args.diagram, sc).text())
                return EXIT_OK
            print(registry.describe(engine.form, tuple(args.specs)))
            return EXIT_OK
        _import_mujoco()
        from teleop_mj import arm_run
        from teleop_mj.analysis import command as transparency_command
        from teleop_mj.analysis import margin as margin_command
        from teleop_mj.analysis import tradeoff as tradeoff_command
        from teleop_mj.live import command as site_command
        from teleop_mj.sweep import command as sweep_command

        commands = {"run": cmd_run, "compare": cmd_compare, "transparency": transparency_command.run,
                    "sweep": sweep_command.run, "margin": margin_command.run, "tradeoff": tradeoff_command.run,
                    "site": site_command.run, "arm": arm_run.command}
        args.gl_error = _gl_error  # why the user's MUJOCO_GL was dropped, or "": a command's video says it
        code = commands[args.command](args, argv)
        if code == EXIT_OK and stop_requested():  # a signal after the last point that checks for it
            return EXIT_INTERRUPTED.get(stop_requested(), 130)
        return code
    except (BadInput, ValueError) as exc:
        if debug:
            raise
        print(f"teleop-mj: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except VideoError as exc:
        print(f"teleop-mj: error: --video: {exc}", file=sys.stderr)
        return EXIT_NO_VIDEO
    except ResultsNotPlaced as exc:
        print(f"teleop-mj: error: {exc}", file=sys.stderr)
        return EXIT_NOT_PLACED
    except SystemExit as exc:  # --help
        return int(exc.code or 0)
    except (KeyboardInterrupt, Interrupted) as exc:
        name = getattr(exc, "signal_name", "SIGINT")
        if isinstance(exc, CompileStopped):  # before the run began: nothing of it exists
            print(f"teleop-mj: {exc}; nothing was saved, numba's cache keeps what it finished", file=sys.stderr)
            if own:  # the process's own command: skip the ~1 s teardown of numba's compiler (nothing to flush)
                import os

                sys.stdout.flush()
                sys.stderr.flush()
                os._exit(EXIT_INTERRUPTED.get(name, 130))
        else:
            print(f"teleop-mj: interrupted by {name}; what was saved before is kept", file=sys.stderr)
        return EXIT_INTERRUPTED.get(name, 130)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
