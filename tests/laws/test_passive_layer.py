"""teleop_mj.laws.passive_layer, the law functions called directly: the observer counts the current sample with the
ports' signs, the controller never acts on a passive exchange, damps an exchange that generates energy by exactly its
deficit, and is capped by b_max and by the motor's headroom (the controller endob-passive: tests/test_passive_layer.py)."""

import math

import numpy as np
import pytest

from teleop_mj.laws import passive_layer as layer

T = 1e-4
MASTER = layer.Port(T, 0.5, 1.0, 0.0, math.inf, 500.0, 1.0)
SLAVE = layer.Port(T, 0.5, 0.2 * 0.04, 0.0, math.inf, 500.0, 1.0)


def exchange(master, slave, D):
    """Run both ports over the readings master[k], slave[k] = (q, dq, f) with each site's E_in reaching the other D
    steps later (the packet of step k is put together after its observe): the states and torques per step."""
    sm, ss = layer.ZERO, layer.ZERO
    sent_m, sent_s, out = [], [], []
    for k in range(len(master)):
        sm = layer.observe(MASTER, sm, *master[k])
        ss = layer.observe(SLAVE, ss, *slave[k])
        sent_m.append(sm.E_in)
        sent_s.append(ss.E_in)
        there_m = sent_s[k - D] if k >= D else 0.0
        there_s = sent_m[k - D] if k >= D else 0.0
        tau_m, sm = layer.control(MASTER, sm, there_m, master[k][1], 0.0)
        tau_s, ss = layer.control(SLAVE, ss, there_s, slave[k][1], 0.0)
        out.append((sm, ss, tau_m, tau_s))
    return out


def lossy_exchange(n=400, D=20):
    """A passive exchange: the hand pushes the master up (input), the slave gives the body less, D steps later."""
    t = np.arange(n) * T
    dq = 0.02 * (1.0 + np.sin(40 * t))  # >= 0: the master moves up under the hand's push
    master = [(0.0, float(v), -30.0) for v in dq]  # f_h = -30 N: P_h = 30 * 0.5 dq >= 0
    slave = [(0.0, 0.0, 0.0)] * D + [(0.0, 0.9 * float(v) / 0.2, 750.0) for v in dq[:n - D]]  # 90 % of it, late
    return master, slave


def test_the_observer_counts_this_sample_and_the_ports_signs():
    """P_h = -f_h ds_m enters at the master (f_h <= 0 pressing up while it rises); the slave giving the body power
    (f_e > 0 while it rises) leaves the two-port, scaled by alpha beta; the arc's ds = l cos(q) dq with sine."""
    s = layer.observe(MASTER, layer.ZERO, 0.0, 0.1, -20.0)
    assert s.E_in == 20.0 * 0.5 * 0.1 * T and s.E_out == 0.0 and s.p == 20.0 * 0.5 * 0.1
    s = layer.observe(SLAVE, layer.ZERO, 0.0, 0.1, 500.0)
    assert s.E_out == pytest.approx(0.2 * 0.04 * 500.0 * 0.5 * 0.1 * T, rel=1e-15) and s.E_in == 0.0
    arc = MASTER._replace(sine=1.0)
    assert layer.power(arc, 0.3, 0.1, -20.0) == -1.0 * -20.0 * (0.5 * math.cos(0.3) * 0.1)


def test_a_passive_exchange_never_makes_the_controller_act():
    out = exchange(*lossy_exchange(), D=20)
    assert all(sm.damping == 0.0 and ss.damping == 0.0 and tm == 0.0 and ts == 0.0 for sm, ss, tm, ts in out)
    assert min(sm.W + ss.W for sm, ss, _, _ in out) >= 0.0
    assert out[-1][1].E_out > 0.0  # the slave did give energy out: the test is not vacuous


def test_an_exchange_that_generates_energy_is_damped_by_exactly_its_deficit():
    """The master gives the hand energy (moves down under its push) with nothing from the slave: each step its
    damper b = -W / (T dq^2) books exactly the deficit it sees, and pushes against the motion."""
    n = 50
    master = [(0.0, -0.01, -30.0)] * n
    slave = [(0.0, 0.0, 0.0)] * n
    out = exchange(master, slave, D=5)
    for sm, _, tau_m, _ in out:
        assert sm.W < 0.0 and sm.damping > 0.0 and tau_m > 0.0  # up, against the downward motion
        assert tau_m == -sm.damping * -0.01
    E_pc = np.array([sm.E_pc for sm, _, _, _ in out])
    W = np.array([sm.W for sm, _, _, _ in out])
    # the readings here do not answer the damping, so the deficit grows until the motor's 500 N m binds
    headroom = 500.0 * 0.01 * T  # the most a 500 N m damper dissipates in one period at 0.01 rad/s
    booked = np.diff(E_pc, prepend=0.0)
    assert booked == pytest.approx(np.minimum(-W, headroom), rel=1e-9)
    assert [sm.capped for sm, _, _, _ in out] == [1.0 if -w > headroom * (1 + 1e-12) else 0.0 for w in W]
    assert (booked < -W * (1 - 1e-9)).any() and (np.abs(booked + W) <= 1e-9 * -W).any()  # both cases seen


def test_the_damping_is_capped_by_b_max_and_by_the_motor_s_headroom():
    master = [(0.0, -0.01, -30.0)] * 3
    s = layer.ZERO
    capped = MASTER._replace(b_max=100.0)
    for q, dq, f in master:
        s = layer.observe(capped, s, q, dq, f)
        tau, s = layer.control(capped, s, 0.0, dq, 0.0)
    assert s.damping == 100.0 and s.capped == 1.0 and tau == 1.0  # b_max: tau = 100 * 0.01
    s = layer.observe(MASTER, layer.ZERO, 0.0, -0.01, -30.0)
    tau, s = layer.control(MASTER, s, 0.0, -0.01, 499.0)  # the law already asks 499 N m of 500
    assert tau == pytest.approx(1.0, rel=1e-12) and s.capped == 1.0
    assert s.E_pc == pytest.approx(s.damping * 1e-4 * T, rel=1e-12)  # only what the motor applies is booked


def test_a_carried_deficit_waits_while_the_port_takes_energy_in():
    """W grows only by the other port's input: while the port takes energy in (p > 0) the deficit is carried and the
    damper is off (damping the hand's push would not restore W); it acts again when the port gives energy out."""
    master = [(0.0, -0.01, -30.0)] * 10 + [(0.0, 0.01, -30.0)] * 10 + [(0.0, -0.01, -30.0)] * 5
    out = exchange(master, [(0.0, 0.0, 0.0)] * len(master), D=5)
    W = [sm.W for sm, _, _, _ in out]
    assert all(w < 0.0 for w in W)
    assert [sm.damping > 0.0 for sm, _, _, _ in out] == [True] * 10 + [False] * 10 + [True] * 5
    assert W[10:20] == [W[10]] * 10  # carried unchanged while it takes energy in
