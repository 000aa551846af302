"""Independent reference model: eqs. (1)-(5) of the paper as a plain ODE, integrated with RK4.

No MuJoCo and nothing of teleop_mj.physics.plant: the lift robot is re-derived from the paper (as read in
MODEL_NOTES) with the paper's kinematics s_m = l_m q_m, s_s = l_s q_s. State

    x = (q_m, dq_m, s_h, ds_h, q_s, dq_s, s_e, ds_e)

    a_m(t) ddq_m = tau_m - tau_mext - f_h l_m - b_m - g_m                              (1)
    a_s(t) ddq_s = tau_s - tau_sext - f_e l_s - b_s - g_s                              (1)
    f_h = -max(K_h (s_h - s_m) + D_h (ds_h - ds_m), 0)   while s_h > s_m, else 0       (2)-(3)
    f_e = +max(K_e (s_s - s_e) + D_e (ds_s - ds_e), 0)   while s_s > s_e, else 0       (2)-(3)
    M_h dds_h = M_h dds_h^r + k_h (ds_h^r - ds_h) + b_h (s_h^r - s_h) + lambda_h f_h   (4)
    M_e dds_e = f_e - M_e g + N                                                        (5)

with the true plant terms of Sect. 4.1 (teleop_mj.params.Plant) and the floor force N >= 0.

Floor: a rigid unilateral constraint, s_e >= 0. While the body rests on the floor (s_e <= 0 and
ds_e <= 0) the floor supplies N = max(M_e g - f_e, 0): the body stays put until the slave pushes
with more than its weight, then it leaves with (f_e - M_e g) / M_e. When a step would carry a
falling body below the floor, the crossing is located (linear interpolation of s_e over the step),
the step is integrated up to it, the impact is perfectly plastic (ds_e -> 0, no bounce) and the
rest of the step goes on with the body on the floor. No stiffness or damping to choose, no stiff
mode limiting the step, and s_e = 0 exactly at rest. MuJoCo's floor differs: a soft constraint
(solref time constant body.floor_timeconst) that the body sinks ~5 um into at rest, rises out of as
the slave unloads it, and sinks ~0.7 mm into at the touch-down impact; the runs differ most there.

``simulate_reference`` runs it in the engines' loop (teleop_mj.engine.loop.Loop): the controller
(make_controller, the same objects as on the MuJoCo plant) reads a Measurement of state k every
``sim.steps_per_control`` steps and its torques are held until the next control step; each physics
step dt is one RK4 step (touch-down: two partial steps). The result is a teleop_mj.result.Result
with the same signals.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

from teleop_mj.control.controller import Controller, make_controller
from teleop_mj.engine.loop import Loop
from teleop_mj.measurement import Measurement
from teleop_mj.physics.operator import desired_path  # the operator's input, not plant physics
from teleop_mj.result import Result

L_M = L_S = 0.5  # m, distances from the shafts to the contact points (Sect. 4.1)


class Rig:
    """The reference model as the plant of teleop_mj.engine.loop.Loop (what the loop and Result.from_log ask
    of a plant): state k sensed as a Measurement, s_h, s_e, ds_e, s_h_ref, ``advance``; no MuJoCo warnings."""

    l_m = L_M
    l_s = L_S
    s_e0 = 0.0
    data = SimpleNamespace(warning=SimpleNamespace(number=np.zeros(1, dtype=int)))  # check_warnings: none

    def __init__(self, scenario):
        self.scenario, self.model = scenario, ReferenceModel(scenario)
        self.dt = scenario.sim.dt
        self.k, self.t = 0, 0.0
        self.x = (0.0,) * 8  # Sect. 4.1: everything at 0, at rest; both contacts just touching, body on the floor
        self.state = Measurement()
        self.sense()

    def sense(self) -> None:
        """State k into ``state`` (eqs. (2)-(3) for the forces) and the plant's other signals."""
        q_m, dq_m, s_h, ds_h, q_s, dq_s, s_e, ds_e = self.x
        st = self.state
        st.f_h, st.f_e, st.contact_h, st.contact_e = self.model.contact(self.x)
        st.t, st.q_m, st.dq_m, st.q_s, st.dq_s = self.t, q_m, dq_m, q_s, dq_s
        self.s_h, self.s_e, self.ds_e = s_h, s_e, ds_e
        self.s_h_ref = desired_path(self.scenario.operator, self.t)[0]

    def advance(self, tau_m: float, tau_s: float) -> None:
        """One physics step dt with the torques held (one RK4 step; a touch-down: two partial steps)."""
        self.x = self.model.step(self.t, self.x, self.dt, tau_m, tau_s)
        self.k += 1
        self.t = self.k * self.dt
        self.sense()

    @staticmethod
    def warnings() -> dict[str, int]:
        return {}


class ReferenceModel:
    """The ODE of eqs. (1)-(5) for one scenario; ``step`` advances x by dt with torques held."""

    def __init__(self, scenario, *, l_m: float = L_M, l_s: float = L_S):
        self.scenario = scenario
        self.l_m, self.l_s = l_m, l_s
        self.op = scenario.operator
        self.M_e, self.g = scenario.body.M_e, scenario.body.g

    # ------------------------------------------------------------------ eqs. (2)-(3)
    def contact(self, x) -> tuple[float, float, bool, bool]:
        """(f_h, f_e, contact_h, contact_e): eqs. (2)-(3) with s_m = l_m q_m, s_s = l_s q_s.

        A contact holds while the bodies overlap (s_h > s_m, s_s > s_e); its force is clipped to push
        only: f_h <= 0 (the master presses the hand down), f_e >= 0 (the slave presses the body up).
        """
        q_m, dq_m, s_h, ds_h, q_s, dq_s, s_e, ds_e = x
        c = self.scenario.contact
        s_m, s_s = self.l_m * q_m, self.l_s * q_s
        contact_h, contact_e = s_h > s_m, s_s > s_e
        f_h = min(c.D_h * (self.l_m * dq_m - ds_h) + c.K_h * (s_m - s_h), 0.0) if contact_h else 0.0
        f_e = max(c.D_e * (self.l_s * dq_s - ds_e) + c.K_e * (s_s - s_e), 0.0) if contact_e else 0.0
        return f_h, f_e, contact_h, contact_e

    # ------------------------------------------------------------------ eqs. (1), (4), (5)
    def rhs(self, t: float, x, tau_m: float, tau_s: float) -> tuple:
        """dx/dt at time t with motor torques (tau_m, tau_s)."""
        q_m, dq_m, s_h, ds_h, q_s, dq_s, s_e, ds_e = x
        p, n, op = self.scenario.plant, self.scenario.nominal, self.op
        f_h, f_e, _, _ = self.contact(x)
        # true plant of Sect. 4.1
        a_m = n.a_mn * (1.0 + p.da_m * math.cos(math.pi * t))
        a_s = n.a_sn * (1.0 + p.da_s * math.cos(math.pi * t))
        b_m = (n.b_mn_q * q_m + n.b_mn_dq * dq_m) * (1.0 + p.db_m * math.sin(math.pi * t))
        b_s = (n.b_sn_q * q_s + n.b_sn_dq * dq_s) * (1.0 + p.db_s * math.cos(2.0 * math.pi * t))
        g_m = n.g_mn * (1.0 + p.dg_m * math.sin(q_m))
        g_s = n.g_sn * (1.0 + p.dg_s * math.sin(q_s))
        tau_mext = tau_sext = p.tau_ext * math.sin(2.0 * math.pi * t)
        ddq_m = (tau_m - tau_mext - f_h * self.l_m - b_m - g_m) / a_m
        ddq_s = (tau_s - tau_sext - f_e * self.l_s - b_s - g_s) / a_s
        # operator, eq. (4), stable reading: the net operator term on the hand is lambda_h f_h
        s_r, ds_r, dds_r = desired_path(op, t)
        dds_h = dds_r + (op.k_h * (ds_r - ds_h) + op.b_h * (s_r - s_h) + op.lambda_h * f_h) / op.M_h
        # body, eq. (5), on the rigid floor
        net = f_e - self.M_e * self.g
        if s_e <= 0.0 and ds_e <= 0.0:  # resting on the floor: N = max(-net, 0) holds it
            net = max(net, 0.0)
        return dq_m, ddq_m, ds_h, dds_h, dq_s, ddq_s, ds_e, net / self.M_e

    def rk4(self, t: float, x, h: float, tau_m: float, tau_s: float) -> tuple:
        """One classical Runge-Kutta step of length h (torques held)."""
        f = self.rhs
        k1 = f(t, x, tau_m, tau_s)
        k2 = f(t + 0.5 * h, tuple(xi + 0.5 * h * ki for xi, ki in zip(x, k1)), tau_m, tau_s)
        k3 = f(t + 0.5 * h, tuple(xi + 0.5 * h * ki for xi, ki in zip(x, k2)), tau_m, tau_s)
        k4 = f(t + h, tuple(xi + h * ki for xi, ki in zip(x, k3)), tau_m, tau_s)
        h6 = h / 6.0
        return tuple(xi + h6 * (a + 2.0 * b + 2.0 * c + d) for xi, a, b, c, d in zip(x, k1, k2, k3, k4))

    def step(self, t: float, x, dt: float, tau_m: float, tau_s: float) -> tuple:
        """x at t + dt; a touch-down inside the step is located and made a plastic impact."""
        x1 = self.rk4(t, x, dt, tau_m, tau_s)
        if x1[6] >= 0.0:
            return x1
        s_e = max(x[6], 0.0)
        theta = s_e / (s_e - x1[6])  # fraction of the step at which s_e reaches the floor
        xc = self.rk4(t, x, theta * dt, tau_m, tau_s) if theta > 0.0 else x
        xc = xc[:6] + (0.0, 0.0)  # plastic impact on the rigid floor
        return self.rk4(t + theta * dt, xc, (1.0 - theta) * dt, tau_m, tau_s)


def simulate_reference(scenario, controller: Controller | str = "endob", *, seed: int = 0) -> Result:
    """Run ``scenario`` on the reference model with ``controller`` (an object or a method name).

    The engines' loop (teleop_mj.engine.loop.Loop: sampling, sensor noise of the seed, computation delay,
    range check, log layout), every control step logged; only the plant differs.
    ``scenario.plant.kinematics`` is ignored: the reference always has the paper's s = l q.
    """
    sim = scenario.sim
    if isinstance(controller, str):
        controller = make_controller(controller, scenario, l_m=L_M, l_s=L_S, dt=sim.steps_per_control * sim.dt)
    controller.reset()
    loop = Loop(scenario, Rig(scenario), controller, seed, log_every=1)
    wall = loop.run()
    return loop.result(*loop.rows(), wall_s=wall, engine={"name": "reference", "reason": "the ODE reference"})
