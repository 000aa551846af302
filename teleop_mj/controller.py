"""Bilateral controllers: ENDOB + continuous TSM (the paper's), NDOB + TSM, and TSM alone.

This module never imports mujoco. A controller is any object with

    reset() -> None
    step(m: Measurement) -> (tau_m, tau_s)      # motor torques [N m], already within limits

and, for logging, the attributes in ``LOGGED`` (its inspectable state after the latest step).
``make_controller`` builds the three named methods of the paper.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

from teleop_mj.nominal import NominalModel
from teleop_mj.observer import ENDOB, binomial_gains
from teleop_mj.params import TSM

METHODS = {
    "endob": "ENDOB (Taylor order observer.r, default 3) + continuous TSM: the paper's method",
    "ndob": "first-order NDOB (r = 1) + continuous TSM: the paper's 'traditional NDOB' comparison",
    "baseline": "continuous TSM without observer (d_hat = 0): the paper's baseline",
}

# Controller state logged every step (read as attributes after ``step``)
LOGGED = ("e_P", "de_P", "e_F", "u_P", "u_F", "d_P_hat", "d_F_hat", "saturated")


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

    def reset(self) -> None: ...

    def step(self, m: Measurement) -> tuple[float, float]: ...


def _spow(x: float, p: float) -> float:
    """|x|^p sign(x), continuous through 0."""
    return math.copysign(abs(x) ** p, x)


class BilateralTSM:
    """Eqs. (26)-(28) with optional observers (19)-(20), torque map (14) and saturation.

    The force loop exists only while both contacts hold; otherwise u_F = 0 and (14) still applies.
    The force observer restarts at contact onset so d_F_hat starts from 0. The observers are fed
    the virtual inputs that the saturated torques actually produce (eqs. 11, 13 on clipped torques).
    """

    def __init__(self, *, name: str, model: NominalModel, tsm: TSM, tau_max: float, dt: float,
                 observer_P: ENDOB | None, observer_F: ENDOB | None):
        self.name = name
        self.model = model
        self.tsm = tsm
        self.tau_max = tau_max
        self.dt = dt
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

    def step(self, m: Measurement) -> tuple[float, float]:
        md, g = self.model, self.tsm
        alpha, beta = md.alpha, md.beta
        # tracking errors, eq. (7), with the nominal kinematics s = l q
        self.e_P = e_P = md.l_m * m.q_m - alpha * md.l_s * m.q_s
        self.de_P = de_P = md.l_m * m.dq_m - alpha * md.l_s * m.dq_s
        self.e_F = e_F = m.f_h + beta * m.f_e
        f_1n, f_2n = md.f_n(m.q_m, m.dq_m, m.q_s, m.dq_s, m.f_h, m.f_e)

        obs_P, obs_F = self.observer_P, self.observer_F
        d_P_hat = obs_P.estimate(de_P) if obs_P is not None else 0.0

        # position loop, eqs. (26)-(27)
        gamma = g.gamma
        self.sigma = sigma = e_P + g.c_1 * _spow(de_P, gamma)
        u_P = (-f_1n - d_P_hat - _spow(de_P, 2.0 - gamma) / (g.c_1 * gamma)
               - g.K_P * sigma - g.eta_1 * _spow(sigma, g.rho_1))

        # force loop, eq. (28), only while both contacts hold
        in_contact = m.contact_h and m.contact_e
        if in_contact and not self.force_loop and obs_F is not None:
            obs_F.reset(e_F)
        self.force_loop = in_contact
        if in_contact:
            d_F_hat = obs_F.estimate(e_F) if obs_F is not None else 0.0
            u_F = -f_2n - d_F_hat - g.eta_2 * _spow(e_F, g.rho_2) - g.K_F * e_F
        else:
            d_F_hat = u_F = 0.0

        # torque map (14), then the motor limits
        tau_m, tau_s = md.torques(u_P, u_F)
        lim = self.tau_max
        sat = abs(tau_m) > lim or abs(tau_s) > lim
        if sat:
            tau_m = max(-lim, min(lim, tau_m))
            tau_s = max(-lim, min(lim, tau_s))

        # observers see what the clipped torques really produce
        if obs_P is not None or (in_contact and obs_F is not None):
            u_P_applied, u_F_applied = md.virtual(tau_m, tau_s) if sat else (u_P, u_F)
            if obs_P is not None:
                obs_P.update(u_P_applied + f_1n)
            if in_contact and obs_F is not None:
                obs_F.update(u_F_applied + f_2n)

        self.u_P, self.u_F, self.d_P_hat, self.d_F_hat = u_P, u_F, d_P_hat, d_F_hat
        self.tau_m, self.tau_s, self.saturated = tau_m, tau_s, float(sat)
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
        obs_P = ENDOB(binomial_gains(r, ob.o_P), dt)
        obs_F = ENDOB(binomial_gains(r, ob.o_F), dt)
    return BilateralTSM(name=method, model=model, tsm=scenario.tsm, tau_max=scenario.teleop.tau_max, dt=dt,
                        observer_P=obs_P, observer_F=obs_F)
