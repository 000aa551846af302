"""The paper's controller in the compiled form (teleop_mj.control.form): the centralised law, a site's half
(``PaperSite``) and a causal split's half (``AppliedSite``), each a block the compiled engine compiles on its
own and calls through its address.

No equation lives here: a step is teleop_mj.laws.tsm.step (and, deferred, tsm.observe) on the block's
constants and state; what is wiring is written once here and called by the Python classes too:

* ``site_saturated``: a site applies only its own row of the torque map, so it saturated where the torque it
  applies was clipped (PaperSite, paper_step);
* ``applied_correction``: the causal split's deferred observer update corrects the torques of the step it
  pairs with by the other site's applied torque as received (AppliedSite, applied_step).

Constants: ``Paper`` (the law's Law, both observers' Spec and gains, the side: 1.0 master, 0.0 slave; 1.0
for the centralised law). State ``x``: the layout X_* below (the law's force-loop flag and e_F low-pass, both
observers' (z, eps), a deferred step's inputs, and a split site's own previous torque).
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np

from teleop_mj.control.arrays import block, store
from teleop_mj.control.form import CompiledHalf, CompiledLaw
from teleop_mj.laws import jitable
from teleop_mj.laws import observer as observer_law
from teleop_mj.laws import tsm as tsm_law

W = observer_law.WIDTH
Paper = namedtuple("Paper", ("law", "spec_P", "L_P", "spec_F", "L_F", "master"))
# the state: force loop on, e_F low-pass, the position and force observers' (z, eps), the deferred step's
# observer inputs v_P, v_F at its (q_m, q_s) with its computed torques, a split site's own previous torque and
# whether it has stepped
X_FORCE_LOOP, X_E_F_LP, X_P, X_F = 0, 1, 2, 2 + 2 * W
X_V_P, X_V_F, X_Q_M, X_Q_S, X_TAU_M, X_TAU_S, X_TAU, X_STEPPED = range(2 + 4 * W, 10 + 4 * W)
X_SIZE = 10 + 4 * W


def constants(law, master: bool = True) -> Paper:
    """A BilateralTSM's constants (teleop_mj.control.controller) in the block's form."""
    obs = [(o.spec, o.L_w) if o is not None else (observer_law.NONE, observer_law.ZERO)
           for o in (law.observer_P, law.observer_F)]
    return Paper(law.constants, obs[0][0], tuple(obs[0][1]), obs[1][0], tuple(obs[1][1]), 1.0 if master else 0.0)


def state(law) -> np.ndarray:
    """The state after reset: each observer restarted at 0 (teleop_mj.laws.observer.reset), the rest 0."""
    x = np.zeros(X_SIZE)
    for obs, at in ((law.observer_P, X_P), (law.observer_F, X_F)):
        if obs is not None:
            z, e = observer_law.reset(obs.spec, obs.L_w, 0.0)
            x[at:at + 2 * W] = (*z, *e)
    return x


def central(law) -> CompiledLaw:
    """The centralised law (endob, ndob, baseline on a wire) as a CompiledLaw."""
    return CompiledLaw(central_step, constants(law), state(law), name=law.name)


def half(site, applied: bool) -> CompiledHalf:
    """A PaperSite (applied: an AppliedSite) as a CompiledHalf."""
    send, step = (applied_send, applied_step) if applied else (paper_send, paper_step)
    return CompiledHalf(site.side, send, step, constants(site.law, site.side == "master"), state(site.law),
                        tuple(site.PAYLOAD), name=site.law.name)


# ------------------------------------------------------------------ the wiring both engines call
@jitable
def site_saturated(law_saturated, tau, tau_max):
    """A site's step saturated: its law clipped a torque and the one this site applies is at the limit."""
    return law_saturated and abs(tau) >= tau_max


@jitable
def applied_correction(master, tau_rx, tau_m, tau_s):
    """(dtau_m, dtau_s) of a causal split's deferred update: the other site's applied torque tau_rx (as received)
    less this site's idea of it (tau_m, tau_s: the torques it computed at the step it pairs with)."""
    if master:
        return 0.0, tau_rx - tau_s
    return tau_rx - tau_m, 0.0


# ------------------------------------------------------------------ the blocks
@jitable
def law_step(c, x, q_m, dq_m, q_s, dq_s, f_h, f_e, contact_h, contact_e, defer):
    """teleop_mj.laws.tsm.step on the state x: (tau_m, tau_s, u_P, u_F, d_P_hat, d_F_hat, saturated)."""
    state_P = (block(x, X_P, W), block(x, X_P + W, W))
    state_F = (block(x, X_F, W), block(x, X_F + W, W))
    (tau_m, tau_s, u_P, u_F, d_P_hat, d_F_hat, sat, force_loop, _, _, _, _, state_P, state_F, v_P, v_F,
     e_F_lp) = tsm_law.step(c.law, c.spec_P, c.L_P, state_P, c.spec_F, c.L_F, state_F, x[X_FORCE_LOOP] != 0.0,
                            x[X_E_F_LP], q_m, dq_m, q_s, dq_s, f_h, f_e, contact_h, contact_e, defer)
    store(x, X_P, state_P[0])
    store(x, X_P + W, state_P[1])
    store(x, X_F, state_F[0])
    store(x, X_F + W, state_F[1])
    x[X_FORCE_LOOP] = 1.0 if force_loop else 0.0
    x[X_E_F_LP] = e_F_lp
    if defer:
        x[X_V_P], x[X_V_F], x[X_Q_M], x[X_Q_S], x[X_TAU_M], x[X_TAU_S] = v_P, v_F, q_m, q_s, tau_m, tau_s
    return tau_m, tau_s, u_P, u_F, d_P_hat, d_F_hat, sat


@jitable
def law_observe(c, x, dtau_m, dtau_s):
    """teleop_mj.laws.tsm.observe: the update law_step(defer=True) left, its torques corrected by dtau."""
    state_P, state_F = tsm_law.observe(
        c.law, c.spec_P, c.L_P, (block(x, X_P, W), block(x, X_P + W, W)), c.spec_F, c.L_F,
        (block(x, X_F, W), block(x, X_F + W, W)), x[X_FORCE_LOOP] != 0.0, x[X_V_P], x[X_V_F], dtau_m, dtau_s,
        x[X_Q_M], x[X_Q_S])
    store(x, X_P, state_P[0])
    store(x, X_P + W, state_P[1])
    store(x, X_F, state_F[0])
    store(x, X_F + W, state_F[1])


def central_step(c, x, m):
    """The centralised law: one step on the Reading m (the seven OUTPUTS)."""
    return law_step(c, x, m.q_m, m.dq_m, m.q_s, m.dq_s, m.f_h, m.f_e, m.contact_h, m.contact_e, False)


@jitable
def site_step(c, x, local, remote, got, defer):
    """A site's half of the law: the whole law on its local reading and the other site's as received (at rest
    before the first), its own row applied: (tau, saturated, u_P, u_F, d_P_hat, d_F_hat)."""
    q, dq, f, contact = (remote[0], remote[1], remote[2], remote[3]) if got else (0.0, 0.0, 0.0, 0.0)
    master = c.master != 0.0
    if master:
        a = (local.q, local.dq, local.f, local.contact)
        b = (q, dq, f, contact > 0.5)
    else:
        a = (q, dq, f, contact > 0.5)
        b = (local.q, local.dq, local.f, local.contact)
    tau_m, tau_s, u_P, u_F, d_P_hat, d_F_hat, sat = law_step(c, x, a[0], a[1], b[0], b[1], a[2], b[2], a[3], b[3],
                                                             defer)
    tau = tau_m if master else tau_s
    return tau, site_saturated(sat, tau, c.law.tau_max), u_P, u_F, d_P_hat, d_F_hat


def paper_send(c, x, local):
    return local.q, local.dq, local.f, 1.0 if local.contact else 0.0


def paper_step(c, x, local, remote, got):
    return site_step(c, x, local, remote, got, False)


def applied_send(c, x, local):
    return local.q, local.dq, local.f, 1.0 if local.contact else 0.0, x[X_TAU]


def applied_step(c, x, local, remote, got):
    """AppliedSite: first the deferred update of the previous step, with the other site's applied torque."""
    if x[X_STEPPED] != 0.0:
        dtau_m, dtau_s = applied_correction(c.master != 0.0, remote[4] if got else 0.0, x[X_TAU_M], x[X_TAU_S])
        law_observe(c, x, dtau_m, dtau_s)
    r = site_step(c, x, local, remote, got, True)
    x[X_TAU] = r[0]
    x[X_STEPPED] = 1.0
    return r
