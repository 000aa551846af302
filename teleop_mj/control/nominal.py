"""The controller's nominal model: virtual inputs (11), (13), their inverse (14), f_1n and f_2n.

Pure scalar functions of the nominal parameters (teleop_mj.params.Nominal), shared by the
controller and by the computation of the true lumped disturbances d_P, d_F. With the typo fixed
(MODEL_NOTES): f_2n divides by a_mn, a_sn once, as eq. (9) implies.

Kinematic map (``nominal.kinematics``):

* ``"linear"`` (the paper's): s = l q, so ds = l dq, dds = l ddq, and the contact force acts at
  lever arm l.
* ``"sine"`` (the lever's real map): s = l sin q with Jacobian J = l cos q, so ds = J dq and
  dds = J ddq - l sin q dq^2 (a centripetal term), and the contact force acts at lever arm J
  (tau = J^T f). Then a ddq = tau - f J - b - g gives

      dde_P = J_m tau_m / a_mn - alpha J_s tau_s / a_sn + f_1n + d_P
      f_1n  = -(J_m mt + c_m) + alpha (J_s st + c_s)
      f_2n  = -D_hn (J_m mt + c_m) - beta D_en (J_s st + c_s)

  with mt = (f_h J_m + b_mn + g_mn) / a_mn, st likewise, c = l sin q dq^2; eqs. (11), (13), (14)
  are the paper's with l replaced by J (the linear system in x = J_m tau_m / a_mn, y = J_s tau_s /
  a_sn is unchanged), singular only at cos q = 0 (outside the rig's |q| < 1.5 rad).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from teleop_mj.params import Nominal


@dataclass(frozen=True)
class NominalModel:
    """Nominal model plus the scaling (alpha, beta) and lever lengths l_m, l_s [m].

    Every function takes scalars or numpy arrays; q_m, q_s matter only for ``kinematics == "sine"``.
    """

    n: Nominal
    alpha: float
    beta: float
    l_m: float
    l_s: float

    @property
    def sine(self) -> bool:
        return self.n.kinematics == "sine"

    def jacobians(self, q_m, q_s):
        """(J_m, J_s) = (ds_m/dq_m, ds_s/dq_s) [m/rad]."""
        if self.sine:
            return self.l_m * np.cos(q_m), self.l_s * np.cos(q_s)
        return self.l_m, self.l_s

    def positions(self, q_m, q_s):
        """(s_m, s_s): the tip heights in the controller's kinematics [m]."""
        if self.sine:
            return self.l_m * np.sin(q_m), self.l_s * np.sin(q_s)
        return self.l_m * q_m, self.l_s * q_s

    def master_terms(self, q_m: float, dq_m: float, f_h: float) -> float:
        """(f_h J_m + b_mn + g_mn) / a_mn: the known part of the master's deceleration [rad/s^2]."""
        n = self.n
        arm = self.l_m * np.cos(q_m) if self.sine else self.l_m
        return (f_h * arm + n.b_mn_q * q_m + n.b_mn_dq * dq_m + n.g_mn) / n.a_mn

    def slave_terms(self, q_s: float, dq_s: float, f_e: float) -> float:
        n = self.n
        arm = self.l_s * np.cos(q_s) if self.sine else self.l_s
        return (f_e * arm + n.b_sn_q * q_s + n.b_sn_dq * dq_s + n.g_sn) / n.a_sn

    def f_n(self, q_m: float, dq_m: float, q_s: float, dq_s: float, f_h: float, f_e: float) -> tuple[float, float]:
        """(f_1n, f_2n) of eqs. (10), (12)."""
        mt = self.master_terms(q_m, dq_m, f_h)
        st = self.slave_terms(q_s, dq_s, f_e)
        if self.sine:  # the nominal tip accelerations' drift: -J ddq's known part minus the centripetal term
            J_m, J_s = self.jacobians(q_m, q_s)
            acc_m = J_m * mt + self.l_m * np.sin(q_m) * dq_m * dq_m
            acc_s = J_s * st + self.l_s * np.sin(q_s) * dq_s * dq_s
            return -acc_m + self.alpha * acc_s, -self.n.D_hn * acc_m - self.beta * self.n.D_en * acc_s
        f_1n = -self.l_m * mt + self.alpha * self.l_s * st
        f_2n = -self.n.D_hn * self.l_m * mt - self.beta * self.n.D_en * self.l_s * st
        return f_1n, f_2n

    def virtual(self, tau_m: float, tau_s: float, q_m=0.0, q_s=0.0) -> tuple[float, float]:
        """(u_P, u_F) that torques (tau_m, tau_s) produce at (q_m, q_s): eqs. (11), (13)."""
        J_m, J_s = self.jacobians(q_m, q_s)
        x = J_m * tau_m / self.n.a_mn
        y = J_s * tau_s / self.n.a_sn
        return x - self.alpha * y, self.n.D_hn * x + self.beta * self.n.D_en * y

    def torques(self, u_P: float, u_F: float, q_m=0.0, q_s=0.0) -> tuple[float, float]:
        """(tau_m, tau_s) for virtual inputs (u_P, u_F) at (q_m, q_s): eq. (14), the inverse of eqs. (11), (13)."""
        n, a, b = self.n, self.alpha, self.beta
        J_m, J_s = self.jacobians(q_m, q_s)
        den = b * n.D_en + a * n.D_hn
        tau_m = n.a_mn * (b * n.D_en * u_P + a * u_F) / (den * J_m)
        tau_s = n.a_sn * (u_F - n.D_hn * u_P) / (den * J_s)
        return tau_m, tau_s
