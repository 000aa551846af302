"""ENDOB (eqs. 19-25): gains, error dynamics (Theorem 1) and the Euler-discretised observer."""

import math

import numpy as np
import pytest

from teleop_mj.control.observer import ENDOB, binomial_gains, error_matrix, euler_transient, max_pole_step

DT = 1e-4


def test_binomial_gains_values():
    o = 7.5
    assert binomial_gains(3, o) == pytest.approx([3 * o, 3 * o**2, o**3], rel=1e-15)
    assert binomial_gains(1, o) == [o]
    # the paper's Sect. 4.1 gains
    assert binomial_gains(3, 100.0) == pytest.approx([300.0, 3e4, 1e6], rel=1e-15)
    assert binomial_gains(3, 200.0) == pytest.approx([600.0, 1.2e5, 8e6], rel=1e-15)


@pytest.mark.parametrize("r", range(1, 7))
def test_error_matrix_characteristic_polynomial_is_s_plus_o_to_the_r(r):
    """eq. (23): |sI - A_e| = s^r + l^1 s^(r-1) + ... + l^r, here (s + o)^r."""
    o = 3.0
    gains = binomial_gains(r, o)
    a_e = error_matrix(gains)
    assert a_e.shape == (r, r)
    np.testing.assert_allclose(np.poly(a_e), [1.0, *gains], rtol=1e-6)
    np.testing.assert_allclose(np.poly(a_e), np.poly([-o] * r), rtol=1e-6)


def simulate(r, d_coeffs, duration=0.5, o=100.0):
    """Plant y' = v + d(t) (forward Euler, as the observer), known v; returns t, d_hat - d, d."""
    obs = ENDOB(binomial_gains(r, o), DT)
    n = int(round(duration / DT))
    t = np.arange(n) * DT
    d = np.polyval(d_coeffs, t)
    v = 2.0 * np.sin(7.0 * t) + 0.5
    y, err = 0.3, np.empty(n)
    for k in range(n):
        err[k] = obs.estimate(y) - d[k]
        obs.update(v[k])
        y += DT * (v[k] + d[k])
    return t, err, d


@pytest.mark.parametrize("r, d_coeffs", [
    (1, [3.0]),                      # constant
    (2, [4.0, 1.0]),                 # ramp
    (3, [-5.0, 4.0, 1.0]),           # parabola
    (4, [6.0, -5.0, 4.0, 1.0]),      # cubic
])
def test_order_r_tracks_polynomial_of_degree_below_r_exactly(r, d_coeffs):
    t, err, d = simulate(r, d_coeffs)
    assert abs(err[0]) > 0.1                         # it starts wrong (z = 0) ...
    tail = t >= 0.4                                   # ... and after ~40 time constants 1/o
    assert np.max(np.abs(err[tail])) <= 1e-9 * np.max(np.abs(d[tail]))


@pytest.mark.parametrize("r, d_coeffs, lag", [
    (1, [4.0, 1.0], -4.0 / 100),                  # ramp: d_hat lags by slope / o
    (2, [-5.0, 4.0, 1.0], 10.0 / 100**2),         # parabola: error -d'' / o^2
    (3, [6.0, -5.0, 4.0, 1.0], -36.0 / 100**3),   # cubic: error d''' / o^3
])
def test_too_low_order_leaves_a_steady_lag(r, d_coeffs, lag):
    _, err, d = simulate(r, d_coeffs)
    assert err[-1] == pytest.approx(lag, rel=1e-3)
    assert abs(err[-1]) > 1e3 * 1e-9 * np.max(np.abs(d))   # far above the exact-order residual


def test_reset_makes_the_next_estimate_exactly_zero():
    obs = ENDOB(binomial_gains(3, 100.0), DT)
    for k in range(50):
        obs.estimate(0.01 * k)
        obs.update(5.0)
    assert obs.estimate(0.5) != 0.0
    for y in (0.0, 0.123456789, -3.7e4):
        obs.reset(y)
        assert obs.estimate(y) == 0.0
        assert obs.d_hat == 0.0


def test_update_is_euler_step_of_eq_19():
    gains = binomial_gains(3, 50.0)
    obs = ENDOB(gains, DT)
    obs.z = [0.1, -2.0, 30.0]
    y, v = 0.7, -1.3
    eps = [z + l * y for z, l in zip(obs.z, gains)]
    assert obs.estimate(y) == pytest.approx(eps[0], rel=1e-15)
    obs.update(v)
    shift = [eps[1], eps[2], 0.0]
    want = [z + DT * (s - l * (eps[0] + v)) for z, s, l in zip([0.1, -2.0, 30.0], shift, gains)]
    np.testing.assert_allclose(obs.z, want, rtol=1e-14)


def _transient_by_iteration(oT, r, steps=3000):
    """Peak |d_hat error| of e_{k+1} = (I + T A_e) e_k from e_0 = (1, 0, ...), iterated in the scaled coordinates
    e_i / o^i (where I + T A_e depends on oT only): an independent check of the closed form."""
    m = np.eye(r) + oT * error_matrix(binomial_gains(r, 1.0))
    e, peak = np.eye(r)[:, 0], 1.0
    for _ in range(steps):
        e = m @ e
        peak = max(peak, abs(e[0]))
    return peak


@pytest.mark.parametrize("r", range(1, 9))
def test_euler_transient_closed_form_matches_the_recursion(r):
    for oT in (0.02, 0.1, 0.3, min(2.0 / r, 1.0), 0.5, 0.8, 1.0, 1.5, 1.9):
        # beyond o T = 1 the terms alternate and cancel: both sums lose digits (only error messages use them)
        rel = 1e-9 if oT <= 1.0 else 1e-4
        assert euler_transient(oT, r) == pytest.approx(_transient_by_iteration(oT, r), rel=rel), oT


def test_euler_transient_at_the_old_limit_is_large():
    """The issue's numbers: at o T = 1.9 (accepted by the old o T < 2) an initial error grows 114x (r = 3),
    3.3e4x (r = 5); even at o T = 1 (deadbeat) it is 2x (r = 3) and 35x (r = 8)."""
    assert euler_transient(1.9, 3) == pytest.approx(113.92, rel=1e-4)
    assert euler_transient(1.9, 5) == pytest.approx(3.29e4, rel=1e-3)
    assert euler_transient(1.0, 3) == pytest.approx(2.0) and euler_transient(1.0, 8) == pytest.approx(35.0)


@pytest.mark.parametrize("r", range(1, 9))
def test_the_allowed_margin_has_no_overshoot_and_no_oscillation(r):
    """Every o T up to max_pole_step(r) = min(1, 2/r): pole 1 - o T >= 0, peak error exactly the initial one
    (the continuous observer's); 5% beyond it (r >= 3) the error overshoots, as at the first step 1 - r o T."""
    x_max = max_pole_step(r)
    assert x_max == min(1.0, 2.0 / r)  # so the pole 1 - o T >= 0
    for f in np.linspace(0.01, 1.0, 40):
        assert _transient_by_iteration(f * x_max, r) <= 1.0 + 1e-12, f
    if r >= 3:
        assert _transient_by_iteration(1.05 * x_max, r) > 1.04


def test_largest_allowed_pole_is_accepted_and_just_above_is_refused():
    for r in (1, 3, 8):
        o = max_pole_step(r) / DT
        ENDOB(binomial_gains(r, o), DT)
        with pytest.raises(ValueError, match=f"r = {r}, all poles at"):
            ENDOB(binomial_gains(r, 1.001 * o), DT)
    with pytest.raises(ValueError, match=r"o dt = 1.9 > 1 = min\(1, 2/r\).*pole 1 - oT = -0.9 is negative"):
        ENDOB(binomial_gains(1, 1.9 / DT), DT)  # the old o dt < 2 took it: the error alternates in sign


@pytest.mark.parametrize("gains, dt, match", [
    ([], DT, "at least one gain"),
    ([-1.0], DT, "not Hurwitz"),
    ([1.0, -1.0], DT, "not Hurwitz"),
    ([0.0], DT, "not Hurwitz"),                       # pole on the imaginary axis
    ([1.0], 0.0, "dt = 0"),
    ([1.0], -1e-4, "dt = -0.0001"),
    ([1.0], math.nan, "dt = nan"),
    (binomial_gains(1, 3e4), DT, "o dt = 3 > 1"),      # o dt = 3: Euler unstable
    (binomial_gains(3, 2.5e4), DT, "o dt = 2.5 > 0.6667"),
    ([1.0, 1e9], DT, "unstable"),                      # not binomial: poles -0.5 +- 3.2e4 i, |1 + dt p| > 1
])
def test_bad_observer_raises(gains, dt, match):
    with pytest.raises(ValueError, match=match):
        ENDOB(gains, dt)


@pytest.mark.parametrize("r, o, match", [(0, 1.0, "r = 0"), (-2, 1.0, "r = -2"),
                                         (2, -1.0, "o = -1"), (2, 0.0, "o = 0"), (2, math.nan, "o = nan")])
def test_bad_binomial_gains_raise(r, o, match):
    with pytest.raises(ValueError, match=match):
        binomial_gains(r, o)


@pytest.mark.parametrize("r", [1, 2, 3])
def test_unrolled_observer_matches_the_generic_one(r):
    """ENDOB3 (the control loop's fast path) against the generic list implementation, step by step."""
    from teleop_mj.control.observer import ENDOB3, make_observer

    gains = binomial_gains(r, 150.0)
    fast, slow = make_observer(gains, DT), ENDOB(gains, DT)
    assert isinstance(fast, ENDOB3)
    rng = np.random.default_rng(r)
    fast.reset(0.3), slow.reset(0.3)
    for y, v in rng.normal(size=(3000, 2)):
        assert fast.estimate(y) == pytest.approx(slow.estimate(y), rel=1e-12, abs=1e-12)
        fast.update(v), slow.update(v)
    np.testing.assert_allclose(fast.z, slow.z, rtol=1e-12)
    assert len(fast.z) == r and len(fast.eps) == r
    assert isinstance(make_observer(binomial_gains(4, 10.0), DT), ENDOB) and not isinstance(
        make_observer(binomial_gains(4, 10.0), DT), ENDOB3)
