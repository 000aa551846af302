"""The n-DOF laws of teleop_mj.laws.task_space in closed form: the torque map inverts (11), (13); the lever is
their n = k = 1 case; the null-space term leaves the task alone; damped least squares only near a
singularity; an arm held at rest stays at rest; the per-axis observer and TSM are the scalar laws."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from teleop_mj import params
from teleop_mj.control.observer import binomial_gains
from teleop_mj.laws import observer as obs
from teleop_mj.laws import task_space as ts
from teleop_mj.laws import torque_map, tsm
from teleop_mj.physics import arm

ALPHA, BETA = 0.2, 0.04
NOM = params.Nominal()
ARM2, TOUCH = "assets/arm2.xml", "assets/touch_ur5e.xml"


def law(k, **kw):
    return ts.constants(params.TSM(), alpha=ALPHA, beta=BETA, D_hn=NOM.D_hn, D_en=NOM.D_en, k=k, **kw)


def terms(path, dq_scale=0.0, seed=0, q_off=0.1):
    """The nominal terms of a shipped pair at its rest pose moved a little, with rates dq_scale * N(0, 1)."""
    nom = arm.Nominal(path)
    p = nom.pair
    rng = np.random.default_rng(seed)
    d = mujoco.MjData(p.model)
    mujoco.mj_resetDataKeyframe(p.model, d, p.rest)
    q_m = d.qpos[p.master.qpos] + q_off * rng.normal(size=p.master.n)
    q_s = d.qpos[p.slave.qpos] + q_off * rng.normal(size=p.slave.n)
    dq_m, dq_s = dq_scale * rng.normal(size=p.master.n), dq_scale * rng.normal(size=p.slave.n)
    return nom, nom.evaluate(q_m, dq_m, q_s, dq_s), (q_m, dq_m, q_s, dq_s)


# ------------------------------------------------------------------ the loops' linear algebra
@pytest.mark.parametrize("k", range(1, 7))
def test_cholesky_and_jacobi_match_numpy(k):
    rng = np.random.default_rng(k)
    B = rng.normal(size=(k, k + 2))
    G = ts.gram(B, 0.0)
    np.testing.assert_allclose(G, B @ B.T, rtol=1e-14, atol=1e-14)
    b = rng.normal(size=k)
    np.testing.assert_allclose(ts.cholesky_solve(G, b), np.linalg.solve(G, b), rtol=1e-10)
    lo, hi = ts.eig_min_max(G)
    w = np.linalg.eigvalsh(G)
    assert lo == pytest.approx(w[0], rel=1e-10, abs=1e-14) and hi == pytest.approx(w[-1], rel=1e-12)


# ------------------------------------------------------------------ the torque map, eq. (14)
@pytest.mark.parametrize("path", [ARM2, TOUCH])
def test_the_map_inverts_u_P_and_u_F_to_round_off(path):
    """A tau = v: the torques of (u_P, u_F) produce (u_P, u_F) again through eqs. (11), (13), on a square
    arm (arm2, the Touch) and a redundant one (the 6-DOF slave), with the null-space term in play."""
    nom, (tm, tsl), (_, dq_m, _, dq_s) = terms(path, dq_scale=0.5)
    k = nom.pair.k
    c = law(k, k_null=5.0)
    rng = np.random.default_rng(3)
    for _ in range(5):
        u_P, u_F = rng.normal(size=k) * 3.0, rng.normal(size=k) * 50.0
        v_m, v_s = ts.split(c, u_P, u_F)
        h_m = ts.hold_torque(tm.c, tm.J, np.ones(k), dq_m, 5.0, 0.1 * dq_m, 50.0)
        h_s = ts.hold_torque(tsl.c, tsl.J, np.ones(k), dq_s, 5.0, 0.1 * dq_s, 50.0)
        tau_m, lam_m, cond_m = ts.side_torque(tm.A, tm.J, v_m, h_m, 0.05, 0.05)
        tau_s, lam_s, cond_s = ts.side_torque(tsl.A, tsl.J, v_s, h_s, 0.05, 0.05)
        assert lam_m == 0.0 and lam_s == 0.0 and cond_m > 0.05 and cond_s > 0.05  # far from a singularity
        uP2, uF2 = ts.virtual(c, tm.A, tsl.A, tau_m, tau_s)
        np.testing.assert_allclose(uP2, u_P, rtol=1e-11, atol=1e-11 * np.abs(u_P).max())
        np.testing.assert_allclose(uF2, u_F, rtol=1e-11, atol=1e-11 * np.abs(u_F).max())


def test_split_is_the_levers_two_by_two_solve():
    c = law(3)
    u_P, u_F = np.array([1.0, -2.0, 0.5]), np.array([30.0, 4.0, -7.0])
    v_m, v_s = ts.split(c, u_P, u_F)
    np.testing.assert_allclose(v_m - ALPHA * v_s, u_P, rtol=1e-14)
    np.testing.assert_allclose(NOM.D_hn * v_m + BETA * NOM.D_en * v_s, u_F, rtol=1e-14)


@pytest.mark.parametrize("u", [(0.3, 0.0), (0.0, 12.0), (-1.7, 40.0)])
def test_one_joint_one_axis_is_the_levers_torque_map(u):
    """n = k = 1 with A = l / a_n: the lever's eq. (14) (teleop_mj.laws.torque_map.torques) to round-off."""
    l_m, l_s = 0.5, 0.5
    c = law(1)
    J_m, J_s = np.array([[l_m]]), np.array([[l_s]])
    A_m, A_s = J_m / NOM.a_mn, J_s / NOM.a_sn
    v_m, v_s = ts.split(c, np.array([u[0]]), np.array([u[1]]))
    tau_m, _, _ = ts.side_torque(A_m, J_m, v_m, np.zeros(1), 0.05, 0.05)
    tau_s, _, _ = ts.side_torque(A_s, J_s, v_s, np.zeros(1), 0.05, 0.05)
    want = torque_map.torques(NOM.a_mn, NOM.a_sn, NOM.D_hn, NOM.D_en, ALPHA, BETA, l_m, l_s, u[0], u[1])
    assert tau_m[0] == pytest.approx(want[0], rel=1e-14, abs=1e-14)
    assert tau_s[0] == pytest.approx(want[1], rel=1e-14, abs=1e-14)


@pytest.mark.parametrize("contact", [False, True])
def test_one_joint_one_axis_is_the_levers_whole_step(contact):
    """The lever's whole control step (teleop_mj.laws.tsm.step, no observer, s = l q) from the task-space laws
    with J = l, M_n = a_n, c_n = b_n + g_n, dJ dq = 0: errors, u_P, u_F and both torques to round-off."""
    tsm_p = params.TSM()
    lc = tsm.constants(NOM, tsm_p, alpha=ALPHA, beta=BETA, l_m=0.5, l_s=0.5, tau_max=500.0)
    q_m, dq_m, q_s, dq_s, f_h, f_e = 0.031, -0.2, 0.14, 0.9, -12.0, 290.0
    out = tsm.step(lc, obs.NONE, obs.ZERO, (obs.ZERO, obs.ZERO), obs.NONE, obs.ZERO, (obs.ZERO, obs.ZERO), False,
                   0.0, q_m, dq_m, q_s, dq_s, f_h, f_e, contact, contact, False)
    tau_m, tau_s, u_P, u_F = out[:4]
    e_P, de_P, e_F = out[8], out[9], out[10]
    c = law(1)
    one = np.ones(1)
    J_m, J_s = 0.5 * np.ones((1, 1)), 0.5 * np.ones((1, 1))
    A_m, A_s = J_m / NOM.a_mn, J_s / NOM.a_sn
    c_m = one * (NOM.b_mn_q * q_m + NOM.b_mn_dq * dq_m + NOM.g_mn)
    c_s = one * (NOM.b_sn_q * q_s + NOM.b_sn_dq * dq_s + NOM.g_sn)
    a_m0 = ts.drift(A_m, c_m, J_m, f_h * one, 0 * one)
    a_s0 = ts.drift(A_s, c_s, J_s, f_e * one, 0 * one)
    r = ts.control_step(c, np.zeros(0), np.zeros((1, 0)), np.zeros(0), np.zeros((1, 0)), False, 1e-4,
                        0.5 * q_m * one, 0.5 * dq_m * one, 0.5 * q_s * one, 0.5 * dq_s * one, f_h * one, f_e * one,
                        contact, A_m, A_s, J_m, J_s, a_m0, a_s0, 0 * one, 0 * one, -500 * one, 500 * one, -500 * one,
                        500 * one)
    for got, want in ((r[6], e_P), (r[7], de_P), (r[8], e_F), (r[2], u_P), (r[3], u_F), (r[0], tau_m),
                      (r[1], tau_s)):
        assert got[0] == pytest.approx(want, rel=1e-12, abs=1e-12)
    assert (r[3][0] == 0.0) == (not contact)


def test_the_null_space_term_does_not_disturb_the_task():
    """(I - A^+ A) tau0 gives A of it = 0 on the redundant 6-DOF slave, and adding it changes no task
    acceleration of the map's torques; it changes the joint torques (it is not a no-op)."""
    _, (_, tsl), (_, _, _, dq_s) = terms(TOUCH, dq_scale=1.0)
    rng = np.random.default_rng(5)
    tau0 = rng.normal(size=6) * 20.0
    N_tau0 = ts.null_space(tsl.A, tau0, 0.0)
    assert np.abs(ts.matvec(tsl.A, N_tau0)).max() < 1e-12 * np.abs(ts.matvec(tsl.A, tau0)).max()
    assert np.linalg.norm(N_tau0) > 0.1 * np.linalg.norm(tau0)
    v = rng.normal(size=3)
    with_null, _, _ = ts.side_torque(tsl.A, tsl.J, v, tau0, 0.05, 0.05)
    without, _, _ = ts.side_torque(tsl.A, tsl.J, v, np.zeros(6), 0.05, 0.05)
    np.testing.assert_allclose(ts.matvec(tsl.A, with_null), ts.matvec(tsl.A, without), rtol=1e-10, atol=1e-12)
    assert np.abs(with_null - without).max() > 1.0


def test_damped_least_squares_only_near_a_singularity():
    """arm2's slave stretched out (elbow straight: J singular): lam^2 > 0, torques finite and bounded by
    |v| / lam; away from it lam^2 = 0 exactly; the damping rises continuously from 0 at eps."""
    nom = arm.Nominal(ARM2)
    p = nom.pair
    rest = p.model.key_qpos[p.rest]
    q_m = rest[p.master.qpos]
    v = np.array([0.3, -0.8])
    lam = []
    for elbow in (-1.5, -0.3, -0.1, -0.03, -1e-3, 0.0):
        _, tsl = nom.evaluate(q_m, np.zeros(2), np.array([0.2, elbow]), np.zeros(2))
        lam2, cond = ts.damping(tsl.A, tsl.J, 0.05, 0.05)
        tau, lam2b, _ = ts.side_torque(tsl.A, tsl.J, v, np.zeros(2), 0.05, 0.05)
        assert lam2b == lam2 and np.all(np.isfinite(tau))
        if cond >= 0.05:
            assert lam2 == 0.0
            np.testing.assert_allclose(ts.matvec(tsl.A, tau), v, rtol=1e-10)
        else:
            assert lam2 > 0.0 and np.linalg.norm(tau) <= np.linalg.norm(v) / (2 * math.sqrt(lam2)) * (1 + 1e-9)
        lam.append((cond, lam2))
    assert lam[0][1] == 0.0 and lam[-1][0] < 1e-6 and lam[-1][1] > 0.0
    # Chiaverini's ramp: continuous at eps
    s = 0.05 / math.sqrt(2 - 0.05**2)  # A = diag(1, s): sigma_min / sigma_rms = eps exactly
    for f, positive in ((1.0 + 1e-9, False), (1.0 - 1e-6, True)):
        lam2, cond = ts.damping(np.eye(2), np.diag([1.0, s * f]), 0.05, 0.05)
        assert abs(cond - 0.05) < 1e-6 and (lam2 > 0.0) == positive and lam2 < 1e-8


# ------------------------------------------------------------------ energy at rest
@pytest.mark.parametrize("path", [ARM2, TOUCH])
def test_an_arm_held_at_rest_stays_at_rest(path):
    """At rest with e_P = 0 and e_F = 0 in contact (f_h = -beta f_e), an exact nominal model: u_P = -f_1n,
    u_F = -f_2n, so the map's torques are c + J^T f and MuJoCo's joint accelerations are 0 (no kinetic energy
    appears), the redundant 6-DOF slave included (its self-motion is held by the null-space term)."""
    nom = arm.Nominal(path)
    p, m = nom.pair, nom.pair.model
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, p.rest)
    q_m, q_s = d.qpos[p.master.qpos].copy(), d.qpos[p.slave.qpos].copy()
    z_m, z_s = np.zeros(p.master.n), np.zeros(p.slave.n)
    tm, tsl = nom.evaluate(q_m, z_m, q_s, z_s)
    k = p.k
    f_e = np.linspace(20.0, 60.0, k)
    f_h = -BETA * f_e
    c = law(k, k_null=3.0)
    a_m0 = ts.drift(tm.A, tm.c, tm.J, f_h, tm.dJdq)
    a_s0 = ts.drift(tsl.A, tsl.c, tsl.J, f_e, tsl.dJdq)
    big = 1e9 * np.ones(max(p.master.n, p.slave.n))
    L = np.array(binomial_gains(3, 100.0))
    h_m = ts.hold_torque(tm.c, tm.J, f_h, z_m, 3.0, z_m, 50.0)
    h_s = ts.hold_torque(tsl.c, tsl.J, f_e, z_s, 3.0, z_s, 50.0)
    r = ts.control_step(c, L, np.zeros((k, 3)), L, np.zeros((k, 3)), False, 1e-4, tm.x, tm.dx, tsl.x, tsl.dx, f_h, f_e,
                        True, tm.A, tsl.A, tm.J, tsl.J, a_m0, a_s0, h_m, h_s, -big[:p.master.n], big[:p.master.n],
                        -big[:p.slave.n], big[:p.slave.n])
    tau_m, tau_s = r[0], r[1]
    np.testing.assert_allclose(tau_m, tm.c + tm.J.T @ f_h, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(tau_s, tsl.c + tsl.J.T @ f_e, rtol=1e-9, atol=1e-9)
    # MuJoCo, the same model: the torques and the contacts' forces on the end-effectors (-f) hold every joint
    d.ctrl[p.master.motors], d.ctrl[p.slave.motors] = tau_m, tau_s
    for side, f in ((p.master, f_h), (p.slave, f_e)):
        F = np.zeros(3)
        F[p.axis_index] = -f
        mujoco.mj_applyFT(m, d, F, np.zeros(3), _site_pos(m, d, side.site),
                          side.body, d.qfrc_applied)
    mujoco.mj_forward(m, d)
    arm_dofs = np.r_[p.master.dofs, p.slave.dofs]
    assert np.abs(d.qacc[arm_dofs]).max() < 1e-7
    # the planted-bug contrast: without the contact's J^T f in the torques the arms accelerate
    d.ctrl[p.slave.motors] = tau_s - tsl.J.T @ f_e
    mujoco.mj_forward(m, d)
    assert np.abs(d.qacc[p.slave.dofs]).max() > 1e-2


def _site_pos(m, d, site):
    mujoco.mj_fwdPosition(m, d)  # mj_applyFT's Jacobian needs the com-based stage too
    return d.site_xpos[site].copy()


# ------------------------------------------------------------------ per axis: the scalar laws
def test_observers_per_axis_are_the_scalar_observer_bit_for_bit():
    L = binomial_gains(3, 100.0)
    Lw = tuple(L) + (0.0,) * (obs.WIDTH - 3)
    spec = obs.Spec(True, False, 3, 1e-4)
    rng = np.random.default_rng(2)
    y, v = rng.normal(size=3), rng.normal(size=3)
    La = np.array(L)
    z = ts.observer_reset(La, y)
    eps = ts.observer_estimate(La, z, 1.1 * y)
    z2 = ts.observer_update(La, z, eps, v, 1e-4)
    for a in range(3):
        st = obs.reset(spec, Lw, y[a])
        st = obs.estimate(spec, st, Lw, 1.1 * y[a])
        st = obs.update(spec, st, Lw, v[a])
        assert tuple(z2[a]) == st[0][:3]
        assert tuple(eps[a]) == st[1][:3]


def test_tsm_laws_per_axis_are_the_scalar_law_bit_for_bit():
    """position_law and force_law on k axes are eqs. (26)-(28) of teleop_mj.laws.tsm.step, axis by axis (the
    same expressions in the same order: the same bits)."""
    lc = tsm.constants(NOM, params.TSM(), alpha=ALPHA, beta=BETA, l_m=0.5, l_s=0.5, tau_max=500.0)
    c = law(2)
    for q_m, dq_m, q_s, dq_s, f_h, f_e in ((0.01, 0.3, -0.02, 0.1, -3.0, 80.0), (-0.05, -0.7, 0.2, 0.4, -9.0, 30.0)):
        out = tsm.step(lc, obs.NONE, obs.ZERO, (obs.ZERO, obs.ZERO), obs.NONE, obs.ZERO, (obs.ZERO, obs.ZERO),
                       False, 0.0, q_m, dq_m, q_s, dq_s, f_h, f_e, True, True, False)
        e_P, de_P, e_F = out[8], out[9], out[10]
        mt = (f_h * 0.5 + NOM.b_mn_q * q_m + NOM.b_mn_dq * dq_m + NOM.g_mn) * lc.inv_a_mn
        st = (f_e * 0.5 + NOM.b_sn_q * q_s + NOM.b_sn_dq * dq_s + NOM.g_sn) * lc.inv_a_sn
        f_1n, f_2n = lc.al_s * st - 0.5 * mt, -lc.Dl_m * mt - lc.bDl_s * st
        u_P, _ = ts.position_law(c, np.array([e_P, e_P]), np.array([de_P, de_P]), np.array([f_1n, f_1n]),
                                 np.zeros(2))
        u_F = ts.force_law(c, np.array([e_F, e_F]), np.array([f_2n, f_2n]), np.zeros(2))
        assert u_P[0] == u_P[1] == out[2]
        assert u_F[0] == u_F[1] == out[3]


def test_the_laws_compile_with_numba_and_give_the_same_bits():
    numba = pytest.importorskip("numba")
    nom, (tm, tsl), (_, dq_m, _, dq_s) = terms(TOUCH, dq_scale=0.5)
    k = nom.pair.k
    c = law(k, k_null=2.0)
    L = np.array(binomial_gains(3, 100.0))
    f_h, f_e = np.array([0.3, -0.2, 0.5]), np.array([5.0, 1.0, -20.0])
    a_m0, a_s0 = ts.drift(tm.A, tm.c, tm.J, f_h, tm.dJdq), ts.drift(tsl.A, tsl.c, tsl.J, f_e, tsl.dJdq)
    args = (c, L, np.full((k, 3), 0.01), L, np.full((k, 3), -0.02), True, 1e-4, tm.x, tm.dx, tsl.x, tsl.dx, f_h,
            f_e, True, tm.A, tsl.A, tm.J, tsl.J, a_m0, a_s0,
            ts.hold_torque(tm.c, tm.J, f_h, dq_m, 2.0, -dq_m, 20.0),
            ts.hold_torque(tsl.c, tsl.J, f_e, dq_s, 2.0, -dq_s, 20.0),
            nom.pair.master.lo, nom.pair.master.hi, nom.pair.slave.lo, nom.pair.slave.hi)
    py = ts.control_step(*args)

    @numba.njit(error_model="numpy")
    def kernel(*a):
        return ts.control_step(*a)

    jit = kernel(*args)
    for a, b in zip(py, jit):
        assert np.array_equal(np.asarray(a), np.asarray(b)), (a, b)
