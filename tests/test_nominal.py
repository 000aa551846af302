"""Nominal model: virtual inputs (11), (13), their inverse (14), f_1n, f_2n and the error dynamics (10)."""

import numpy as np
import pytest

from teleop_mj.control.nominal import NominalModel
from teleop_mj.params import Nominal

L_M, L_S = 0.5, 0.4
SCALES = [(0.2, 0.04), (0.2, 0.1), (1.0, 1.0), (3.0, 0.005)]


def model(alpha=0.2, beta=0.04):
    return NominalModel(n=Nominal(), alpha=alpha, beta=beta, l_m=L_M, l_s=L_S)


@pytest.fixture
def rng():
    return np.random.default_rng(20240611)


@pytest.mark.parametrize("alpha, beta", SCALES)
def test_torque_map_inverts_virtual_both_ways(rng, alpha, beta):
    md = model(alpha, beta)
    for u_P, u_F in rng.uniform(-100, 100, size=(50, 2)):
        assert md.virtual(*md.torques(u_P, u_F)) == pytest.approx((u_P, u_F), rel=1e-12, abs=1e-12)
    for tau_m, tau_s in rng.uniform(-500, 500, size=(50, 2)):
        assert md.torques(*md.virtual(tau_m, tau_s)) == pytest.approx((tau_m, tau_s), rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("alpha, beta", SCALES)
def test_virtual_is_eqs_11_and_13(rng, alpha, beta):
    md, n = model(alpha, beta), Nominal()
    tau_m, tau_s = rng.uniform(-500, 500, size=2)
    u_P = L_M * tau_m / n.a_mn - alpha * L_S * tau_s / n.a_sn
    u_F = n.D_hn * L_M * tau_m / n.a_mn + beta * n.D_en * L_S * tau_s / n.a_sn
    assert md.virtual(tau_m, tau_s) == pytest.approx((u_P, u_F), rel=1e-13)


@pytest.mark.parametrize("alpha, beta", SCALES)
def test_zero_force_input_maps_back_to_zero(rng, alpha, beta):
    """Out of contact u_F = 0 and (14) still applies: the torques produce u_F = 0 exactly (to rounding)."""
    md = model(alpha, beta)
    for u_P in rng.uniform(-100, 100, size=20):
        tau = md.torques(u_P, 0.0)
        assert tau[0] != 0.0 and tau[1] != 0.0       # both motors act
        got_P, got_F = md.virtual(*tau)
        assert got_P == pytest.approx(u_P, rel=1e-12)
        assert abs(got_F) <= 1e-12 * abs(u_P) * Nominal().D_hn


def test_methods_work_elementwise_on_arrays(rng):
    md = model()
    a, b, c, d, e, f = rng.uniform(-5, 5, size=(6, 30))
    for method, args in [(md.virtual, (a, b)), (md.torques, (a, b)), (md.f_n, (a, b, c, d, e, f))]:
        vec = method(*args)
        loop = np.array([method(*row) for row in zip(*args)]).T
        np.testing.assert_allclose(np.asarray(vec), loop, rtol=1e-14)


def reference_f_n(alpha, beta, q_m, dq_m, q_s, dq_s, f_h, f_e):
    """The paper's f_1n (eq. 10) and f_2n (eq. 12, a_mn / a_sn divided once) with Sect. 4.1's nominal model."""
    a_mn, a_sn, D_hn, D_en = 5.0, 10.0, 25.882, 20.0
    b_mn, g_mn = -16.0 * q_m - 8.0 * dq_m, 0.5
    b_sn, g_sn = -10.0 * q_s - 4.0 * dq_s, 0.5
    master = (f_h * L_M + b_mn + g_mn) / a_mn
    slave = (f_e * L_S + b_sn + g_sn) / a_sn
    f_1n = -L_M * master + alpha * L_S * slave
    f_2n = -D_hn * L_M * master - beta * D_en * L_S * slave
    return f_1n, f_2n


@pytest.mark.parametrize("alpha, beta", SCALES)
def test_f_n_matches_the_paper(rng, alpha, beta):
    md = model(alpha, beta)
    for _ in range(20):
        q_m, dq_m, q_s, dq_s = rng.uniform(-1, 1, size=4)
        f_h, f_e = rng.uniform(-40, 0), rng.uniform(0, 900)
        got = md.f_n(q_m, dq_m, q_s, dq_s, f_h, f_e)
        assert got == pytest.approx(reference_f_n(alpha, beta, q_m, dq_m, q_s, dq_s, f_h, f_e), rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("alpha, beta", SCALES)
def test_error_dynamics_identity_on_the_nominal_plant(rng, alpha, beta):
    """Plant = nominal model, no disturbance: dde_P = u_P + f_1n (eq. 10, d_P = 0) and the acceleration part
    of de_F (eq. 9), D_hn l_m qdd_m + beta D_en l_s qdd_s, is u_F + f_2n."""
    md, n = model(alpha, beta), Nominal()
    for _ in range(20):
        q_m, dq_m, q_s, dq_s = rng.uniform(-1, 1, size=4)
        f_h, f_e = rng.uniform(-40, 0), rng.uniform(0, 900)
        tau_m, tau_s = rng.uniform(-500, 500, size=2)
        qdd_m = (tau_m - f_h * L_M - (n.b_mn_q * q_m + n.b_mn_dq * dq_m) - n.g_mn) / n.a_mn
        qdd_s = (tau_s - f_e * L_S - (n.b_sn_q * q_s + n.b_sn_dq * dq_s) - n.g_sn) / n.a_sn
        u_P, u_F = md.virtual(tau_m, tau_s)
        f_1n, f_2n = md.f_n(q_m, dq_m, q_s, dq_s, f_h, f_e)
        scale = 1e-12 * (abs(u_P) + abs(f_1n) + abs(u_F) + abs(f_2n))
        assert L_M * qdd_m - alpha * L_S * qdd_s == pytest.approx(u_P + f_1n, abs=scale)
        assert n.D_hn * L_M * qdd_m + beta * n.D_en * L_S * qdd_s == pytest.approx(u_F + f_2n, abs=scale)
