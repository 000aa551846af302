"""Arms over a channel (groundwork, docs/robots.md "Over a network"): the classic architectures per joint with one
TDPA port per side (teleop_mj.control.arm_sites, laws.passivity.axes), their two-site loop and the paper's method
split causally (teleop_mj.engine.arm_network). Short runs (<= 1 s simulated)."""

from __future__ import annotations

import math
from collections import deque
from pathlib import Path

import numpy as np
import pytest

from teleop_mj import params
from teleop_mj.control import arm_sites
from teleop_mj.control.architectures import make_sites
from teleop_mj.params import Coupling
from teleop_mj.control.observer import binomial_gains
from teleop_mj.control.sites import LocalReading
from teleop_mj.laws import passivity as tdpa_law
from teleop_mj.laws import task_space as ts
from teleop_mj.laws.operator import Hand, Path as OpPath
from teleop_mj.engine import arm_network
from teleop_mj.physics import arm

ROOT = Path(__file__).resolve().parents[1]
ARM2, TOUCH = ROOT / "assets" / "arm2.xml", ROOT / "assets" / "touch_ur5e.xml"
OP, CON = params.Operator(), params.Contact()
RUN = dict(hand=Hand(OP.M_h, OP.k_h, OP.b_h, OP.lambda_h - 1.0), path_params=OpPath(OP.s_ref_amp, OP.t_turn, 1),
           K_h=CON.K_h, D_h=CON.D_h, K_e=CON.K_e, D_e=CON.D_e, tau_ext=params.Plant().tau_ext, log_every=1)


def sites(arch, duration, delay, tdpa=True):
    return arm_network.simulate_sites(ARM2, arch, Coupling(), beta=0.04, duration=duration, delay=delay, tdpa=tdpa,
                                      **RUN)


# ------------------------------------------------------------------ the port over axes
def test_a_ports_power_is_f_dot_v_over_the_axes():
    # energy moved from one axis to the other at one port is no input to the channel
    assert tdpa_law.axes([2.0, 0.0], [0.0, 2.0], [1.0, 2.0], [2.0, -1.0], 0.0) == (0.0, 0.0, math.sqrt(5), math.sqrt(5))
    assert tdpa_law.axes([3.0, 0.0], [0.0, 1.0], [1.0, 0.0], [3.0, 0.0], 0.0)[:2] == (2.0, 0.0)
    assert tdpa_law.axes([0.5, 0.0], [0.0, 2.0], [0.0, 0.0], [0.0, 0.0], 0.0)[:2] == (0.0, 1.5)
    # a wave port keeps its own split: u . u / 2 in, w . w / 2 out
    assert tdpa_law.axes([2.0, 1.0], [0.5, 2.5], [0.0, 0.0], [0.0, 0.0], 1.0)[:2] == (3.0, 3.0)


@pytest.mark.parametrize("arch", ["pp", "pf", "4ch", "wave"])
def test_the_ports_damping_acts_on_every_axis(arch):
    """A half stepped with TDPA's damping pc differs from one stepped without by pc times its port's v (an
    impedance half's force) or F (an admittance half's command) on every axis, so it dissipates what the
    observer books, pc |v|^2 T or pc |F|^2 T."""
    km, ks = arm_sites.KINDS[arch]
    g = dict(K_s=[9000.0, 4000.0], D_s=[600.0, 300.0], K_m=[900.0, 500.0], D_m=[60.0, 40.0], B_m=[10.0, 5.0],
             b=[20.0, 10.0], m_tip=[1.0, 0.5])
    for side, kind, other in (("master", km, ks), ("slave", ks, km)):
        c = arm_sites.joint_constants(side, alpha=1.0, beta=0.03, period=1e-4, **g)
        rx = tuple(0.1 * (i + 1) for i in range(2 * arm_sites.WIDTH[other]))
        q, dq, f = np.array([0.02, -0.01]), np.array([0.3, -0.5]), np.array([4.0, -7.0])
        halves = [arm_sites.AxesHalf(side, kind, c, other) for _ in range(2)]
        taus, ports = [], []
        for h, pc in zip(halves, (0.0, 0.37)):
            h.send(q, dq, f)
            ports.append(h.port(q, dq, f, rx))
            taus.append(h.step(q, dq, f, rx, pc))
        _, _, F, v = ports[0]
        if halves[0].PORT_KIND == "impedance":
            # the torque's change is the force's, pc v in channel units (the slave's beta: a 4ch slave's)
            scale = np.array([1.0, 1.0]) if side == "master" else np.array([0.03, 0.03]) / 1.0
            np.testing.assert_allclose((taus[0] - taus[1]) * scale, 0.37 * np.array(v), rtol=1e-9)
        else:
            # the command yields by pc F: through the PD's damping D_s / alpha (and, for pp / pf, the drift's
            # stiffness K_s T / alpha, the yield integrated over the step)
            gain = np.array(g["D_s"]) + (np.array(g["K_s"]) * 1e-4 if kind != "wave_slave" else 0.0)
            np.testing.assert_allclose(taus[0] - taus[1], 0.37 * np.array(F) * gain / 1.0, rtol=1e-9)
        assert np.all(taus[0] != taus[1])


# ------------------------------------------------------------------ n = 1 is the lever
@pytest.mark.parametrize("arch", ["pp", "pf", "4ch", "wave"])
def test_one_axis_is_the_levers_half_and_tdpa(arch):
    """k = 1 with the lever's own constants: the same torques and packets as the lever's TDPA-wrapped halves
    (teleop_mj.control.architectures.make_sites), step by step over a 20-step delay where TDPA acts; only the
    port's |F|, |v| (a square root of a square) may round differently."""
    T, D = 1e-4, 20
    lm, ls = make_sites(arch, l_m=0.5, l_s=0.5, alpha=0.2, beta=0.04, period=T, tau_max=500.0,
                        nominal=params.Nominal(), tdpa=True)
    am, as_ = arm_sites.make_arm_sites(arch, (lm.half.c,), (ls.half.c,), period=T, tdpa=True)
    to_s, to_m = deque([None] * D), deque([None] * D)
    acted = 0.0
    for j in range(3000):
        t = j * T
        rm = LocalReading(t, 0.05 * math.sin(7 * t), 0.35 * math.cos(7 * t), -3 + 2 * math.sin(11 * t), True)
        rs = LocalReading(t, 0.2 * math.sin(5 * t + 1), math.cos(5 * t + 1), 60 + 30 * math.sin(13 * t), True)
        pm, pa = lm.send(rm), am.send([rm.q], [rm.dq], [rm.f])
        ps, pb = ls.send(rs), as_.send([rs.q], [rs.dq], [rs.f])
        np.testing.assert_allclose(pa, pm, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(pb, ps, rtol=1e-9, atol=1e-12)
        to_s.append((pm, pa))
        to_m.append((ps, pb))
        xs, xm = to_s.popleft(), to_m.popleft()
        tau_lm = lm.step(rm, None if xm is None else xm[0])
        tau_am = am.step([rm.q], [rm.dq], [rm.f], None if xm is None else xm[1])
        tau_ls = ls.step(rs, None if xs is None else xs[0])
        tau_as = as_.step([rs.q], [rs.dq], [rs.f], None if xs is None else xs[1])
        np.testing.assert_allclose([tau_am[0], tau_as[0]], [tau_lm, tau_ls], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose([am.W, as_.W], [lm.W, ls.W], rtol=1e-9, atol=1e-12)
        acted = max(acted, lm.port.state.damping, ls.port.state.damping)
    assert acted > 0.0 or arch == "wave"  # TDPA acted somewhere (a wave channel stays passive by itself)


# ------------------------------------------------------------------ the two-site loop on arm2
def test_alike_arms_map_joints_onto_scaled_task_motions():
    pair = arm.load_pair(ARM2)
    nominal = arm.Nominal(ARM2, pair)
    rho, resid, _, _ = arm_network.similarity(pair, nominal)
    assert rho == pytest.approx(0.6, rel=1e-12) and resid < 1e-12
    # on every pose, not only at rest: the same angles put the master's tip at rho times the slave's displacement
    rng = np.random.default_rng(1)
    q0 = pair.model.key_qpos[pair.rest][pair.master.qpos]
    for _ in range(20):
        q = q0 + rng.uniform(-1.0, 1.0, 2)
        tm, tsl = nominal.evaluate(q, np.zeros(2), q, np.zeros(2))
        np.testing.assert_allclose(tm.x, rho * tsl.x, atol=1e-14)
        assert np.abs(tsl.x).max() > 1e-2


def test_joint_space_needs_alike_arms():
    with pytest.raises(arm.ArmModelError, match="alike arms"):
        arm_network.simulate_sites(TOUCH, "pf", Coupling(), beta=0.1, duration=1e-3, **RUN)
    with pytest.raises(ValueError, match="unknown architecture 'pq'"):
        arm_sites.make_arm_sites("pq", (), (), period=1e-4)


@pytest.mark.parametrize("arch", ["pp", "pf"])
def test_at_zero_delay_tdpa_dissipates_only_the_one_sample_lag_of_a_power_pair(arch):
    """The standard observer counts this step's output before the other side's input of this step has arrived
    (docs/network.md, as on the lever): the slave's controller dissipates that lag, the channel's balance stays
    at rounding, and the torques stay within 0.5 % of the run with the controllers off."""
    r, off = sites(arch, 0.2, 0.0), sites(arch, 0.2, 0.0, tdpa=False)
    assert r["E_net_min_J"] >= -1e-9 and np.any(r["pc_s"] > 0.0)
    assert np.abs(r["tau_s"] - off["tau_s"]).max() < 5e-3 * np.abs(off["tau_s"]).max()


@pytest.mark.parametrize("arch", ["wave"])
def test_tdpa_never_acts_at_zero_delay_with_a_passive_coupling(arch):
    r = sites(arch, 0.2, 0.0)
    assert np.all(r["pc_m"] == 0.0) and np.all(r["pc_s"] == 0.0)
    # a power pair's ports book the same energies (W = 0); the wave loop's one step each way holds waves in
    # transit, whose energy is never negative
    assert r["E_net_min_J"] == 0.0 and (np.all(r["E_net"] == 0.0) if arch != "wave" else np.all(r["E_net"] >= 0.0))
    off = sites(arch, 0.2, 0.0, tdpa=False)
    np.testing.assert_array_equal(r["tau_m"], off["tau_m"])
    np.testing.assert_array_equal(r["tau_s"], off["tau_s"])
    assert np.abs(r["tau_s"]).max() > 1.0  # the coupling did work


@pytest.mark.parametrize("path, alpha, beta, amp", [(ARM2, 0.2, 0.04, 0.2), (TOUCH, 0.25, 0.1, -0.02)])
def test_task_space_coupling_of_any_pair(path, alpha, beta, amp):
    """space="task": one axis per task axis, for unlike arms too (touch_ur5e: 3 and 6 joints, the slave's null space
    held); on a wire pf's TDPA dissipates only the standard observer's one-sample lag (the balance at rounding, the
    torques within 1 % of the run with the controllers off) and the master tracks."""
    kw = dict(RUN, path_params=OpPath(amp, OP.t_turn, 1), space="task", alpha=alpha, beta=beta, duration=0.2)
    on = arm_network.simulate_sites(path, "pf", Coupling(), tdpa=True, **kw)
    off = arm_network.simulate_sites(path, "pf", Coupling(), tdpa=False, **kw)
    assert on["E_net_min_J"] >= -1e-9
    assert np.abs(on["tau_s"] - off["tau_s"]).max() <= 1e-2 * np.abs(off["tau_s"]).max()
    assert np.abs(on["x_m"]).max() > 5e-4 and np.abs(on["e_P"]).max() < 0.05 * np.abs(on["x_m"]).max()
    assert on["similarity_residual"] is None and on["rho"] == alpha


def test_the_energy_bound_holds_over_a_delayed_channel():
    """4ch over 50 ms one way: with TDPA min E_net (every step) >= -1e-9 J and its controllers acted; its observers
    alone (no controller) see the channel generate energy."""
    on = sites("4ch", 0.5, 0.05)
    off = sites("4ch", 0.5, 0.05, tdpa=False)
    assert on["E_net_min_J"] >= -1e-9 and on["pc_s"].max() > 0.0
    assert off["E_net_min_J"] < -1e-3 and np.all(off["pc_s"] == 0.0)


def test_the_split_method_on_a_wire_is_the_centralised_loop():
    pair = arm.load_pair(ARM2)
    tsm, nom, ob = params.TSM(), params.Nominal(), params.Observer()
    law = ts.constants(tsm, alpha=0.2, beta=0.04, D_hn=nom.D_hn, D_en=nom.D_en, k=pair.k, k_null=2.0, k_post=20.0)
    heavy = arm.scaled_masses(pair.model, pair, 1.1, 1.2)
    kw = dict(RUN, L_P=binomial_gains(ob.r, ob.o_P), L_F=binomial_gains(ob.r, ob.o_F), duration=0.05,
              plant_model=heavy)
    split = arm_network.simulate_applied(ARM2, law, **kw)
    whole = arm.simulate(ARM2, law, **kw)
    for name in ("tau_m", "tau_s", "e_P", "e_F", "x_s"):
        np.testing.assert_array_equal(split[name], whole[name])
    np.testing.assert_array_equal(split["d_P_hat_m"], whole["d_P_hat"])
    assert np.abs(whole["d_P_hat"]).max() > 1e-3  # the observers had something to estimate
    delayed = arm_network.simulate_applied(ARM2, law, delay=1e-3, **kw)
    assert not np.array_equal(delayed["tau_m"], whole["tau_m"]) and np.all(np.isfinite(delayed["tau_s"]))


def test_the_script_refuses_bad_input_in_one_line(capsys):
    import importlib.util
    spec = importlib.util.spec_from_file_location("arm_network_script", ROOT / "scripts" / "arm_network.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.main(["--delay", "-1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--delay" in err
    assert mod.main(["--archs", "pq"]) == 2
