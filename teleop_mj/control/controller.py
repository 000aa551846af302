"""Bilateral controllers: ENDOB + continuous TSM (the paper's), NDOB + TSM, and TSM alone.

This module never imports mujoco. A controller is any object with

    reset() -> None
    step(m: Measurement) -> (tau_m, tau_s)      # motor torques [N m], already within limits

and, for logging, the attributes in ``LOGGED`` (its inspectable state after the latest step);
teleop_mj.engine checks them before a run starts.
``make_controller`` builds the three named methods of the paper.
"""

from __future__ import annotations

from typing import Protocol

from teleop_mj.control.nominal import NominalModel
from teleop_mj.control.observer import ENDOB, binomial_gains, make_observer
from teleop_mj.laws import observer as observer_law
from teleop_mj.laws import tsm as tsm_law
from teleop_mj.measurement import Measurement
from teleop_mj.params import TSM

METHODS = {
    "endob": "ENDOB (Taylor order observer.r, default 3) + continuous TSM: the paper's method",
    "ndob": "first-order NDOB (r = 1) + continuous TSM: the paper's 'traditional NDOB' comparison",
    "baseline": "continuous TSM without observer (d_hat = 0): the paper's baseline",
}

# Controller state the loop logs every step (read as attributes after ``step``)
LOGGED = ("u_P", "u_F", "d_P_hat", "d_F_hat", "saturated")


class Controller(Protocol):
    name: str
    u_P: float  # virtual position input [m/s^2], eq. (27)
    u_F: float  # virtual force input [N/s], eq. (28)
    d_P_hat: float
    d_F_hat: float
    saturated: float  # 1.0 when the torques were clipped this step

    def reset(self) -> None: ...

    def step(self, m: Measurement) -> tuple[float, float]: ...


class _Absent:
    """An absent observer in teleop_mj.laws.tsm.step's terms (d_hat = 0; its state is never read)."""

    spec, L_w, state = observer_law.NONE, observer_law.ZERO, (observer_law.ZERO, observer_law.ZERO)


_ABSENT = _Absent()


class BilateralTSM:
    """Eqs. (26)-(28) with optional observers (19)-(20), torque map (14) and saturation.

    The force loop exists only while both contacts hold; otherwise u_F = 0 and (14) still applies.
    The force observer restarts at contact onset so d_F_hat starts from 0. The observers are fed
    the virtual inputs that the saturated torques actually produce (eqs. 11, 13 on clipped torques).
    """

    def __init__(self, *, name: str, model: NominalModel, tsm: TSM, tau_max: float,
                 observer_P: ENDOB | None, observer_F: ENDOB | None, defer: bool = False, dt: float = 0.0):
        self.name = name
        self.dt = dt  # the control period [s]: only the e_F low-pass (tsm.T_eF > 0) needs it
        self.defer = defer  # observers updated by ``observe`` at the next step (teleop_mj.control.sites.AppliedSite)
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
        self.e_F_lp = 0.0
        self.e_P = self.de_P = self.e_F = 0.0
        self.u_P = self.u_F = self.d_P_hat = self.d_F_hat = 0.0
        self.sigma = 0.0
        self.tau_m = self.tau_s = 0.0
        self.saturated = 0.0
        self.v_P = self.v_F = self.q_m = self.q_s = 0.0
        # the law's constants by name (teleop_mj.laws.tsm); NominalModel is the slow obvious reference (tests compare)
        md = self.model
        self.constants = tsm_law.constants(md.n, self.tsm, alpha=md.alpha, beta=md.beta, l_m=md.l_m, l_s=md.l_s,
                                           tau_max=self.tau_max, dt=self.dt)

    def step(self, m: Measurement) -> tuple[float, float]:
        o_P, o_F = self.observer_P or _ABSENT, self.observer_F or _ABSENT
        (tau_m, tau_s, u_P, u_F, d_P_hat, d_F_hat, sat, self.force_loop, e_P, de_P, e_F, sigma,
         o_P.state, o_F.state, self.v_P, self.v_F, self.e_F_lp) = tsm_law.step(
            self.constants, o_P.spec, o_P.L_w, o_P.state, o_F.spec, o_F.L_w, o_F.state, self.force_loop, self.e_F_lp,
            m.q_m, m.dq_m, m.q_s, m.dq_s, m.f_h, m.f_e, m.contact_h, m.contact_e, self.defer)
        self.q_m, self.q_s = m.q_m, m.q_s
        self.e_P, self.de_P, self.e_F, self.sigma = e_P, de_P, e_F, sigma
        self.u_P, self.u_F, self.d_P_hat, self.d_F_hat = u_P, u_F, d_P_hat, d_F_hat
        self.tau_m, self.tau_s, self.saturated = tau_m, tau_s, 1.0 if sat else 0.0
        return tau_m, tau_s

    def compiled(self):
        """This law in the compiled form (teleop_mj.control.tsm_blocks.central): a CompiledLaw at reset."""
        from teleop_mj.control import tsm_blocks

        return tsm_blocks.central(self)

    def observe(self, dtau_m: float, dtau_s: float) -> None:
        """The observers' update that the latest ``step`` deferred (defer=True), with its torques corrected by
        dtau = applied - computed [N m] (teleop_mj.laws.tsm.observe)."""
        o_P, o_F = self.observer_P or _ABSENT, self.observer_F or _ABSENT
        o_P.state, o_F.state = tsm_law.observe(
            self.constants, o_P.spec, o_P.L_w, o_P.state, o_F.spec, o_F.L_w, o_F.state, self.force_loop,
            self.v_P, self.v_F, dtau_m, dtau_s, self.q_m, self.q_s)


def make_controller(method: str, scenario, *, l_m: float, l_s: float, dt: float,
                    defer: bool = False) -> BilateralTSM:
    """One of ``METHODS`` with the scenario's gains; dt is the control period [s]; defer: see BilateralTSM."""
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
                        observer_P=obs_P, observer_F=obs_F, defer=defer, dt=dt)
