"""teleop_mj.physics.arm: a master/slave pair from MJCF by the convention of docs/robots.md (one-line errors for
every break of it), the nominal model through MuJoCo's dynamics, the plant's couplings and force sensors, and
the small centralised loop (the observers' estimates vanish with an exact nominal model)."""

from __future__ import annotations

import shutil
from pathlib import Path

import mujoco
import numpy as np
import pytest

from teleop_mj import params
from teleop_mj.control.observer import binomial_gains
from teleop_mj.laws import task_space as ts
from teleop_mj.laws.operator import Hand, Path as OpPath
from teleop_mj.physics import arm

ROOT = Path(__file__).resolve().parents[1]
ARM2, TOUCH = ROOT / "assets" / "arm2.xml", ROOT / "assets" / "touch_ur5e.xml"


def test_the_shipped_pairs_load():
    p = arm.load_pair(ARM2)
    assert (p.axes, p.master.n, p.slave.n, p.k) == ("xz", 2, 2, 2)
    assert p.body_dof >= 0 and np.allclose(p.body_normal, [0, 0, 1])
    np.testing.assert_array_equal(p.slave.hi, [500.0, 500.0])
    q = arm.load_pair(TOUCH)
    assert (q.axes, q.master.n, q.slave.n) == ("xyz", 3, 6)
    assert q.body_dof == -1 and np.allclose(q.body_normal, [0, 0, -1])
    np.testing.assert_array_equal(q.slave.hi, [150, 150, 150, 28, 28, 28])


# ------------------------------------------------------------------ one-line errors
def mutate(tmp_path, old, new, count=1):
    """arm2 with ``old`` replaced by ``new`` in its robot file (``count`` times, -1: all; old and new may be
    tuples of as many replacements), in tmp_path."""
    text = (ROOT / "assets" / "arm2_robot.xml").read_text()
    for o, n in zip(*(((old,), (new,)) if isinstance(old, str) else (old, new))):
        assert o in text, o
        text = text.replace(o, n, count)
    (tmp_path / "arm2_robot.xml").write_text(text)
    shutil.copy(ARM2, tmp_path / "arm2.xml")
    return tmp_path / "arm2.xml"


CASES = [
    ('<text name="teleop_axes" data="xz"/>', "", "no task axes: add <custom><text name=\"teleop_axes\""),
    ('data="xz"', 'data="zx"', 'teleop_axes = "zx": give distinct axes of "xyz" in that order'),
    ('data="xz"', 'data="xyz"', "the master has 2 joint(s) for 3 task axes (xyz)"),
    ("master_joint2", "master_elbow", "joint master_elbow moves master_ee but is not one of master_joint1 ..", -1),
    ('<motor name="slave_motor2" joint="slave_joint2" ctrlrange="-500 500"/>', "",
     'no actuator slave_motor2: add <motor name="slave_motor2" joint="slave_joint2"'),
    ('<motor name="slave_motor2" joint="slave_joint2" ctrlrange="-500 500"/>',
     '<motor name="slave_motor2" joint="slave_joint1" ctrlrange="-500 500"/>',
     "actuator slave_motor2 does not drive joint slave_joint2"),
    ('<motor name="master_motor1" joint="master_joint1" ctrlrange="-100 100"/>',
     '<motor name="master_motor1" joint="master_joint1" ctrlrange="-100 100" gear="2"/>',
     "actuator master_motor1 is not a plain torque motor"),
    ('<motor name="master_motor1" joint="master_joint1" ctrlrange="-100 100"/>',
     '<position name="master_motor1" joint="master_joint1" kp="10" ctrlrange="-1 1"/>',
     "actuator master_motor1 is not a plain torque motor"),
    ('<motor name="master_motor1" joint="master_joint1" ctrlrange="-100 100"/>',
     '<motor name="master_motor1" joint="master_joint1"/>', "actuator master_motor1 has no torque limit"),
    ('<jointvel name="slave_dq2" joint="slave_joint2"/>', "", 'no sensor slave_dq2: add <jointvel name="slave_dq2"'),
    ('<jointpos name="slave_q1" joint="slave_joint1"/>', '<jointpos name="slave_q1" joint="slave_joint2"/>',
     "sensor slave_q1 is not a jointpos sensor of slave_joint1"),
    ('<force name="master_ee_force" site="master_ee"/>', "", "no sensor master_ee_force: add <force"),
    ("slave_ee\"", "slave_tool\"", "no site slave_ee: add <site name=\"slave_ee\"/>", -1),
    (('<site name="master_ee"/>', '<joint name="master_joint2"/>'),
     ("", '<joint name="master_joint2"/><site name="master_ee"/>'), "site master_ee is on a body with a joint"),
    ("hand_z", "hand_w", "no joint hand_z for task axis z", -1),
    ('<joint name="hand_x" type="slide" axis="1 0 0"/>', '<joint name="hand_x" type="slide" axis="0 1 0"/>',
     "joint hand_x slides along [0.0, 1.0, 0.0], not the world's x axis"),
    ('<key name="rest"', '<key name="home"', "no keyframe rest"),
    ('<site name="body_site" pos="0 0 0.3"/>', "", "no site body_site"),
    ('<joint name="master_joint1"/>', '<joint name="master_joint1" type="ball"/>', "MuJoCo cannot load it"),
]


@pytest.mark.parametrize("case", CASES, ids=[c[2][:40] for c in CASES])
def test_every_break_of_the_convention_is_a_one_line_error(tmp_path, case):
    old, new, want, *count = case
    path = mutate(tmp_path, old, new, *count)
    with pytest.raises(arm.ArmModelError) as e:
        arm.load_pair(path)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(str(path)) and want in msg, msg


def test_the_unmutated_copy_loads(tmp_path):
    """The mutation helper itself: with nothing changed the copy is a valid pair (so each case's error is its own)."""
    assert arm.load_pair(mutate(tmp_path, "<mujoco", "<mujoco")).k == 2


def test_a_missing_file_and_a_broken_file(tmp_path):
    with pytest.raises(arm.ArmModelError, match=r"no such file"):
        arm.load_pair(tmp_path / "nope.xml")
    (tmp_path / "bad.xml").write_text("<mujoco><worldbody><body></worldbody></mujoco>")
    with pytest.raises(arm.ArmModelError, match=r"bad.xml: MuJoCo cannot load it: ") as e:
        arm.load_pair(tmp_path / "bad.xml")
    assert "\n" not in str(e.value)


def test_a_nominal_model_of_another_pair_is_refused():
    with pytest.raises(arm.ArmModelError, match=r"the nominal model has 3 master joints .* describe the same pair"):
        arm.Nominal(TOUCH, arm.load_pair(ARM2))


# ------------------------------------------------------------------ the nominal model
@pytest.mark.parametrize("path", [ARM2, TOUCH])
def test_nominal_terms_are_mujocos_dynamics(path):
    """M, c, J, A = J M^-1 and dJ dq against MuJoCo's full forward pass and a finite difference of J; x is the
    site's displacement from rest (0 at rest)."""
    nom = arm.Nominal(path)
    p, m = nom.pair, nom.pair.model
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, p.rest)
    rest = [d.qpos[s.qpos].copy() for s in (p.master, p.slave)]
    tm0, ts0 = nom.evaluate(rest[0], 0 * rest[0], rest[1], 0 * rest[1])
    assert np.abs(tm0.x).max() == 0.0 and np.abs(ts0.x).max() == 0.0
    rng = np.random.default_rng(1)
    q_m, q_s = rest[0] + 0.2 * rng.normal(size=p.master.n), rest[1] + 0.2 * rng.normal(size=p.slave.n)
    dq_m, dq_s = rng.normal(size=p.master.n), rng.normal(size=p.slave.n)
    tm, tsl = nom.evaluate(q_m, dq_m, q_s, dq_s)
    d.qpos[p.master.qpos], d.qpos[p.slave.qpos] = q_m, q_s
    d.qvel[p.master.dofs], d.qvel[p.slave.dofs] = dq_m, dq_s
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    jp = np.zeros((3, m.nv))
    for s, t, q, dq in ((p.master, tm, q_m, dq_m), (p.slave, tsl, q_s, dq_s)):
        Ms = M[np.ix_(s.dofs, s.dofs)]
        np.testing.assert_allclose(t.M, Ms, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(t.c, d.qfrc_bias[s.dofs] - d.qfrc_passive[s.dofs], rtol=1e-12, atol=1e-12)
        mujoco.mj_jacSite(m, d, jp, None, s.site)
        np.testing.assert_allclose(t.J, jp[p.axis_index][:, s.dofs], rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(t.A, t.J @ np.linalg.inv(Ms), rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(t.dx, t.J @ dq, rtol=1e-14)
        # dJ dq by a central difference of J along dq
        h = 1e-6
        Js = []
        for sign in (1, -1):
            d2 = mujoco.MjData(m)
            d2.qpos[:] = d.qpos
            d2.qpos[s.qpos] = q + sign * h * dq
            mujoco.mj_fwdPosition(m, d2)
            mujoco.mj_jacSite(m, d2, jp, None, s.site)
            Js.append(jp[p.axis_index][:, s.dofs].copy())
        np.testing.assert_allclose(t.dJdq, (Js[0] - Js[1]) / (2 * h) @ dq, rtol=1e-6, atol=1e-8)


# ------------------------------------------------------------------ the plant
def test_the_end_effector_force_sensors_read_f_h_and_f_e():
    """After the hand has pushed the master up and the slave has pressed into the body for a while, the force
    sensors (world task axes) read the couplings' f_h and f_e, up to the 1 g end-effector's weight and inertia;
    and the couplings act equal and opposite (f_h on the hand, -f_h on the master)."""
    c = params.Contact()
    plant = arm.Plant(ARM2, K_h=c.K_h, D_h=c.D_h, K_e=c.K_e, D_e=c.D_e)
    p = plant.pair
    q_m0, _, q_s0, _ = plant.state()
    for _ in range(300):
        q_m, dq_m, q_s, dq_s = plant.state()
        # joint PD about a raised pose: the master pulls its tip down against the hand, the slave pushes up
        tau_m = 30.0 * (q_m0 - q_m) - 1.0 * dq_m + np.array([-3.0, -1.0])
        tau_s = 3000.0 * (q_s0 + np.array([0.02, 0.0]) - q_s) - 50.0 * dq_s
        f_h, f_e, contact = plant.step(tau_m, tau_s, np.zeros(2))
    mujoco.mj_forward(plant.m, plant.d)  # the force sensors of the state the last step reached
    f_h, f_e, *_ = plant.couplings()
    s_h, s_e = plant.sensed_forces()
    assert np.linalg.norm(f_h) > 1.0 and f_e[1] > 50.0
    np.testing.assert_allclose(s_h, f_h, atol=0.02 + 0.01 * np.abs(f_h).max())
    np.testing.assert_allclose(s_e, f_e, atol=0.02 + 0.01 * np.abs(f_e).max())


# ------------------------------------------------------------------ the small loop
def run(path, plant_model=None, amp=0.2, duration=0.3):
    p = arm.load_pair(path)
    law = ts.constants(params.TSM(), alpha=0.2, beta=0.04, D_hn=25.882, D_en=20.0, k=p.k, k_null=2.0)
    op = params.Operator()
    n = params.Nominal()
    return arm.simulate(path, law, L_P=binomial_gains(3, 100.0), L_F=binomial_gains(3, 200.0),
                        hand=Hand(op.M_h, op.k_h, op.b_h, op.lambda_h - 1.0), path_params=OpPath(amp, op.t_turn, 1),
                        duration=duration, K_h=n.K_hn, D_h=n.D_hn, K_e=n.K_en, D_e=n.D_en, plant_model=plant_model,
                        log_every=10)


@pytest.mark.parametrize("path", [ARM2, TOUCH])
def test_with_an_exact_nominal_model_the_position_observer_goes_to_zero(path):
    """Exact nominal model, exact contact parameters, no tau_ext: d_P = 0, so d_P_hat -> 0 while the arms move
    (arm2 presses into the body, the Touch's 6-DOF slave moves freely); with a plant 20% heavier than the nominal
    model the same estimate is large (the observer sees what it should)."""
    p = arm.load_pair(path)
    exact = run(path)
    heavy = run(path, plant_model=arm.scaled_masses(p.model, p, 1.2, 1.2))
    late = exact["t"] > 0.2
    assert np.abs(exact["x_m"][late]).max() > 1e-4  # the master moved
    small, large = np.abs(exact["d_P_hat"][late]).max(), np.abs(heavy["d_P_hat"][late]).max()
    assert small < 1e-3 and large > 100 * small, (small, large)
    assert np.abs(exact["e_P"][late]).max() < 1e-6


def test_with_an_exact_nominal_model_at_rest_the_force_observer_goes_to_zero():
    """The operator holds the Touch's stylus still (path amplitude 0), the slave in free motion (e_F = f_h):
    d_F (which carries the grip's K term and the hand's acceleration, unknown to the model) vanishes at rest,
    and d_F_hat goes to the discrete-time TSM band (e_F ~ 5e-6 N, the same as the lever's); a heavier plant
    leaves it large."""
    p = arm.load_pair(TOUCH)
    exact = run(TOUCH, amp=0.0)
    heavy = run(TOUCH, amp=0.0, plant_model=arm.scaled_masses(p.model, p, 1.2, 1.2))
    late = exact["t"] > 0.2
    assert not exact["contact"][late].any()
    assert np.abs(exact["e_F"][late]).max() < 1e-5
    small, large = np.abs(exact["d_F_hat"][late]).max(), np.abs(heavy["d_F_hat"][late]).max()
    assert small < 1e-3 and large > 1000 * small, (small, large)


def test_the_users_pair_of_docs_robots_md_loads_and_runs(tmp_path):
    """The example pair written out in docs/robots.md (one hinge master, one slide slave, task axis z) loads with
    no code and the centralised loop tracks with it."""
    text = (ROOT / "docs" / "robots.md").read_text()
    xml = text.split("```xml\n", 1)[1].split("```", 1)[0]
    path = tmp_path / "my_pair.xml"
    path.write_text(xml)
    p = arm.load_pair(path)
    assert (p.axes, p.master.n, p.slave.n) == ("z", 1, 1)
    r = run(path, duration=0.2)
    late = r["t"] > 0.1
    assert np.all(np.isfinite(r["e_P"])) and np.abs(r["x_m"][late]).max() > 1e-4
    assert np.abs(r["e_P"][late]).max() < 1e-6


def test_physics_arm_imports_nothing_from_control():
    """The arms' physics stands below the controllers: it takes the laws, never teleop_mj.control."""
    import ast

    tree = ast.parse((ROOT / "teleop_mj" / "physics" / "arm.py").read_text())
    names = [n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
    names += [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
    assert names and not [n for n in names if n and n.startswith("teleop_mj.control")]


@pytest.mark.parametrize("args, want", [(["--duration", "0"], "--duration 0.0: must be > 0"),
                                        (["--model", "nope.xml"], "nope.xml: no such file"),
                                        (["--methods", "pid"], "unknown method 'pid'")])
def test_the_demo_refuses_bad_input_in_one_line(args, want, tmp_path):
    import subprocess
    import sys

    p = subprocess.run([sys.executable, str(ROOT / "scripts" / "arm2_demo.py"), *args, "--json", str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and want in p.stderr, (p.returncode, p.stderr)
    assert p.stdout == "" and not (tmp_path / "o").exists()


def test_the_demo_runs_and_reports(tmp_path):
    import json
    import subprocess
    import sys

    out = tmp_path / "demo.json"
    p = subprocess.run([sys.executable, str(ROOT / "scripts" / "arm2_demo.py"), "--duration", "0.05", "--json",
                        str(out)], capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    r = json.loads(out.read_text())
    assert [x["method"] for x in r["runs"]] == ["endob", "baseline"]
    assert all(x["status"] == "ok" and x["speed_ratio"] > 1 for x in r["runs"]) and r["bare_mj_step_us"] > 0
