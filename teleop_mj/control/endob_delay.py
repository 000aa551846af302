"""endob-delay: the paper's ENDOB + TSM split into one servo per site, each on its delayed error.

The slave site makes alpha s_s track the master's tip as received, r = s_m(t - T_fwd) (its rate from the
received dq_m); the master site makes f_h track -beta f_e(t - T_bwd), the slave's force as received. Each
site runs the paper's TSM and ENDOB on its own lever's nominal model and feeds its observer only its own
applied torque (teleop_mj.laws.delay has the equations; docs/endob_delay.md the derivation and the
results). With ``ff`` the slave also feeds forward the master's nominal tip acceleration of the step
before the one it tracks, as received (the master computes it from the torque it applied).

Packets: master -> slave (q_m, dq_m, a_m) with a_m that nominal acceleration; slave -> master (f_e,
contact_e). Before the first packet a site takes the other at rest (r = 0, no slave contact).
Only the paper's kinematics s = l q (nominal.kinematics = "linear").

Variants, as plugin factories (--controller teleop_mj.control.endob_delay:NAME): ``damped`` and
``band_damped`` add a damper at the master's tip, which holds the loop from 2.7 ms one way on, where the
loop with both delayed errors at 0 is unstable; ``without_ff`` drops the feed-forward.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

from teleop_mj.control.arrays import block, store
from teleop_mj.control.controller import make_controller
from teleop_mj.control.form import CompiledHalf
from teleop_mj.control.registry import two_sites
from teleop_mj.laws import delay as delay_law
from teleop_mj.laws import jitable
from teleop_mj.laws import observer as observer_law

W = observer_law.WIDTH
# the paper's law constants (teleop_mj.laws.tsm.Law), the site's observer (spec, gains), the acceleration
# feed-forward on (1.0) or off, the master's tip damper (teleop_mj.laws.delay.Damper; B = 0: none)
Site = namedtuple("Site", ("law", "spec", "L", "ff", "damper"))
# the state: the observer's (z, eps); the force loop on (master); the latest step's logged values; the
# nominal tip acceleration of the master's latest step, its damper's band-pass state (master)
X_OBS, X_LOOP, X_E, X_U, X_D, X_A, X_Z = 0, 2 * W, 2 * W + 1, 2 * W + 2, 2 * W + 3, 2 * W + 4, 2 * W + 5
X_SIZE = 2 * W + 9  # the damper's band-passes: 4 floats at X_Z
FF = True  # the default: the slave feeds the received acceleration forward
B_DAMPED = 100.0  # N s/m: the damped variant's plain tip damper (docs/endob_delay.md)
BAND = (100.0, 1, 8.0, 0.5)  # the band-passed variant's damper: B [N s/m], sections, centre [Hz], Q


@jitable
def load(x):
    return block(x, X_OBS, W), block(x, X_OBS + W, W)


@jitable
def keep(x, state, e, u, d_hat):
    store(x, X_OBS, state[0])
    store(x, X_OBS + W, state[1])
    x[X_E], x[X_U], x[X_D] = e, u, d_hat


def master_send(c, x, local):
    return local.q, local.dq, x[X_A]


def master_step(c, x, local, remote, got):
    g = c.law.beta * remote[0] if got else 0.0
    contact = False  # both contacts hold: its own and the slave's as received
    if local.contact and got:
        contact = remote[1] > 0.5
    tau, sat, u_F, d_hat, e, state, z = delay_law.master_step(c.law, c.spec, c.L, load(x), x[X_LOOP] != 0.0,
                                                              local.q, local.dq, local.f, g, 0.0, contact, c.damper,
                                                              block(x, X_Z, 4))
    keep(x, state, e, u_F, d_hat)
    store(x, X_Z, z)
    x[X_LOOP] = 1.0 if contact else 0.0
    law = c.law  # the tip's nominal acceleration under the torque applied, for the slave's feed-forward
    x[X_A] = law.l_m * (tau - law.b_mn_q * local.q - law.b_mn_dq * local.dq - law.g_mn - local.f * law.l_m) * law.inv_a_mn
    return tau, sat, 0.0, u_F, 0.0, d_hat


def slave_send(c, x, local):
    return local.f, 1.0 if local.contact else 0.0


def slave_step(c, x, local, remote, got):
    law = c.law
    r, dr, a_r = (law.l_m * remote[0], law.l_m * remote[1], c.ff * remote[2]) if got else (0.0, 0.0, 0.0)
    tau, sat, u_P, d_hat, e, state = delay_law.slave_step(law, c.spec, c.L, load(x), local.q, local.dq, local.f, r,
                                                          dr, a_r)
    keep(x, state, e, u_P, d_hat)
    return tau, sat, u_P, 0.0, d_hat, 0.0


def master_log(c, x):
    return x[X_E], x[X_D]


def slave_log(c, x):
    return x[X_E], x[X_U], x[X_D]


def state(spec, L) -> np.ndarray:
    x = np.zeros(X_SIZE)
    z, e = observer_law.reset(spec, L, 0.0)
    x[X_OBS:X_OBS + 2 * W] = (*z, *e)
    return x


def damper(B: float, n: int = 0, f0: float = 0.0, Q: float = 1.0, *, dt: float) -> delay_law.Damper:
    """The master's tip damper: B [N s/m] on ds_m (n = 0) or on ds_m through n = 1, 2 band-passes at f0 [Hz]."""
    if n not in (0, 1, 2):
        raise ValueError(f"endob-delay damper: n = {n}: 0 (plain) or 1, 2 band-pass sections")
    w0 = 2 * math.pi * f0
    return delay_law.Damper(float(B), float(n), w0 * w0, w0 / Q if n else 0.0, dt)


def halves(scenario, *, l_m, l_s, dt, ff: bool = FF, damping=None) -> tuple[CompiledHalf, CompiledHalf]:
    """(master, slave) for this scenario (the paper's gains and observer order: observer.r, o_P, o_F); damping:
    the master's tip damper (``damper``), whose force the master's servo adds to -beta f_e as received (None:
    none)."""
    if scenario.nominal.kinematics != "linear":
        raise ValueError("endob-delay: nominal.kinematics = 'sine' is not supported; use 'linear' (s = l q)")
    if scenario.passivity.tdpa:
        raise ValueError("passivity.tdpa = true with controller 'endob-delay': its sites exchange positions and"
                         " forces, not a power pair at a port; set passivity.tdpa = false")
    law = make_controller("endob", scenario, l_m=l_m, l_s=l_s, dt=dt)
    P, F = law.observer_P, law.observer_F
    sm = Site(law.constants, F.spec, tuple(F.L_w), 1.0 if ff else 0.0, damping or delay_law.NO_DAMPER)
    ss = Site(law.constants, P.spec, tuple(P.L_w), 1.0 if ff else 0.0, delay_law.NO_DAMPER)
    master = CompiledHalf("master", master_send, master_step, sm, state(F.spec, sm.L), ("q_m", "dq_m", "a_m"),
                          name="endob-delay", log=master_log, log_names=("e_F_D_m", "d_F_hat_m"))
    slave = CompiledHalf("slave", slave_send, slave_step, ss, state(P.spec, ss.L), ("f_e", "contact_e"),
                         name="endob-delay", log=slave_log, log_names=("e_P_D_s", "u_P_s", "d_P_hat_s"))
    return master, slave


def build(scenario, *, l_m, l_s, dt, seed):
    """endob-delay, the built-in: both servos on the delayed errors themselves (no damper)."""
    return two_sites(*halves(scenario, l_m=l_m, l_s=l_s, dt=dt), scenario, name="endob-delay", dt=dt, seed=seed)


def damped(scenario, *, l_m, l_s, dt):
    """The variant with the master's tip damper B_DAMPED, as a plugin factory
    (--controller teleop_mj.control.endob_delay:damped): from 2.7 ms one way on the loop with both delayed errors
    at 0 is unstable, and the damper trades e_F_D for a loop that holds (docs/endob_delay.md)."""
    return halves(scenario, l_m=l_m, l_s=l_s, dt=dt, damping=damper(B_DAMPED, dt=dt))


def band_damped(scenario, *, l_m, l_s, dt):
    """The variant whose tip damper acts only through BAND's band-passes on ds_m, as a plugin factory
    (--controller teleop_mj.control.endob_delay:band_damped): it leaves less of the operator's motion in e_F_D
    than the plain damper (docs/endob_delay.md)."""
    B, n, f0, Q = BAND
    return halves(scenario, l_m=l_m, l_s=l_s, dt=dt, damping=damper(B, n, f0, Q, dt=dt))


def without_ff(scenario, *, l_m, l_s, dt):
    """endob-delay without the acceleration feed-forward, as a plugin factory
    (--controller teleop_mj.control.endob_delay:without_ff): the slave's observer estimates the reference's
    whole acceleration (docs/endob_delay.md: what the feed-forward buys)."""
    return halves(scenario, l_m=l_m, l_s=l_s, dt=dt, ff=False)
