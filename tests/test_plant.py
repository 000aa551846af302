"""The MuJoCo plant: the scene, the paper's physics acting through it, the contact law's geometry."""

import math

import mujoco
import numpy as np
import pytest

from teleop_mj.physics.plant import JOINTS, LiftPlant, scene_path
from teleop_mj.scenario import preset

LIFT = preset("lift")
# a rig that holds still: no operator path, no external torques
STILL = LIFT.replace({"operator.s_ref_amp": 0.0, "plant.tau_ext": 0.0})


@pytest.fixture(scope="module")
def model():
    return mujoco.MjModel.from_xml_path(str(scene_path()))


@pytest.mark.parametrize("kind, count", [
    (mujoco.mjtObj.mjOBJ_BODY, "nbody"), (mujoco.mjtObj.mjOBJ_JOINT, "njnt"), (mujoco.mjtObj.mjOBJ_GEOM, "ngeom"),
    (mujoco.mjtObj.mjOBJ_SITE, "nsite"), (mujoco.mjtObj.mjOBJ_ACTUATOR, "nu"), (mujoco.mjtObj.mjOBJ_SENSOR, "nsensor"),
    (mujoco.mjtObj.mjOBJ_CAMERA, "ncam"), (mujoco.mjtObj.mjOBJ_LIGHT, "nlight"),
])
def test_every_element_is_named(model, kind, count):
    n = getattr(model, count)
    assert n > 0
    names = [mujoco.mj_id2name(model, kind, i) for i in range(n)]
    if kind == mujoco.mjtObj.mjOBJ_BODY:
        names = names[1:]  # the world body
    assert all(names), names
    assert len(set(names)) == len(names)


def test_scene_has_the_rig_and_two_cameras(model):
    assert [model.joint(j).name for j in JOINTS] == list(JOINTS)
    assert {model.camera(i).name for i in range(model.ncam)} >= {"rig", "closeup"}
    assert model.actuator("tau_m").ctrlrange.tolist() == [-500, 500]


def test_levers_and_masses():
    p = LiftPlant(LIFT)
    assert p.l_m == pytest.approx(0.5, abs=1e-12) and p.l_s == pytest.approx(0.5, abs=1e-12)
    m = p.model
    assert m.body("body").mass[0] == 80.0 and m.body("hand").mass[0] == pytest.approx(0.2525)
    # gravity acts on the body only: levers and hand are gravity-compensated
    assert m.body_gravcomp[m.body("master_lever").id] == 1 and m.body_gravcomp[m.body("slave_lever").id] == 1
    assert m.body_gravcomp[m.body("hand").id] == 1 and m.body_gravcomp[m.body("body").id] == 0


@pytest.mark.parametrize("t", [0.0, 0.25, 0.5, 1.3, 7.77])
def test_hinge_inertia_is_exactly_a_of_t(t):
    p = LiftPlant(LIFT)
    p.t = t
    p._set_inertia()
    mujoco.mj_forward(p.model, p.data)
    full = np.zeros((p.model.nv, p.model.nv))
    mujoco.mj_fullM(p.model, p.data, full)
    a_m, a_s = 5 * (1 + 0.1 * math.cos(math.pi * t)), 10 * (1 + 0.2 * math.cos(math.pi * t))
    assert full[0, 0] == pytest.approx(a_m, rel=1e-14)
    assert full[2, 2] == pytest.approx(a_s, rel=1e-14)
    assert p.true_inertia(t) == pytest.approx((a_m, a_s), rel=1e-14)


def test_rest_state_is_just_touching():
    p = LiftPlant(LIFT)
    assert (p.state.q_m, p.state.q_s, p.s_h, p.s_e) == (0.0, 0.0, 0.0, 0.0)
    assert p.state.f_h == 0.0 and p.state.f_e == 0.0 and not p.state.contact_h and not p.state.contact_e
    assert -1e-4 < p.s_e0 < 0  # the body sits a few micrometres into MuJoCo's soft floor


def _floor_force(p) -> float:
    total = 0.0
    f = np.zeros(6)
    for i in range(p.data.ncon):
        mujoco.mj_contactForce(p.model, p.data, i, f)
        total += f[0] * p.data.contact[i].frame[2]  # normal force, projected on z
    return total


@pytest.mark.parametrize("kinematics", ["geometric", "ideal"])
def test_zero_torques_body_stays_and_forces_balance(kinematics):
    """Zero motor torques: the body stays on the floor, which carries exactly M_e g; no warnings."""
    p = LiftPlant(STILL.replace({"plant.kinematics": kinematics}))
    for _ in range(5000):
        p.advance(0.0, 0.0)
    assert abs(p.s_e) < 1e-6
    assert p.state.f_e == 0.0  # the slave (negative stiffness, gravity torque) falls away from the body
    assert _floor_force(p) == pytest.approx(80 * 9.81, rel=1e-6)
    assert p.warnings() == {}


def test_contact_forces_balance_at_rest_under_load():
    """Slave held pressing into the resting body: floor force + f_e = M_e g, static."""
    p = LiftPlant(STILL)
    push = 300.0  # N on the body, held by the motor torque that balances it statically
    for _ in range(20000):
        tau_s = push * p.l_s + p.scenario.nominal.g_sn * (1 + 0.1 * math.sin(p.state.q_s)) \
            + (p.scenario.nominal.b_sn_q * p.state.q_s) - 2000.0 * (p.state.f_e - push) * 1e-3 - 40.0 * p.state.dq_s
        p.advance(0.0, tau_s)
    assert 250 < p.state.f_e < 350  # pressing hard, body still down
    assert _floor_force(p) + p.state.f_e == pytest.approx(80 * 9.81, rel=1e-5)
    assert abs(p.ds_e) < 1e-6 and p.s_e < 1e-4


@pytest.mark.parametrize("q, s", [(0.02, 0.015), (0.3, 0.16), (-0.1, -0.045)])
def test_geometric_contact_is_equal_and_opposite_at_the_contact_point(q, s):
    """The generalized forces of the contact law equal MuJoCo's own J^T F for the same force and point."""
    p = LiftPlant(STILL)
    m, d = p.model, p.data
    d.qpos[:] = (q, s, q, 0.3 + p.s_e0)  # penetrate the hand into the master tip; the body lifted clear
    d.qvel[:] = (0.3, -0.1, 0.2, 0.05)
    mujoco.mj_forward(m, d)
    p.sense()
    assert p.state.contact_h and p.state.f_h < 0
    P = -p.state.f_h
    fromto = d.sensor("fromto_h").data
    point = 0.5 * (fromto[:3] + fromto[3:])
    n = np.array(p.normal_h)
    expect = np.zeros(m.nv)
    mujoco.mj_applyFT(m, d, P * n, np.zeros(3), point, m.body("master_lever").id, expect)
    mujoco.mj_applyFT(m, d, -P * n, np.zeros(3), point, m.body("hand").id, expect)
    b_m = (-16 * q - 8 * 0.3)
    g_m = 0.5 * (1 + 0.1 * math.sin(q))
    assert p.qfrc[0] == pytest.approx(expect[0] - b_m - g_m, rel=1e-12)
    # the hand: contact + operator muscles (zero path: -b_h s - k_h ds + (lambda_h - 1) f_h)
    muscle = -101.0 * s - 10.1 * (-0.1) + (0.5 - 1.0) * p.state.f_h
    assert p.qfrc[1] == pytest.approx(expect[1] + muscle, rel=1e-12)
    # lever arm: the contact point is l cos q from the pivot, not l
    assert expect[0] == pytest.approx(P * (0.5 * math.cos(q)), rel=1e-3)


def test_geometric_and_ideal_agree_for_small_angles():
    """Penetration depth of the two kinematics agree to second order in q."""
    forces = {}
    for kin in ("geometric", "ideal"):
        p = LiftPlant(STILL.replace({"plant.kinematics": kin}))
        d = p.data
        d.qpos[:] = (1e-3, 1e-3 * 0.5 + 1e-4, 0.0, p.s_e0)
        mujoco.mj_forward(p.model, p.data)
        p.sense()
        forces[kin] = p.state.f_h
    assert forces["ideal"] == pytest.approx(-0.95 * 28683 * 1e-4, rel=1e-9)
    assert forces["geometric"] == pytest.approx(forces["ideal"], rel=1e-3)


def test_contact_never_pulls():
    p = LiftPlant(STILL.replace({"plant.kinematics": "ideal"}))
    d = p.data
    d.qpos[:] = (0.0, 1e-6, 0.0, p.s_e0)  # 1 um penetration, separating fast
    d.qvel[:] = (0.0, -1.0, 0.0, 0.0)
    mujoco.mj_forward(p.model, d)
    p.sense()
    assert p.state.contact_h and p.state.f_h == 0.0


def test_gravity_compensation_holds_free_levers():
    """No applied forces at all: the gravity-compensated levers and hand do not move."""
    p = LiftPlant(STILL)
    m, d = p.model, p.data
    for _ in range(2000):
        mujoco.mj_step(m, d)
    assert np.abs(d.qpos[:3]).max() < 1e-12


@pytest.mark.parametrize("tau_max", [200.0, 850.0])  # the geometry holds up to 885 N m (geometry.py)
def test_the_motor_limit_is_the_scenarios(tau_max):
    """MuJoCo applies exactly the torque the controller logged, up to teleop.tau_max (not the MJCF's 500)."""
    p = LiftPlant(STILL.replace({"teleop.tau_max": tau_max}))
    assert p.model.actuator_ctrlrange.tolist() == [[-tau_max, tau_max]] * 2
    p.advance(0.0, 0.9 * tau_max)
    assert p.data.actuator_force[1] == pytest.approx(0.9 * tau_max)


@pytest.mark.parametrize("kinematics", ["geometric", "ideal"])
def test_contact_force_under_motion_is_eqs_2_3_by_hand(kinematics):
    """Both pairs penetrated and moving: f = K x penetration + D x penetration rate, from the lever geometry by hand.

    Geometric: the master tip's lowest point rises l_m sin q_m, the pad's top face s_h, so the penetration is
    s_h - l_m sin q_m and its rate ds_h - l_m cos q_m dq_m (the slave: l_s sin q_s - s_e, l_s cos q_s dq_s - ds_e);
    the push acts vertically at lever arm l cos q. Ideal: sin q -> q, cos q -> 1. The damping terms are 15% and
    8% of the forces here, so a wrong D_h or D_e fails by far more than the 1e-9 tolerance."""
    p = LiftPlant(STILL.replace({"plant.kinematics": kinematics}))
    c, n = p.scenario.contact, p.scenario.nominal
    l = 0.5
    geo = kinematics == "geometric"
    rise, arm = (math.sin, math.cos) if geo else ((lambda q: q), (lambda q: 1.0))
    q_m, dq_m, ds_h = 0.3, 0.4, -0.1
    q_s, dq_s, ds_e = 0.4, 0.5, -0.2
    s_h = l * rise(q_m) + 2e-3
    s_e = l * rise(q_s) - 3e-3
    p.data.qpos[:] = (q_m, s_h, q_s, s_e + p.s_e0)
    p.data.qvel[:] = (dq_m, ds_h, dq_s, ds_e)
    mujoco.mj_forward(p.model, p.data)
    p.sense()
    push_h = c.K_h * 2e-3 + c.D_h * (ds_h - l * arm(q_m) * dq_m)
    push_e = c.K_e * 3e-3 + c.D_e * (l * arm(q_s) * dq_s - ds_e)
    assert 0.1 < -c.D_h * (ds_h - l * arm(q_m) * dq_m) / push_h < 0.2  # damping really matters here
    assert p.state.contact_h and p.state.contact_e
    assert p.state.f_h == pytest.approx(-push_h, rel=1e-9)
    assert p.state.f_e == pytest.approx(push_e, rel=1e-9)
    # equal and opposite: the body feels +push_e, the slave -push_e at lever arm l cos q_s
    assert p.qfrc[3] == pytest.approx(push_e, rel=1e-9)
    b_s = (n.b_sn_q * q_s + n.b_sn_dq * dq_s) * (1 + p.scenario.plant.db_s)  # t = 0: cos(2 pi t) = 1
    g_s = n.g_sn * (1 + p.scenario.plant.dg_s * math.sin(q_s))
    assert p.qfrc[2] == pytest.approx(-push_e * l * arm(q_s) - b_s - g_s, rel=1e-9)
