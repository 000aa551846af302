"""Speed and memory of teleop_mj, as ratios measured in one run on the same model.

    python scripts/bench.py [--repeats 3] [--controller endob] [--json out.json] [--no-artifacts] [--no-memory]
                            [--video-only] [--video-seconds 3] [--recording-only] [--channel-only]
                            [--architectures-only] [--compile-only] [--compiled-only]

Measures (best of --repeats, to shrug off a shared machine's noise):
* bare:        a bare ``mj_step`` loop on the plant's model (body on the floor, levers at rest);
* plant:       the plant alone per step (armature, contact law, plant terms, mj_step1/2), zero torques;
* closed loop: one step of the full 10 s lift run (plant + controller + logging), from simulate() on the
               Python engine (sim.engine = python);
* bare nstep:  a bare ``mj_step(m, d, nstep=N)`` on the same model (MuJoCo's own loop, no Python per step);
* compiled:    one step of the same run on the compiled engine (sim.engine = compiled: the loop inside
               MuJoCo's control callback), and compiled / bare nstep (the goal: <= 1.25);
* plugin:      one step of the same run with the example compiled plugin (scripts/compiled_plugin_example.py)
               on the compiled engine / bare nstep (the goal: <= 1.5), and on the Python engine / bare nstep;
               and the call's cost: the example with its filter off (the paper's law, through the plugin's
               C function) over the built-in endob, both compiled (--no-plugin skips);
all interleaved in each repeat, so a loaded machine slows them alike;
* lossy channel: endob-applied over a 50 ms channel each way with 5 ms jitter and 1 % loss, the same 10 s
               run on the compiled and on the Python engine, each over a bare ``mj_step(m, d, nstep=N)``
               timed between them (interleaved, best of --repeats);
and prints closed-loop / bare and the real-time factor of the 10 s run. Then, on that run:
* recording:   write_recording's wall time as a fraction of the simulation's;
* recording cost: whole-process wall time of `teleop-mj run --no-video --no-figures` with the Rerun
               recording over the same run with --no-rerun, alternated, each in a fresh --out; the median
               of the pairs' ratios (the goal: <= 1.20);
* video:       frames per second of the whole video path (render + overlay + H.264 encode) at 640x480
               from the rig camera, for both looks (--quality fast, the default, and full), alternated
               in one run (best of --repeats each), and their ratio fast / full; and a frame's time in
               bare ``mj_step`` steps timed between the renders, so fps here = 1 / (that x your bare step);
* architectures: one step of the 10 s run of pp, pf, 4ch and wave with TDPA over the lossy channel
               (ARCH_CHANNEL: 50 ms, 5 ms jitter, 1 % loss) on the compiled engine over bare nstep (the goal: <= 1.4), the Python
               engine's ratio beside it, interleaved per repeat (--architectures-only: only these);
* compile (--compile-only): CPU seconds of a whole `teleop-mj run` (lift, endob, 0.05 s, no artifacts) in a
               copy of the package with an empty NUMBA_CACHE_DIR (cold), again (warm), after an edit to one
               controller law (laws/tsm.py: only the paper's law's block recompiles) and after an edit to a law
               of the loop (laws/plant.py: the loop recompiles), each beyond the warm run (the goals: cold <= 15 s,
               law edit <= 5 s);
* compiled (--compiled-only): one step of the 10 s run on the compiled engine / bare nstep, interleaved;
* memory:      peak RSS of `teleop-mj run` (no artifacts) for lift-cycles at 1, 3 and 12 cycles
               (10, 30 and 120 s, logged at 1 kHz), and 3 cycles logged every step, each in a fresh process.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import mujoco

from teleop_mj.physics.plant import LiftPlant
from teleop_mj.scenario import preset
from teleop_mj.engine import simulate


def _peak_rss_mb(cycles: int, log_every: int = 10) -> float:
    """Peak RSS of a lift-cycles run in a fresh process (VmHWM: ru_maxrss would count the forked parent)."""
    code = ("import sys, tempfile; from teleop_mj.cli import main; "
            "d = tempfile.mkdtemp(); "
            f"rc = main(['run', '--scenario', 'lift-cycles', '--set', 'operator.cycles={cycles}', "
            f"'--set', 'sim.log_every={log_every}', '--duration', '{10 * cycles}', '--out', d + '/r', '--quiet', "
            "'--no-video', '--no-rerun', '--no-figures']); "
            "print([l for l in open('/proc/self/status') if l.startswith('VmHWM')][0].split()[1]); sys.exit(rc)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return int(proc.stdout.split()[-1]) / 1024


def per_step(fn, n: int) -> float:
    t0 = time.perf_counter()
    fn(n)
    return (time.perf_counter() - t0) / n


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--controller", default="endob")
    ap.add_argument("--scenario", default="lift")
    ap.add_argument("--json", help="also write the numbers to this file")
    ap.add_argument("--no-artifacts", dest="artifacts", action="store_false", help="skip recording and video")
    ap.add_argument("--no-memory", dest="memory", action="store_false", help="skip the long-run memory check")
    ap.add_argument("--no-plugin", dest="plugin", action="store_false", help="skip the compiled plugin's figures")
    ap.add_argument("--plugin-only", action="store_true", help="measure only the compiled plugin's figures")
    ap.add_argument("--video-only", action="store_true", help="measure only the video (both looks)")
    ap.add_argument("--video-seconds", type=float, default=3.0, help="simulated seconds of the video's run")
    ap.add_argument("--recording-only", action="store_true", help="measure only the recording's cost (whole processes)")
    ap.add_argument("--channel-only", action="store_true", help="measure only the lossy channel's figure")
    ap.add_argument("--study-only", action="store_true",
                    help="measure only the delay study's wall time against N_runs x steps x bare step / cores")
    ap.add_argument("--study-runs", type=int, default=24, help="delay-study cases --study-only runs (spread over all)")
    ap.add_argument("--architectures-only", action="store_true",
                    help="measure only pp, pf, 4ch, wave with TDPA over the channel, compiled and Python / bare nstep")
    ap.add_argument("--against", metavar="TREE", help="also time the 10 s run's loop in another source tree of"
                    " teleop_mj (e.g. `git worktree add /tmp/old REV`), interleaved with this tree's Python engine")
    ap.add_argument("--compile-only", action="store_true",
                    help="measure only the JIT: a cold first run, a warm one, after editing a law, after editing the loop")
    ap.add_argument("--compiled-only", action="store_true", help="measure only the compiled engine / bare nstep")
    args = ap.parse_args(argv)
    if args.compile_only:
        _report(compile_cost(args.controller), args.json)
        return 0
    if args.compiled_only:
        _report(compiled_figures(preset(args.scenario), args.controller, args.repeats), args.json)
        return 0
    if args.recording_only:
        _report(recording_cost(args.scenario, args.controller, args.repeats), args.json)
        return 0
    if args.plugin_only:
        _report(plugin_figures(preset(args.scenario), args.repeats), args.json)
        return 0
    if args.channel_only:
        _report(lossy_channel(preset(args.scenario), args.repeats), args.json)
        return 0
    if args.architectures_only:
        _report(architectures(args.scenario, args.repeats), args.json)
        return 0
    if args.study_only:
        _report(study(args.study_runs), args.json)
        return 0
    if args.video_only:
        out = video_fps(preset(args.scenario), args.controller, args.repeats, args.video_seconds)
        _report(out, args.json)
        return 0

    sc = preset(args.scenario)
    plant = LiftPlant(sc)
    m, d = plant.model, plant.data

    def bare(n):
        for _ in range(n):
            mujoco.mj_step(m, d)

    def bare_nstep(n):
        mujoco.mj_step(m, d, nstep=n)

    def plant_only(n):
        for _ in range(n):
            plant.advance(0.0, 0.0)

    best = {"bare_us": [], "bare_nstep_us": [], "plant_us": [], "closed_loop_us": [], "closed_loop_compiled_us": [],
            "run_wall_s": [], "run_wall_compiled_s": []}
    compiled = sc.replace({"sim.engine": "compiled"})
    compile_s = simulate(compiled.replace({"sim.duration": 0.01}), args.controller).engine["compile_s"]
    for _ in range(args.repeats):
        plant.reset()
        best["bare_us"].append(per_step(bare, 50_000) * 1e6)
        plant.reset()
        best["bare_nstep_us"].append(per_step(bare_nstep, 100_000) * 1e6)
        rc = simulate(compiled, args.controller)
        best["closed_loop_compiled_us"].append(rc.wall_s / rc.steps * 1e6)
        best["run_wall_compiled_s"].append(rc.wall_s)
        plant.reset()
        best["plant_us"].append(per_step(plant_only, 10_000) * 1e6)  # 1 s: at zero torque the hand goes through the pad at 1.8 s
        r = simulate(sc.replace({"sim.engine": "python"}), args.controller)
        best["closed_loop_us"].append(r.wall_s / r.steps * 1e6)
        best["run_wall_s"].append(r.wall_s)
    out = {k: min(v) for k, v in best.items()}
    out.update(lossy_channel(sc, args.repeats))
    if args.plugin:
        out.update(plugin_figures(sc, args.repeats))
    if args.against:
        out.update(against(args.against, args.scenario, args.controller, args.repeats))
    if args.artifacts:
        import tempfile

        from teleop_mj.outputs import recording

        with tempfile.TemporaryDirectory() as tmp:
            rec = recording.write_recording(r, Path(tmp) / "recording.rrd")
            out["recording_over_sim"] = rec["wall_s"] / r.wall_s
        out.update(recording_cost(args.scenario, args.controller, args.repeats))
        out.update(video_fps(sc, args.controller, args.repeats, args.video_seconds))
    out.update(architectures(args.scenario, args.repeats))
    if args.memory:
        for cycles in (1, 3, 12):
            out[f"peak_rss_MB_lift_cycles_{cycles}"] = _peak_rss_mb(cycles)
        out["peak_rss_MB_lift_cycles_3_undecimated"] = _peak_rss_mb(3, log_every=1)
    out["closed_loop_over_bare"] = out["closed_loop_us"] / out["bare_us"]
    out["compiled_over_bare_nstep"] = out["closed_loop_compiled_us"] / out["bare_nstep_us"]
    out["python_over_bare_nstep"] = out["closed_loop_us"] / out["bare_nstep_us"]
    out["compiled_realtime_factor"] = sc.sim.duration / out["run_wall_compiled_s"]
    out["jit_load_s"] = compile_s
    out["plant_over_bare"] = out["plant_us"] / out["bare_us"]
    out["realtime_factor"] = sc.sim.duration / out["run_wall_s"]
    out.update(scenario=args.scenario, controller=args.controller, dt=sc.sim.dt, duration=sc.sim.duration,
               mujoco=mujoco.__version__, python=sys.version.split()[0])
    _report(out, args.json)
    return 0


def compile_cost(controller: str = "endob") -> dict:
    """CPU seconds (user + system) of whole `teleop-mj run` processes in a copy of the package (so the edits below
    touch no tree of yours) with an empty NUMBA_CACHE_DIR: cold, warm, after editing a controller law (tsm.py),
    after editing a law the loop reaches (plant.py); each edit appends a comment, which changes the sources'
    hash and nothing else. The figures beyond the warm run are what a user waits for."""
    import os
    import resource
    import shutil
    import tempfile

    root = Path(__file__).resolve().parents[1]

    def cpu() -> float:
        r = resource.getrusage(resource.RUSAGE_CHILDREN)
        return r.ru_utime + r.ru_stime

    out: dict = {"compile_controller": controller}
    with tempfile.TemporaryDirectory() as tmp:
        tree = Path(tmp) / "tree"
        shutil.copytree(root / "teleop_mj", tree / "teleop_mj", ignore=shutil.ignore_patterns("__pycache__"))
        shutil.copytree(root / "assets", tree / "assets")
        env = {**os.environ, "PYTHONPATH": str(tree), "NUMBA_CACHE_DIR": f"{tmp}/cache"}

        def run(label: str) -> None:
            t0 = cpu()
            subprocess.run([sys.executable, "-m", "teleop_mj", "run", "--scenario", "lift", "--controller", controller,
                            "--duration", "0.05", "--no-video", "--no-rerun", "--no-figures", "--quiet",
                            "--out", f"{tmp}/{label}"], cwd=tree, env=env, check=True, stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL)
            out[f"cpu_{label}_s"] = cpu() - t0
            engine = json.loads((Path(tmp) / label / "summary.json").read_text())["engine"]
            out[f"jit_{label}"] = ", ".join([f"loop {engine['jit']}"] + [f"{b['block']}/{b['side']} {b['jit']}"
                                                                         for b in engine.get("blocks", ())])

        run("cold")
        run("warm")
        for label, law in (("law_edit", "laws/tsm.py"), ("loop_edit", "laws/plant.py")):
            f = tree / "teleop_mj" / law
            f.write_text(f.read_text() + "\n# edited by scripts/bench.py --compile-only\n")
            run(label)
            run(f"{label}_warm")
    for label in ("cold", "law_edit", "loop_edit"):
        out[f"{label}_beyond_warm_s"] = out[f"cpu_{label}_s"] - out["cpu_warm_s"]
    return out


def compiled_figures(sc, controller: str, repeats: int) -> dict:
    """One step of the run on the compiled engine over a bare ``mj_step(m, d, nstep=N)`` timed just before it
    (best of ``repeats`` each)."""
    plant = LiftPlant(sc)
    m, d = plant.model, plant.data

    def bare_nstep(n):
        mujoco.mj_step(m, d, nstep=n)

    compiled = sc.replace({"sim.engine": "compiled"})
    simulate(compiled.replace({"sim.duration": 0.01}), controller)  # compile or load
    bare, step = [], []
    for _ in range(repeats):
        plant.reset()
        bare.append(per_step(bare_nstep, 100_000))
        r = simulate(compiled, controller)
        assert r.engine["name"] == "compiled" and r.status == "ok", (r.engine, r.message)
        step.append(r.wall_s / r.steps)
    return {"controller": controller, "compiled_us": min(step) * 1e6, "bare_nstep_us": min(bare) * 1e6,
            "compiled_over_bare_nstep": min(step) / min(bare)}


LOSSY = {"channel.delay": 0.05, "channel.jitter": 0.005, "channel.loss": 0.01}


def lossy_channel(sc, repeats: int, controller: str = "endob-applied") -> dict:
    """The two-site run over a lossy, jittery 50 ms channel (LOSSY): per step on the compiled engine and on
    the Python engine, each over a bare ``mj_step(nstep)`` loop on the same model timed just before it."""
    lossy = sc.replace(LOSSY)
    plant = LiftPlant(lossy)
    m, d = plant.model, plant.data

    def bare_nstep(n):
        mujoco.mj_step(m, d, nstep=n)

    simulate(lossy.replace({"sim.engine": "compiled", "sim.duration": 0.01}), controller)  # load the kernels
    best: dict[str, list[float]] = {"compiled": [], "python": [], "bare_c": [], "bare_p": []}
    for _ in range(repeats):
        for engine in ("compiled", "python"):
            plant.reset()
            best["bare_" + engine[0]].append(per_step(bare_nstep, 100_000))
            r = simulate(lossy.replace({"sim.engine": engine}), controller)
            assert r.engine["name"] == engine and r.status == "ok", (engine, r.status, r.message)
            best[engine].append(r.wall_s / r.steps)
    b = {k: min(v) for k, v in best.items()}
    return {"lossy_controller": controller, "lossy_compiled_us": b["compiled"] * 1e6,
            "lossy_python_us": b["python"] * 1e6, "lossy_bare_nstep_us": min(b["bare_c"], b["bare_p"]) * 1e6,
            "lossy_compiled_over_bare_nstep": b["compiled"] / b["bare_c"],
            "lossy_python_over_bare_nstep": b["python"] / b["bare_p"]}


def plugin_figures(sc, repeats: int) -> dict:
    """Per step of the run with the example compiled plugin (scripts/compiled_plugin_example.py): compiled /
    bare nstep and Python / bare nstep, the bare loop timed beside each; and the call's cost, the example with
    its filter off (the paper's law through the plugin's C function) over the built-in endob, both compiled."""
    plant = LiftPlant(sc)
    m, d = plant.model, plant.data

    def bare_nstep(n):
        mujoco.mj_step(m, d, nstep=n)

    example = _example()
    dt = sc.sim.dt * sc.sim.steps_per_control
    plugin = example.factory(sc, l_m=plant.l_m, l_s=plant.l_s, dt=dt)
    plugin_off = example.factory(sc, l_m=plant.l_m, l_s=plant.l_s, dt=dt, tau_f=0.0)  # the paper's law
    compiled, python = sc.replace({"sim.engine": "compiled"}), sc.replace({"sim.engine": "python"})
    jit = simulate(compiled.replace({"sim.duration": 0.01}), plugin).engine  # compiles (or loads) the plugin
    best: dict[str, list[float]] = {}
    for _ in range(repeats):
        for key, run, c in (("plugin_compiled", compiled, plugin), ("plugin_python", python, plugin),
                            ("plugin_off_compiled", compiled, plugin_off), ("endob_compiled", compiled, "endob")):
            plant.reset()
            best.setdefault(f"{key}_bare_nstep_us", []).append(per_step(bare_nstep, 100_000) * 1e6)
            r = simulate(run, c)
            assert r.engine["name"] == run.sim.engine and r.status == "ok", (key, r.engine, r.message)
            best.setdefault(f"{key}_us", []).append(r.wall_s / r.steps * 1e6)
    out = {k: min(v) for k, v in best.items()}
    for key in ("plugin_compiled", "plugin_python"):
        out[f"{key}_over_bare_nstep"] = out[f"{key}_us"] / out[f"{key}_bare_nstep_us"]
    out["plugin_call_cost"] = out["plugin_off_compiled_us"] / out["endob_compiled_us"]
    out["plugin_compile_s"] = jit.get("plugin_compile_s", 0.0)
    return out


def _example():
    """scripts/compiled_plugin_example.py as a module (its factory takes tau_f)."""
    import importlib.util

    path = Path(__file__).resolve().parent / "compiled_plugin_example.py"
    spec = importlib.util.spec_from_file_location("compiled_plugin_example", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


ARCHITECTURES = ("pp", "pf", "4ch", "wave")
ARCH_CHANNEL = {**LOSSY, "passivity.tdpa": True}  # TDPA acts (pp, pf, 4ch) over this channel


def architectures(scenario: str, repeats: int) -> dict:
    """Per step of the run, for each classic architecture with TDPA over ARCH_CHANNEL: compiled / bare nstep
    and Python / bare nstep, the bare loop timed beside each pair of runs (best of ``repeats`` each)."""
    sc = preset(scenario).replace(ARCH_CHANNEL)
    plant = LiftPlant(sc)
    m, d = plant.model, plant.data

    def bare_nstep(n):
        mujoco.mj_step(m, d, nstep=n)

    compiled, python = sc.replace({"sim.engine": "compiled"}), sc.replace({"sim.engine": "python"})
    simulate(compiled.replace({"sim.duration": 0.01}), ARCHITECTURES[0])  # load the kernels once
    best: dict[str, list[float]] = {}
    for _ in range(repeats):
        for name in ARCHITECTURES:
            plant.reset()
            best.setdefault("arch_bare_nstep_us", []).append(per_step(bare_nstep, 100_000) * 1e6)
            for engine, run in (("compiled", compiled), ("python", python)):
                r = simulate(run, name)
                assert r.engine["name"] == engine and r.status == "ok", (name, r.engine, r.status)
                best.setdefault(f"{name}_tdpa_{engine}_us", []).append(r.wall_s / r.steps * 1e6)
    out = {k: min(v) for k, v in best.items()}
    for name in ARCHITECTURES:
        for engine in ("compiled", "python"):
            out[f"{name}_tdpa_{engine}_over_bare_nstep"] = out[f"{name}_tdpa_{engine}_us"] / out["arch_bare_nstep_us"]
    out["arch_channel"] = ", ".join(f"{k} = {v}" for k, v in ARCH_CHANNEL.items())
    return out


def study(runs: int) -> dict:
    """The delay study's cost against its ideal: ``runs`` of its cases (spread evenly over the whole grid:
    every controller, channel and TDPA setting), run as the study runs them (scripts/delay_study.py: one
    pool of os.cpu_count() workers, fresh processes), wall time over runs x steps x bare mj_step(nstep) /
    cores, the bare step timed on the lift model just before and after (the smaller)."""
    import os
    import time

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import delay_study

    cases = delay_study.cases(10.0)
    picked = [cases[round(i * (len(cases) - 1) / max(1, runs - 1))] for i in range(min(runs, len(cases)))]
    plant = LiftPlant(preset("lift"))
    m, d = plant.model, plant.data

    def bare_nstep(n):
        mujoco.mj_step(m, d, nstep=n)

    bare0 = per_step(bare_nstep, 100_000)
    cores = os.cpu_count() or 1
    t0 = time.perf_counter()
    rows = delay_study.run_all(picked, cores)
    wall = time.perf_counter() - t0
    plant.reset()
    bare = min(bare0, per_step(bare_nstep, 100_000))
    steps = sum(round(c["overrides"]["sim.duration"] / 1e-4) for c in picked)
    engines = sorted({r["engine"] for r in rows})
    return {"study_runs": len(picked), "study_engines": ", ".join(engines), "study_wall_s": wall,
            "study_bare_nstep_us": bare * 1e6, "study_cores": cores,
            "study_ideal_s": steps * bare / cores, "study_over_ideal": wall / (steps * bare / cores)}


def against(tree: str, scenario: str, controller: str, repeats: int) -> dict:
    """The 10 s run's loop wall time in ``tree`` and here (Python engine), each in a fresh process, alternated."""
    here = str(Path(__file__).resolve().parents[1])
    code = ("import sys; from teleop_mj.scenario import preset; from teleop_mj.engine import simulate; sc = preset(sys.argv[1]);"
            " sc = sc.replace({'sim.engine': 'python'}) if 'engine' in sc.sim.__dataclass_fields__ else sc;"
            " print(simulate(sc, sys.argv[2]).wall_s)")
    walls: dict[str, list[float]] = {"here": [], "there": []}
    for _ in range(repeats):
        for name, path in (("there", tree), ("here", here)):
            proc = subprocess.run([sys.executable, "-c", code, scenario, controller], capture_output=True, text=True,
                                  check=True, cwd=path, env={**__import__("os").environ, "PYTHONPATH": path})
            walls[name].append(float(proc.stdout.split()[-1]))
    return {"run_wall_s_here": min(walls["here"]), "run_wall_s_against": min(walls["there"]),
            "here_over_against": min(walls["here"]) / min(walls["there"])}


def recording_cost(scenario: str, controller: str, repeats: int) -> dict:
    """Whole-process wall time of `teleop-mj run --no-video --no-figures` with the recording and with
    --no-rerun, alternated (one unmeasured pair first), each in a fresh temporary --out.

    The ratio is taken pair by pair and the median quoted, so a machine's drift cancels."""
    import statistics
    import tempfile

    base = [sys.executable, "-m", "teleop_mj", "run", "--scenario", scenario, "--controller", controller,
            "--no-video", "--no-figures", "--quiet"]
    walls: dict[str, list[float]] = {"with": [], "without": []}
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(repeats + 1):
            for name, extra in (("with", []), ("without", ["--no-rerun"])):
                t0 = time.perf_counter()
                subprocess.run(base + extra + ["--out", f"{tmp}/{name}{k}"], check=True, stdout=subprocess.DEVNULL)
                if k:  # the first pair warms the file cache and numba's
                    walls[name].append(time.perf_counter() - t0)
    ratios = [a / b for a, b in zip(walls["with"], walls["without"])]
    return {"run_with_recording_s": statistics.median(walls["with"]),
            "run_without_recording_s": statistics.median(walls["without"]),
            "recording_cost_ratio": statistics.median(ratios)}


def video_fps(sc, controller: str, repeats: int, seconds: float) -> dict:
    """Frames/s of render_video (render + overlay + H.264) at 640x480, rig camera, for each look, and a
    frame's time in bare ``mj_step`` steps (timed between the renders, on the plant's model).

    The looks alternate with the bare steps, so on a shared machine all see the same load; the ratios
    are the figures to compare across days and machines."""
    import tempfile

    from teleop_mj.outputs import video

    short = simulate(sc.replace({"sim.duration": seconds}), controller)
    plant = LiftPlant(sc)
    m, d = plant.model, plant.data

    def bare(n):
        for _ in range(n):
            mujoco.mj_step(m, d)

    best = {q: 0.0 for q in video.QUALITIES}
    bare_s = []
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(repeats):
            for q in best:
                plant.reset()
                bare_s.append(per_step(bare, 20_000))
                info = video.render_video(short, Path(tmp) / f"{q}.mp4", quality=q)
                best[q] = max(best[q], info["render_fps"])
    step = min(bare_s)
    return {"video_fps_640x480": best[video.DEFAULT_QUALITY],  # the default look, as before
            **{f"video_fps_640x480_{q}": v for q, v in best.items()},
            "video_fast_over_full": best["fast"] / best["full"], "video_frames": int(round(seconds * 30)),
            "video_bare_step_us": step * 1e6,
            **{f"video_frame_in_bare_steps_{q}": 1.0 / (v * step) for q, v in best.items()}}


def _report(out: dict, json_path: str | None) -> None:
    width = max(len(k) for k in out)
    for k, v in out.items():
        print(f"{k:<{width}}  {v:.4g}" if isinstance(v, float) else f"{k:<{width}}  {v}")
    if json_path:
        with open(json_path, "w") as f:
            json.dump(out, f, indent=2)


if __name__ == "__main__":
    sys.exit(main())
