"""A compiled plugin: the paper's ENDOB + TSM law on low-pass-filtered force sensors.

    teleop-mj run --controller scripts/compiled_plugin_example.py:factory --no-video

The form of teleop_mj.control.plugins.CompiledLaw: a ``step(c, x, m)`` numba compiles into the compiled
engine (the same function runs on the Python engine, with the same bits). The law itself is teleop_mj's
(teleop_mj.laws.tsm.step with the ENDOBs of teleop_mj.laws.observer); what this variant adds is a first-order
low-pass filter on the two force sensors, y <- y + a (f - y) each control step, a = dt / (dt + tau_f),
tau_f = TAU_F (or the factory's ``tau_f``). With tau_f = 0 the filter is off (a = 1) and the run is the
built-in ``endob``'s, bit for bit (tests/test_compiled_plugin.py holds it so). At TAU_F = 0.5 ms it lifts
the body as endob does; at 2 ms the lift preset diverges near 7 s (the filter's lag in the force loop).

Copy this file and change ``step``: the state lives in the float array ``x`` (its layout below), the
constants in the tuple ``c`` (any nesting of namedtuples of numbers).
"""

from collections import namedtuple

import numpy as np

from teleop_mj.control.controller import make_controller
from teleop_mj.control.plugins import CompiledLaw
from teleop_mj.laws import jitable
from teleop_mj.laws import observer as obs
from teleop_mj.laws import tsm

TAU_F = 5e-4  # the force filter's time constant [s] (0: no filter, the paper's law)

W = obs.WIDTH
# x: the force loop's flag, the position and force observers' (z, eps), the filtered forces, the law's own
# e_F low-pass state (tsm.T_eF; off by default)
X_LOOP, X_P, X_F, X_FH, X_FE, X_EF_LP = 0, 1, 1 + 2 * W, 1 + 4 * W, 2 + 4 * W, 3 + 4 * W
N_X = 4 + 4 * W

Constants = namedtuple("Constants", ("law", "spec_P", "L_P", "spec_F", "L_F", "a"))


@jitable
def load(x, at):
    """An observer's state (z, eps) from x[at:at + 2 W]."""
    z = (x[at], x[at + 1], x[at + 2], x[at + 3], x[at + 4], x[at + 5], x[at + 6], x[at + 7])
    e = (x[at + 8], x[at + 9], x[at + 10], x[at + 11], x[at + 12], x[at + 13], x[at + 14], x[at + 15])
    return z, e


@jitable
def store(x, at, state):
    for i in range(W):
        x[at + i] = state[0][i]
        x[at + W + i] = state[1][i]


@jitable
def step(c, x, m):
    if c.a == 1.0:  # no filter: the sensors as they read
        f_h, f_e = m.f_h, m.f_e
    else:
        f_h = x[X_FH] + c.a * (m.f_h - x[X_FH])
        f_e = x[X_FE] + c.a * (m.f_e - x[X_FE])
    x[X_FH], x[X_FE] = f_h, f_e
    (tau_m, tau_s, u_P, u_F, d_P_hat, d_F_hat, sat, force_loop, _, _, _, _, state_P, state_F, _, _,
     e_F_lp) = tsm.step(c.law, c.spec_P, c.L_P, load(x, X_P), c.spec_F, c.L_F, load(x, X_F), x[X_LOOP] != 0.0,
                        x[X_EF_LP], m.q_m, m.dq_m, m.q_s, m.dq_s, f_h, f_e, m.contact_h, m.contact_e, False)
    store(x, X_P, state_P)
    store(x, X_F, state_F)
    x[X_LOOP] = 1.0 if force_loop else 0.0
    x[X_EF_LP] = e_F_lp
    return tau_m, tau_s, u_P, u_F, d_P_hat, d_F_hat, sat


def factory(scenario, *, l_m, l_s, dt, tau_f=None):
    """The paper's endob for this scenario (its constants and observers' gains), its forces filtered."""
    paper = make_controller("endob", scenario, l_m=l_m, l_s=l_s, dt=dt)
    o_P, o_F = paper.observer_P, paper.observer_F
    tau_f = TAU_F if tau_f is None else tau_f
    c = Constants(paper.constants, o_P.spec, o_P.L_w, o_F.spec, o_F.L_w, dt / (dt + tau_f))
    x = np.zeros(N_X)
    for at, o in ((X_P, o_P), (X_F, o_F)):
        z, e = obs.reset(o.spec, o.L_w, 0.0)
        x[at:at + W], x[at + W:at + 2 * W] = z, e
    return CompiledLaw(step, c, x, name="endob-filtered")
