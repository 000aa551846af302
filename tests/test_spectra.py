"""The Welch / H1 estimator against closed forms."""

import numpy as np
import pytest

from teleop_mj.analysis.spectra import FRF, h1, ratio, welch
from teleop_mj.physics.operator import multisine_lines, schroeder_phases


def _spring_damper_record(K, D, *, fs=2000.0, f_lo=1.0, f_hi=50.0, periods=8, noise=0.0, seed=0):
    """A multisine velocity v, its position x (integrated numerically) and F = K x + D v (+ noise)."""
    n = int(fs / f_lo) * periods
    t = np.arange(n) / fs
    lines = multisine_lines(f_lo, f_hi)
    phase = schroeder_phases(len(lines))
    v = np.sin(2 * np.pi * np.outer(t, lines) + phase).sum(axis=1) * 0.01
    # trapezoidal integration of v from x(0) = 0; the constant it leaves is the detrend's to remove
    x = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) / fs)])
    F = K * x + D * v
    rng = np.random.default_rng(seed)
    F = F + noise * F.std() * rng.standard_normal(n)
    return v, F, fs, lines


@pytest.mark.parametrize("noise", [0.0, 0.05])
def test_spring_damper_identified_within_2_percent_and_2_degrees(noise):
    K, D = 3000.0, 20.0
    v, F, fs, lines = _spring_damper_record(K, D, noise=noise)
    frf = h1(v, F, fs, int(fs), window_name="boxcar", overlap=0.0, detrend="constant")
    k = np.rint(lines).astype(int)
    est = frf.at(k)
    w = 2 * np.pi * est.f
    # the closed form, with the trapezoid's own integrator (w dt / 2) / tan(w dt / 2) at this fs
    dt = 1 / fs
    trap = (w * dt / 2) / np.tan(w * dt / 2)
    exact = D + K * trap / (1j * w)
    good = est.coherence > 0.99
    assert good.sum() >= 0.9 * len(lines)
    mag_err = np.abs(np.abs(est.H[good]) / np.abs(exact[good]) - 1)
    ph_err = np.abs(np.degrees(np.angle(est.H[good] / exact[good])))
    assert mag_err.max() < 0.02
    assert ph_err.max() < 2.0
    if noise == 0.0:
        assert mag_err.max() < 1e-6  # leakage-free: a whole number of periods on the bins


def test_spring_damper_with_hann_window_and_a_continuous_closed_form():
    """Hann, 50 % overlap, the continuous K / (j w) + D: still within 2 % / 2 deg where coherent.

    Bins of 0.25 Hz put the 0.5 Hz lines on every other bin: Hann spreads a line over its two
    neighbours only, so no line leaks into another's bin."""
    K, D = 3000.0, 20.0
    v, F, fs, lines = _spring_damper_record(K, D, fs=5000.0, f_lo=0.5, f_hi=40, periods=12, noise=0.02)
    frf = h1(v, F, fs, int(4 * fs), window_name="hann", overlap=0.5, detrend="constant")
    est = frf.at(np.rint(lines / 0.25).astype(int))
    exact = D + K / (1j * 2 * np.pi * est.f)
    good = est.coherence > 0.99
    assert good.sum() >= 0.8 * len(lines)
    assert np.abs(np.abs(est.H[good]) / np.abs(exact[good]) - 1).max() < 0.02
    assert np.abs(np.degrees(np.angle(est.H[good] / exact[good]))).max() < 2.0


def test_coherence_flags_noise_and_unexcited_bins():
    v, F, fs, lines = _spring_damper_record(3000.0, 20.0, f_hi=20.0, noise=3.0)
    frf = h1(v, F, fs, int(fs), window_name="boxcar", overlap=0.0, detrend="constant")
    unexcited = np.arange(25, 100)  # no line above 20 Hz
    assert (frf.coherence[unexcited] < 0.9).all()
    assert not frf.reliable()[unexcited].any()
    clean = h1(*_spring_damper_record(3000.0, 20.0, f_hi=20.0)[:2], fs, int(fs), window_name="boxcar", overlap=0, detrend="constant")
    assert (clean.coherence[1:21] > 0.999).all()


def test_welch_density_integrates_to_the_variance():
    rng = np.random.default_rng(1)
    x = rng.standard_normal(200_000)
    sp = welch(x, x, 1000.0, 1024)
    df = sp.f[1] - sp.f[0]
    assert sp.S_uu.sum() * df == pytest.approx(1.0, rel=0.03)
    assert np.allclose(sp.S_uy.real, sp.S_uu) and np.allclose(sp.S_uy.imag, 0.0)


def test_cross_spectrum_sign_convention_is_conj_u_times_y():
    """y lagging u by a quarter period: H1 = y / u has phase -90 degrees."""
    fs, f = 1000.0, 10.0
    t = np.arange(10_000) / fs
    u, y = np.sin(2 * np.pi * f * t), np.sin(2 * np.pi * f * t - np.pi / 2)
    frf = h1(u, y, fs, 1000, window_name="boxcar", overlap=0.0, detrend="constant")
    assert np.degrees(np.angle(frf.H[10])) == pytest.approx(-90.0, abs=1e-6)


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="shorter than one segment"):
        h1(np.zeros(10), np.zeros(10), 1.0, 100)
    with pytest.raises(ValueError, match="differ in length"):
        h1(np.zeros(100), np.zeros(99), 1.0, 10)
    with pytest.raises(ValueError, match="window"):
        h1(np.zeros(100), np.zeros(100), 1.0, 10, window_name="flat")
    a = FRF(f=np.array([1.0, 2.0]), H=np.ones(2), coherence=np.ones(2))
    b = FRF(f=np.array([1.0, 3.0]), H=np.ones(2), coherence=np.ones(2))
    with pytest.raises(ValueError, match="frequency grids"):
        ratio(a, b)
