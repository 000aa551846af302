"""The pieces of every stepping loop (teleop_mj.engine.loop.Loop runs them: the Python engine, the compiled
engine's Python side, the Gymnasium environment): the sensor noise and the Measurement it makes, the
computation delay, the log row, the rig's range check and its messages, MuJoCo's warnings, the Result.

The laws among them (the noise added to a reading, the delay's ring, the range) are teleop_mj.laws.rig's,
which the compiled kernels (teleop_mj.engine.kernels) call too.
"""

from __future__ import annotations

import numpy as np

from teleop_mj.control import diagram
from teleop_mj.laws.operator import path_end
from teleop_mj.laws.rig import BOUNDS, compute_delay, in_range, measured
from teleop_mj.measurement import Measurement
from teleop_mj.physics.plant import RANGE
from teleop_mj.result import LOG_COLUMNS, LogStream, Result

NOISE_BLOCK = 4096  # control steps of sensor noise drawn at a time (memory stays flat on long runs)
WARNING_CHECK = 100  # physics steps between looks at MuJoCo's warning counters


class Sensors:
    """The scenario's sensor noise (sensors.q_noise, dq_noise, f_noise) from the run's seed, drawn NOISE_BLOCK
    control steps at a time, and the Measurement of the plant's state it makes (the state itself when there
    is no noise: the controller then reads the plant's sensors)."""

    def __init__(self, scenario, seed: int, state: Measurement | None = None):
        sn = scenario.sensors
        self.sigma = [sn.q_noise, sn.dq_noise, sn.q_noise, sn.dq_noise, sn.f_noise, sn.f_noise]
        self.noisy = any(self.sigma)
        self.rng = np.random.default_rng(seed)
        self.state = state
        self.meas = Measurement() if self.noisy else state
        self._noise: list = []

    def block(self) -> np.ndarray:
        """The next NOISE_BLOCK control steps' draws, (NOISE_BLOCK, 6): q_m, dq_m, q_s, dq_s, f_h, f_e."""
        return self.rng.standard_normal((NOISE_BLOCK, 6)) * self.sigma

    def measure(self, j: int) -> Measurement:
        """The Measurement of control step j (steps in order from 0): the plant's sensors plus draw j."""
        if self.noisy:
            if j % NOISE_BLOCK == 0:
                self._noise = self.block().tolist()
            st, m = self.state, self.meas
            m.t, m.contact_h, m.contact_e = st.t, st.contact_h, st.contact_e
            m.q_m, m.dq_m, m.q_s, m.dq_s, m.f_h, m.f_e = measured(st.q_m, st.dq_m, st.q_s, st.dq_s, st.f_h, st.f_e,
                                                                  self._noise[j % NOISE_BLOCK], 0)
        return self.meas


def log_row(st: Measurement, plant, u_P: float, u_F: float, tau_m: float, tau_s: float, d_P_hat: float,
            d_F_hat: float, saturated: float, tau_m_applied: float, tau_s_applied: float) -> tuple:
    """The logged row of control step j (teleop_mj.result.LOG_COLUMNS): the true state k = j N, what the
    controller computed from its Measurement, and the torques the motors apply (ComputeDelay)."""
    return (st.t, plant.s_h, plant.s_h_ref, st.q_m, st.dq_m, st.q_s, st.dq_s, plant.s_e, plant.ds_e, st.f_h, st.f_e,
            u_P, u_F, tau_m, tau_s, d_P_hat, d_F_hat, st.contact_h, st.contact_e, saturated, tau_m_applied,
            tau_s_applied)


class ComputeDelay:
    """sim.compute_delay: the torques computed at control step j reach the motors at step j + D; until the
    first arrives the motors apply 0. D = 0 (the paper's loop) hands the same floats through.

    Every controller is delayed the same way, here in the loop and not in the controller: the controller
    (its observers included) still believes its torque acts at once, which is the effect studied."""

    def __init__(self, steps: int):
        self.D = steps
        self.ring = [0.0] * (2 * steps)  # teleop_mj.laws.rig.compute_delay's pairs
        self.j = 0

    def apply(self, tau_m: float, tau_s: float) -> tuple[float, float]:
        """The torques the motors apply at this control step, given those just computed (one call a step)."""
        if not self.D:
            return tau_m, tau_s
        out = compute_delay(self.ring, 0, self.D, self.j, tau_m, tau_s)
        self.j += 1
        return out


def next_row(st: Measurement) -> tuple:
    """What closes a decimated row (teleop_mj.result.NEXT_COLUMNS): the next control step's state."""
    return (st.dq_m, st.dq_s, st.f_h, st.f_e, st.q_m, st.q_s)


def check_warnings(plant) -> None:
    """Raise Diverged if MuJoCo warned (it reset or clamped its state)."""
    if plant.data.warning.number.any():
        name, count = next(iter(plant.warnings().items()))
        raise Diverged(plant.t, f"MuJoCo warning {name}", count,
                       "(MuJoCo reset or clamped its state: the simulation blew up; try a smaller sim.dt, --dt)")


class Diverged(Exception):
    def __init__(self, t: float, signal: str, value: float, cause: str):
        super().__init__(f"diverged at t = {t:.4f} s: {signal} = {value:.6g} {cause}")
        self.t, self.signal, self.value = t, signal, value


# a state inside the range (each signal mid-way between its bounds), in in_range's order
_MID = tuple((lo + hi) / 2 for lo, hi in BOUNDS.values())


def check_state(st: Measurement, plant, tau_m: float, tau_s: float, channel: str = "") -> None:
    """Raise Diverged naming the first signal that is non-finite or outside the rig's range.

    ``plant`` needs s_h, s_e and scenario (a LiftPlant, or the compiled engine's view of one)."""
    signals = (st.q_m, st.q_s, plant.s_h, plant.s_e, st.dq_m, st.dq_s, st.f_h, st.f_e, tau_m, tau_s)
    if in_range(*signals):
        return
    for i, (name, value) in enumerate(zip(BOUNDS, signals)):  # the first signal the law refuses on its own
        if not in_range(*_MID[:i], value, *_MID[i + 1:]):
            lo, hi, unit, cause = RANGE[name]
            if value != value or value in (float("inf"), float("-inf")):
                cause = ("is not finite: a numerical blow-up; the step is likely too coarse for the contact"
                         " stiffness (try a smaller --dt) or the gains are unstable")
            else:
                cause = f"{unit} is outside the rig's range [{lo:g}, {hi:g}]: {cause}"
            raise Diverged(st.t, name, value, cause + operator_hint(plant.scenario.operator, st) + channel)


def operator_hint(op, st: Measurement) -> str:
    """What the operator had to do with a runaway: its path had ended, or its hand is off the master.
    A hand in contact during the path is not blamed (a lost body contact is ContactLost's message)."""
    why = "nothing holds the levers, whose b = b_q q terms are a negative stiffness, so they drift away"
    end = path_end(op)
    if st.t >= end:
        return (f"; the operator's path ended at t = {end:g} s: its hand no longer holds the master (it is"
                f" {'pressed down by' if st.contact_h else 'off'} it), and {why} (give the operator more"
                f" operator.cycles, or a shorter duration)")
    if not st.contact_h:
        return f"; the operator's hand is off the master while its path still runs: {why}"
    return ""


def channel_hint(scenario) -> str:
    """The channel's part of a divergence message: "" on a wire."""
    ch = scenario.channel
    if ch.is_wire:
        return ""
    return (f"; the network channel is the likely cause (delay {ch.delay:g} s / {ch.back:g} s back, jitter"
            f" {ch.jitter:g} s, loss {ch.loss:g}, {ch.rate_hz or 'control-rate'} Hz packets): the sites act on stale"
            " data; shorten channel.delay, or use an architecture that stays passive (wave, or passivity.tdpa = true)")


def run_result(rows: np.ndarray, net: np.ndarray | None, *, scenario, controller, plant, wall_s: float, seed: int,
               status: str, message: str, stop_signal: str, totals: tuple[float, float, float] | None,
               engine: dict) -> Result:
    """The Result of a run from its log (rows, LOG_COLUMNS [+ NEXT_COLUMNS], or the LogStream it went to) and, for
    two sites, the network's
    rows (controller.NETWORK_COLUMNS) with the channel's statistics. ``totals``: (sum |d tau_m|, sum |d tau_s|,
    saturated steps) over every control step, for a decimated log (None when every step is logged)."""
    ending = dict(scenario=scenario, controller=controller.name, plant=plant, wall_s=wall_s, steps=plant.k, seed=seed,
                  status=status, message=message, stop_signal=stop_signal)
    if isinstance(rows, LogStream):  # the log went to the stream's file: the Result reads it there
        result, row0 = Result.from_stream(rows, **ending), rows.first
        if rows.net_columns:
            result.channel = controller.channel_stats()
    else:
        result, row0 = Result.from_log(rows, **ending), rows[0] if len(rows) else None
    if net is not None:
        net = net[: len(rows)]
        result.add_network({name: net[:, i].copy() for i, name in enumerate(controller.NETWORK_COLUMNS)},
                           controller.channel_stats())
    if totals is not None and row0 is not None:  # none logged: metrics has no statistics to give either
        N = scenario.sim.steps_per_control
        n_ctrl = max(1, (plant.k + N - 1) // N)
        # the first step's |tau - 0| is not a variation: drop it as the undecimated sum does
        first = abs(row0[LOG_COLUMNS.index("tau_m")]), abs(row0[LOG_COLUMNS.index("tau_s")])
        result.loop_stats = {"tau_m_total_variation": totals[0] - first[0],
                             "tau_s_total_variation": totals[1] - first[1], "saturated_fraction": totals[2] / n_ctrl}
    result.engine = engine
    result.diagram = diagram.build(controller).to_dict()  # the run's wiring as data (summary.json's "diagram")
    return result
