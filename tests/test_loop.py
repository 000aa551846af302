"""The one loop (teleop_mj.engine.loop, teleop_mj.laws.rig): the Python engine, the compiled engine and the
Gymnasium environment run the same control step. Each path is checked here against a reference written
out by hand (the sensors' noise, the computation delay, the rig's range), not against another path, so
a change to the shared step or its laws fails on all three."""

import math
import re

import numpy as np
import pytest

from teleop_mj.control.registry import build
from teleop_mj.engine import simulate
from teleop_mj.engine.step import NOISE_BLOCK
from teleop_mj.laws import rig
from teleop_mj.measurement import Measurement
from teleop_mj.physics.geometry import L_M, L_S
from teleop_mj.physics.plant import RANGE, LiftPlant
from teleop_mj.result import SIGNALS
from teleop_mj.scenario import preset

PATHS = ("python", "compiled", "env")
NOISY = {"sensors.q_noise": 1e-4, "sensors.dq_noise": 1e-3, "sensors.f_noise": 0.5}
# the rig's range as the README states it ("When a run goes wrong"), bounds included; forces by sign
SPEC = {"q_m": (-1.5, 1.5), "q_s": (-1.5, 1.5), "s_h": (-1.0, 1.0), "s_e": (-0.05, 2.0), "dq_m": (-1e3, 1e3),
        "dq_s": (-1e3, 1e3), "f_h": (-1e6, 0.0), "f_e": (0.0, 1e6), "tau_m": (-1e6, 1e6), "tau_s": (-1e6, 1e6)}


def run(path: str, sc, method: str = "endob", seed: int = 3):
    """(Result, the plant it ran, the environment's steps) of ``method`` on ``sc`` along one path (the
    environment: zero residual, recorded)."""
    if path != "env":
        sc = sc.replace({"sim.engine": path})
        plant = LiftPlant(sc)
        r = simulate(sc, method, seed=seed, plant=plant)
        assert r.engine["name"] == path
        return r, plant, None
    gymnasium = pytest.importorskip("gymnasium")
    import teleop_mj.envs  # noqa: F401  registers the environment

    env = gymnasium.make("teleop_mj/Lift-v0", scenario=sc, base_controller=method, record=True).unwrapped
    env.reset(seed=seed)
    steps = []
    while True:
        _, _, terminated, truncated, info = env.step(np.zeros(2, np.float32))
        steps.append((terminated, truncated, info))
        if terminated or truncated:
            return env.result(), env.plant, steps


class HandNoise:
    """endob on a noiseless run reading the plant's state plus the seed's draws, added here by hand: the
    sensors as specified (rng(seed).standard_normal, NOISE_BLOCK control steps at a time, times sigma)."""

    def __init__(self, sc, seed: int):
        sn = sc.sensors
        self.sigma = np.array([sn.q_noise, sn.dq_noise, sn.q_noise, sn.dq_noise, sn.f_noise, sn.f_noise])
        self.seed = seed
        N = sc.sim.steps_per_control
        self.inner = build("endob", sc, l_m=L_M, l_s=L_S, dt=N * sc.sim.dt, seed=seed)

    def reset(self):
        self.inner.reset()
        self.rng, self.j = np.random.default_rng(self.seed), 0

    def step(self, m):
        if self.j % NOISE_BLOCK == 0:
            self.draws = self.rng.standard_normal((NOISE_BLOCK, 6)) * self.sigma
        w = [float(x) for x in self.draws[self.j % NOISE_BLOCK]]
        self.j += 1
        return self.inner.step(Measurement(t=m.t, q_m=m.q_m + w[0], dq_m=m.dq_m + w[1], q_s=m.q_s + w[2],
                                           dq_s=m.dq_s + w[3], f_h=m.f_h + w[4], f_e=m.f_e + w[5],
                                           contact_h=m.contact_h, contact_e=m.contact_e))

    def __getattr__(self, name):  # name, u_P, u_F, d_hats, saturated: the inner controller's
        return getattr(self.inner, name)


@pytest.mark.parametrize("path", PATHS)
def test_each_path_reads_the_plant_plus_the_seeds_noise(path):
    """0.45 s at 10 kHz: 4500 control steps, into the second block of draws."""
    sc = preset("lift").replace({"sim.duration": 0.45, **NOISY})
    clean = sc.replace({"sensors.q_noise": 0.0, "sensors.dq_noise": 0.0, "sensors.f_noise": 0.0,
                        "sim.engine": "python"})
    ref = simulate(clean, HandNoise(sc, seed=3), seed=3)
    got, _, _ = run(path, sc, seed=3)
    assert ref.status == got.status == "ok" and len(got.t) == 4500 > NOISE_BLOCK
    for name in SIGNALS:
        np.testing.assert_array_equal(got[name], ref[name], err_msg=name)
    assert ref["tau_m"].std() > 0 and not np.array_equal(ref["tau_m"], simulate(clean, "endob", seed=3)["tau_m"])


@pytest.mark.parametrize("path", PATHS)
def test_each_path_applies_the_torques_computed_compute_delay_steps_before(path):
    D = 3
    got, _, _ = run(path, preset("lift").replace({"sim.duration": 0.05, "sim.compute_delay": D}))
    assert got.status == "ok" and got["tau_m"].std() > 0
    for name in ("tau_m", "tau_s"):
        computed, applied = got[name], got[name + "_applied"]
        np.testing.assert_array_equal(applied[:D], 0.0)
        np.testing.assert_array_equal(applied[D:], computed[:-D])


def test_the_rigs_range_is_the_documented_one_and_the_one_checked():
    """The documented range is the plant's and the law's; the law checks it, bounds included:
    tests/laws/test_rig.py."""
    assert {n: RANGE[n][:2] for n in RANGE} == SPEC == rig.BOUNDS


DIVERGING = preset("lift").replace({"contact.K_e": 1e11, "sim.duration": 2.0})


@pytest.fixture(scope="module")
def diverged():
    return {path: run(path, DIVERGING) for path in PATHS}


@pytest.mark.parametrize("path", PATHS)
def test_each_path_stops_at_the_first_state_outside_the_range_before_logging_or_advancing_it(path, diverged):
    r, plant, _ = diverged[path]
    assert r.status == "diverged" and "f_e = " in r.message
    lo, hi = SPEC["f_e"]
    assert not lo <= plant.state.f_e <= hi  # the state the plant stands in is outside the documented range
    for name in ("q_m", "q_s", "s_h", "s_e", "dq_m", "dq_s", "f_h", "f_e", "tau_m", "tau_s"):
        lo, hi = SPEC[name]
        assert ((lo <= r[name]) & (r[name] <= hi)).all(), name  # every logged row was inside
    N, dt = DIVERGING.sim.steps_per_control, DIVERGING.sim.dt
    assert DIVERGING.sim.log_every == 1 and r.steps == plant.k == len(r.t) * N  # not advanced past that state
    t_stop = float(re.search(r"at t = (\S+) s", r.message).group(1))
    assert t_stop == pytest.approx(plant.k * dt, abs=1e-9) and r.t[-1] == pytest.approx(t_stop - N * dt)


def test_an_episode_ends_at_the_control_step_where_the_engines_stop(diverged):
    """The environment checks the observed state before advancing, as the engines: its last step is the one
    whose state (its last observation) left the range; the plant stays there; its record is the engines' run."""
    r, plant, steps = diverged["env"]
    ref, ref_plant, _ = diverged["compiled"]
    *before, (terminated, truncated, info) = steps
    assert terminated and not truncated and not any(t or u for t, u, _ in before)
    assert info["status"] == "diverged" and info["message"] == ref.message == diverged["python"][0].message
    assert len(steps) == len(ref.t) + 1 and len(r.t) == len(ref.t)  # one step more than rows: the last is not logged
    assert plant.k == ref_plant.k and info["t"] == pytest.approx(plant.k * DIVERGING.sim.dt)
    assert plant.state.f_e == ref_plant.state.f_e > SPEC["f_e"][1]  # it stands in the state that failed
    for name in SIGNALS:
        np.testing.assert_array_equal(r[name], ref[name], err_msg=name)


def test_a_lost_contact_ends_an_episode_as_it_stops_the_engines(thin_plate):
    """The planted thin plate of tests/test_contact_depth.py: the environment terminates (it used to raise
    ContactLost out of step) with the engines' message, at the same step."""
    gymnasium = pytest.importorskip("gymnasium")
    import teleop_mj.envs  # noqa: F401  registers the environment

    sc = preset("lift").replace({"body.M_e": 150.0, "operator.s_ref_amp": 0.3, "teleop.tau_max": 880.0,
                                 "sim.duration": 2.0})

    plant = LiftPlant(sc)
    thin_plate(plant)
    ref = simulate(sc, "endob", seed=0, plant=plant)
    env = gymnasium.make("teleop_mj/Lift-v0", scenario=sc, record=True).unwrapped
    thin_plate(env.plant)
    env.reset(seed=0)
    n = 0
    while True:
        n += 1
        _, reward, terminated, truncated, info = env.step(np.zeros(2, np.float32))
        if terminated or truncated:
            break
    assert ref.status == "diverged" and "the body contact was lost" in ref.message
    assert terminated and info["status"] == "diverged" and info["message"] == ref.message
    assert math.isfinite(reward) and env.plant.k == ref.steps and len(env.result().t) == len(ref.t)
