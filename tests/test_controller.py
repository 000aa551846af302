"""Bilateral ENDOB + continuous TSM controller (eqs. 26-28, 14), its observers and saturation."""

import dataclasses

import numpy as np
import pytest

from teleop_mj.control.controller import METHODS, make_controller
from teleop_mj.control.observer import binomial_gains
from teleop_mj.measurement import Measurement
from teleop_mj.params import Observer
from teleop_mj.scenario import preset

DT = 1e-4
LIFT = preset("lift")


def ctrl(method="endob", scenario=LIFT):
    return make_controller(method, scenario, l_m=0.5, l_s=0.5, dt=DT)


def meas(**kw):
    """A small, unsaturated state in both contacts (override any field)."""
    base = dict(t=0.1, q_m=0.02, dq_m=0.01, q_s=0.09, dq_s=0.04, f_h=-10.0, f_e=240.0,
                contact_h=True, contact_e=True)
    return Measurement(**{**base, **kw})


def test_methods_and_observer_gains():
    assert set(METHODS) == {"endob", "ndob", "baseline"}
    c = ctrl("endob")
    assert c.observer_P.r == c.observer_F.r == 3
    assert c.observer_P.L == pytest.approx([300.0, 3e4, 1e6])        # 3 o_P, 3 o_P^2, o_P^3 with o_P = 100
    assert c.observer_F.L == pytest.approx([600.0, 1.2e5, 8e6])      # o_F = 200
    c = ctrl("ndob")
    assert c.observer_P.L == pytest.approx([100.0]) and c.observer_F.L == pytest.approx([200.0])
    c = ctrl("baseline")
    assert c.observer_P is None and c.observer_F is None
    c.step(meas())
    assert c.d_P_hat == 0.0 and c.d_F_hat == 0.0


def test_unknown_method_names_the_choices():
    with pytest.raises(ValueError, match="'pid'.*endob, ndob, baseline"):
        ctrl("pid")


@pytest.mark.parametrize("scenario", [
    LIFT.replace({"observer.r": 4}),
    dataclasses.replace(LIFT, observer=Observer(r=4)),
])
def test_observer_order_follows_the_scenario(scenario):
    c = ctrl("endob", scenario)
    assert c.observer_P.L == pytest.approx(binomial_gains(4, 100.0))
    assert c.observer_F.L == pytest.approx(binomial_gains(4, 200.0))
    assert ctrl("ndob", scenario).observer_P.r == 1          # ndob stays first order


@pytest.mark.parametrize("method", list(METHODS))
def test_tsm_position_control_is_continuous_across_zero_velocity_error(method):
    """u_P jumps by 2 |de_P|^(2 - gamma) / (c_1 gamma) across de_P = 0, plus terms linear in de_P
    (f_1n, L^1 de_P in d_P_hat): it vanishes as de_P -> 0."""
    g = LIFT.tsm
    diffs = []
    for eps in 10.0 ** -np.arange(6, 13):
        u = {}
        for sign in (1, -1):
            c = ctrl(method)
            c.step(meas(dq_m=sign * eps / 0.5, dq_s=0.0, contact_h=False))
            assert c.de_P == pytest.approx(sign * eps, rel=1e-12)
            u[sign] = c.u_P
        diffs.append(abs(u[1] - u[-1]))
        assert diffs[-1] == pytest.approx(2 * eps ** (2 - g.gamma) / (g.c_1 * g.gamma), rel=1e-9, abs=1e3 * eps)
    assert all(a > b for a, b in zip(diffs, diffs[1:])) and diffs[-1] < 1e-4


@pytest.mark.parametrize("method", list(METHODS))
def test_force_control_is_continuous_across_zero_force_error(method):
    """In contact u_F jumps by eta_2 (|e+|^rho_2 + |e-|^rho_2) across e_F = 0."""
    g, beta = LIFT.tsm, LIFT.teleop.beta
    diffs = []
    for eps in 10.0 ** -np.arange(6, 13):
        u, e = {}, {}
        for sign in (1, -1):
            c = ctrl(method)
            c.step(meas(f_h=-beta * 240.0 + sign * eps))
            assert c.d_F_hat == 0.0 and np.sign(c.e_F) == sign
            u[sign], e[sign] = c.u_F, abs(c.e_F)
        diffs.append(abs(u[1] - u[-1]))
        assert diffs[-1] == pytest.approx(g.eta_2 * (e[1] ** g.rho_2 + e[-1] ** g.rho_2), rel=1e-3)
    assert all(a > b for a, b in zip(diffs, diffs[1:])) and diffs[-1] < 1e-3


@pytest.mark.parametrize("method", list(METHODS))
@pytest.mark.parametrize("contact_h, contact_e", [(True, False), (False, True), (False, False)])
def test_no_force_loop_without_both_contacts(method, contact_h, contact_e):
    c = ctrl(method)
    for k in range(5):
        tau = c.step(meas(t=k * DT, q_m=0.02 + 1e-4 * k, contact_h=contact_h, contact_e=contact_e))
        assert c.u_F == 0.0 and c.d_F_hat == 0.0 and c.saturated == 0.0
        assert tau == pytest.approx(c.model.torques(c.u_P, 0.0), rel=1e-12)
        assert c.u_P != 0.0
    if c.observer_F is not None:
        assert c.observer_F.z == [0.0] * c.observer_F.r     # the force observer was never advanced


def test_force_loop_in_contact_uses_both_virtual_inputs():
    c = ctrl("endob")
    tau = c.step(meas())
    assert c.u_F != 0.0 and c.saturated == 0.0
    assert tau == pytest.approx(c.model.torques(c.u_P, c.u_F), rel=1e-12)


@pytest.mark.parametrize("scenario", [LIFT, preset("paper"), LIFT.replace({"tsm.gamma_p": 7, "tsm.gamma_q": 5})])
@pytest.mark.parametrize("sign", [1, -1])
def test_step_implements_eqs_26_to_28_and_14(scenario, sign):
    """First step of a fresh ENDOB controller (z = 0: d_P_hat = l^1 de_P; contact onset: d_F_hat = 0)."""
    c = make_controller("endob", scenario, l_m=0.5, l_s=0.4, dt=DT)
    md, g = c.model, scenario.tsm
    alpha, beta = scenario.teleop.alpha, scenario.teleop.beta
    m = meas(q_m=sign * 0.02, dq_m=sign * 0.01, f_h=-12.0, f_e=(12.0 + sign * 0.3) / beta)
    tau = c.step(m)
    spow = lambda x, p: np.sign(x) * abs(x) ** p  # noqa: E731
    e_P, de_P = 0.5 * m.q_m - alpha * 0.4 * m.q_s, 0.5 * m.dq_m - alpha * 0.4 * m.dq_s
    e_F = m.f_h + beta * m.f_e
    f_1n, f_2n = md.f_n(m.q_m, m.dq_m, m.q_s, m.dq_s, m.f_h, m.f_e)
    sigma = e_P + g.c_1 * spow(de_P, g.gamma)
    d_P_hat = 300.0 * de_P
    u_P = -f_1n - d_P_hat - spow(de_P, 2 - g.gamma) / (g.c_1 * g.gamma) - g.K_P * sigma - g.eta_1 * spow(sigma, g.rho_1)
    u_F = -f_2n - 0.0 - g.eta_2 * spow(e_F, g.rho_2) - g.K_F * e_F
    assert (c.e_P, c.de_P, c.e_F) == pytest.approx((e_P, de_P, e_F), rel=1e-12)
    assert c.d_P_hat == pytest.approx(d_P_hat, rel=1e-12) and c.d_F_hat == 0.0
    assert (c.u_P, c.u_F) == pytest.approx((u_P, u_F), rel=1e-12)
    assert c.saturated == 0.0 and tau == pytest.approx(md.torques(u_P, u_F), rel=1e-12)


def manual_update(z, L, y, v):
    """eq. (19) one Euler step: eps = z + L y, z += dt ((A - L C) eps - L v)."""
    eps = [zi + li * y for zi, li in zip(z, L)]
    shift = eps[1:] + [0.0]
    return [zi + DT * (si - li * (eps[0] + v)) for zi, si, li in zip(z, shift, L)]


@pytest.mark.parametrize("method", ["endob", "ndob"])
def test_saturation_clips_torques_and_observers_see_the_clipped_input(method):
    c = ctrl(method)
    c.step(meas())                                 # one ordinary step so the observers hold a state
    assert c.saturated == 0.0
    z_P, z_F = list(c.observer_P.z), list(c.observer_F.z)
    m = meas(q_m=1.0, dq_m=2.0)                    # huge position error
    tau = c.step(m)
    assert c.saturated == 1.0
    assert max(abs(t) for t in tau) == pytest.approx(500.0) and all(abs(t) <= 500.0 for t in tau)
    unclipped = c.model.torques(c.u_P, c.u_F)
    assert max(abs(t) for t in unclipped) > 500.0
    np.testing.assert_allclose(tau, np.clip(unclipped, -500.0, 500.0), rtol=1e-12)

    f_1n, f_2n = c.model.f_n(m.q_m, m.dq_m, m.q_s, m.dq_s, m.f_h, m.f_e)
    u_P_applied, u_F_applied = c.model.virtual(*tau)
    assert abs(u_P_applied - c.u_P) > 1.0          # clipping really changed the input
    np.testing.assert_allclose(c.observer_P.z, manual_update(z_P, c.observer_P.L, c.de_P, u_P_applied + f_1n),
                               rtol=1e-12)
    np.testing.assert_allclose(c.observer_F.z, manual_update(z_F, c.observer_F.L, c.e_F, u_F_applied + f_2n),
                               rtol=1e-12)
    wrong = manual_update(z_P, c.observer_P.L, c.de_P, c.u_P + f_1n)
    assert not np.allclose(c.observer_P.z, wrong, rtol=1e-6)


def test_unsaturated_observer_update_uses_commanded_inputs():
    c = ctrl("endob")
    z_P = list(c.observer_P.z)
    m = meas()
    c.step(m)
    f_1n, _ = c.model.f_n(m.q_m, m.dq_m, m.q_s, m.dq_s, m.f_h, m.f_e)
    np.testing.assert_allclose(c.observer_P.z, manual_update(z_P, c.observer_P.L, c.de_P, c.u_P + f_1n),
                               rtol=1e-12)


@pytest.mark.parametrize("method", ["endob", "ndob"])
def test_force_observer_restarts_at_contact_onset(method):
    c = ctrl(method)
    hats = []
    for k in range(20):
        c.step(meas(t=k * DT, f_h=-10.0 + 0.05 * k))
        hats.append(c.d_F_hat)
    assert hats[0] == 0.0 and all(h != 0.0 for h in hats[1:])
    for k in range(5):
        c.step(meas(t=(20 + k) * DT, contact_e=False))
        assert c.d_F_hat == 0.0 and c.u_F == 0.0
    c.step(meas(t=25 * DT, f_h=-7.0))
    assert c.d_F_hat == 0.0 and c.u_F != 0.0
    c.step(meas(t=26 * DT, f_h=-7.0))
    assert c.d_F_hat != 0.0


def test_reset_restores_a_fresh_controller():
    fresh, used = ctrl(), ctrl()
    for k in range(10):
        used.step(meas(t=k * DT, q_m=0.02 + 1e-3 * k))
    used.reset()
    assert used.step(meas()) == fresh.step(meas())
