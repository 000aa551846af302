"""The bilateral continuous TSM law, eqs. (26)-(28), on the nominal model's errors (7) and f_1n, f_2n (10), (12).

One control step (``step``): the errors and f_1n, f_2n, the observers' estimates d_P_hat (of de_P) and
d_F_hat (of e_F, the force observer restarted at contact onset so d_F_hat starts from 0), the law, the
torque map, then the observers' updates with the virtual inputs the (possibly clipped) torques really
produce. The force loop exists only while both contacts hold; otherwise u_F = 0 and (14) still applies.
"""

from __future__ import annotations

import math
from collections import namedtuple

from teleop_mj.laws import jitable, torque_map
from teleop_mj.laws import observer as obs

# the law's constants: lever lengths l_m, l_s and alpha l_s, beta; the nominal b, g and 1 / a (Sect. 2);
# D_hn l_m and beta D_en l_s; the TSM gains (gamma2 = 2 - gamma, inv_c1g = 1 / (c_1 gamma)); the torque map's
# coefficients (teleop_mj.laws.torque_map.coefficients), tau_max; the kinematics (sine: s = l sin q) and
# alpha, D_hn, beta D_en, a_mn, a_sn of eqs. (11), (13); the e_F low-pass (tsm.T_eF > 0) and its coefficient
Law = namedtuple("Law", (
    "l_m", "l_s", "al_s", "beta", "b_mn_q", "b_mn_dq", "g_mn", "inv_a_mn", "b_sn_q", "b_sn_dq", "g_sn", "inv_a_sn",
    "Dl_m", "bDl_s", "c_1", "gamma", "gamma2", "inv_c1g", "K_P", "eta_1", "rho_1", "eta_2", "rho_2", "K_F",
    "tm_uP", "tm_uF", "ts_uP", "ts_uF", "tau_max", "sine", "alpha", "D_hn", "bD_en", "a_mn", "a_sn",
    "lp_F", "a_F"))


def lowpass_coefficient(T: float, dt: float) -> float:
    """a of the e_F low-pass y <- y + a (e_F - y): 1 - exp(-dt / T), the exact sampling of dy/dt = (e_F - y) / T
    with e_F held over each step (a unit step reads 1 - exp(-(n + 1) dt / T) n steps after the step's sample)."""
    return 1.0 - math.exp(-dt / T)


def constants(n, tsm, *, alpha, beta, l_m, l_s, tau_max, dt: float = 0.0) -> Law:
    """The law's constants from the nominal parameters ``n`` (teleop_mj.params.Nominal) and gains ``tsm`` (TSM);
    dt, the control period [s], is needed only by the e_F low-pass (tsm.T_eF > 0)."""
    coef = torque_map.coefficients(n.a_mn, n.a_sn, n.D_hn, n.D_en, alpha, beta, l_m, l_s)
    lp = tsm.T_eF > 0
    if lp and not dt > 0:
        raise ValueError(f"tsm.T_eF = {tsm.T_eF!r}: the e_F low-pass needs the control period (give dt > 0)")
    return Law(l_m, l_s, alpha * l_s, beta, n.b_mn_q, n.b_mn_dq, n.g_mn, 1.0 / n.a_mn, n.b_sn_q, n.b_sn_dq, n.g_sn,
               1.0 / n.a_sn, n.D_hn * l_m, beta * n.D_en * l_s,
               tsm.c_1, tsm.gamma, 2.0 - tsm.gamma, 1.0 / (tsm.c_1 * tsm.gamma), tsm.K_P, tsm.eta_1, tsm.rho_1,
               tsm.eta_2, tsm.rho_2, tsm.K_F, *coef, tau_max,
               n.kinematics == "sine", alpha, n.D_hn, beta * n.D_en, n.a_mn, n.a_sn,
               lp, lowpass_coefficient(tsm.T_eF, dt) if lp else 1.0)


@jitable
def position_law(c, e_P, de_P, f_1n, d_P_hat):
    """The position loop, eqs. (26)-(27): (u_P, sigma) from the error e_P, its rate de_P, the nominal f_1n and
    the observer's d_P_hat; |x|^p sign(x) written out (continuous through 0)."""
    a = abs(de_P)
    gamma, gamma2, rho_1 = c.gamma, c.gamma2, c.rho_1
    sigma = e_P + c.c_1 * (a**gamma if de_P >= 0.0 else -(a**gamma))
    reach = c.inv_c1g * (a**gamma2 if de_P >= 0.0 else -(a**gamma2))
    tsm = c.eta_1 * (sigma**rho_1 if sigma >= 0.0 else -((-sigma) ** rho_1))
    return -f_1n - d_P_hat - reach - c.K_P * sigma - tsm, sigma


@jitable
def force_law(c, e_F, f_2n, d_F_hat):
    """The force loop, eq. (28): u_F from the error e_F its feedback terms see, the nominal f_2n and d_F_hat."""
    rho_2 = c.rho_2
    tsm_F = c.eta_2 * (e_F**rho_2 if e_F >= 0.0 else -((-e_F) ** rho_2))
    return -f_2n - d_F_hat - tsm_F - c.K_F * e_F


@jitable
def step(c, spec_P, L_P, state_P, spec_F, L_F, state_F, force_loop, e_F_lp, q_m, dq_m, q_s, dq_s, f_h, f_e,
         contact_h, contact_e, defer):
    """One control step on one measurement, with the observers' states (teleop_mj.laws.observer;
    spec.present False: no observer, d_hat = 0): (tau_m, tau_s, u_P, u_F, d_P_hat, d_F_hat, saturated,
    force_loop, e_P, de_P, e_F, sigma, state_P, state_F, v_P, v_F, e_F_lp), state_P, state_F the observers' new
    states and v_P = u_P' + f_1n, v_F = u_F' + f_2n their inputs (eq. 20) from the torques computed here;
    e_F_lp the e_F low-pass's state (c.lp_F, tsm.T_eF > 0; else it stays as given).

    defer: leave the observers' update to ``observe`` at the next step (a split site, which learns the
    other site's applied torque only then); the states returned are then only estimated.

    Written as one function (no helpers but the loops' laws, the torque map's and the observers'): the
    Python engine pays for every call."""
    l_m, l_s, al_s = c.l_m, c.l_s, c.al_s
    bmq, bmdq, gm, inv_am = c.b_mn_q, c.b_mn_dq, c.g_mn, c.inv_a_mn
    bsq, bsdq, gs, inv_as = c.b_sn_q, c.b_sn_dq, c.g_sn, c.inv_a_sn
    e_F = f_h + c.beta * f_e
    cos_m = cos_s = 1.0
    if c.sine:  # eqs. (7), (10), (12) with s = l sin q, J = l cos q (teleop_mj.control.nominal derives them)
        alpha = c.alpha
        sin_m, cos_m, sin_s, cos_s = math.sin(q_m), math.cos(q_m), math.sin(q_s), math.cos(q_s)
        J_m, J_s = l_m * cos_m, l_s * cos_s
        e_P = l_m * sin_m - al_s * sin_s
        de_P = J_m * dq_m - alpha * J_s * dq_s
        acc_m = J_m * (f_h * J_m + bmq * q_m + bmdq * dq_m + gm) * inv_am + l_m * sin_m * dq_m * dq_m
        acc_s = J_s * (f_e * J_s + bsq * q_s + bsdq * dq_s + gs) * inv_as + l_s * sin_s * dq_s * dq_s
        f_1n = alpha * acc_s - acc_m
        f_2n = -c.D_hn * acc_m - c.bD_en * acc_s
    else:  # the tracking errors, eq. (7), and f_1n, f_2n, eqs. (10), (12), with the paper's s = l q
        e_P = l_m * q_m - al_s * q_s
        de_P = l_m * dq_m - al_s * dq_s
        mt = (f_h * l_m + bmq * q_m + bmdq * dq_m + gm) * inv_am
        st = (f_e * l_s + bsq * q_s + bsdq * dq_s + gs) * inv_as
        f_1n = al_s * st - l_m * mt
        f_2n = -c.Dl_m * mt - c.bDl_s * st

    d_P_hat = d_F_hat = 0.0
    if spec_P.present:
        state_P = obs.estimate(spec_P, state_P, L_P, de_P)
        d_P_hat = state_P[1][0]

    u_P, sigma = position_law(c, e_P, de_P, f_1n, d_P_hat)

    # force loop, eq. (28), only while both contacts hold; its observer restarts at contact onset
    in_contact = contact_h and contact_e
    if in_contact:
        if spec_F.present:
            if not force_loop:
                state_F = obs.reset(spec_F, L_F, e_F)
            state_F = obs.estimate(spec_F, state_F, L_F, e_F)
            d_F_hat = state_F[1][0]
        e_Fb = e_F  # what the feedback terms see: e_F, or (tsm.T_eF > 0) e_F low-passed, restarted at onset
        if c.lp_F:
            e_F_lp = e_F_lp + c.a_F * (e_F - e_F_lp) if force_loop else e_F
            e_Fb = e_F_lp
        u_F = force_law(c, e_Fb, f_2n, d_F_hat)
    else:
        u_F = 0.0

    tau_m, tau_s, sat, u_P_applied, u_F_applied = torque_map.apply(c, u_P, u_F, cos_m, cos_s, q_m, q_s)
    # the observers see the virtual inputs the (clipped) torques really produce
    v_P, v_F = u_P_applied + f_1n, u_F_applied + f_2n
    if not defer:
        if spec_P.present:
            state_P = obs.update(spec_P, state_P, L_P, v_P)
        if in_contact and spec_F.present:
            state_F = obs.update(spec_F, state_F, L_F, v_F)
    return (tau_m, tau_s, u_P, u_F, d_P_hat, d_F_hat, sat, in_contact, e_P, de_P, e_F, sigma, state_P, state_F,
            v_P, v_F, e_F_lp)


@jitable
def observe(c, spec_P, L_P, state_P, spec_F, L_F, state_F, force_loop, v_P, v_F, dtau_m, dtau_s, q_m, q_s):
    """The observers' update (eq. 20) of a step that ``step`` deferred: (state_P, state_F).

    v_P, v_F: that step's inputs from the torques it computed; dtau_m, dtau_s: the torques really applied
    less those computed (a split site: 0 for its own row, the other site's as received less its own idea of
    it), at that step's (q_m, q_s). Eqs. (11), (13) are linear in the torques, so v + virtual(dtau) is the
    input of the applied torques; on a wire dtau = 0 and the update is ``step``'s, bit for bit.
    force_loop: the force loop ran at that step."""
    du_P, du_F = torque_map.virtual(c, dtau_m, dtau_s, q_m, q_s)
    if spec_P.present:
        state_P = obs.update(spec_P, state_P, L_P, v_P + du_P)
    if force_loop and spec_F.present:
        state_F = obs.update(spec_F, state_F, L_F, v_F + du_F)
    return state_P, state_F
