"""teleop_mj.laws.torque_map: eq. (14) and its inverse, eqs. (11) and (13), to round-off, and the motors' limit."""

import math

import pytest

from teleop_mj.laws import torque_map as tm
from teleop_mj.laws import tsm
from teleop_mj.params import TSM, Nominal

ALPHA, BETA, L_M, L_S = 0.2, 0.04, 0.5, 0.45


def law(kinematics="linear", tau_max=500.0):
    return tsm.constants(Nominal(kinematics=kinematics), TSM(), alpha=ALPHA, beta=BETA, l_m=L_M, l_s=L_S,
                         tau_max=tau_max)


@pytest.mark.parametrize("kinematics", ["linear", "sine"])
@pytest.mark.parametrize("u_P, u_F", [(1.0, 0.0), (0.0, 1.0), (-3.2, 40.0), (1e-3, -250.0)])
def test_eqs_11_and_13_invert_eq_14_to_round_off(kinematics, u_P, u_F):
    c = law(kinematics, tau_max=1e9)  # no clipping here
    q_m, q_s = 0.3, -0.2
    J_m, J_s = (L_M * math.cos(q_m), L_S * math.cos(q_s)) if kinematics == "sine" else (L_M, L_S)
    n = Nominal()
    tau_m, tau_s = tm.torques(n.a_mn, n.a_sn, n.D_hn, n.D_en, ALPHA, BETA, J_m, J_s, u_P, u_F)
    back = tm.virtual(c, tau_m, tau_s, q_m, q_s)
    assert back == pytest.approx((u_P, u_F), rel=1e-12, abs=1e-12 * max(abs(u_P), abs(u_F)))
    # and apply() (the map's coefficients at J = l, divided by cos q in the sine kinematics) is the same map
    got = tm.apply(c, u_P, u_F, math.cos(q_m), math.cos(q_s), q_m, q_s)
    assert got[:2] == pytest.approx((tau_m, tau_s), rel=1e-12) and got[2] is False and got[3:] == (u_P, u_F)


def test_eq_11_and_13_by_hand():
    """u_P = l_m tau_m / a_mn - alpha l_s tau_s / a_sn, u_F = D_hn l_m tau_m / a_mn + beta D_en l_s tau_s / a_sn."""
    n, c = Nominal(), law()
    u_P, u_F = tm.virtual(c, 10.0, -20.0, 0.0, 0.0)
    x, y = L_M * 10.0 / n.a_mn, L_S * -20.0 / n.a_sn
    assert (u_P, u_F) == pytest.approx((x - ALPHA * y, n.D_hn * x + BETA * n.D_en * y), rel=1e-15)


def test_a_clipped_torque_reports_the_virtual_inputs_the_clipped_torques_produce():
    c = law(tau_max=5.0)
    tau_m, tau_s, sat, u_P, u_F = tm.apply(c, 50.0, 300.0, 1.0, 1.0, 0.0, 0.0)
    assert sat and max(abs(tau_m), abs(tau_s)) == 5.0 and abs(tau_m) <= 5.0 and abs(tau_s) <= 5.0
    assert (u_P, u_F) == tm.virtual(c, tau_m, tau_s, 0.0, 0.0) != (50.0, 300.0)
