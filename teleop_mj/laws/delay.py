"""The delay-compensated split of the paper's method (``endob-delay``, docs/endob_delay.md): one servo per site.

Over a channel the paper's e_P = s_m - alpha s_s and e_F = f_h + beta f_e cannot both be driven to 0 by two
sites that see each other only T late. What each site can drive to 0 is its error in the delayed sense:

* the slave site, e_P_D = r - alpha s_s with r = s_m(t - T_fwd), the master's tip as received: a local
  position servo on its own lever (the TSM of eqs. (26)-(27) and an ENDOB of eq. (19)-(20) on de_P_D);
* the master site, e_F_D = f_h + g with g = beta f_e(t - T_bwd), the slave's force as received: a local force
  servo on its own lever (eq. (28) and an ENDOB on e_F_D).

Each error's dynamics is the paper's with the other lever's terms moved into the lumped disturbance:

    dde_P_D = a_r + f_1n + u_P + d_P,   f_1n = alpha l_s (f_e l_s + b_sn + g_sn) / a_sn + a_r_ff,
                                        u_P = -alpha l_s tau_s / a_sn
    de_F_D  = f_2n + u_F + d_F,         f_2n = -D_hn l_m (f_h l_m + b_mn + g_mn) / a_mn + dg_ff,
                                        u_F = D_hn l_m tau_m / a_mn

a_r = d^2 r / dt^2 the reference's acceleration and dg/dt the received force's rate: a_r_ff and dg_ff are
whatever the site knows of them (0, or the other site's nominal estimate as received), the observer
estimates the rest. Each site inverts only its own lever (the one-lever rows of eq. (14)) and feeds its
observer the virtual input its own clipped torque really produced: nothing it could not know.

``c`` is the paper's law's constants (teleop_mj.laws.tsm.Law); the observers' spec, gains and state are
teleop_mj.laws.observer's.
"""

from __future__ import annotations

from collections import namedtuple

from teleop_mj.laws import jitable
from teleop_mj.laws import observer as obs
from teleop_mj.laws import tsm


@jitable
def clip(tau, lim):
    """(tau within +-lim, whether it was clipped)."""
    if tau > lim:
        return lim, True
    if tau < -lim:
        return -lim, True
    return tau, False


@jitable
def slave_step(c, spec, L, state, q_s, dq_s, f_e, r, dr, a_r_ff):
    """The slave's position servo on e_P_D = r - alpha s_s (r, dr: the master's tip and its rate as received;
    a_r_ff: the reference's acceleration the site assumes): (tau_s, saturated, u_P, d_P_hat, e_P_D, state)."""
    al_s = c.al_s
    e = r - al_s * q_s
    de = dr - al_s * dq_s
    f_1n = al_s * (f_e * c.l_s + c.b_sn_q * q_s + c.b_sn_dq * dq_s + c.g_sn) * c.inv_a_sn + a_r_ff
    d_hat = 0.0
    if spec.present:
        state = obs.estimate(spec, state, L, de)
        d_hat = state[1][0]
    u_P, _ = tsm.position_law(c, e, de, f_1n, d_hat)
    tau, sat = clip(-c.a_sn * u_P / al_s, c.tau_max)
    u_applied = -al_s * tau * c.inv_a_sn if sat else u_P  # what the clipped torque really produces
    if spec.present:
        state = obs.update(spec, state, L, u_applied + f_1n)
    return tau, sat, u_P, d_hat, e, state


# the master's tip damper: B [N s/m]; n = 0 a plain damper on ds_m, n = 1, 2 that many second-order band-passes
# (w0/Q) s / (s^2 + (w0/Q) s + w0^2) in series on ds_m (w0sq = w0^2, a = w0/Q), Euler at dt
Damper = namedtuple("Damper", ("B", "n", "w0sq", "a", "dt"))
NO_DAMPER = Damper(0.0, 0.0, 0.0, 0.0, 1.0)


@jitable
def band_pass(d, z, v):
    """The damper's band-passes on v = ds_m: (w, dw/dt, the next state); z = (x_1, y_1, x_2, y_2), w the last
    stage's y at this step (no feed-through: w does not depend on this step's v)."""
    x1, y1, x2, y2 = z
    dy1 = -d.w0sq * x1 - d.a * y1 + d.a * v
    if d.n < 1.5:
        return y1, dy1, (x1 + d.dt * y1, y1 + d.dt * dy1, 0.0, 0.0)
    dy2 = -d.w0sq * x2 - d.a * y2 + d.a * y1
    return y2, dy2, (x1 + d.dt * y1, y1 + d.dt * dy1, x2 + d.dt * y2, y2 + d.dt * dy2)


@jitable
def master_step(c, spec, L, state, force_loop, q_m, dq_m, f_h, g, dg_ff, in_contact, d, z):
    """The master's force servo on e_F_D + B w = f_h + g + B w (g = beta f_e as received; dg_ff: the rate of g
    the site assumes; d: its tip damper, w = ds_m (d.n = 0) or ds_m band-passed, z the band-passes' state; B = 0:
    the servo on e_F_D itself), only while both contacts hold (in_contact: its own and the slave's as received;
    the observer restarts at onset, as the paper's); otherwise u_F = 0. A plain damper's rate B dds_m joins
    D_hn dds_m in u_F and f_2n, as if the hand's contact damping were D_hn + B; a band-passed one's rate is
    known from its state and joins f_2n. (tau_m, saturated, u_F, d_F_hat, the servo's error, state, z)."""
    v = c.l_m * dq_m
    Dl, w, dw = c.Dl_m, v, 0.0
    if d.n > 0.5:
        w, dw, z = band_pass(d, z, v)
    else:
        Dl = c.Dl_m + d.B * c.l_m
    e = f_h + g + d.B * w
    u_F = d_hat = 0.0
    if in_contact:
        f_2n = -Dl * (f_h * c.l_m + c.b_mn_q * q_m + c.b_mn_dq * dq_m + c.g_mn) * c.inv_a_mn + dg_ff + d.B * dw
        if spec.present:
            if not force_loop:
                state = obs.reset(spec, L, e)
            state = obs.estimate(spec, state, L, e)
            d_hat = state[1][0]
        u_F = tsm.force_law(c, e, f_2n, d_hat)
        tau, sat = clip(c.a_mn * u_F / Dl, c.tau_max)
        u_applied = Dl * tau * c.inv_a_mn if sat else u_F
        if spec.present:
            state = obs.update(spec, state, L, u_applied + f_2n)
        return tau, sat, u_F, d_hat, e, state, z
    return 0.0, False, u_F, d_hat, e, state, z
