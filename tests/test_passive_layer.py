"""The passivity layer at the physical ports (teleop_mj.laws.passive_layer, controller endob-passive;
docs/passivity_layer.md) in runs: the observers alone are endob-applied, both engines bit for bit, packets and the
deferred update, the built ports (the law's closed forms: tests/laws/test_passive_layer.py)."""

import math

import numpy as np

from teleop_mj.engine import simulate
from teleop_mj.scenario import preset

T = 1e-4  # the lift's control period [s]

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
