"""scripts/my_controller.py's position-force law in compiled site halves (teleop_mj.control.plugins.CompiledHalf).

    teleop-mj run --controller scripts/compiled_halves_example.py:factory --set channel.delay=0.01 --no-video

Each half is a ``send(c, x, local)`` and a ``step(c, x, local, remote, got)`` that numba compiles into the
compiled engine, where they run over the scenario's channel; on the Python engine the same functions run
as Python, with the same bits, and with the same bits as scripts/my_controller.py (its arithmetic, in the
same order: tests/test_compiled_plugin.py holds all three equal).
"""

from collections import namedtuple

import numpy as np

from teleop_mj.control.plugins import CompiledHalf
from teleop_mj.laws import jitable

K_P, K_D = 2.0e4, 1.8e3  # the slave's PD in tip coordinates [N/m], [N s/m]

Master = namedtuple("Master", ("b_q", "b_dq", "g", "beta", "l", "tau_max"))
Slave = namedtuple("Slave", ("b_q", "b_dq", "g", "alpha", "l", "l_m", "K_P", "K_D", "tau_max"))


@jitable
def clip(tau, limit):
    """(tau within +-limit, saturated)."""
    return max(-limit, min(limit, tau)), abs(tau) > limit


@jitable
def send_master(c, x, local):
    return local.q, local.dq


@jitable
def step_master(c, x, local, remote, got):
    """Cancel the lever's nominal b and g, display the body's force scaled by beta (0 before the first packet)."""
    tau = c.b_q * local.q + c.b_dq * local.dq + c.g - c.beta * remote[0] * c.l
    return clip(tau, c.tau_max)


@jitable
def send_slave(c, x, local):
    return (local.f,)


@jitable
def step_slave(c, x, local, remote, got):
    """PD-track the master's tip scaled by 1 / alpha, cancel the body's measured push and the nominal b, g."""
    q_m, dq_m = remote
    push = c.K_P * (c.l_m * q_m / c.alpha - c.l * local.q) + c.K_D * (c.l_m * dq_m / c.alpha - c.l * local.dq)
    tau = c.b_q * local.q + c.b_dq * local.dq + c.g + (local.f + push) * c.l
    return clip(tau, c.tau_max)


def factory(scenario, *, l_m, l_s, dt):
    n, tp = scenario.nominal, scenario.teleop
    master = Master(n.b_mn_q, n.b_mn_dq, n.g_mn, tp.beta, l_m, tp.tau_max)
    slave = Slave(n.b_sn_q, n.b_sn_dq, n.g_sn, tp.alpha, l_s, l_m, K_P, K_D, tp.tau_max)
    return (CompiledHalf("master", send_master, step_master, master, np.zeros(0), ("q_m", "dq_m"), name="pf-halves"),
            CompiledHalf("slave", send_slave, step_slave, slave, np.zeros(0), ("f_e",), name="pf-halves"))
