"""teleop_mj.laws.rig: the range check (bounds included, NaN out), the sensors' noise draws, the computation
delay's ring."""

import math

import numpy as np
import pytest

from teleop_mj.laws import rig

MID = dict(q_m=0.0, q_s=0.0, s_h=0.0, s_e=0.0, dq_m=0.0, dq_s=0.0, f_h=-1.0, f_e=1.0, tau_m=0.0, tau_s=0.0)


@pytest.mark.parametrize("name", list(rig.BOUNDS))
def test_each_bound_is_inside_and_a_step_beyond_it_or_nan_is_out(name):
    lo, hi = rig.BOUNDS[name]
    for v, inside in ((lo, True), (hi, True), (math.nextafter(lo, -math.inf), False),
                      (math.nextafter(hi, math.inf), False), (math.nan, False)):
        assert rig.in_range(**{**MID, name: v}) is inside, (name, v)
    assert rig.in_range(**MID)


def test_the_sensors_read_the_truth_plus_draws_at_their_offset():
    w = np.arange(20.0) * 0.1
    assert rig.measured(1.0, 2.0, 3.0, 4.0, 5.0, 6.0, w, 6) == pytest.approx(
        (1.6, 2.7, 3.8, 4.9, 6.0, 7.1), rel=1e-15)


@pytest.mark.parametrize("D", [0, 1, 3])
def test_torques_computed_at_step_j_reach_the_motors_at_step_j_plus_d(D):
    ring = np.full(2 + 2 * D, np.nan)
    ring[2:] = 0.0  # the motors apply 0 before the first torques arrive
    applied = [rig.compute_delay(ring, 2, D, j, float(j + 1), -float(j + 1)) for j in range(8)]
    assert applied == [(0.0, 0.0) if j < D else (float(j - D + 1), -float(j - D + 1)) for j in range(8)]
    assert math.isnan(ring[0]) and math.isnan(ring[1])  # nothing written before ``at``
