"""teleop_mj.laws.passivity: one TDPA port, step by step, its bookkeeping by hand: E_in and E_out summed step by
step, W = E_in there - E_out here + E_pc, the controllers dissipating exactly the deficit (or their cap), the drift
compensation spending only the surplus. (Where this step's own output enters W is the observer's timing: the
deficits here are built in steps where the port cannot act, so the checks hold whichever step counts it.)"""

import math

import pytest

from teleop_mj.laws import passivity as tdpa

T = 1e-3
INF = math.inf


def port(admittance=False, a_max=INF, dv_max=INF, act=True, drift_tau=0.0):
    return tdpa.Port(1.0 if admittance else 0.0, T, a_max, dv_max, 1.0 if act else 0.0, drift_tau)


def test_the_energies_are_summed_and_a_deficit_is_dissipated_at_once():
    c, s = port(), tdpa.ZERO
    s = tdpa.step(c, s, 2.0, 0.0, 1.0, 2.0, 0.0, 0.0)  # 2 W in
    assert (s.E_in, s.E_out, s.E_pc, s.W, s.damping) == (2.0 * T, 0.0, 0.0, 0.0, 0.0)
    s = tdpa.step(c, s, 0.0, 5.0, -2.5, 0.0, 3e-3, 0.0)  # 5 W out at v = 0 (nothing to damp); 3 mJ in there
    assert (s.E_in, s.E_out, s.E_pc, s.damping) == (2.0 * T, 5.0 * T, 0.0, 0.0)
    # W = 3 mJ - 5 mJ at v = 2 m/s: the controller dissipates the 2 mJ at once, a = 2 mJ / (T v^2) = 0.5 N s/m
    s = tdpa.step(c, s, 0.0, 0.0, 0.0, 2.0, 3e-3, 0.0)
    assert s.damping == pytest.approx(0.5, rel=1e-12) and s.E_pc == pytest.approx(2e-3, rel=1e-12)
    assert s.W == pytest.approx(0.0, abs=1e-18) and (s.E_in, s.E_out) == (2.0 * T, 5.0 * T)
    s = tdpa.step(c, s, 0.0, 0.0, 0.0, 2.0, 3e-3, 0.0)  # balanced: nothing more to do
    assert s.damping == 0.0 and s.E_pc == pytest.approx(2e-3, rel=1e-12)


def test_the_impedance_controller_dissipates_exactly_the_deficit():
    """W = 1 mJ - 5 mJ < 0 at v = 2 m/s: a = 4 mJ / (T v^2) = 1 N s/m, E_pc = a v^2 T = 4 mJ, W after = 0."""
    c = port()
    s = tdpa.ZERO._replace(E_out=5e-3)
    s = tdpa.step(c, s, 0.0, 0.0, -3.0, 2.0, 1e-3, 0.0)
    assert s.damping == pytest.approx(1.0, rel=1e-12) and s.capped == 0.0
    assert s.E_pc == pytest.approx(4e-3, rel=1e-12) and s.W == pytest.approx(0.0, abs=1e-18)


def test_a_capped_controller_leaves_the_rest_of_the_deficit_in_w():
    c = port(a_max=0.25)
    s = tdpa.step(c, tdpa.ZERO._replace(E_out=5e-3), 0.0, 0.0, -3.0, 2.0, 1e-3, 0.0)
    assert (s.damping, s.capped) == (0.25, 1.0)
    assert s.E_pc == pytest.approx(0.25 * 4.0 * T, rel=1e-12) and s.W == pytest.approx(-4e-3 + 1e-3, rel=1e-12)


def test_the_admittance_controller_acts_on_the_force_within_dv_max():
    """c = -W / (T F^2): at F = 4 N, W = -4 mJ: c = 0.25 m/(N s), |c F| = 1 m/s; capped at dv_max = 0.5 m/s."""
    s0 = tdpa.ZERO._replace(E_out=5e-3)
    s = tdpa.step(port(admittance=True), s0, 0.0, 0.0, 4.0, 0.0, 1e-3, 0.0)
    assert s.damping == pytest.approx(0.25, rel=1e-12) and s.W == pytest.approx(0.0, abs=1e-18)
    s = tdpa.step(port(admittance=True, dv_max=0.5), s0, 0.0, 0.0, 4.0, 0.0, 1e-3, 0.0)
    assert s.damping == pytest.approx(0.5 / 4.0, rel=1e-12) and s.capped == 1.0
    assert s.W == pytest.approx(-4e-3 + 0.125 * 16.0 * T, rel=1e-12)


def test_no_motion_no_damping_and_an_observer_only_port_never_acts():
    s0 = tdpa.ZERO._replace(E_out=5e-3)
    s = tdpa.step(port(), s0, 0.0, 0.0, -3.0, 0.0, 1e-3, 0.0)  # v = 0: the deficit waits in W
    assert (s.damping, s.E_pc) == (0.0, 0.0) and s.W == pytest.approx(-4e-3, rel=1e-12)
    s = tdpa.step(port(act=False), s0, 0.0, 0.0, -3.0, 2.0, 1e-3, 0.0)
    assert (s.damping, s.E_pc) == (0.0, 0.0) and s.W == pytest.approx(-4e-3, rel=1e-12)


def test_the_drift_compensation_spends_no_more_than_the_surplus():
    """dv_d = -drift / drift_tau, its energy F dv_d T at most W: with W = 1 mJ and F dv_d T = -(2 N)(-0.1 m/s)T
    = 0.2 mJ it is taken whole (E_pc -= 0.2 mJ); with W = 0.05 mJ it is scaled to spend exactly W."""
    c = port(admittance=True, drift_tau=0.1)
    s = tdpa.step(c, tdpa.ZERO, 0.0, 0.0, 2.0, 0.0, 1e-3, 0.01)
    assert s.dv_drift == pytest.approx(-0.1, rel=1e-15) and s.E_pc == pytest.approx(2.0 * 0.1 * T, rel=1e-12)
    s = tdpa.step(c, tdpa.ZERO, 0.0, 0.0, -2.0, 0.0, 5e-5, 0.01)  # the pull takes energy: F dv_d T = 0.2 mJ > W
    assert s.dv_drift == pytest.approx(-0.1 * 5e-5 / 2e-4, rel=1e-12) and s.W == pytest.approx(0.0, abs=1e-18)
    s = tdpa.step(c, tdpa.ZERO, 0.0, 0.0, -2.0, 0.0, 1.5e-4, 0.01)  # a surplus between half and all of it
    assert s.dv_drift == pytest.approx(-0.1 * 1.5e-4 / 2e-4, rel=1e-12) and s.W == pytest.approx(0.0, abs=1e-18)


def test_split_puts_positive_power_in_and_negative_out():
    assert tdpa.split(2.0, 3.0) == (6.0, 0.0, 2.0, 3.0)
    assert tdpa.split(-2.0, 3.0) == (0.0, 6.0, -2.0, 3.0)
    assert tdpa.split(0.0, 3.0) == (0.0, 0.0, 0.0, 3.0)
