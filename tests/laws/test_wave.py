"""teleop_mj.laws.wave: the transform of a power pair into waves, u^2 - w^2 = 2 F v, its inverse, and the two
ends' solutions of it."""

import math

import numpy as np
import pytest

from teleop_mj.laws.wave import master_end, power_pair, slave_end, waves


@pytest.mark.parametrize("b", [0.3, 1.0, 500.0])
def test_energy_identity_and_inverse(b):
    rng = np.random.default_rng(1)
    for F, v in rng.normal(size=(50, 2)) * (30.0, 0.1):
        u, w = waves(F, v, b)
        assert u * u - w * w == pytest.approx(2.0 * F * v, rel=1e-12, abs=1e-12)
        F2, v2 = power_pair(u, w, b)
        assert (F2, v2) == pytest.approx((F, v), rel=1e-12, abs=1e-12)


def test_ends_solve_the_transform():
    b, v, w = 40.0, 0.07, -1.3
    F, u = master_end(v, w, b)
    assert waves(F, v, b) == pytest.approx((u, w))
    u, F_s = 2.1, 12.0
    v_s, w = slave_end(u, F_s, b)
    assert waves(F_s, v_s, b) == pytest.approx((u, w))  # power out of the channel: F_s v_s


@pytest.mark.parametrize("b", [0.5, 500.0])
def test_the_waves_of_a_power_pair_by_hand(b):
    """u = (b v + F) / sqrt(2 b), w = (b v - F) / sqrt(2 b): at F = 0 the waves are equal (no power), at v = 0
    opposite; a pure impedance F = b v sends no wave back (w = 0: the matched termination)."""
    r = math.sqrt(2 * b)
    assert waves(0.0, 0.3, b) == pytest.approx((b * 0.3 / r, b * 0.3 / r), rel=1e-15)
    assert waves(7.0, 0.0, b) == pytest.approx((7.0 / r, -7.0 / r), rel=1e-15)
    u, w = waves(b * 0.3, 0.3, b)
    assert w == 0.0 and u == pytest.approx(r * 0.3, rel=1e-15)
    F, u = master_end(0.3, 0.0, b)  # nothing comes back: the master feels its own wave impedance
    assert F == pytest.approx(b * 0.3, rel=1e-15) and u == pytest.approx(r * 0.3, rel=1e-15)
