"""A master/slave pair of arms from any MJCF named by the convention of docs/robots.md.

``load_pair(path)`` reads the model and checks it against the convention, raising ArmModelError (one line:
the missing or wrong element and how to fix it). ``Nominal`` evaluates the nominal model of a pair (a second
MJCF of the same names with nominal parameters) at a measured state through MuJoCo's own dynamics: the mass
matrix (mj_crb, mj_factorM, mj_solveM), the bias and passive forces (mj_rne, mj_passive), the site Jacobian
and its rate (mj_jacSite, mj_jacDot); teleop_mj.laws.task_space takes the arrays. ``Plant`` drives the true
model: the hand's grip and the environment's contact (laws.task_space.grip, push) applied at the
end-effectors, the operator's muscles on the hand's slides, the motors.

Nothing here imports teleop_mj.control: this is groundwork of the n-DOF rig, the engines do not call it yet.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from teleop_mj.laws import task_space as ts
from teleop_mj.laws.operator import base_path, muscle_force

ASSETS = Path(__file__).resolve().parents[2] / "assets"
AXES = "xyz"
SIDES = ("master", "slave")
DOC = "docs/robots.md"
HINGE, SLIDE = int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)


class ArmModelError(ValueError):
    """A pair's MJCF breaks the naming convention of docs/robots.md; the message is one line."""


@dataclass(frozen=True)
class Side:
    """One arm: its joints (ids, qpos and dof addresses, from base to tip), motors (ids, limits), sensors'
    addresses in sensordata, the end-effector site and body."""
    name: str
    joints: np.ndarray
    qpos: np.ndarray
    dofs: np.ndarray
    motors: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    q_sensors: np.ndarray
    dq_sensors: np.ndarray
    force_sensor: int
    site: int
    body: int

    @property
    def n(self) -> int:
        return len(self.joints)


@dataclass(frozen=True)
class Pair:
    """A checked master/slave pair: the model, its task axes (indices into x, y, z), both sides, the hand
    (slides per axis, site), the environment (site, contact normal, the slide along gravity or -1) and the
    rest keyframe (x = 0 there)."""
    path: Path
    model: mujoco.MjModel
    axes: str
    axis_index: np.ndarray
    master: Side
    slave: Side
    hand_qpos: np.ndarray
    hand_dofs: np.ndarray
    hand_site: int
    hand_body: int
    body_site: int
    body_body: int
    body_normal: np.ndarray
    body_dof: int
    rest: int

    @property
    def k(self) -> int:
        return len(self.axes)


def _name(m, obj, i) -> str:
    return mujoco.mj_id2name(m, obj, i) or f"#{i}"


def _id(m, obj, name) -> int:
    return mujoco.mj_name2id(m, obj, name)


def _ancestors(m, body) -> list[int]:
    out = []
    while body > 0:
        out.append(body)
        body = int(m.body_parentid[body])
    return out


def load_pair(path, model: mujoco.MjModel | None = None) -> Pair:
    """The pair of ``path`` (an MJCF file), checked against docs/robots.md; ``model``: already loaded from it."""
    path = Path(path)
    where = str(path)

    def fail(msg):
        raise ArmModelError(f"{where}: {msg} ({DOC})")

    if model is None:
        if not path.is_file():
            raise ArmModelError(f"{where}: no such file (give the path of an MJCF file; {DOC})")
        try:
            model = mujoco.MjModel.from_xml_path(str(path))
        except ValueError as e:
            first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
            raise ArmModelError(f"{where}: MuJoCo cannot load it: {first}") from None
    m = model

    t = _id(m, mujoco.mjtObj.mjOBJ_TEXT, "teleop_axes")
    if t < 0:
        fail('no task axes: add <custom><text name="teleop_axes" data="xz"/></custom> (a subset of xyz)')
    adr, size = int(m.text_adr[t]), int(m.text_size[t])
    axes = bytes(m.text_data[adr:adr + size]).split(b"\0")[0].decode()
    if not axes or any(a not in AXES for a in axes) or len(set(axes)) != len(axes) or sorted(axes) != list(axes):
        fail(f'teleop_axes = "{axes}": give distinct axes of "xyz" in that order, e.g. "xz" or "xyz"')
    k = len(axes)

    sides = {}
    for side in SIDES:
        joints = []
        while (j := _id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{side}_joint{len(joints) + 1}")) >= 0:
            joints.append(j)
        if not joints:
            fail(f"no joint {side}_joint1: name the {side}'s joints {side}_joint1 .. {side}_jointN from base to tip")
        n = len(joints)
        for i, j in enumerate(joints, 1):
            if int(m.jnt_type[j]) not in (HINGE, SLIDE):
                kind = mujoco.mjtJoint(int(m.jnt_type[j])).name[6:].lower()
                fail(f"joint {side}_joint{i} is a {kind} joint: an arm's"
                     " joints are hinges or slides (one degree of freedom each)")
        for i in range(1, n):
            if int(m.jnt_bodyid[joints[i - 1]]) not in _ancestors(m, int(m.jnt_bodyid[joints[i]])):
                fail(f"joint {side}_joint{i + 1} is not moved by {side}_joint{i}: number a serial chain from base to"
                     " tip")
        site = _id(m, mujoco.mjtObj.mjOBJ_SITE, f"{side}_ee")
        if site < 0:
            fail(f'no site {side}_ee: add <site name="{side}_ee"/> at the {side}\'s end-effector')
        body = int(m.site_bodyid[site])
        chain = set(_ancestors(m, body))
        for i, j in enumerate(joints, 1):
            if int(m.jnt_bodyid[j]) not in chain:
                fail(f"site {side}_ee is not moved by {side}_joint{i}: put it on a body at the tip of the chain")
        moving = [jj for jj in range(m.njnt) if int(m.jnt_bodyid[jj]) in chain]
        for jj in moving:
            if jj not in joints:
                fail(f"joint {_name(m, mujoco.mjtObj.mjOBJ_JOINT, jj)} moves {side}_ee but is not one of"
                     f" {side}_joint1 .. {side}_joint{n}: name it {side}_joint<i> in chain order or remove it")
        if n < k:
            fail(f"the {side} has {n} joint(s) for {k} task axes ({axes}): an arm needs at least one joint per axis")

        motors, lo, hi = [], [], []
        for i, j in enumerate(joints, 1):
            name = f"{side}_motor{i}"
            a = _id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
            fix = f'<motor name="{name}" joint="{side}_joint{i}" ctrlrange="-LIMIT LIMIT"/>'
            if a < 0:
                fail(f"no actuator {name}: add {fix}")
            if int(m.actuator_trntype[a]) != int(mujoco.mjtTrn.mjTRN_JOINT) or int(m.actuator_trnid[a, 0]) != j:
                fail(f"actuator {name} does not drive joint {side}_joint{i}: write {fix}")
            if (int(m.actuator_gaintype[a]) != int(mujoco.mjtGain.mjGAIN_FIXED) or m.actuator_gainprm[a, 0] != 1.0
                    or int(m.actuator_biastype[a]) != int(mujoco.mjtBias.mjBIAS_NONE) or m.actuator_gear[a, 0] != 1.0
                    or int(m.actuator_dyntype[a]) != int(mujoco.mjtDyn.mjDYN_NONE)):
                fail(f"actuator {name} is not a plain torque motor (gain 1, gear 1, no bias or dynamics): write {fix}")
            if not m.actuator_ctrllimited[a]:
                fail(f"actuator {name} has no torque limit: give it ctrlrange=\"-LIMIT LIMIT\"")
            motors.append(a)
            lo.append(float(m.actuator_ctrlrange[a, 0]))
            hi.append(float(m.actuator_ctrlrange[a, 1]))
        if _id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{side}_motor{n + 1}") >= 0:
            fail(f"actuator {side}_motor{n + 1} has no joint {side}_joint{n + 1}: remove it or add the joint")

        def sensor(name, kind, obj, what):
            s = _id(m, mujoco.mjtObj.mjOBJ_SENSOR, name)
            tag = {mujoco.mjtSensor.mjSENS_JOINTPOS: "jointpos", mujoco.mjtSensor.mjSENS_JOINTVEL: "jointvel",
                   mujoco.mjtSensor.mjSENS_FORCE: "force"}[kind]
            attr = "site" if kind == mujoco.mjtSensor.mjSENS_FORCE else "joint"
            fix = f'<{tag} name="{name}" {attr}="{what}"/>'
            if s < 0:
                fail(f"no sensor {name}: add {fix}")
            if int(m.sensor_type[s]) != int(kind) or int(m.sensor_objid[s]) != obj:
                fail(f"sensor {name} is not a {tag} sensor of {what}: write {fix}")
            return int(m.sensor_adr[s])

        q_s = [sensor(f"{side}_q{i}", mujoco.mjtSensor.mjSENS_JOINTPOS, j, f"{side}_joint{i}")
               for i, j in enumerate(joints, 1)]
        dq_s = [sensor(f"{side}_dq{i}", mujoco.mjtSensor.mjSENS_JOINTVEL, j, f"{side}_joint{i}")
                for i, j in enumerate(joints, 1)]
        f_s = sensor(f"{side}_ee_force", mujoco.mjtSensor.mjSENS_FORCE, site, f"{side}_ee")
        if any(int(m.jnt_bodyid[jj]) == body for jj in range(m.njnt)):
            fail(f"site {side}_ee is on a body with a joint: put it on a joint-less child body of the last link"
                 " (its force sensor reads the force across that weld)")
        ji = np.array(joints)
        sides[side] = Side(side, ji, m.jnt_qposadr[ji].astype(int), m.jnt_dofadr[ji].astype(int),
                           np.array(motors), np.array(lo), np.array(hi), np.array(q_s), np.array(dq_s), f_s, site,
                           body)

    master, slave = sides["master"], sides["slave"]

    hand_site = _id(m, mujoco.mjtObj.mjOBJ_SITE, "hand_site")
    if hand_site < 0:
        fail('no site hand_site: add the operator\'s hand, a body with <site name="hand_site"/> and slides hand_<axis>')
    hand_body = int(m.site_bodyid[hand_site])
    hand_q, hand_d = [], []
    for a in axes:
        j = _id(m, mujoco.mjtObj.mjOBJ_JOINT, f"hand_{a}")
        unit = np.eye(3)[AXES.index(a)]
        fix = f'<joint name="hand_{a}" type="slide" axis="{" ".join(str(int(u)) for u in unit)}"/>'
        if j < 0:
            fail(f"no joint hand_{a} for task axis {a}: add {fix} to the hand")
        if int(m.jnt_type[j]) != SLIDE or int(m.jnt_bodyid[j]) not in _ancestors(m, hand_body):
            fail(f"joint hand_{a} is not a slide that moves hand_site: write {fix} in the hand's body")
        hand_q.append(int(m.jnt_qposadr[j]))
        hand_d.append(int(m.jnt_dofadr[j]))

    body_site = _id(m, mujoco.mjtObj.mjOBJ_SITE, "body_site")
    if body_site < 0:
        fail('no site body_site: add <site name="body_site"/> at the environment\'s contact point, its z axis the'
             " direction the slave pushes")
    j = _id(m, mujoco.mjtObj.mjOBJ_JOINT, "body_slide")
    body_dof = -1
    if j >= 0:
        if int(m.jnt_type[j]) != SLIDE:
            fail("joint body_slide is not a slide: write <joint name=\"body_slide\" type=\"slide\" axis=\"0 0 1\"/>")
        body_dof = int(m.jnt_dofadr[j])

    rest = _id(m, mujoco.mjtObj.mjOBJ_KEY, "rest")
    if rest < 0:
        fail('no keyframe rest: add <keyframe><key name="rest" qpos="..."/></keyframe>, the start pose (x = 0 there)')
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, rest)
    mujoco.mj_kinematics(m, d)
    for a, qadr in zip(axes, hand_q):
        jid = int(np.flatnonzero(m.jnt_qposadr == qadr)[0])
        if abs(float(np.dot(d.xaxis[jid], np.eye(3)[AXES.index(a)]))) < 1 - 1e-9:
            fail(f"joint hand_{a} slides along {np.round(d.xaxis[jid], 3).tolist()}, not the world's {a} axis:"
                 f" set its axis to the world's {a}")
    normal = d.site_xmat[body_site].reshape(3, 3)[:, 2].copy()
    return Pair(path, m, axes, np.array([AXES.index(a) for a in axes]), master, slave, np.array(hand_q),
                np.array(hand_d), hand_site, hand_body, body_site, int(m.site_bodyid[body_site]), normal, body_dof,
                rest)


# ------------------------------------------------------------------ the nominal model
@dataclass
class Terms:
    """One side's nominal terms at a state: task position x (from rest), its rate dx = J dq, J (k x n), M (n x n),
    c (n: bias less passive forces), dJ dq (k), A = J M^-1 (k x n)."""
    x: np.ndarray
    dx: np.ndarray
    J: np.ndarray
    M: np.ndarray
    c: np.ndarray
    dJdq: np.ndarray
    A: np.ndarray


class Nominal:
    """The nominal model the controller knows: a second MJCF of the pair with the same names (checked), evaluated at
    the measured joint states. Every call sets the arms' qpos and qvel in its own MjData (the rest of the scene at
    its rest pose) and runs only the position and velocity stages it needs."""

    def __init__(self, path, pair: Pair | None = None, model: mujoco.MjModel | None = None):
        self.pair = load_pair(path, model)
        if pair is not None:
            for side in SIDES:
                a, b = getattr(self.pair, side), getattr(pair, side)
                if a.n != b.n or self.pair.axes != pair.axes:
                    raise ArmModelError(f"{path}: the nominal model has {a.n} {side} joints and axes"
                                        f" {self.pair.axes!r}, the plant {b.n} and {pair.axes!r}: describe the same"
                                        f" pair ({DOC})")
        m = self.m = self.pair.model
        self.d = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, self.d, self.pair.rest)
        mujoco.mj_kinematics(m, self.d)
        ax = self.pair.axis_index
        self.x0 = {s: self.d.site_xpos[getattr(self.pair, s).site][ax].copy() for s in SIDES}
        self._jp = np.zeros((3, m.nv))
        self._M = np.zeros((m.nv, m.nv))

    def evaluate(self, q_m, dq_m, q_s, dq_s) -> tuple[Terms, Terms]:
        """(master's Terms, slave's Terms) at the given joint positions and rates."""
        m, d, p = self.m, self.d, self.pair
        d.qpos[p.master.qpos] = q_m
        d.qpos[p.slave.qpos] = q_s
        d.qvel[:] = 0.0
        d.qvel[p.master.dofs] = dq_m
        d.qvel[p.slave.dofs] = dq_s
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_crb(m, d)
        mujoco.mj_factorM(m, d)
        mujoco.mj_comVel(m, d)
        mujoco.mj_passive(m, d)
        bias = np.zeros(m.nv)
        mujoco.mj_rne(m, d, 0, bias)
        mujoco.mj_fullM(m, d, self._M)
        out = []
        for name, dq in (("master", dq_m), ("slave", dq_s)):
            s = getattr(p, name)
            mujoco.mj_jacSite(m, d, self._jp, None, s.site)
            J = self._jp[p.axis_index][:, s.dofs].copy()
            mujoco.mj_jacDot(m, d, self._jp, None, d.site_xpos[s.site], s.body)
            dJdq = ts.matvec(self._jp[p.axis_index][:, s.dofs], np.asarray(dq, dtype=float))
            # A^T = M^-1 J^T over the whole tree; the arms' chains are separate, so the block is the side's own
            Jfull = np.zeros((p.k, m.nv))
            Jfull[:, s.dofs] = J
            MinvJT = np.zeros((p.k, m.nv))
            mujoco.mj_solveM(m, d, MinvJT, Jfull)
            A = MinvJT[:, s.dofs].copy()
            x = d.site_xpos[s.site][p.axis_index] - self.x0[name]
            out.append(Terms(x, ts.matvec(J, np.asarray(dq, dtype=float)), J, self._M[np.ix_(s.dofs, s.dofs)].copy(),
                             bias[s.dofs] - d.qfrc_passive[s.dofs], dJdq, A))
        return out[0], out[1]


# ------------------------------------------------------------------ the true plant
class Plant:
    """The true pair: MuJoCo steps it with the motors' torques, the hand's grip (laws.task_space.grip, per task
    axis, both signs) and the environment's push (laws.task_space.push, one-sided along body_site's z axis)
    applied equal and opposite at the end-effector and hand/body sites (xfrc_applied), and the operator's
    muscle forces on the hand's slides.

    The step is split as the lever's plant's (mj_step1 / mj_step2): the position and velocity stages of state k
    are computed first, so ``state()`` and ``couplings()`` read state k; ``step(tau_m, tau_s, muscles)``
    applies everything over the step from k and senses k + 1."""

    def __init__(self, path, *, K_h, D_h, K_e, D_e, model: mujoco.MjModel | None = None):
        self.pair = p = load_pair(path, model)
        self.m, self.d = p.model, mujoco.MjData(p.model)
        mujoco.mj_resetDataKeyframe(self.m, self.d, p.rest)
        mujoco.mj_forward(self.m, self.d)
        mujoco.mj_step1(self.m, self.d)
        self.K_h, self.D_h, self.K_e, self.D_e = K_h, D_h, K_e, D_e
        self.x0 = {n: self.d.site_xpos[s].copy() for n, s in
                   (("master", p.master.site), ("slave", p.slave.site), ("hand", p.hand_site))}
        self._jp = np.zeros((3, self.m.nv))

    def site_vel(self, site) -> tuple[np.ndarray, np.ndarray]:
        """(world position, linear velocity) of a site at the current state."""
        mujoco.mj_jacSite(self.m, self.d, self._jp, None, site)
        return self.d.site_xpos[site].copy(), ts.matvec(self._jp, self.d.qvel)

    def state(self):
        """(q_m, dq_m, q_s, dq_s) of the current state."""
        d, p = self.d, self.pair
        return (d.qpos[p.master.qpos].copy(), d.qvel[p.master.dofs].copy(), d.qpos[p.slave.qpos].copy(),
                d.qvel[p.slave.dofs].copy())

    def couplings(self):
        """(f_h, f_e as task k-vectors, f_h and f_e as world 3-vectors, contact_e, hand x, hand dx) now."""
        p, ax = self.pair, self.pair.axis_index
        pm, vm = self.site_vel(p.master.site)
        ph, vh = self.site_vel(p.hand_site)
        ps, vs = self.site_vel(p.slave.site)
        pe, ve = self.site_vel(p.body_site)
        x_m, x_h = (pm - self.x0["master"])[ax], (ph - self.x0["hand"])[ax]
        fh = ts.grip(self.K_h, self.D_h, x_m, vm[ax], x_h, vh[ax])
        f_h = np.zeros(3)
        f_h[ax] = fh
        f_e, contact = ts.push(self.K_e, self.D_e, p.body_normal, ps, vs, pe, ve)
        return fh, f_e[ax], f_h, f_e, contact, x_h, vh[ax]

    def step(self, tau_m, tau_s, muscles, ext_m=0.0, ext_s=0.0):
        """One step with the motors' torques, the couplings of the current state, the operator's muscle
        forces (k-vector, on the hand's slides) and the unknown joint torques tau_ext (ext_m, ext_s, acting
        against the motors as in eq. 1): (f_h, f_e, contact_e) applied over it."""
        m, d, p = self.m, self.d, self.pair
        f_h, f_e, f_h3, f_e3, contact, _, _ = self.couplings()
        d.ctrl[p.master.motors] = tau_m
        d.ctrl[p.slave.motors] = tau_s
        d.xfrc_applied[:] = 0.0
        # f is the force an end-effector exerts on its partner: the partner gets +f, the end-effector -f,
        # each at its site (the torque about the body's centre of mass goes with it)
        for body, site, F in ((p.master.body, p.master.site, -f_h3), (p.hand_body, p.hand_site, f_h3),
                              (p.slave.body, p.slave.site, -f_e3), (p.body_body, p.body_site, f_e3)):
            if body == 0:
                continue  # a fixed environment takes the force on the world
            d.xfrc_applied[body, :3] += F
            d.xfrc_applied[body, 3:] += np.cross(d.site_xpos[site] - d.xipos[body], F)
        d.qfrc_applied[:] = 0.0
        d.qfrc_applied[p.hand_dofs] = muscles
        d.qfrc_applied[p.master.dofs] = -np.asarray(ext_m)
        d.qfrc_applied[p.slave.dofs] = -np.asarray(ext_s)
        mujoco.mj_step2(m, d)
        mujoco.mj_step1(m, d)
        return f_h, f_e, contact

    def sensed_forces(self):
        """The end-effector force sensors in the world's task axes: (master's, slave's). Each reads minus the
        force the contact exerts on its end-effector, i.e. f_h and f_e, plus the end-effector body's own
        weight and inertia."""
        p, d, ax = self.pair, self.d, self.pair.axis_index
        out = []
        for s in (p.master, p.slave):
            R = d.site_xmat[s.site].reshape(3, 3)
            out.append((R @ d.sensordata[s.force_sensor:s.force_sensor + 3])[ax])
        return out[0], out[1]


def scaled_masses(model: mujoco.MjModel, pair: Pair, factor_m: float, factor_s: float) -> mujoco.MjModel:
    """A copy of ``model`` with every link of the master (slave) arm ``factor_m`` (``factor_s``) times as heavy
    and as inert: the same perturbation of the inertia as the lever's a = a_n (1 + da)."""
    out = copy.copy(model)
    for side, f in ((pair.master, factor_m), (pair.slave, factor_s)):
        for j in side.joints:
            b = int(model.jnt_bodyid[j])
            out.body_mass[b] = model.body_mass[b] * f
            out.body_inertia[b] = model.body_inertia[b] * f
    return out


# ------------------------------------------------------------------ a small centralised loop (groundwork)
def simulate(path, law, *, L_P, L_F, hand, path_params, duration, K_h, D_h, K_e, D_e, nominal_model=None,
             plant_model=None, tau_ext=0.0, log_every=10, perturb=None):
    """The paper's centralised method on a pair, on a loop of its own: GROUNDWORK until the engines take arms
    (the diagram of issue 19); the lever's runs do not use it. Each step: the nominal terms at the measured
    joint state, the couplings, teleop_mj.laws.task_space.control_step, the operator (eq. 4 per axis: the paper's
    path on the vertical axis, 0 on the others), one MuJoCo step. The hand grips the master's end-effector, so
    the force loop runs throughout: out of the environment's contact it drives f_h to 0 (docs/robots.md).

    law: laws.task_space.Law; L_P, L_F: the observers' gains (empty: none); hand: laws.operator.Hand;
    path_params: laws.operator.Path; nominal_model / plant_model: MjModels of ``path`` with changed parameters
    (default: both the file's own, an exact nominal model); tau_ext: amplitude of the unknown joint torques
    tau_ext sin(2 pi t) on every joint; perturb(t, model): called before each step to change the plant's model
    (e.g. its masses, as the lever's a(t)). Returns a dict of arrays logged every ``log_every`` steps."""
    plant = Plant(path, K_h=K_h, D_h=D_h, K_e=K_e, D_e=D_e, model=plant_model)
    p = plant.pair
    nominal = Nominal(path, p, model=nominal_model)
    dt = float(p.model.opt.timestep)
    k = p.k
    vert = p.axes.index("z") if "z" in p.axes else 0
    L_P = np.asarray(L_P, dtype=float)
    L_F = np.asarray(L_F, dtype=float)
    z_P, z_F = np.zeros((k, len(L_P))), np.zeros((k, len(L_F)))
    force_loop = False
    steps = int(round(duration / dt))
    log: dict[str, list] = {n: [] for n in ("t", "e_P", "e_F", "x_m", "x_s", "f_h", "f_e", "d_P_hat", "d_F_hat",
                                            "tau_m", "tau_s", "contact", "lam2_m", "lam2_s", "cond_m", "cond_s",
                                            "saturated", "s_e", "q_m", "q_s")}
    zero_m, zero_s = np.zeros(p.master.n), np.zeros(p.slave.n)
    q_rest_m, q_rest_s = p.model.key_qpos[p.rest][p.master.qpos], p.model.key_qpos[p.rest][p.slave.qpos]
    for i in range(steps):
        t = i * dt
        if perturb is not None:
            perturb(t, plant.m)
        q_m, dq_m, q_s, dq_s = plant.state()
        tm, tsl = nominal.evaluate(q_m, dq_m, q_s, dq_s)
        f_h, f_e, _, _, contact, x_h, dx_h = plant.couplings()
        a_m0 = ts.drift(tm.A, tm.c, tm.J, f_h, tm.dJdq)
        a_s0 = ts.drift(tsl.A, tsl.c, tsl.J, f_e, tsl.dJdq)
        tau0_m = ts.hold_torque(tm.c, tm.J, f_h, dq_m, law.k_null, q_rest_m - q_m, law.k_post)
        tau0_s = ts.hold_torque(tsl.c, tsl.J, f_e, dq_s, law.k_null, q_rest_s - q_s, law.k_post)
        # the hand grips, so its contact always holds: the force loop always runs (e_F = f_h in free motion)
        out = ts.control_step(law, L_P, z_P, L_F, z_F, force_loop, dt, tm.x, tm.dx, tsl.x, tsl.dx, f_h, f_e,
                              True, tm.A, tsl.A, tm.J, tsl.J, a_m0, a_s0, tau0_m, tau0_s, p.master.lo, p.master.hi,
                              p.slave.lo, p.slave.hi)
        (tau_m, tau_s, _u_P, _u_F, d_P_hat, d_F_hat, e_P, _de_P, e_F, z_P, z_F, force_loop, lam2_m, lam2_s,
         cond_m, cond_s, sat) = out
        s_r, ds_r, dds_r = base_path(path_params, t)
        muscles = np.zeros(k)
        for a in range(k):
            r = (s_r, ds_r, dds_r) if a == vert else (0.0, 0.0, 0.0)
            muscles[a] = muscle_force(hand, r[0], r[1], r[2], x_h[a], dx_h[a], f_h[a])
        ext = tau_ext * math.sin(2 * math.pi * t)
        if i % log_every == 0:
            for name, v in (("t", t), ("e_P", e_P), ("e_F", e_F), ("x_m", tm.x), ("x_s", tsl.x), ("f_h", f_h),
                            ("f_e", f_e), ("d_P_hat", d_P_hat), ("d_F_hat", d_F_hat), ("tau_m", tau_m),
                            ("tau_s", tau_s), ("contact", contact), ("lam2_m", lam2_m), ("lam2_s", lam2_s),
                            ("cond_m", cond_m), ("cond_s", cond_s), ("saturated", sat),
                            ("s_e", plant.d.qpos[p.model.jnt_qposadr[p.model.dof_jntid[p.body_dof]]]
                             if p.body_dof >= 0 else 0.0), ("q_m", q_m), ("q_s", q_s)):
                log[name].append(np.copy(v))
        plant.step(tau_m, tau_s, muscles, ext + zero_m, ext + zero_s)
        if not np.all(np.isfinite(plant.d.qpos)):
            break
    return {n: np.array(v) for n, v in log.items()}
