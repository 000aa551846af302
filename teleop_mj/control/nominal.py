"""The controller's nominal model: virtual inputs (11), (13), their inverse (14), f_1n and f_2n.

Pure scalar functions of the nominal parameters (teleop_mj.params.Nominal), shared by the
controller and by the computation of the true lumped disturbances d_P, d_F. With the typo fixed
(MODEL_NOTES): f_2n divides by a_mn, a_sn once, as eq. (9) implies.
"""

from __future__ import annotations

from dataclasses import dataclass

from teleop_mj.params import Nominal


@dataclass(frozen=True)
class NominalModel:
    """Nominal model plus the scaling (alpha, beta) and lever lengths l_m, l_s [m]."""

    n: Nominal
    alpha: float
    beta: float
    l_m: float
    l_s: float

    def master_terms(self, q_m: float, dq_m: float, f_h: float) -> float:
        """(f_h l_m + b_mn + g_mn) / a_mn: the known part of the master's deceleration [rad/s^2]."""
        n = self.n
        return (f_h * self.l_m + n.b_mn_q * q_m + n.b_mn_dq * dq_m + n.g_mn) / n.a_mn

    def slave_terms(self, q_s: float, dq_s: float, f_e: float) -> float:
        n = self.n
        return (f_e * self.l_s + n.b_sn_q * q_s + n.b_sn_dq * dq_s + n.g_sn) / n.a_sn

    def f_n(self, q_m: float, dq_m: float, q_s: float, dq_s: float, f_h: float, f_e: float) -> tuple[float, float]:
        """(f_1n, f_2n) of eqs. (10), (12)."""
        mt = self.master_terms(q_m, dq_m, f_h)
        st = self.slave_terms(q_s, dq_s, f_e)
        f_1n = -self.l_m * mt + self.alpha * self.l_s * st
        f_2n = -self.n.D_hn * self.l_m * mt - self.beta * self.n.D_en * self.l_s * st
        return f_1n, f_2n

    def virtual(self, tau_m: float, tau_s: float) -> tuple[float, float]:
        """(u_P, u_F) that torques (tau_m, tau_s) produce: eqs. (11), (13)."""
        x = self.l_m * tau_m / self.n.a_mn
        y = self.l_s * tau_s / self.n.a_sn
        return x - self.alpha * y, self.n.D_hn * x + self.beta * self.n.D_en * y

    def torques(self, u_P: float, u_F: float) -> tuple[float, float]:
        """(tau_m, tau_s) for virtual inputs (u_P, u_F): eq. (14), the inverse of eqs. (11), (13)."""
        n, a, b = self.n, self.alpha, self.beta
        den = b * n.D_en + a * n.D_hn
        tau_m = n.a_mn * (b * n.D_en * u_P + a * u_F) / (den * self.l_m)
        tau_s = n.a_sn * (u_F - n.D_hn * u_P) / (den * self.l_s)
        return tau_m, tau_s
