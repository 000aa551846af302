"""The passivity layer at the physical ports (teleop_mj.laws.passive_layer, controller endob-passive;
docs/passivity_layer.md): the observer's bookkeeping, the controller's closed form, that it never acts on a passive
exchange and acts on one that generates energy, and both engines bit for bit."""

import math

import numpy as np
import pytest

from teleop_mj.engine import simulate
from teleop_mj.laws import passive_layer as layer
from teleop_mj.scenario import preset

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


LIFT = {"sim.duration": 0.3, "channel.delay": 0.005}


def test_the_observers_alone_leave_endob_applied_s_torques_bit_for_bit():
    sc = preset("lift-100ms").replace({"sim.duration": 0.3})
    a = simulate(sc, "endob-applied")
    b = simulate(sc, "teleop_mj.control.endob_passive:observers")
    for k in ("tau_m", "tau_s", "q_m", "q_s", "f_h", "f_e", "d_P_hat", "d_F_hat"):
        assert np.array_equal(a[k], b[k]), k
    assert b["E_in_m"][-1] > 0.0 and not b["damping_m"].any() and not b["damping_s"].any()


def test_both_engines_give_the_same_bits():
    sc = preset("lift-100ms").replace(LIFT)
    runs = [simulate(sc.replace({"sim.engine": e}), "endob-passive") for e in ("python", "compiled")]
    assert runs[1].engine["name"] == "compiled"
    assert (runs[0]["damping_m"] > 0).any() and (runs[0]["damping_s"] > 0).any()  # the controller acted
    for k in runs[0].signals:
        assert np.array_equal(runs[0][k], runs[1][k], equal_nan=True), k


def two_port(r):
    tp = r.scenario.teleop
    hand = -r["f_h"][:-1] * np.diff(r["s_m_tip"])
    body = -tp.alpha * tp.beta * r["f_e"][:-1] * np.diff(r["s_s_tip"])
    return np.concatenate(([0.0], np.cumsum(hand + body))), float((np.abs(hand) + np.abs(body)).max())


def test_a_run_that_generates_energy_is_held_within_one_step_s_energy_by_a_deadbeat_damper():
    """lift-100ms generates energy without the layer by 2.5 s; with an uncapped (deadbeat, a_max = 1) layer min E_2port
    of the physical ports stays above minus one control period's energy."""
    sc = preset("lift-100ms").replace({"sim.duration": 2.5})
    E0, step0 = two_port(simulate(sc, "endob-applied"))
    assert E0.min() < -100 * step0
    E, step = two_port(simulate(sc.replace({"passivity.a_max": 1.0}), "endob-passive"))
    assert E.min() >= -step


def test_each_packet_carries_the_torque_its_site_applied_with_the_damping():
    """The causal split's other site corrects its observers by the torque this site really applied: the law's plus
    the layer's damping, sent at the next step (a site sends before it computes) and received a one-way delay later."""
    sc = preset("lift-100ms").replace({**LIFT, "passivity.a_max": 1.0})
    r = simulate(sc, "endob-passive")
    D = 50  # 5 ms at 0.1 ms
    acted = np.flatnonzero(r["damping_m"][: -D - 1] > 0)
    assert acted.size > 10
    assert np.array_equal(r["tau_m_rx"][acted + D + 1], r["tau_m"][acted])
    assert np.array_equal(r["tau_s_rx"][D + 1:], r["tau_s"][: -D - 1])


def test_the_layer_s_observers_agree_with_the_energies_at_the_physical_ports():
    """What the observers book at each port is the hand's and the scaled body's energy of the logged tips (to the
    one-sample shift between a velocity read at the sample and the tip's forward difference)."""
    r = simulate(preset("lift-100ms").replace({"sim.duration": 1.0}), "endob-passive")
    tp = r.scenario.teleop
    hand = np.concatenate(([0.0], np.cumsum(-r["f_h"][:-1] * np.diff(r["s_m_tip"]))))
    body = np.concatenate(([0.0], np.cumsum(-tp.alpha * tp.beta * r["f_e"][:-1] * np.diff(r["s_s_tip"]))))
    for seen, true in ((r["E_in_m"] - r["E_out_m"], hand), (r["E_in_s"] - r["E_out_s"], body)):
        assert np.abs(true).max() > 0.01
        assert np.abs(seen - true).max() < 0.02 * np.abs(true).max()


def test_the_deferred_observer_update_is_fed_the_torque_this_site_applied(monkeypatch):
    """The observers see only torques really applied: at the next step this site's own row is corrected by the
    layer's damping (applied less computed), the other's by its torque as received."""
    from teleop_mj.control import endob_passive as ep
    from teleop_mj.control import tsm_blocks as tb
    from teleop_mj.control.form import Local

    h = ep.half(preset("lift-100ms"), "master", l_m=0.5, l_s=0.5, dt=T)
    c, x = h.constants, h.state.copy()
    local = Local(0.0, 0.01, -0.05, -30.0, True)  # moving down under the hand's push: the port gives energy out
    remote = (0.0, 0.0, 0.0, 0.0, 7.0, 0.0)  # nothing received from the body's port: a deficit
    ep.send(c, x, local)
    tau = ep.step(c, x, local, remote, True)[0]
    law_tau_m, law_tau_s = x[tb.X_TAU_M], x[tb.X_TAU_S]
    assert x[ep.AT + ep.layer.State._fields.index("damping")] > 0.0 and tau != law_tau_m
    seen = []
    monkeypatch.setattr(tb, "law_observe", lambda c, x, dtau_m, dtau_s: seen.append((dtau_m, dtau_s)))
    ep.send(c, x, local)
    ep.step(c, x, local, remote, True)
    assert seen == [(tau - law_tau_m, 7.0 - law_tau_s)]


def test_a_carried_deficit_waits_while_the_port_takes_energy_in():
    """W grows only by the other port's input: while the port takes energy in (p > 0) the deficit is carried and the
    damper is off (damping the hand's push would not restore W); it acts again when the port gives energy out."""
    master = [(0.0, -0.01, -30.0)] * 10 + [(0.0, 0.01, -30.0)] * 10 + [(0.0, -0.01, -30.0)] * 5
    out = exchange(master, [(0.0, 0.0, 0.0)] * len(master), D=5)
    W = [sm.W for sm, _, _, _ in out]
    assert all(w < 0.0 for w in W)
    assert [sm.damping > 0.0 for sm, _, _, _ in out] == [True] * 10 + [False] * 10 + [True] * 5
    assert W[10:20] == [W[10]] * 10  # carried unchanged while it takes energy in


def test_the_built_ports_take_the_scenario_s_scales_geometry_and_cap():
    from teleop_mj.control import endob_passive as ep

    sc = preset("lift-100ms")
    tp, n = sc.teleop, sc.nominal
    pm, ps = (ep.half(sc, side, l_m=0.5, l_s=0.5, dt=T).constants.port for side in ("master", "slave"))
    assert (pm.scale, ps.scale) == (1.0, tp.alpha * tp.beta)
    assert pm.sine == ps.sine == (0.0 if sc.plant.kinematics == "ideal" else 1.0) == 1.0  # the lever's arc
    assert (pm.b_max, ps.b_max) == (sc.passivity.a_max * n.a_mn / T, sc.passivity.a_max * n.a_sn / T)
    ideal = ep.half(sc.replace({"plant.kinematics": "ideal", "passivity.a_max": 0.0}), "master", l_m=0.5, l_s=0.5,
                    dt=T).constants.port
    assert ideal.sine == 0.0 and ideal.b_max == math.inf
