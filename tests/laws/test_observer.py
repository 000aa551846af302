"""teleop_mj.laws.observer: the Euler-discretised ENDOB (19)-(20) called directly. Driven by a disturbance that is
a polynomial of order below r, its estimate converges to it exactly (to round-off); one order short, it lags."""

import math

import numpy as np
import pytest

from teleop_mj.laws import observer as obs

DT = 1e-3


def observer(r, o, *, unroll=None):
    L = tuple(math.comb(r, i) * o**i for i in range(1, r + 1)) + (0.0,) * (obs.WIDTH - r)
    return obs.Spec(True, r <= 3 if unroll is None else unroll, r, DT), L


def run(r, d, o=40.0, n=3000, unroll=None):
    """d_hat at every step of y' = v + d(t) (Euler, v a known input), and d at the same steps."""
    spec, L = observer(r, o, unroll=unroll)
    y = 0.3
    state = obs.reset(spec, L, y)
    est, true = [], []
    for k in range(n):
        t = k * DT
        v = math.sin(3 * t)
        state = obs.estimate(spec, state, L, y)
        est.append(state[1][0])
        true.append(d(t))
        state = obs.update(spec, state, L, v)
        y += DT * (v + d(t))
    return np.array(est), np.array(true)


@pytest.mark.parametrize("r, coeffs", [(1, (2.0,)), (2, (2.0, -3.0)), (3, (2.0, -3.0, 1.5)),
                                       (5, (1.0, 0.5, -0.2, 0.05, -0.01)), (8, (1.0, -1.0, 0.3, 0.1))])
def test_a_polynomial_of_order_below_r_is_estimated_exactly_once_the_transient_has_gone(r, coeffs):
    """d(t) = sum c_i t^i, degree < r: the discrete chain eps_i <- eps_i + T eps_(i+1) holds such a polynomial
    exactly, so the error decays as (1 - o T)^k and then is round-off."""
    est, true = run(r, lambda t: sum(c * t**i for i, c in enumerate(coeffs)))
    assert abs(est[0]) == 0.0  # a reset starts from 0
    assert np.abs(est[-500:] - true[-500:]).max() < 1e-9 * max(1.0, np.abs(true).max())
    assert np.abs(est[:50] - true[:50]).max() > 0.1  # it did start away from it


@pytest.mark.parametrize("r", [1, 2, 3])
def test_a_polynomial_of_order_r_leaves_a_steady_lag(r):
    """One degree too many, d = t^r: the estimate follows with a constant lag, r! / o^r (all poles at -o)."""
    o = 40.0
    est, true = run(r, lambda t: t**r, o=o)
    err = est[-500:] - true[-500:]
    np.testing.assert_allclose(err, -math.factorial(r) / o**r, rtol=1e-3)


@pytest.mark.parametrize("r", [1, 2, 3])
def test_the_unrolled_rows_are_the_generic_observer_bit_for_bit(r):
    d = lambda t: 1.0 + 2.0 * t - t * t  # noqa: E731
    a, _ = run(r, d, unroll=True)
    b, _ = run(r, d, unroll=False)
    assert np.array_equal(a, b)


def test_one_update_is_the_euler_step_of_eq_20():
    """z <- z + T (eps_(i+1) - l^i (eps_0 + v)), eps_r = 0; an order below WIDTH keeps its unused rows at 0."""
    spec, L = observer(3, 10.0)
    z = (0.1, -0.2, 0.3) + (0.0,) * 5
    state = obs.estimate(spec, (z, obs.ZERO), L, 0.5)
    e = state[1]
    assert e[:3] == tuple(z[i] + L[i] * 0.5 for i in range(3)) and e[3:] == (0.0,) * 5
    z2, _ = obs.update(spec, state, L, 0.7)
    w = e[0] + 0.7
    assert z2 == (z[0] + DT * (e[1] - L[0] * w), z[1] + DT * (e[2] - L[1] * w), z[2] - DT * L[2] * w) + (0.0,) * 5
