"""The compiled engine (teleop_mj.engine): the Python engine's arrays bit for bit, its exit paths, the choice."""

import json
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from teleop_mj import errors
from teleop_mj.control.controller import make_controller
from teleop_mj.engine import choose, kernels
from teleop_mj.laws.operator import base_path
from teleop_mj.physics import geometry as G
from teleop_mj.physics import plant as plant_module
from teleop_mj.physics.plant import LiftPlant
from teleop_mj.runner import summarize
from teleop_mj.scenario import preset
from teleop_mj.engine import simulate

LIFT = preset("lift").replace({"sim.duration": 0.3})
NOISE = {"sensors.q_noise": 1e-4, "sensors.dq_noise": 1e-3, "sensors.f_noise": 0.5}
DELAY = {"channel.delay": 0.002, "channel.delay_back": 0.0013}


def _both(sc, method, *, seed=3, plant_hook=None, progress=None):
    """(compiled, python) results of the same run, each on a fresh plant (returned for its MjData)."""
    out = []
    for engine in ("compiled", "python"):
        errors.clear_stop()
        s = sc.replace({"sim.engine": engine})
        plant = LiftPlant(s)
        if plant_hook:
            plant_hook(plant)
        r = simulate(s, method, seed=seed, plant=plant, progress=progress(plant) if progress else None)
        assert r.engine["name"] == engine
        out.append((r, plant))
    return out


def _assert_identical(rc, rp):
    assert rc.status == rp.status and rc.message == rp.message and rc.steps == rp.steps
    assert set(rc.signals) == set(rp.signals) and rc.network == rp.network
    for name in rp.signals:
        assert np.array_equal(rc.signals[name], rp.signals[name], equal_nan=True), name
    assert rc.loop_stats == rp.loop_stats and rc.channel == rp.channel and rc.warnings == rp.warnings


CASES = {
    "endob": ("endob", {}),
    "ndob": ("ndob", {}),
    "baseline": ("baseline", {}),
    "endob-r5": ("endob", {"observer.r": 5, "observer.o_P": 60.0, "observer.o_F": 60.0}),
    "endob-ideal": ("endob", {"plant.kinematics": "ideal"}),
    "ndob-ideal": ("ndob", {"plant.kinematics": "ideal"}),
    "endob-sine": ("endob", {"nominal.kinematics": "sine"}),
    "baseline-sine-ideal": ("baseline", {"nominal.kinematics": "sine", "plant.kinematics": "ideal"}),
    "endob-noise": ("endob", NOISE),
    "ndob-noise-every3-log4": ("ndob", {**NOISE, "sim.control_every": 3, "sim.log_every": 4}),
    "endob-every2": ("endob", {"sim.control_every": 2}),
    "endob-delay": ("endob", DELAY),
    "ndob-delay-noise-log3": ("ndob", {**DELAY, **NOISE, "sim.log_every": 3}),
    "endob-applied-delay-log3": ("endob-applied", {**DELAY, "sim.log_every": 3}),
    "baseline-delay-sine": ("baseline", {"channel.delay": 0.001, "nominal.kinematics": "sine"}),
    "endob-compute1": ("endob", {"sim.compute_delay": 1}),
    "ndob-compute3-every2-log3": ("ndob", {"sim.compute_delay": 3, "sim.control_every": 2, "sim.log_every": 3}),
    "endob-compute3-delay-noise": ("endob", {"sim.compute_delay": 3, **DELAY, **NOISE}),
    "baseline-compute1-delay": ("baseline", {"sim.compute_delay": 1, "channel.delay": 0.001}),
}
# the operator's excitation (transparency): started, faded in (the chirp also out) inside the 0.3 s run; both
# engines read the plant's one table (teleop_mj.physics.operator.Excitation.table)
EXCITATIONS = {
    "multisine": {"operator.excitation": "multisine", "operator.exc_t0": 0.05, "operator.exc_fade": 0.1,
                  "operator.exc_f_lo": 2.0, "operator.exc_f_hi": 40.0},
    "chirp": {"operator.excitation": "chirp", "operator.exc_t0": 0.02, "operator.exc_fade": 0.08,
              "operator.exc_sweep": 0.25, "operator.exc_f_lo": 2.0, "operator.exc_f_hi": 40.0},
}
for _kind, _exc in EXCITATIONS.items():
    CASES[f"endob-{_kind}"] = ("endob", _exc)
    CASES[f"endob-applied-10ms-{_kind}"] = ("endob-applied", {**_exc, "channel.delay": 0.01})


# every two-site controller the kernels run, over each kind of channel (teleop_mj.laws.channel): jitter with loss
# (three seeds of the links' draws), a packet every 4th control step, a shorter way back with jitter, loss alone;
# decimated, and with a compute delay: {name: (channel and sim settings, seed)}
JITTER_LOSS = {"channel.delay": 0.002, "channel.jitter": 0.001, "channel.loss": 0.05}
CHANNELS = {
    **{f"jitter-loss-seed{s}": (JITTER_LOSS, s) for s in (0, 1, 2)},
    "rate": ({"channel.delay": 0.001, "channel.rate_hz": 2500.0}, 3),
    "back-jitter": ({"channel.delay": 0.002, "channel.delay_back": 0.0007, "channel.jitter": 0.0005}, 3),
    "loss": ({"channel.loss": 0.2}, 3),
    "jitter-loss-rate-log3": ({**JITTER_LOSS, "channel.rate_hz": 5000.0, "sim.log_every": 3}, 4),
    "jitter-loss-compute1": ({**JITTER_LOSS, "sim.compute_delay": 1, **NOISE}, 5),
}
SPLIT_NAMES = ("endob", "ndob", "baseline", "endob-applied", "ndob-applied")


def _bit_identical(sc, method, seed=3):
    """Every logged signal, the loop statistics, the channel's and the final MjData state are equal."""
    (rc, pc), (rp, pp) = _both(sc, method, seed=seed)
    assert rp.status == "ok" and len(rp.t) > 50
    _assert_identical(rc, rp)
    for field in ("qpos", "qvel", "qacc", "qacc_warmstart", "sensordata", "ctrl", "qfrc_applied"):
        assert np.array_equal(getattr(pc.data, field), getattr(pp.data, field)), field
    assert np.array_equal(pc.model.dof_armature, pp.model.dof_armature)
    assert (pc.k, pc.t) == (pp.k, pp.t)
    # not a run of zeros: the contacts closed (so did the force loop), the torques moved, and so did the force
    # observer's estimate, where there is one (baseline has none: d_F_hat = 0 throughout)
    assert (rp["contact_h"] * rp["contact_e"]).any() and rp["tau_s"].std() > 0
    assert (rp["d_F_hat"].std() > 0) == (method != "baseline"), method
    assert_excited(rp)
    return rp


def assert_excited(r):
    """An excited run's logged path left the paper's by more than half the excitation's peak."""
    op = r.scenario.operator
    if op.excitation != "none":
        base = np.array([base_path(op, t)[0] for t in r.t])
        assert np.abs(r["s_h_ref"] - base).max() > 0.5 * op.exc_amp


@pytest.mark.parametrize("case", CASES)
def test_compiled_equals_python_bit_for_bit(case):
    """The control callback runs where mj_step1 ends, so ctrl, qfrc_applied and the next step's armature act
    as in the mj_step1 / sense / mj_step2 split: the same bits."""
    method, over = CASES[case]
    _bit_identical(LIFT.replace(over), method)


@pytest.mark.parametrize("channel", CHANNELS)
@pytest.mark.parametrize("method", SPLIT_NAMES)
def test_compiled_equals_python_over_any_channel(method, channel):
    """The two sites over jitter, loss, a packet rate, unequal delays: the same packets arrive at the same
    steps on both engines (the links' draws handed to the kernels), so the network columns and the channel's
    statistics agree too."""
    over, seed = CHANNELS[channel]
    rp = _bit_identical(LIFT.replace(over), method, seed)
    st = rp.channel["forward"]
    # the channel did its work: packets lost, reordered, held between arrivals
    if "channel.loss" in over:
        assert st["lost"] > 0 and (rp["lost_ms"] > 0).any()
    if "channel.jitter" in over:
        assert st["dropped_late"] > 0 and st["delay_max_s"] > st["delay_mean_s"]
    if "channel.rate_hz" in over:
        assert st["sent"] <= len(rp.t) * rp.scenario.sim.log_every // 2 + 1
    assert (rp["arrived_s"] == 0).any() and (rp["arrived_s"] == 1).any()


def test_compiled_channel_across_blocks_of_draws():
    """More packets than one block of the links' draws (teleop_mj.laws.channel.BLOCK): the kernels run on the
    blocks handed over between chunks, the second into the slot of the first."""
    from teleop_mj.laws.channel import BLOCK

    sc = LIFT.replace({**JITTER_LOSS, "sim.duration": 0.5})
    rp = _bit_identical(sc, "endob-applied", 6)
    assert rp.channel["backward"]["sent"] > BLOCK


@pytest.mark.parametrize("method, log_every", [("endob", 1), ("endob", 3), ("endob-applied", 3), ("pf", 1)])
def test_a_duration_that_ends_inside_a_control_period_ends_alike_on_both_engines(method, log_every):
    """0.2537 s at dt = 1e-4 s with a control period of 10 physics steps: 2537 physics steps, 254 control steps
    (docs/model_notes.md, "One loop"), the last one holding its torques for the 7 physics steps left; the log
    has ceil(254 / log_every) samples, the last at control step log_every * (samples - 1). Both engines end on
    the same physics step, with the same last partial period's state."""
    sc = LIFT.replace({"sim.duration": 0.2537, "sim.control_every": 10, "sim.log_every": log_every, **DELAY})
    (rc, pc), (rp, pp) = _both(sc, method)
    assert rp.status == rc.status == "ok"
    _assert_identical(rc, rp)
    for field in ("qpos", "qvel", "qacc", "sensordata", "ctrl", "qfrc_applied"):
        assert np.array_equal(getattr(pc.data, field), getattr(pp.data, field)), field
    n_control = 254
    samples = -(-n_control // log_every)
    assert pc.k == pp.k == rp.steps == 2537 and pp.t == pytest.approx(0.2537, abs=1e-12)
    assert len(rp.t) == samples
    assert rp.t[-1] == pytest.approx(log_every * (samples - 1) * 1e-3, abs=1e-12)
    assert (rp["contact_h"] * rp["contact_e"]).any() and rp["tau_s"].std() > 0


def test_a_diverged_run_stops_alike_on_both_engines():
    """The range check in compiled code: same message, same partial arrays, status diverged."""
    (rc, _), (rp, _) = _both(LIFT.replace({"contact.K_e": 1e11, "sim.duration": 2.0}), "endob")
    assert rp.status == "diverged" and "f_e = " in rp.message
    _assert_identical(rc, rp)


def test_a_lost_contact_stops_alike_on_both_engines():
    """The planted thin plate of tests/test_contact_depth.py: the compiled sense names the lost pair."""
    sc = LIFT.replace({"body.M_e": 150.0, "operator.s_ref_amp": 0.3, "teleop.tau_max": 880.0, "sim.duration": 2.0,
                       "sim.log_every": 5})

    def thin_plate(plant):
        g = plant.model.geom("body_underside")
        g.size[2], g.pos[2] = 0.005, 0.335
        plant.depth_holds["body"] = G.depth_holds(tuple(g.size))
        plant.reset()

    (rc, _), (rp, _) = _both(sc, "endob", plant_hook=thin_plate)
    assert rp.status == "diverged" and "the body contact was lost" in rp.message
    _assert_identical(rc, rp)


def _stop_at(frac, action):
    def make(plant):
        def progress(f):
            if f >= frac:
                action(plant)
        return progress
    return make


def _sigterm(plant):
    errors.request_stop(15)


def _warn(plant):
    plant.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number = 1


def _ctrl_c(plant):
    raise KeyboardInterrupt


@pytest.mark.parametrize("action, status, text", [
    (_sigterm, "interrupted", "interrupted by SIGTERM at t = "),
    (_ctrl_c, "interrupted", "interrupted by SIGINT at t = "),
    (_warn, "diverged", "MuJoCo warning mjWARN_BADQACC"),
])
def test_stops_between_chunks_keep_partial_results_alike(action, status, text):
    """A stop request, Ctrl-C or a MuJoCo warning seen between chunks: the same partial results as the Python
    engine, which checks at the same steps."""
    try:
        (rc, _), (rp, _) = _both(LIFT.replace({"sim.log_every": 3}), "endob", progress=_stop_at(0.3, action))
    finally:
        errors.clear_stop()
    assert rp.status == status and text in rp.message and 0.05 < rp.t[-1] < 0.2
    _assert_identical(rc, rp)
    assert rc.stop_signal == rp.stop_signal


def test_auto_picks_the_engine_that_covers_the_run_and_says_why():
    assert choose(LIFT, "endob")[0] == "compiled"
    assert choose(LIFT.replace(DELAY), "ndob")[0] == "compiled"
    for ch in ({"channel.jitter": 0.001}, {"channel.loss": 0.01}, {"channel.rate_hz": 1000.0}):
        assert choose(LIFT.replace(ch), "endob")[0] == "compiled", ch
    for sc, ctrl, why in [
        (LIFT, make_controller("endob", LIFT, l_m=0.5, l_s=0.5, dt=1e-4), "Python object"),
    ]:
        engine, reason = choose(sc, ctrl)
        assert engine == "python" and why in reason and reason.startswith("sim.engine = auto")
        with pytest.raises(ValueError, match="sim.engine = compiled cannot run this: .*" + why.split()[0]):
            choose(sc.replace({"sim.engine": "compiled"}), ctrl)
    assert choose(LIFT.replace({"sim.engine": "python"}), "endob") == ("python", "sim.engine = python")
    for kind in ("multisine", "chirp"):  # the operator's excitation (transparency, Z-width) runs compiled
        r = simulate(LIFT.replace({"sim.duration": 0.01, "operator.excitation": kind}), "pp")
        assert r.engine["name"] == "compiled", kind
    assert choose(LIFT.replace({"passivity.tdpa": True, "channel.loss": 0.01}), "wave")[0] == "compiled"


def test_summary_json_names_the_engine_and_its_compile_time():
    r = simulate(LIFT.replace({"sim.duration": 0.01}), "endob")
    s = json.loads(json.dumps(summarize(r, command="test")))
    assert s["engine"]["name"] == "compiled" and "covers" in s["engine"]["reason"]
    assert s["engine"]["compile_s"] == r.engine["compile_s"] and s["engine"]["jit"] == r.engine["jit"]
    # the first compiled run of a process compiles or loads from numba's cache, and says how long that took;
    # a run after it finds the kernels in the process (earlier tests may have been that first run)
    assert s["engine"]["jit"] in ("compiled", "cached", "loaded")
    assert s["engine"]["jit"] == "loaded" or s["engine"]["compile_s"] > 0
    again = simulate(LIFT.replace({"sim.duration": 0.01}), "endob").engine
    assert (again["jit"], again["compile_s"]) == ("loaded", 0.0)
    assert s["parameters"]["sim"]["engine"] == "auto"


def test_a_warm_start_loads_the_cached_kernels():
    """numba's cache=True: a fresh process loads the compiled callback instead of compiling it (cold: ~10 s;
    the load's time is scripts/bench.py's jit_load_s, not asserted here: it depends on the machine's load)."""
    code = ("from teleop_mj.scenario import preset; from teleop_mj.engine import simulate; "
            "r = simulate(preset('lift').replace({'sim.duration': 0.01}), 'endob'); print(r.engine['compile_s'], r.engine['jit'])")
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)  # fills the cache if cold
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True)
    seconds, jit = out.stdout.split()
    assert jit == "cached", (jit, seconds)


def test_both_engines_call_the_one_plant_law():
    from teleop_mj.laws import plant as plant_law
    from teleop_mj.result import LOG_COLUMNS, NEXT_COLUMNS

    assert plant_module.law is kernels.plant_law and plant_module.LOST_NORMAL_Z is plant_law.LOST_NORMAL_Z
    assert kernels.LOG_WIDTH == len(LOG_COLUMNS) and len(NEXT_COLUMNS) == 6
    # Python's max(x, 0.0) kept exactly: NaN and -0.0 pass through
    assert np.isnan(plant_law.ideal_pair(1.0, np.nan, 1.0, 1.0, 0.5, 1.0)[0])
    assert plant_law.ideal_pair(1.0, -1.0, 1.0, 1.0, 0.5, 1.0)[0] == 0.0


def test_a_python_run_during_a_compiled_one_is_not_touched_by_its_callback():
    """MuJoCo's control callback is global: while a compiled run has it registered, another run's mj_step1 calls
    it too, and it must leave that mjData alone (here a Python-engine run started from the progress bar)."""
    short = LIFT.replace({"sim.duration": 0.05, "sim.engine": "python"})
    inner = []

    def progress(frac):
        if not inner:
            inner.append(simulate(short, "endob"))

    outer = simulate(LIFT.replace({"sim.duration": 0.05}), "endob", progress=progress)
    alone = simulate(short, "endob")
    assert outer.engine["name"] == "compiled" and inner[0].engine["name"] == "python"
    _assert_identical(inner[0], alone)
    _assert_identical(outer, simulate(LIFT.replace({"sim.duration": 0.05}), "endob"))


def test_cli_refuses_sim_engine_compiled_it_cannot_cover_before_simulating(tmp_path, capsys):
    from teleop_mj.cli import main

    plugin = f"{Path(__file__).resolve().parents[1]}/scripts/my_controller.py:factory"  # a plain-Python plugin
    code = main(["run", "--controller", plugin, "--set", "sim.engine=compiled",
                 "--out", str(tmp_path / "r"),
                 "--no-video", "--no-rerun", "--no-figures", "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "sim.engine = compiled cannot run this" in err
    assert not (tmp_path / "r").exists()
