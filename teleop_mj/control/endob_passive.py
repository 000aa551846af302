"""``endob-passive``: the causal split ``endob-applied`` inside a passivity layer at the physical ports
(teleop_mj.laws.passive_layer; docs/passivity_layer.md).

Each site is an AppliedSite half of the paper's method (teleop_mj.control.tsm_blocks: the law, its deferred
observer update with the other site's applied torque) with a port around it:

* send: the port's observer counts this sample's power (the hand's at the master, the body's scaled at the
  slave), then the packet: the AppliedSite's payload and this port's E_in;
* step: the deferred observer update, now fed this site's applied torque too (the law's plus the layer's
  damping: the observers see only torques really applied), the law's step, then the port's controller with the
  other site's E_in as received; the torque applied and sent is the law's plus the damping.

With the controller off (``act`` False) the torques are endob-applied's, bit for bit.

Constants: ``Site`` (the law's tsm_blocks.Paper, the port's passive_layer.Port). State ``x``: the law's
(tsm_blocks.X_SIZE floats), then the port's State. Log: E_in, E_out, damping, capped, E_pc, then W
(TwoSites' E_net = W_m + W_s).
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np

from teleop_mj.control import tsm_blocks as tb
from teleop_mj.control.arrays import block, store
from teleop_mj.control.controller import make_controller
from teleop_mj.control.form import CompiledHalf
from teleop_mj.control.registry import two_sites
from teleop_mj.laws import passive_layer as layer

Site = namedtuple("Site", ("paper", "port"))
N = len(layer.State._fields)
AT = tb.X_SIZE  # the port's state after the law's
E_IN_AT = 5  # the other site's E_in in its payload (after q, dq, f, contact, tau)


def send(c, x, local):
    s = layer.observe(c.port, layer.State(*block(x, AT, N)), local.q, local.dq, local.f)
    store(x, AT, s)
    return local.q, local.dq, local.f, 1.0 if local.contact else 0.0, x[tb.X_TAU], s.E_in


def step(c, x, local, remote, got):
    master = c.paper.master != 0.0
    if x[tb.X_STEPPED] != 0.0:
        dtau_m, dtau_s = tb.applied_correction(master, remote[4] if got else 0.0, x[tb.X_TAU_M], x[tb.X_TAU_S])
        if master:  # this site's own row: the layer's damping came on top of the law's torque
            dtau_m = dtau_m + (x[tb.X_TAU] - x[tb.X_TAU_M])
        else:
            dtau_s = dtau_s + (x[tb.X_TAU] - x[tb.X_TAU_S])
        tb.law_observe(c.paper, x, dtau_m, dtau_s)
    tau, sat, u_P, u_F, d_P_hat, d_F_hat = tb.site_step(c.paper, x, local, remote, got, True)
    E_in_there = remote[E_IN_AT] if got else 0.0
    tau_pc, s = layer.control(c.port, layer.State(*block(x, AT, N)), E_in_there, local.dq, tau)
    store(x, AT, s)
    tau = tau + tau_pc
    x[tb.X_TAU] = tau
    x[tb.X_STEPPED] = 1.0
    return tau, sat, u_P, u_F, d_P_hat, d_F_hat


def log(c, x):
    """E_in, E_out, damping, capped, E_pc, W."""
    s = layer.State(*block(x, AT, N))
    return s.E_in, s.E_out, s.damping, s.capped, s.E_pc, s.W


def port(scenario, side: str, *, l: float, dt: float, act: bool) -> layer.Port:
    """The port's constants: passivity.a_max caps the damping at a_max a_n / T (0: only the motor's headroom)."""
    tp, n, ps = scenario.teleop, scenario.nominal, scenario.passivity
    a_n = n.a_mn if side == "master" else n.a_sn
    return layer.Port(dt, l, 1.0 if side == "master" else tp.alpha * tp.beta,
                      0.0 if scenario.plant.kinematics == "ideal" else 1.0,
                      ps.a_max * a_n / dt if ps.a_max > 0 else float("inf"), tp.tau_max, 1.0 if act else 0.0)


def half(scenario, side: str, *, l_m: float, l_s: float, dt: float, act: bool = True) -> CompiledHalf:
    law = make_controller("endob", scenario, l_m=l_m, l_s=l_s, dt=dt, defer=True)
    x = np.concatenate((tb.state(law), np.zeros(N)))
    x_ = "_m" if side == "master" else "_s"
    payload = (("q_m", "dq_m", "f_h", "contact_h", "tau_m") if side == "master" else
               ("q_s", "dq_s", "f_e", "contact_e", "tau_s")) + (f"E_in{x_}",)
    c = Site(tb.constants(law, side == "master"),
             port(scenario, side, l=l_m if side == "master" else l_s, dt=dt, act=act))
    return CompiledHalf(side, send, step, c, x, payload, name="endob_passive", log=log,
                        log_names=tuple(f"{n}{x_}" for n in ("E_in", "E_out", "damping", "capped", "E_pc")),
                        energy=True)


def build(scenario, *, l_m, l_s, dt, seed, act: bool = True):
    """endob-applied's two halves, each in its port (``act`` False: the observers alone)."""
    if scenario.passivity.tdpa:
        raise ValueError("passivity.tdpa = true with controller 'endob-passive': its layer is its passivity"
                         " controller (at the physical ports, not the channel's); set passivity.tdpa = false")
    return two_sites(*(half(scenario, side, l_m=l_m, l_s=l_s, dt=dt, act=act) for side in ("master", "slave")),
                     scenario, name="endob-passive", dt=dt, seed=seed)


def observers(scenario, *, l_m, l_s, dt):
    """The layer's observers without its controller, as a plugin factory (--controller
    teleop_mj.control.endob_passive:observers): endob-applied's torques with the ports' energies logged."""
    return tuple(half(scenario, side, l_m=l_m, l_s=l_s, dt=dt, act=False) for side in ("master", "slave"))
