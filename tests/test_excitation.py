"""operator.excitation: the signal added to the desired path s_h^r, and "none" leaving runs unchanged."""

import math

import numpy as np
import pytest

from teleop_mj.params import Operator
from teleop_mj.physics.operator import Excitation, base_path, desired_path, multisine_lines, schroeder_phases
from teleop_mj.physics.plant import LiftPlant
from teleop_mj.scenario import preset
from teleop_mj.engine import simulate

LIFT = preset("lift")


def test_none_is_the_papers_path_exactly():
    """No excitation: the desired path is the law's paper path itself (its closed form: tests/laws/test_operator.py)."""
    op = Operator()
    for t in (0.0, 0.3, 4.999, 5.0, 7.2, 10.0, 12.0):
        assert desired_path(op, t) == base_path(op, t)


def test_none_leaves_a_run_bit_identical_whatever_the_other_excitation_keys():
    sc = LIFT.replace({"sim.duration": 0.3})
    other = sc.replace({"operator.exc_amp": 0.01, "operator.exc_f_lo": 3.0, "operator.exc_f_hi": 30.0,
                        "operator.exc_t0": 0.0, "operator.exc_fade": 0.0})
    a, b = simulate(sc, "endob"), simulate(other, "endob")
    for k in a.signals:
        assert np.array_equal(a[k], b[k]), k


def test_the_plant_adds_the_excitation_to_the_logged_desired_path():
    sc = LIFT.replace({"sim.duration": 0.3, "operator.excitation": "multisine", "operator.exc_t0": 0.05,
                       "operator.exc_fade": 0.1})
    r = simulate(sc, "endob")
    ex = Excitation(sc.operator)
    want = np.array([base_path(sc.operator, t)[0] + ex(t)[0] for t in r.t])
    assert np.allclose(r["s_h_ref"], want, rtol=0, atol=1e-15)
    assert np.abs(r["s_h_ref"] - [base_path(sc.operator, t)[0] for t in r.t]).max() > 1e-4


@pytest.mark.parametrize("kind", ["multisine", "chirp"])
def test_derivatives_are_those_of_the_signal(kind):
    """dx and ddx match central differences of x, through the fades too (eq. (4)'s feedforward)."""
    op = Operator(excitation=kind, exc_t0=0.2, exc_fade=0.3, exc_sweep=2.0, exc_f_lo=1.0, exc_f_hi=8.0)
    ex = Excitation(op)
    h = 1e-5
    for t in np.linspace(0.0, 2.5, 251):
        x, dx, ddx = ex(t)
        xp, xm = ex(t + h)[0], ex(t - h)[0]
        assert dx == pytest.approx((xp - xm) / (2 * h), abs=1e-6 * max(1.0, abs(dx)) + 1e-9)
        dxp, dxm = ex(t + h)[1], ex(t - h)[1]
        assert ddx == pytest.approx((dxp - dxm) / (2 * h), abs=1e-5 * max(1.0, abs(ddx)) + 1e-7)
    assert ex(0.1) == (0.0, 0.0, 0.0)  # before exc_t0
    if kind == "chirp":
        assert ex(2.3) == (0.0, 0.0, 0.0)  # after the sweep


def test_multisine_peak_lines_and_amplitudes():
    op = Operator(excitation="multisine", exc_amp=1e-3, exc_f_lo=0.5, exc_f_hi=10.0, exc_fade=0.0)
    ex = Excitation(op)
    fs, period = 2000, 2.0
    t = np.arange(int(fs * period)) / fs
    x = np.array([ex(ti)[0] for ti in t])
    assert np.abs(x).max() == pytest.approx(1e-3, rel=2e-3)
    X = np.abs(np.fft.rfft(x)) * 2 / len(x)
    k = np.rint(multisine_lines(0.5, 10.0) / 0.5).astype(int)
    assert np.allclose(k, np.arange(1, 21))
    # equal velocity per line: amplitude ~ 1/k, and nothing off the lines
    assert np.allclose(X[k] * k, X[k[0]], rtol=1e-9)
    off = np.setdiff1d(np.arange(len(X)), k)
    assert X[off].max() < 1e-12


@pytest.mark.parametrize("overrides, key", [
    ({"operator.excitation": "square"}, "operator.excitation"),
    ({"operator.excitation": "multisine", "operator.exc_f_hi": 1.0}, "operator.exc_f_hi"),
    ({"operator.excitation": "multisine", "operator.exc_f_lo": 0.001}, "operator.exc_f_hi / operator.exc_f_lo"),
    ({"operator.excitation": "chirp", "operator.exc_fade": 3.0, "operator.exc_sweep": 5.0}, "operator.exc_fade"),
    ({"operator.exc_amp": -1e-3}, "operator.exc_amp"),
])
def test_bad_excitation_keys_are_refused_naming_the_key(overrides, key):
    with pytest.raises(ValueError, match=key.replace(".", r"\.")):
        LIFT.replace(overrides)


def _slow(op, t):
    """x(t) of the multisine the obvious way, from the docstring: lines k f_lo of amplitude ~ 1/k, Schroeder's
    phases, the smoother-step fade w = 6u^5 - 15u^4 + 10u^3 written out."""
    ex = Excitation(op)  # only its peak scaling (the amplitude of the lowest line) is taken from it
    tau = t - op.exc_t0
    if tau < 0:
        return 0.0
    u = min(tau / op.exc_fade, 1.0)
    w = 6 * u**5 - 15 * u**4 + 10 * u**3
    K = int(op.exc_f_hi / op.exc_f_lo + 1e-9)
    phi = schroeder_phases(K)
    return w * sum(ex.line_amp / k * math.sin(2 * math.pi * k * op.exc_f_lo * tau + phi[k - 1]) for k in range(1, K + 1))


@pytest.mark.parametrize("kind", ["multisine", "chirp"])
def test_a_table_from_a_later_step_is_the_same_rows_of_the_table_from_0(kind):
    """Excitation.table(dt, n, k0): rows k0 .. k0 + n - 1, bit for bit the rows of the table from step 0, across
    the blocks it is built in (k0 and n not multiples of TABLE_BLOCK) and from a step other than 0."""
    from teleop_mj.physics.operator import TABLE_BLOCK

    op = LIFT.replace({"operator.excitation": kind, "operator.exc_t0": 0.05, "operator.exc_fade": 0.1,
                       "operator.exc_sweep": 1.5, "operator.exc_f_lo": 2.0, "operator.exc_f_hi": 40.0}).operator
    ex, dt = Excitation(op), 1e-4
    k0, n = 5 * TABLE_BLOCK // 4 + 3, TABLE_BLOCK + 123
    full = ex.table(dt, k0 + n)
    part = ex.table(dt, n, k0)
    assert np.array_equal(part, full[k0:])
    assert np.array_equal(ex.table(dt, 1, k0 + 7)[0], full[k0 + 7])
    assert np.abs(part[:, 0]).max() > 0.5 * op.exc_amp  # the rows compared are excited ones


def test_past_its_table_the_plant_reads_the_excitation_at_its_own_step():
    """A plant stepped past sim.duration (a Gymnasium episode can be) reads each step's own row of the excitation:
    s_h^r is the paper's path plus x(k dt) at every step, before and after the run's end."""
    sc = LIFT.replace({"sim.duration": 0.01, "operator.excitation": "multisine", "operator.exc_t0": 0.0,
                       "operator.exc_fade": 0.002, "operator.exc_f_lo": 20.0, "operator.exc_f_hi": 200.0})
    p = LiftPlant(sc)
    ex, op, dt = Excitation(sc.operator), sc.operator, sc.sim.dt
    n_run = int(round(sc.sim.duration / dt)) + 1  # the steps of the run: what a table of the whole run holds
    got = []
    for _ in range(160):
        p.advance(0.0, 0.0)
        got.append((p.k, p.s_h_ref))
    ks = np.array([k for k, _ in got])
    want = np.array([base_path(op, k * dt)[0] for k in ks]) + ex.at(ks * dt)[:, 0]
    assert ks[-1] > n_run + 50
    np.testing.assert_allclose([s for _, s in got], want, rtol=0, atol=1e-15)
    late = ks >= n_run
    assert np.abs(ex.at(ks[late] * dt)[:, 0]).max() > 0.5 * op.exc_amp  # excited beyond the table too


def test_the_table_is_the_excitation_at_each_physics_step():
    """Row k of the table both engines read is x(k dt), against the signal written out the slow way."""
    sc = LIFT.replace({"sim.duration": 0.3, "operator.excitation": "multisine", "operator.exc_t0": 0.05,
                       "operator.exc_fade": 0.1, "operator.exc_f_lo": 2.0, "operator.exc_f_hi": 40.0})
    op, dt = sc.operator, sc.sim.dt
    table = LiftPlant(sc).excitation
    assert table.shape == (int(round(sc.sim.duration / dt)) + 1, 3)
    ks = np.arange(0, len(table), 97)
    want = np.array([_slow(op, k * dt) for k in ks])
    assert np.abs(table[ks, 0] - want).max() < 1e-15
    assert np.abs(want).max() > 0.5 * op.exc_amp
    # and the scalar form (the ODE reference's) agrees with it to rounding
    ex = Excitation(op)
    assert np.abs(np.array([ex(k * dt) for k in ks]) - table[ks]).max() < 1e-12
