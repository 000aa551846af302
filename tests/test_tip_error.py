"""The physical position error e_P_tip (tips from the MuJoCo sites) and the controller option that
uses the lever's real kinematic map s = l sin q (nominal.kinematics = "sine")."""

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from teleop_mj import metrics
from teleop_mj.control.controller import BilateralTSM, make_controller
from teleop_mj.control.nominal import NominalModel
from teleop_mj.measurement import Measurement
from teleop_mj.params import Nominal
from teleop_mj.physics.plant import LiftPlant
from teleop_mj.result import SIGNALS, Result
from teleop_mj.runner import TABLE, write_run
from teleop_mj.scenario import preset
from teleop_mj.engine import simulate

LIFT = preset("lift")
SHORT = LIFT.replace({"sim.duration": 3.0})  # lifts at 1.69 s: a lifted window 2.09-3 s
SINE = SHORT.replace({"nominal.kinematics": "sine"})


@pytest.fixture(scope="module")
def default_run():
    return simulate(SHORT, "endob")


@pytest.fixture(scope="module")
def sine_run():
    return simulate(SINE, "endob")


# ---------------------------------------------------------------- the tips are the MuJoCo sites
@pytest.mark.parametrize("kinematics", ["geometric", "ideal"])
def test_tip_signals_are_the_site_heights_above_rest(kinematics):
    """Geometric plant: s_*_tip is the site's z above rest, read back from MuJoCo at the logged states.
    Ideal plant: the contact law's own tip l q (the sites are only drawn there)."""
    sc = SHORT.replace({"plant.kinematics": kinematics, "sim.duration": 2.5})
    plant = LiftPlant(sc)
    r = simulate(sc, "endob", plant=plant)
    m, d = plant.model, mujoco.MjData(plant.model)
    mujoco.mj_kinematics(m, d)
    rest = d.site("master_tip_site").xpos[2], d.site("slave_tip_site").xpos[2]
    idx = np.linspace(0, len(r.t) - 1, 60).astype(int)
    site = np.empty((len(idx), 2))
    for k, i in enumerate(idx):
        d.qpos[:] = r.qpos(i)
        mujoco.mj_kinematics(m, d)
        site[k] = d.site("master_tip_site").xpos[2] - rest[0], d.site("slave_tip_site").xpos[2] - rest[1]
    tips = np.stack([r["s_m_tip"][idx], r["s_s_tip"][idx]], axis=-1)
    assert np.abs(r["q_s"]).max() > 0.25  # swung far enough that l sin q and l q differ by > 1 mm
    if kinematics == "geometric":
        np.testing.assert_allclose(tips, site, rtol=0, atol=1e-12)
    else:
        np.testing.assert_array_equal(tips, np.stack([r.l_m * r["q_m"][idx], r.l_s * r["q_s"][idx]], axis=-1))
        assert np.abs(tips - site).max() > 1e-3
    alpha = sc.teleop.alpha
    np.testing.assert_array_equal(r["e_P_tip"], r["s_m_tip"] - alpha * r["s_s_tip"])


def test_the_default_run_shows_the_physical_error_the_controller_does_not_see(default_run):
    """The controller drives its e_P = l_m q_m - alpha l_s q_s to ~1e-11 m, while the tips
    (l sin q) are a millimetre apart while lifted: the paper's bound is about e_P, not e_P_tip."""
    m = metrics.compute(default_run)
    assert m["e_P_max_lifted"] < metrics.E_P_BOUND
    assert 5e-4 < m["e_P_tip_max_lifted"] < 5e-3
    assert m["e_P_tip_rms_lifted"] > 1e4 * m["e_P_rms_lifted"]
    for window in ("after_1s", "steady", "lifted"):
        assert f"e_P_tip_max_{window}" in m and f"e_P_tip_rms_{window}" in m
    keys = [k for k, _ in TABLE]
    assert "e_P_tip_max_lifted" in keys and "e_P_tip_max_after_1s" in keys


def test_tip_signals_are_saved_and_loaded(default_run, tmp_path):
    assert {"s_m_tip", "s_s_tip", "e_P_tip"} <= set(SIGNALS)
    write_run(tmp_path, default_run, command="test")
    back = Result.load(tmp_path)
    for name in ("s_m_tip", "s_s_tip", "e_P_tip"):
        np.testing.assert_array_equal(back[name], default_run[name])


def test_the_reference_ode_tips_are_the_papers():
    """A plant without tip_map (the reference ODE) moves its tips l q: e_P_tip = e_P."""
    from teleop_mj.engine.reference import simulate_reference

    r = simulate_reference(LIFT.replace({"sim.duration": 0.5}), "endob")
    np.testing.assert_array_equal(r["e_P_tip"], r["e_P"])


# ---------------------------------------------------------------- the sine map, closed form
def sine_model(alpha=0.2, beta=0.04, l_m=0.5, l_s=0.4):
    return NominalModel(n=Nominal(kinematics="sine"), alpha=alpha, beta=beta, l_m=l_m, l_s=l_s)


@pytest.mark.parametrize("alpha, beta", [(0.2, 0.04), (1.0, 1.0), (3.0, 0.005)])
def test_sine_torque_map_inverts_the_virtual_inputs(alpha, beta):
    md = sine_model(alpha, beta)
    n = md.n
    rng = np.random.default_rng(7)
    for q_m, q_s, u_P, u_F in rng.uniform([-1.4, -1.4, -100, -100], [1.4, 1.4, 100, 100], size=(40, 4)):
        tau_m, tau_s = md.torques(u_P, u_F, q_m, q_s)
        # eqs. (11), (13) written out with the Jacobians l cos q
        x, y = md.l_m * math.cos(q_m) * tau_m / n.a_mn, md.l_s * math.cos(q_s) * tau_s / n.a_sn
        assert (x - alpha * y, n.D_hn * x + beta * n.D_en * y) == pytest.approx((u_P, u_F), rel=1e-10, abs=1e-10)
        assert md.virtual(tau_m, tau_s, q_m, q_s) == pytest.approx((u_P, u_F), rel=1e-10, abs=1e-10)


def test_sine_f_n_is_the_nominal_tip_dynamics_by_finite_differences():
    """Integrate the nominal levers a ddq = tau - f J - b_n - g_n (f_h, f_e held) for a few us and
    difference s = l sin q twice: dde_P = u_P + f_1n and D_hn dds_m + beta D_en dds_s = u_F + f_2n."""
    md = sine_model()
    n, h = md.n, 1e-5
    rng = np.random.default_rng(3)
    for q_m, dq_m, q_s, dq_s, tau_m, tau_s, f_h, f_e in rng.uniform(
            [-1.0, -3, -1.0, -3, -300, -300, -50, 0], [1.0, 3, 1.0, 3, 300, 300, 0, 900], size=(10, 8)):
        def acc(x):  # x = (q_m, dq_m, q_s, dq_s)
            am = (tau_m - f_h * md.l_m * math.cos(x[0]) - n.b_mn_q * x[0] - n.b_mn_dq * x[1] - n.g_mn) / n.a_mn
            as_ = (tau_s - f_e * md.l_s * math.cos(x[2]) - n.b_sn_q * x[2] - n.b_sn_dq * x[3] - n.g_sn) / n.a_sn
            return np.array([x[1], am, x[3], as_])

        def rk4(x, dt):
            k1 = acc(x); k2 = acc(x + dt / 2 * k1); k3 = acc(x + dt / 2 * k2); k4 = acc(x + dt * k3)
            return x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

        x0 = np.array([q_m, dq_m, q_s, dq_s])
        xs = [rk4(x0, -h), x0, rk4(x0, h)]
        s_m = np.array([md.l_m * math.sin(x[0]) for x in xs])
        s_s = np.array([md.l_s * math.sin(x[2]) for x in xs])
        dds_m, dds_s = (s_m[0] - 2 * s_m[1] + s_m[2]) / h**2, (s_s[0] - 2 * s_s[1] + s_s[2]) / h**2
        u_P, u_F = md.virtual(tau_m, tau_s, q_m, q_s)
        f_1n, f_2n = md.f_n(q_m, dq_m, q_s, dq_s, f_h, f_e)
        scale = 1 + abs(dds_m) + abs(dds_s)
        assert u_P + f_1n == pytest.approx(dds_m - md.alpha * dds_s, abs=1e-5 * scale)
        assert u_F + f_2n == pytest.approx(n.D_hn * dds_m + md.beta * n.D_en * dds_s, abs=1e-4 * scale * n.D_hn)


def test_the_controllers_hot_path_is_the_sine_nominal_model():
    """BilateralTSM's unrolled sine path: e_P, and torques that produce exactly u_P, u_F (eq. 14 with J)."""
    sc = LIFT.replace({"nominal.kinematics": "sine"})
    c = make_controller("baseline", sc, l_m=0.5, l_s=0.5, dt=1e-4)
    md = c.model
    rng = np.random.default_rng(11)
    for q_m, dq_m, q_s, dq_s, f_h, f_e in rng.uniform([-0.5, -0.5, -0.5, -0.5, -40, 0], [0.5, 0.5, 0.5, 0.5, 0, 1000],
                                                      size=(20, 6)):
        c.reset()
        tau = c.step(Measurement(t=0.1, q_m=q_m, dq_m=dq_m, q_s=q_s, dq_s=dq_s, f_h=f_h, f_e=f_e,
                                 contact_h=True, contact_e=True))
        s_m, s_s = md.positions(q_m, q_s)
        assert c.e_P == pytest.approx(s_m - 0.2 * s_s, abs=1e-15)
        if not c.saturated:
            assert md.virtual(*tau, q_m, q_s) == pytest.approx((c.u_P, c.u_F), rel=1e-9, abs=1e-9)
        f_1n, f_2n = md.f_n(q_m, dq_m, q_s, dq_s, f_h, f_e)
        # baseline, eq. (27): u_P = -f_1n - (TSM terms of e_P, de_P only)
        c2 = make_controller("baseline", sc, l_m=0.5, l_s=0.5, dt=1e-4)
        c2.step(Measurement(t=0.1, q_m=q_m, dq_m=dq_m, q_s=q_s, dq_s=dq_s, f_h=0.0, f_e=0.0,
                            contact_h=True, contact_e=True))
        f_1n0, _ = md.f_n(q_m, dq_m, q_s, dq_s, 0.0, 0.0)
        assert c.u_P - c2.u_P == pytest.approx(-(f_1n - f_1n0), rel=1e-9, abs=1e-9)


# ---------------------------------------------------------------- the sine controller closed loop
def test_the_sine_controller_regulates_the_physical_error(sine_run, default_run):
    """On the geometric plant its e_P is the tip error, and it meets the paper's bound on it."""
    r = sine_run
    assert r.status == "ok"
    np.testing.assert_allclose(r["e_P"], r["e_P_tip"], rtol=0, atol=1e-15)
    m, m0 = metrics.compute(r), metrics.compute(default_run)
    assert m["e_P_tip_max_lifted"] < metrics.E_P_BOUND < m0["e_P_tip_max_lifted"]
    assert m["e_F_max_lifted"] < metrics.E_F_BOUND
    # the observer still tracks the true lumped disturbance of its own (sine) model
    assert m["d_P_est_rms_lifted"] < 0.1 * np.sqrt(np.mean(r["d_P"][metrics.windows(r)["lifted"]] ** 2))


def test_decimated_log_keeps_the_sine_disturbance_exact():
    """d_P under sim.log_every needs J at the next control step's q: logged with it."""
    full = simulate(SINE.replace({"sim.duration": 1.0}), "endob")
    dec = simulate(SINE.replace({"sim.duration": 1.0, "sim.log_every": 10}), "endob")
    np.testing.assert_allclose(dec["d_P"], full["d_P"][::10], rtol=0, atol=1e-9 * np.abs(full["d_P"]).max())


# ---------------------------------------------------------------- the default stays bit for bit
class PaperLinearTSM(BilateralTSM):
    """The controller's step before nominal.kinematics existed, verbatim: the oracle of the default."""

    def step(self, m):
        (l_m, l_s, al_s, beta, bmq, bmdq, gm, inv_am, bsq, bsdq, gs, inv_as, Dl_m, bDl_s,
         c_1, gamma, gamma2, inv_c1g, K_P, eta_1, rho_1, eta_2, rho_2, K_F,
         tm_uP, tm_uF, ts_uP, ts_uF, lim) = self.constants[:29]
        q_m, dq_m, q_s, dq_s, f_h, f_e = m.q_m, m.dq_m, m.q_s, m.dq_s, m.f_h, m.f_e
        e_P = l_m * q_m - al_s * q_s
        de_P = l_m * dq_m - al_s * dq_s
        e_F = f_h + beta * f_e
        mt = (f_h * l_m + bmq * q_m + bmdq * dq_m + gm) * inv_am
        st = (f_e * l_s + bsq * q_s + bsdq * dq_s + gs) * inv_as
        f_1n = al_s * st - l_m * mt
        f_2n = -Dl_m * mt - bDl_s * st
        obs_P, obs_F = self.observer_P, self.observer_F
        d_P_hat = obs_P.estimate(de_P) if obs_P is not None else 0.0
        a = abs(de_P)
        sigma = e_P + c_1 * (a**gamma if de_P >= 0.0 else -(a**gamma))
        reach = inv_c1g * (a**gamma2 if de_P >= 0.0 else -(a**gamma2))
        tsm = eta_1 * (sigma**rho_1 if sigma >= 0.0 else -((-sigma) ** rho_1))
        u_P = -f_1n - d_P_hat - reach - K_P * sigma - tsm
        in_contact = m.contact_h and m.contact_e
        if in_contact:
            if not self.force_loop and obs_F is not None:
                obs_F.reset(e_F)
            d_F_hat = obs_F.estimate(e_F) if obs_F is not None else 0.0
            tsm_F = eta_2 * (e_F**rho_2 if e_F >= 0.0 else -((-e_F) ** rho_2))
            u_F = -f_2n - d_F_hat - tsm_F - K_F * e_F
        else:
            d_F_hat = u_F = 0.0
        self.force_loop = in_contact
        tau_m = tm_uP * u_P + tm_uF * u_F
        tau_s = ts_uP * u_P + ts_uF * u_F
        sat = tau_m > lim or tau_m < -lim or tau_s > lim or tau_s < -lim
        u_P_applied, u_F_applied = u_P, u_F
        if sat:
            tau_m = lim if tau_m > lim else (-lim if tau_m < -lim else tau_m)
            tau_s = lim if tau_s > lim else (-lim if tau_s < -lim else tau_s)
            u_P_applied, u_F_applied = self.model.virtual(tau_m, tau_s)
        if obs_P is not None:
            obs_P.update(u_P_applied + f_1n)
        if in_contact and obs_F is not None:
            obs_F.update(u_F_applied + f_2n)
        self.e_P, self.de_P, self.e_F, self.sigma = e_P, de_P, e_F, sigma
        self.u_P, self.u_F, self.d_P_hat, self.d_F_hat = u_P, u_F, d_P_hat, d_F_hat
        self.tau_m, self.tau_s, self.saturated = tau_m, tau_s, 1.0 if sat else 0.0
        return tau_m, tau_s


@pytest.mark.parametrize("method", ["endob", "ndob"])
def test_the_linear_default_is_bit_for_bit_the_papers_controller(default_run, method):
    """The default (nominal.kinematics = "linear") run equals, bit for bit, a run of the verbatim
    pre-option controller, in every signal the old code had (saturation included: tau_s hits 500)."""
    assert LIFT.nominal.kinematics == "linear"
    new = default_run if method == "endob" else simulate(SHORT, method)
    base = make_controller(method, SHORT, l_m=new.l_m, l_s=new.l_s, dt=new.control_dt)
    oracle = PaperLinearTSM(name=method, model=base.model, tsm=base.tsm, tau_max=base.tau_max,
                            observer_P=base.observer_P, observer_F=base.observer_F)
    old = simulate(SHORT, oracle)
    assert new["saturated"].any()
    for name in SIGNALS:
        np.testing.assert_array_equal(new[name], old[name], err_msg=name)


def test_the_sine_option_changes_the_run():
    """The oracle above is not vacuous: the sine option's torques differ from the default's."""
    a = simulate(SHORT.replace({"sim.duration": 0.3}), "endob")
    b = simulate(SINE.replace({"sim.duration": 0.3}), "endob")
    assert not np.array_equal(a["tau_s"], b["tau_s"])


def test_nominal_kinematics_is_a_checked_scenario_key():
    with pytest.raises(ValueError, match="nominal.kinematics"):
        LIFT.replace({"nominal.kinematics": "cubic"})
    assert dataclasses.replace(LIFT.nominal, kinematics="sine").kinematics == "sine"
