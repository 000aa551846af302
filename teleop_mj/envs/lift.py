"""``teleop_mj/Lift-v0``: the lift rig as a Gymnasium environment, one control period per step.

The environment steps the same plant as teleop_mj.engine.python (LiftPlant) in the same order: sense state
j (with the scenario's sensor noise, the same draws as the loop), compute the torques from that
Measurement, hold them for ``sim.steps_per_control`` physics steps, sense state j + 1. With
``action="residual"`` and a zero action, an episode is teleop_mj.engine.simulate(scenario,
base_controller, seed=...) sample for sample (scripts/residual_zero.py shows it).

Observation (float64, shape (10,)), what the two sites measure, scaled to be ~1 in the lift:

    [q_m / 1.5 rad, dq_m / 1 rad/s, f_h / (beta M_e g), contact_h,      master site
     q_s / 1.5 rad, dq_s / 1 rad/s, f_e / (M_e g),      contact_e,      slave site
     t / sim.duration, phase of the operator's cycle]

(1.5 rad is the rig's range, teleop_mj.physics.plant.RANGE; M_e g is the body's weight and
beta M_e g the hand force that holds it; contact_* are 0/1; the phase is t / (2 operator.t_turn)
modulo 1 during the operator's cycles and 1 after them.) The bounds are the rig's range in these
units; the observation that ends a diverged episode is clipped to them (NaN -> 0).

Action (float32, Box [-1, 1]^2, clipped to it): ``"torque"``: (tau_m, tau_s) = action * tau_max;
``"residual"``: (tau_m, tau_s) = base + action * residual_scale, clipped to +-tau_max, where base
is the base controller's torques for this step's Measurement (its observers are not told about
the residual: they see it as part of the lumped disturbance).

Reward, after each step, from the true state it reached (e_P = l_m q_m - alpha l_s q_s [m],
e_F = f_h + beta f_e [N], as teleop_mj.result) and the torques applied:

    reward_e_P  = -w_P * (e_P / e_P_scale)^2
    reward_e_F  = -w_F * (e_F / e_F_scale)^2
    reward_ctrl = -w_ctrl * ((tau_m / tau_max)^2 + (tau_s / tau_max)^2)

each a named entry of ``info`` and each bounded below by -REWARD_FLOOR (a diverged state stays a
finite reward). Defaults: w_P = w_F = 1, e_P_scale = 1 mm, e_F_scale = 1 N, w_ctrl = 0.01.

Each step runs the engines' own control step (teleop_mj.engine.loop.Loop.step): the torques, the
computation delay, the range check of the state the observation showed, the log row, the physics
steps. Episodes end by termination when that state (with this step's torques) is outside the rig's
range, when a contact pair is lost or MuJoCo warns (``info["status"] = "diverged"``, and
``info["message"]`` says why), and by truncation at sim.duration (the end of the operator's path in
the presets). As in the engines, the state is checked *before* the plant advances: the step that
terminates leaves the plant where it was (its observation is the state that failed, and the reward
is computed from it), so an episode ends on the control step at which a run of the engines stops,
and with zero residual its record is the engines' partial run row for row. (The environment used to
check the state it reached after advancing: the same diverged state then ended the episode one step
sooner, at the step that reached it.)

``reset(seed=s)`` makes the episode the loop's run with seed s (sensor noise, channel draws);
``reset()`` without a seed draws the episode's seed from the environment's generator, so a
sequence of episodes is reproducible from the first seed. ``info["seed"]`` holds it.
"""

from __future__ import annotations

import math
import numbers
from pathlib import Path
from types import SimpleNamespace

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from teleop_mj.control.registry import build
from teleop_mj.engine.loop import Loop
from teleop_mj.physics.plant import RANGE, LiftPlant
from teleop_mj.result import Result
from teleop_mj.scenario import Scenario, load

OBSERVATION = ("q_m", "dq_m", "f_h", "contact_h", "q_s", "dq_s", "f_e", "contact_e", "time", "phase")
Q_SCALE = RANGE["q_m"][1]  # rad
DQ_SCALE = 1.0  # rad/s
REWARD_FLOOR = 1e6
ACTIONS = ("residual", "torque")
# what the log row of a torque policy's step reads (teleop_mj.engine.loop.Loop): no controller's internals
TORQUE_POLICY = SimpleNamespace(name="torque policy", u_P=0.0, u_F=0.0, d_P_hat=0.0, d_F_hat=0.0)


class LiftEnv(gym.Env):
    """The lift rig, one control period per step (see the module docstring for spaces and reward).

    scenario: a preset name, a .toml file or a teleop_mj.scenario.Scenario; overrides:
    {"section.key": value} as ``--set`` (strings are parsed as on the command line); control_dt: the
    control period [s] (sets sim.control_dt; None keeps the scenario's); base_controller: a
    built-in controller name, the base of ``action="residual"`` (unused for ``"torque"``);
    residual_scale [N m]: the torque of a residual action of 1; w_P, w_F, w_ctrl, e_P_scale [m],
    e_F_scale [N]: the reward; render_mode "rgb_array" with width, height [px] and camera as the
    videos (teleop_mj.outputs.video); record: keep every step for ``result()``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, scenario: str | Scenario = "lift", overrides: dict | None = None,
                 control_dt: float | None = None, base_controller: str = "endob", action: str = "residual",
                 residual_scale: float = 50.0, w_P: float = 1.0, w_F: float = 1.0, w_ctrl: float = 0.01,
                 e_P_scale: float = 1e-3, e_F_scale: float = 1.0, render_mode: str | None = None,
                 width: int = 640, height: int = 480, camera: str = "rig", record: bool = False):
        self.scenario = sc = _scenario(scenario, overrides, control_dt)
        if action not in ACTIONS:
            raise ValueError(f"action {action!r}: choose one of {', '.join(ACTIONS)}")
        for name, value, positive in (("residual_scale", residual_scale, True), ("w_P", w_P, False),
                                      ("w_F", w_F, False), ("w_ctrl", w_ctrl, False),
                                      ("e_P_scale", e_P_scale, True), ("e_F_scale", e_F_scale, True)):
            _check_weight(name, value, positive)
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode {render_mode!r}: choose 'rgb_array' or None")
        self.action, self.base_controller = action, base_controller
        self.residual_scale = float(residual_scale)
        self.weights = (float(w_P), float(w_F), float(w_ctrl))
        self.e_scales = (float(e_P_scale), float(e_F_scale))
        self.render_mode, self.record = render_mode, record
        if render_mode is not None:
            from teleop_mj.outputs.video import check_video_options

            check_video_options(width=width, height=height, fps=30.0, camera=camera)
        self._view = (camera, width, height)
        self._scene = None

        self.plant = LiftPlant(sc)
        s = sc.sim
        self.N = s.steps_per_control
        self.control_dt = self.N * s.dt
        self.n_steps = int(round(s.duration / s.dt))
        self.metadata = {**self.metadata, "render_fps": 1.0 / self.control_dt}
        g = sc.body.M_e * sc.body.g
        self._f_scale = (sc.teleop.beta * g, g)
        self.tau_max = sc.teleop.tau_max
        if action == "residual":  # an unknown name or a bad combination fails here, not at reset
            build(base_controller, sc, l_m=self.plant.l_m, l_s=self.plant.l_s, dt=self.control_dt, seed=0)

        big_dq, big_f = RANGE["dq_m"][1] / DQ_SCALE, RANGE["f_e"][1]
        high = np.array([1.0, big_dq, big_f / self._f_scale[0], 1.0, 1.0, big_dq, big_f / self._f_scale[1], 1.0,
                         1.0, 1.0])
        low = -high
        low[[3, 7, 8, 9]] = 0.0
        self.observation_space = spaces.Box(low, high, dtype=np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.controller = None
        self._done = True

    # ------------------------------------------------------------------ episode
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.seed_ = int(seed) if seed is not None else int(self.np_random.integers(2**31 - 1))
        p, sc = self.plant, self.scenario
        p.reset()
        if self.action == "residual":  # rebuilt: the channel's links draw from the episode's seed
            self.controller = build(self.base_controller, sc, l_m=p.l_m, l_s=p.l_s, dt=self.control_dt,
                                    seed=self.seed_)
            self.controller.reset()
        # the engines' loop (teleop_mj.engine.loop): noise of seed s, computation delay, checks, log row
        source = TORQUE_POLICY if self.controller is None else self.controller
        self._loop = Loop(sc, p, source, self.seed_, log_every=1 if self.record else 0, stops=False)
        self._j = 0
        self._done = False
        self._meas = self._loop.measure(0)
        return self._observation(), {"seed": self.seed_, "t": p.t, "status": "ok"}

    def step(self, action):
        if self._done:
            raise RuntimeError("the episode has ended (terminated or truncated): call reset() first")
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(2), -1.0, 1.0)
        if not np.isfinite(a).all():
            raise ValueError(f"action {action!r} is not finite")
        p, c, lim, loop = self.plant, self.controller, self.tau_max, self._loop
        if c is not None:
            base_m, base_s = c.step(self._meas)
            want_m = base_m + float(a[0]) * self.residual_scale
            want_s = base_s + float(a[1]) * self.residual_scale
            tau_m, tau_s = min(max(want_m, -lim), lim), min(max(want_s, -lim), lim)
            saturated = 1.0 if (c.saturated or tau_m != want_m or tau_s != want_s) else 0.0
        else:
            tau_m, tau_s = float(a[0]) * lim, float(a[1]) * lim
            saturated = 0.0
        with loop.running():  # state j checked, then the plant advances one control period
            loop.step(self._j, tau_m, tau_s, saturated)
        terminated = loop.status != "ok"
        truncated = not terminated and p.k >= self.n_steps
        self._done = terminated or truncated
        if not terminated:
            self._j += 1
            self._meas = loop.measure(self._j)
        reward, info = self._reward(tau_m, tau_s)
        info.update(seed=self.seed_, t=p.t, status=loop.status)
        if loop.message:
            info["message"] = loop.message
        return self._observation(), reward, terminated, truncated, info

    def _reward(self, tau_m: float, tau_s: float) -> tuple[float, dict]:
        p, sc = self.plant, self.scenario
        st = p.state
        (w_P, w_F, w_ctrl), (P0, F0) = self.weights, self.e_scales
        e_P = p.l_m * st.q_m - sc.teleop.alpha * p.l_s * st.q_s
        e_F = st.f_h + sc.teleop.beta * st.f_e
        lim = self.tau_max
        terms = {"reward_e_P": -w_P * (e_P / P0) ** 2, "reward_e_F": -w_F * (e_F / F0) ** 2,
                 "reward_ctrl": -w_ctrl * ((tau_m / lim) ** 2 + (tau_s / lim) ** 2)}
        terms = {k: _floor(float(v)) for k, v in terms.items()}
        info = {**terms, "e_P": float(e_P), "e_F": float(e_F), "tau_m": float(tau_m), "tau_s": float(tau_s)}
        return float(sum(terms.values())), info

    def _observation(self) -> np.ndarray:
        m, sc = self._meas, self.scenario
        op = sc.operator
        cycle = m.t / (2.0 * op.t_turn)
        phase = cycle - math.floor(cycle) if cycle < op.cycles else 1.0
        obs = np.array([m.q_m / Q_SCALE, m.dq_m / DQ_SCALE, m.f_h / self._f_scale[0], float(m.contact_h),
                        m.q_s / Q_SCALE, m.dq_s / DQ_SCALE, m.f_e / self._f_scale[1], float(m.contact_e),
                        min(m.t / sc.sim.duration, 1.0), phase])
        low, high = self.observation_space.low, self.observation_space.high
        if not ((obs >= low).all() and (obs <= high).all()):  # a diverged state (NaN fails too)
            obs = np.clip(np.nan_to_num(obs, nan=0.0), low, high)
        return obs

    # ------------------------------------------------------------------ outputs
    def result(self) -> Result:
        """The episode so far as a teleop_mj Result (needs record=True), e.g. for teleop_mj.metrics."""
        if not self.record:
            raise RuntimeError("result() needs LiftEnv(record=True): the environment keeps no log otherwise")
        rows, net = self._loop.rows()  # copied: the log goes on growing
        return self._loop.result(rows.copy(), None if net is None else net.copy(), wall_s=0.0,
                                 engine={"name": "gymnasium", "reason": "teleop_mj.envs.LiftEnv"})

    def render(self):
        """The rig now, (height, width, 3) uint8, through the videos' off-screen renderer and overlay."""
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode='rgb_array': nothing to render")
            return None
        from teleop_mj.outputs import video

        camera, width, height = self._view
        if self._scene is None:
            video.select_backend()
            self._scene = video.Scene(camera, width, height)
        p, st = self.plant, self.plant.state
        frame = np.zeros((height, width, 3), np.uint8)
        self._scene.render(p.data.qpos.copy(), frame)
        e_P = p.l_m * st.q_m - self.scenario.teleop.alpha * p.l_s * st.q_s
        now = {"t": np.array([p.t]), "f_h": np.array([st.f_h]), "f_e": np.array([st.f_e]), "e_P": np.array([e_P])}
        lines = video.overlay_lines(None, now, np.array([0]))
        video.Overlay(lines, width, height).draw(frame, lines[0])
        return frame

    def close(self) -> None:
        if self._scene is not None:
            self._scene.close()
            self._scene = None


def _scenario(spec, overrides: dict | None, control_dt: float | None) -> Scenario:
    """The scenario of a preset name, a .toml path or a Scenario, with overrides and the control period."""
    sc = spec if isinstance(spec, Scenario) else load(str(spec) if isinstance(spec, Path) else spec)
    overrides = dict(overrides or {})
    if control_dt is not None:
        if "sim.control_dt" in overrides or "sim.control_every" in overrides:
            raise ValueError("control_dt and overrides['sim.control_dt' or 'sim.control_every']: give one of them")
        overrides.update({"sim.control_dt": control_dt, "sim.control_every": 1})
    if all(not isinstance(v, str) for v in overrides.values()):
        return sc.replace(overrides)
    # any text value: all as --set text (str() of a float round-trips exactly)
    return sc.replace({k: v if isinstance(v, str) else str(v) for k, v in overrides.items()}, from_text=True)


def _check_weight(name: str, value, positive: bool) -> None:
    ok = (isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)
          and (value > 0 if positive else value >= 0))
    if not ok:
        raise ValueError(f"{name} = {value!r}: must be a finite number {'> 0' if positive else '>= 0'}")


def _floor(x: float) -> float:
    return x if x >= -REWARD_FLOOR else -REWARD_FLOOR  # NaN fails the comparison: floored too
