"""teleop_mj.laws.plant: the true plant's terms at known states, by hand: a(t), the contact law (2)-(3) on the
ideal and the geometric pair, and the joint forces ``sense`` computes."""

import math

import pytest

from teleop_mj.laws import plant as law
from teleop_mj.laws.operator import Hand

INERTIA = law.Inertia(5.0, 0.5, 0.1, 10.0, 1.0, 0.2)  # a_n, a_n da, the link's own inertia
CONTACT = law.Contact(30000.0, 25.0, 40000.0, 20.0)
TERMS = law.Terms(2.0, -16.0, -8.0, 0.1, 0.5, 0.2, -10.0, -4.0, 0.3, 0.6, 0.4)
HAND = Hand(0.25, 10.0, 100.0, -0.5)


@pytest.mark.parametrize("t, a_m, a_s", [(0.0, 5.5, 11.0), (0.5, 5.0, 10.0), (1.0, 4.5, 9.0)])
def test_the_inertia_is_a_n_times_1_plus_da_cos_pi_t_and_the_armature_makes_it_up(t, a_m, a_s):
    c = law.cos_pi(t)
    assert law.true_inertia(INERTIA, c) == pytest.approx((a_m, a_s), abs=1e-15)
    assert law.armature(INERTIA, c) == pytest.approx((a_m - 0.1, a_s - 0.2), abs=1e-15)


def test_the_ideal_pair_is_eqs_2_3_and_never_pulls():
    """f = K delta + D ddelta while in contact (delta > 0), at least 0; the hand's f_h = -push, torque on the
    master l x push up; the body's f_e = +push, the slave pushed down."""
    assert law.ideal_pair(-1e-4, 0.3, 1e4, 10.0, 0.5, -1.0) == (0.0, 0.0, 0.0, False)
    f, hinge, slide, on = law.ideal_pair(1e-3, 0.2, 1e4, 10.0, 0.5, -1.0)
    push = 1e4 * 1e-3 + 10.0 * 0.2
    assert on and (f, hinge, slide) == pytest.approx((-push, push * 0.5, -push), rel=1e-15)
    f, hinge, slide, on = law.ideal_pair(1e-3, 0.2, 1e4, 10.0, 0.5, 1.0)
    assert (f, hinge, slide) == pytest.approx((push, -push * 0.5, push), rel=1e-15)
    assert law.ideal_pair(1e-3, -5.0, 1e4, 10.0, 0.5, -1.0) == (-0.0, 0.0, -0.0, True)  # separating fast: no pull


def test_the_geometric_pair_by_hand():
    """A lever along x from a hinge about y at the origin, the contact at (l, 0, 0), the normal up: the lever
    point moves at -l dq along z, so v_sep = -l dq - ds, P = K delta - D v_sep; the hinge gets -l P, the slide -P."""
    l, dq, ds, K, D, delta = 0.5, 0.4, -0.1, 3e4, 25.0, 2e-4
    P, hinge, slide, on = law.geometric_pair(delta, (0.0, 0.0, 1.0), l, 0.0, 0.0, (0.0, 0.0, 0.0, 0.0, 1.0, 0.0),
                                             dq, ds, K, D, 1.0)
    want = K * delta - D * (-l * dq - ds)
    assert on and P == pytest.approx(want, rel=1e-15) and (hinge, slide) == pytest.approx((-l * want, -want))
    assert law.geometric_pair(-1e-6, (0.0, 0.0, 1.0), l, 0.0, 0.0, (0,) * 6, dq, ds, K, D, 1.0)[3] is False


def test_sense_on_the_ideal_plant_gives_every_joint_force_by_hand():
    """At t = 0.25 s (sin pi t = cos pi t = 1/sqrt 2, sin 2 pi t = 1, cos 2 pi t = 0), both contacts closed."""
    geom = law.Geometry(True, 0.5, 0.4, 0.0, 0.0, 0.3)
    q_m, dq_m, q_s, dq_s, s_h, ds_h, s_e, ds_e = 0.1, 0.2, 0.3, -0.1, 0.051, 0.15, 0.1195 + 0.3, -0.02
    sens = (q_m, dq_m, q_s, dq_s, s_h, ds_h, s_e, ds_e) + (0.0,) * 14
    t = 0.25
    s_r, ds_r, dds_r = 0.06, 0.1, -0.2
    out = law.sense(CONTACT, geom, TERMS, HAND, None, None, sens, (0.0, 0.0, 1.0), (0.0, 0.0, 1.0), t,
                    law.cos_pi(t), s_r, ds_r, dds_r)
    lost, *_, f_h, f_e, c_h, c_e, n_h, n_e, qfrc = out[:1] + out[1:]
    push_h = 30000.0 * (s_h - 0.5 * q_m) + 25.0 * (ds_h - 0.5 * dq_m)
    push_e = 40000.0 * (0.4 * q_s - 0.1195) + 20.0 * (0.4 * dq_s - ds_e)
    assert lost == law.LOST_NONE and c_h and c_e
    assert (f_h, f_e) == pytest.approx((-push_h, push_e), rel=1e-12)
    sq = math.sqrt(0.5)
    b_m = (-16.0 * q_m - 8.0 * dq_m) * (1 + 0.1 * sq)
    g_m = 0.5 * (1 + 0.2 * math.sin(q_m))
    b_s = (-10.0 * q_s - 4.0 * dq_s) * (1 + 0.3 * 0.0)
    g_s = 0.6 * (1 + 0.4 * math.sin(q_s))
    tau_ext = 2.0 * 1.0
    muscle = 0.25 * dds_r + 10.0 * (ds_r - ds_h) + 100.0 * (s_r - s_h) - 0.5 * -push_h
    want = (0.5 * push_h - b_m - g_m - tau_ext, -push_h + muscle, -0.4 * push_e - b_s - g_s - tau_ext, push_e)
    assert qfrc == pytest.approx(want, rel=1e-9, abs=1e-9)
    assert out[7] == pytest.approx(0.1195, abs=1e-15)  # s_e from the slide's zero
