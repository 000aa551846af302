"""teleop_mj.laws.architectures: the classic halves' equations called directly, at gains away from their
defaults (4ch's C_2 = 1 makes C_6 = C_2 - 1 vanish, C_3 = 1 makes 1 - C_3 vanish)."""

import pytest

from teleop_mj.laws import architectures as A

# the gains of params.Coupling, but C_2, C_3 and z away from their defaults (1, 1, 0), so every term acts
GAINS = dict(K_s=36000.0, D_s=2400.0, K_m=18000.0, D_m=1200.0, B_m=150.0, k_ff=0.7, C_2=1.5, C_3=0.25, z=0.6,
             a_filter=2e-3, b=500.0)


def half(master: bool, **kw) -> A.Half:
    l, m_tip = (0.5, 20.0) if master else (0.5, 40.0)
    base = dict(master=1.0 if master else 0.0, l=l, b_q=-16.0 if master else -10.0, b_dq=-8.0 if master else -4.0,
                g_n=0.5, tau_max=1e6, alpha=0.2, beta=0.04, T=1e-4, m_tip=m_tip, **GAINS)
    return A.Half(**{**base, **kw})


def test_4ch_master_force_is_lawrences_with_C_6_equal_to_C_2_minus_1():
    """F_cm = z m_m acc + K_m (alpha x_s - x_m) + D_m (alpha v_s - v_m) - C_2 beta f_e + (C_2 - 1) F_h, F_h = -f_h
    (the hand's push): each input's coefficient, at C_2 = 1.5, and the value at one reading."""
    c = half(True)
    s = A.zero(A.FourChannel)

    def F(q=0.1, dq=0.2, f_h=-30.0, x_s=0.3, v_s=0.4, f_e=500.0):
        return A.four_master_port(c, s, q, dq, f_h, True, (x_s, v_s, f_e))[4].F_cf

    a, b, l = c.alpha, c.beta, c.l
    acc = c.T / (c.a_filter + c.T) * (a * 0.4 - 0.0) / c.T  # the remote acceleration's first filtered difference
    want = (c.z * c.m_tip * acc + c.K_m * (a * 0.3 - l * 0.1) + c.D_m * (a * 0.4 - l * 0.2) - 1.5 * b * 500.0
            + 0.5 * 30.0)
    assert F() == pytest.approx(want, rel=1e-12)
    assert F(f_h=-40.0) - F() == pytest.approx(-(1.5 - 1.0) * -10.0, rel=1e-9)  # C_6 on the local hand force
    assert F(f_e=600.0) - F() == pytest.approx(-1.5 * b * 100.0, rel=1e-9)  # C_2 on the remote f_e
    assert F(x_s=0.4) - F() == pytest.approx(c.K_m * a * 0.1, rel=1e-9)
    # at the default C_2 = 1 the local hand force drops out
    c = half(True, C_2=1.0)
    assert F(f_h=-40.0) == F()


def test_4ch_slave_force_weighs_the_remote_hand_force_by_C_3_and_its_own_sensor_by_1_minus_C_3():
    """F_cs = z m_s acc / alpha + K_s (x_m / alpha - x_s) + D_s (v_m / alpha - v_s) + C_3 F_h / beta + (1 - C_3) f_e,
    F_h = -f_h as received: at C_3 = 0.25."""
    c = half(False)
    s = A.zero(A.FourChannel)

    def F(q=0.1, dq=0.2, f_e=500.0, x_m=0.03, v_m=0.04, f_h=-30.0):
        return A.four_slave_port(c, s, q, dq, f_e, True, (x_m, v_m, f_h))[4].F_cf

    a, b, l = c.alpha, c.beta, c.l
    acc = c.T / (c.a_filter + c.T) * 0.04 / c.T
    want = (c.z * c.m_tip * acc / a + c.K_s * (0.03 / a - l * 0.1) + c.D_s * (0.04 / a - l * 0.2)
            + 0.25 * 30.0 / b + 0.75 * 500.0)
    assert F() == pytest.approx(want, rel=1e-12)
    assert F(f_h=-40.0) - F() == pytest.approx(0.25 * 10.0 / b, rel=1e-9)
    assert F(f_e=600.0) - F() == pytest.approx(0.75 * 100.0, rel=1e-9)


def test_4ch_port_and_torque_of_the_force_computed_at_the_port():
    """The port watches (-F_cm, v_m) at the master and (-beta F_cs, alpha v_s) at the slave; the step applies
    the port's force with TDPA's damping a (channel velocity) and the nominal compensation."""
    for master in (True, False):
        c = half(master)
        p_in, p_out, F_p, v_p, s = A.four_master_port(c, A.zero(A.FourChannel), 0.1, 0.2, -30.0, True,
                                                      (0.3, 0.4, 500.0)) if master else A.four_slave_port(
            c, A.zero(A.FourChannel), 0.1, 0.2, 500.0, True, (0.03, 0.04, -30.0))
        sf, sv = (1.0, 1.0) if master else (c.beta, c.alpha)
        assert (F_p, v_p) == pytest.approx((-sf * s.F_cf, sv * c.l * 0.2), rel=1e-15)
        assert (p_in, p_out) == ((F_p * v_p, 0.0) if F_p * v_p > 0 else (0.0, -F_p * v_p))
        pc = 3.0
        tau, s2 = A.four_step(c, s, 0.1, 0.2, 0.0, True, (0, 0, 0), pc, 0.0)
        F_c = s.F_cf - pc * sv * c.l * 0.2 / sf
        assert s2.F_c == pytest.approx(F_c, rel=1e-15)
        B = c.B_m if master else 0.0
        assert tau == pytest.approx(c.b_q * 0.1 + c.b_dq * 0.2 + c.g_n + c.l * (F_c - B * c.l * 0.2), rel=1e-15)


def test_the_torque_is_clipped_at_tau_max():
    c = half(True, tau_max=10.0)
    assert A.torque(c, 0.0, 0.0, 1e3) == (10.0, 1.0) and A.torque(c, 0.0, 0.0, -1e3) == (-10.0, 1.0)
    assert A.torque(c, 0.0, 0.0, 1.0) == (0.5 + 0.5, 0.0)


def test_the_pp_pf_master_sends_its_tip_and_feels_minus_beta_times_the_force_received():
    """Sends (s_m, ds_m) = (l q, l dq); F_c = -(beta F_rx + a v) with TDPA's damping a, then the local damper B_m;
    before the first packet it feels nothing."""
    c = half(True)
    s = A.zero(A.ForceMaster)
    assert A.fm_send(c, s, 0.1, 0.2, -30.0)[0] == (c.l * 0.1, c.l * 0.2)
    v = c.l * 0.2
    tau, s2 = A.fm_step(c, s, 0.1, 0.2, -30.0, True, (400.0,), 2.0, 0.0)
    assert s2.F_c == pytest.approx(-(c.beta * 400.0 + 2.0 * v), rel=1e-15)
    assert tau == pytest.approx(c.b_q * 0.1 + c.b_dq * 0.2 + c.g_n + c.l * (s2.F_c - c.B_m * v), rel=1e-15)
    assert A.fm_step(c, s, 0.1, 0.2, -30.0, False, (400.0,), 0.0, 0.0)[1].F_c == -0.0
    p_in, p_out, F, v_p, _ = A.fm_port(c, s, 0.1, 0.2, -30.0, True, (400.0,))
    assert (F, v_p) == (c.beta * 400.0, v) and (p_in, p_out) == (F * v, 0.0)


def test_pf_slave_tracks_the_master_scaled_and_feeds_k_ff_of_its_force_forward():
    """pf slave: F_c = K_s (x_m / alpha - l q) + D_s (v_m / alpha - l dq), torque with k_ff f_e (k_ff = 0.7)."""
    c = half(False)
    s = A.zero(A.Tracking)
    payload, s = A.pf_slave_send(c, s, 0.1, 0.2, 500.0)
    assert payload == (500.0,) and s.F_sent == c.beta * 500.0
    tau, s2 = A.pf_slave_step(c, s, 0.1, 0.2, 500.0, True, (0.03, 0.04), 0.0, 0.0)
    F_c = c.K_s * (0.03 / c.alpha - c.l * 0.1) + c.D_s * (0.04 / c.alpha - c.l * 0.2)
    assert s2.F_c == pytest.approx(F_c, rel=1e-12)
    assert tau == pytest.approx(c.b_q * 0.1 + c.b_dq * 0.2 + c.g_n + c.l * (F_c + 0.7 * 500.0), rel=1e-12)


def test_wave_master_feels_b_v_minus_sqrt_2b_times_the_held_wave():
    c = half(True)
    s = A.zero(A.WaveMaster)._replace(w_held=0.3)
    payload, s = A.wave_master_send(c, s, 0.1, 0.2, -30.0)
    r = (2 * c.b) ** 0.5
    v = c.l * 0.2
    assert payload[0] == pytest.approx(r * v - 0.3, rel=1e-15)
    assert s.F == pytest.approx(c.b * v - r * 0.3, rel=1e-15)
