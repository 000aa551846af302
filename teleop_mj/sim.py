"""The simulation loop: plant and controller, one control step at a time, into a Result.

Per physics step: the plant senses state k; every ``control_every`` steps the controller reads a
Measurement (with the scenario's sensor noise, from the run's seed) and sets the torques, and one
row is logged; the plant integrates to k + 1 with the torques held.
"""

from __future__ import annotations

import time
from array import array
from typing import Callable

import numpy as np

from teleop_mj.controller import Controller, Measurement
from teleop_mj.plant import LiftPlant
from teleop_mj.result import LOG_COLUMNS, Result


def simulate(scenario, controller: Controller | str, *, seed: int = 0,
             progress: Callable[[float], None] | None = None, plant: LiftPlant | None = None) -> Result:
    """Run ``scenario`` for scenario.sim.duration with ``controller`` (an object or a method name)."""
    from teleop_mj.controller import make_controller

    plant = plant or LiftPlant(scenario)
    sim = scenario.sim
    n_steps = int(round(sim.duration / sim.dt))
    N = sim.control_every
    if isinstance(controller, str):
        controller = make_controller(controller, scenario, l_m=plant.l_m, l_s=plant.l_s, dt=N * sim.dt)
    controller.reset()
    rng = np.random.default_rng(seed)
    sn = scenario.sensors
    noisy = sn.q_noise > 0 or sn.dq_noise > 0 or sn.f_noise > 0
    if noisy:
        n_ctrl = (n_steps + N - 1) // N
        noise = (rng.standard_normal((n_ctrl, 6)) * [sn.q_noise, sn.dq_noise, sn.q_noise, sn.dq_noise,
                                                     sn.f_noise, sn.f_noise]).tolist()

    meas = Measurement() if noisy else plant.state  # noise-free: the controller reads the plant's sensors
    log = array("d")
    extend = log.extend
    tick = max(1, n_steps // 100)
    tau_m = tau_s = 0.0
    p, c, st = plant, controller, plant.state
    wall0 = time.perf_counter()
    for k in range(n_steps):
        if k % N == 0:
            if noisy:
                w = noise[k // N]
                meas.t, meas.contact_h, meas.contact_e = st.t, st.contact_h, st.contact_e
                meas.q_m, meas.dq_m, meas.q_s, meas.dq_s = st.q_m + w[0], st.dq_m + w[1], st.q_s + w[2], st.dq_s + w[3]
                meas.f_h, meas.f_e = st.f_h + w[4], st.f_e + w[5]
            tau_m, tau_s = c.step(meas)
            extend((st.t, p.s_h, p.s_h_ref, st.q_m, st.dq_m, st.q_s, st.dq_s, p.s_e, p.ds_e, st.f_h, st.f_e,
                    c.u_P, c.u_F, tau_m, tau_s, c.d_P_hat, c.d_F_hat, st.contact_h, st.contact_e, c.saturated))
        p.advance(tau_m, tau_s)
        if progress is not None and k % tick == 0:
            progress(k / n_steps)
    wall = time.perf_counter() - wall0
    if progress is not None:
        progress(1.0)
    rows = np.frombuffer(log, dtype=np.float64).reshape(-1, len(LOG_COLUMNS))
    return Result.from_log(rows, scenario=scenario, controller=controller.name, plant=plant, wall_s=wall,
                           steps=n_steps, seed=seed)
