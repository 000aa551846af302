"""Bilateral controllers: ENDOB + continuous TSM (the paper's), NDOB + TSM, and TSM alone.

This module never imports mujoco. A controller is any object with

    reset() -> None
    step(m: Measurement) -> (tau_m, tau_s)      # motor torques [N m], already within limits

and, for logging, the attributes in ``LOGGED`` (its inspectable state after the latest step);
teleop_mj.sim checks them before a run starts.
``make_controller`` builds the three named methods of the paper.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

from teleop_mj.control.nominal import NominalModel
from teleop_mj.control.observer import ENDOB, binomial_gains, make_observer
from teleop_mj.params import TSM

METHODS = {
    "endob": "ENDOB (Taylor order observer.r, default 3) + continuous TSM: the paper's method",
    "ndob": "first-order NDOB (r = 1) + continuous TSM: the paper's 'traditional NDOB' comparison",
    "baseline": "continuous TSM without observer (d_hat = 0): the paper's baseline",
}

# Controller state the loop logs every step (read as attributes after ``step``)
LOGGED = ("u_P", "u_F", "d_P_hat", "d_F_hat", "saturated")


@dataclass(slots=True)
class Measurement:
    """One step's sensor readings: encoders [rad, rad/s], force sensors [N], contact switches."""

    t: float = 0.0
    q_m: float = 0.0
    dq_m: float = 0.0
    q_s: float = 0.0
    dq_s: float = 0.0
    f_h: float = 0.0
    f_e: float = 0.0
    contact_h: bool = False
    contact_e: bool = False


class Controller(Protocol):
    name: str
    u_P: float  # virtual position input [m/s^2], eq. (27)
    u_F: float  # virtual force input [N/s], eq. (28)
    d_P_hat: float
    d_F_hat: float
    saturated: float  # 1.0 when the torques were clipped this step

    def reset(self) -> None: ...

    def step(self, m: Measurement) -> tuple[float, float]: ...


class BilateralTSM:
    """Eqs. (26)-(28) with optional observers (19)-(20), torque map (14) and saturation.

    The force loop exists only while both contacts hold; otherwise u_F = 0 and (14) still applies.
    The force observer restarts at contact onset so d_F_hat starts from 0. The observers are fed
    the virtual inputs that the saturated torques actually produce (eqs. 11, 13 on clipped torques).
    """

    def __init__(self, *, name: str, model: NominalModel, tsm: TSM, tau_max: float,
                 observer_P: ENDOB | None, observer_F: ENDOB | None):
        self.name = name
        self.model = model
        self.tsm = tsm
        self.tau_max = tau_max
        self.observer_P = observer_P
        self.observer_F = observer_F
        self.reset()

    def reset(self) -> None:
        for obs in (self.observer_P, self.observer_F):
            if obs is not None:
                obs.reset()
        self.force_loop = False
        self.e_P = self.de_P = self.e_F = 0.0
        self.u_P = self.u_F = self.d_P_hat = self.d_F_hat = 0.0
        self.sigma = 0.0
        self.tau_m = self.tau_s = 0.0
        self.saturated = 0.0
        # the hot path reads these plain floats; NominalModel is the slow obvious reference (tests compare)
        md, n, g = self.model, self.model.n, self.tsm
        tau_m_uP, tau_m_uF = md.torques(1.0, 0.0)[0], md.torques(0.0, 1.0)[0]
        tau_s_uP, tau_s_uF = md.torques(1.0, 0.0)[1], md.torques(0.0, 1.0)[1]
        self._k = (md.l_m, md.l_s, md.alpha * md.l_s, md.beta,
                   n.b_mn_q, n.b_mn_dq, n.g_mn, 1.0 / n.a_mn, n.b_sn_q, n.b_sn_dq, n.g_sn, 1.0 / n.a_sn,
                   n.D_hn * md.l_m, md.beta * n.D_en * md.l_s,
                   g.c_1, g.gamma, 2.0 - g.gamma, 1.0 / (g.c_1 * g.gamma), g.K_P, g.eta_1, g.rho_1,
                   g.eta_2, g.rho_2, g.K_F,
                   tau_m_uP, tau_m_uF, tau_s_uP, tau_s_uF, self.tau_max)
        # nominal.kinematics = "sine": s = l sin q, J = l cos q (NominalModel documents the derivation)
        self._sine = md.sine
        self._ks = (md.alpha, n.D_hn, md.beta * n.D_en)

    def step(self, m: Measurement) -> tuple[float, float]:
        (l_m, l_s, al_s, beta, bmq, bmdq, gm, inv_am, bsq, bsdq, gs, inv_as, Dl_m, bDl_s,
         c_1, gamma, gamma2, inv_c1g, K_P, eta_1, rho_1, eta_2, rho_2, K_F,
         tm_uP, tm_uF, ts_uP, ts_uF, lim) = self._k
        q_m, dq_m, q_s, dq_s, f_h, f_e = m.q_m, m.dq_m, m.q_s, m.dq_s, m.f_h, m.f_e
        e_F = f_h + beta * f_e
        sine = self._sine
        if sine:  # eqs. (7), (10), (12) with s = l sin q, J = l cos q (NominalModel.f_n)
            alpha, D_hn, bD_en = self._ks
            sin_m, cos_m, sin_s, cos_s = math.sin(q_m), math.cos(q_m), math.sin(q_s), math.cos(q_s)
            J_m, J_s = l_m * cos_m, l_s * cos_s
            e_P = l_m * sin_m - al_s * sin_s
            de_P = J_m * dq_m - alpha * J_s * dq_s
            acc_m = J_m * (f_h * J_m + bmq * q_m + bmdq * dq_m + gm) * inv_am + l_m * sin_m * dq_m * dq_m
            acc_s = J_s * (f_e * J_s + bsq * q_s + bsdq * dq_s + gs) * inv_as + l_s * sin_s * dq_s * dq_s
            f_1n = alpha * acc_s - acc_m
            f_2n = -D_hn * acc_m - bD_en * acc_s
        else:
            # tracking errors, eq. (7), with the nominal kinematics s = l q
            e_P = l_m * q_m - al_s * q_s
            de_P = l_m * dq_m - al_s * dq_s
            # f_1n, f_2n of eqs. (10), (12) (NominalModel.f_n)
            mt = (f_h * l_m + bmq * q_m + bmdq * dq_m + gm) * inv_am
            st = (f_e * l_s + bsq * q_s + bsdq * dq_s + gs) * inv_as
            f_1n = al_s * st - l_m * mt
            f_2n = -Dl_m * mt - bDl_s * st

        obs_P, obs_F = self.observer_P, self.observer_F
        d_P_hat = obs_P.estimate(de_P) if obs_P is not None else 0.0

        # position loop, eqs. (26)-(27); |x|^p sign(x) written out (continuous through 0)
        a = abs(de_P)
        sigma = e_P + c_1 * (a**gamma if de_P >= 0.0 else -(a**gamma))
        reach = inv_c1g * (a**gamma2 if de_P >= 0.0 else -(a**gamma2))
        tsm = eta_1 * (sigma**rho_1 if sigma >= 0.0 else -((-sigma) ** rho_1))
        u_P = -f_1n - d_P_hat - reach - K_P * sigma - tsm

        # force loop, eq. (28), only while both contacts hold
        in_contact = m.contact_h and m.contact_e
        if in_contact:
            if not self.force_loop and obs_F is not None:
                obs_F.reset(e_F)
            d_F_hat = obs_F.estimate(e_F) if obs_F is not None else 0.0
            tsm_F = eta_2 * (e_F**rho_2 if e_F >= 0.0 else -((-e_F) ** rho_2))
            u_F = -f_2n - d_F_hat - tsm_F - K_F * e_F
        else:
            d_F_hat = u_F = 0.0
        self.force_loop = in_contact

        # torque map (14) (NominalModel.torques), then the motor limits
        tau_m = tm_uP * u_P + tm_uF * u_F
        tau_s = ts_uP * u_P + ts_uF * u_F
        if sine:  # the map's l becomes J = l cos q
            tau_m /= cos_m
            tau_s /= cos_s
        sat = tau_m > lim or tau_m < -lim or tau_s > lim or tau_s < -lim
        u_P_applied, u_F_applied = u_P, u_F
        if sat:
            tau_m = lim if tau_m > lim else (-lim if tau_m < -lim else tau_m)
            tau_s = lim if tau_s > lim else (-lim if tau_s < -lim else tau_s)
            # the observers see what the clipped torques really produce, eqs. (11), (13)
            u_P_applied, u_F_applied = self.model.virtual(tau_m, tau_s, q_m, q_s)
        if obs_P is not None:
            obs_P.update(u_P_applied + f_1n)
        if in_contact and obs_F is not None:
            obs_F.update(u_F_applied + f_2n)

        self.e_P, self.de_P, self.e_F, self.sigma = e_P, de_P, e_F, sigma
        self.u_P, self.u_F, self.d_P_hat, self.d_F_hat = u_P, u_F, d_P_hat, d_F_hat
        self.tau_m, self.tau_s, self.saturated = tau_m, tau_s, 1.0 if sat else 0.0
        return tau_m, tau_s


def make_controller(method: str, scenario, *, l_m: float, l_s: float, dt: float) -> BilateralTSM:
    """One of ``METHODS`` with the scenario's gains; dt is the control period [s]."""
    if method not in METHODS:
        raise ValueError(f"unknown controller {method!r}: choose one of {', '.join(METHODS)}")
    model = NominalModel(n=scenario.nominal, alpha=scenario.teleop.alpha, beta=scenario.teleop.beta,
                         l_m=l_m, l_s=l_s)
    ob = scenario.observer
    r = {"endob": ob.r, "ndob": 1, "baseline": None}[method]
    obs_P = obs_F = None
    if r is not None:
        obs_P = make_observer(binomial_gains(r, ob.o_P), dt)
        obs_F = make_observer(binomial_gains(r, ob.o_F), dt)
    return BilateralTSM(name=method, model=model, tsm=scenario.tsm, tau_max=scenario.teleop.tau_max,
                        observer_P=obs_P, observer_F=obs_F)
