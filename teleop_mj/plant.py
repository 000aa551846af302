"""The MuJoCo plant: the lift robot of assets/scene.xml driven by the paper's physics.

The only module (with the renderer) that touches MjData. Every physics step it

* sets each hinge's armature so the joint inertia is exactly the true a_m(t), a_s(t);
* applies b, g and tau_ext of Sect. 4.1 as joint forces (the levers are gravity-compensated, so
  eq. (1) is exactly their dynamics);
* computes the contact law, eqs. (2)-(3), between hand and master tip and between slave tip and
  body from MuJoCo's geometry (signed distance, normal and nearest points of the named geoms,
  read from the geom-distance sensors), and applies it equal and opposite at the contact point
  (as generalized forces J^T F on the joints of both sides);
* applies the operator's muscle force, eq. (4), on the hand's slide.

The floor under the body is MuJoCo's own contact; the body's weight is MuJoCo's gravity.

``kinematics="ideal"`` replaces the lever geometry in the contact law by the paper's s = l q
(penetration s_h - l_m q_m, force acting at lever arm l), for comparison with the ODE reference.

The step is split (mj_step1 / mj_step2) so the forces of state k act over the step from k:
``sense()`` reads state k, the controller runs, ``advance()`` integrates to k + 1.
"""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np

from teleop_mj.operator import desired_path, muscle_force

SCENE = Path(__file__).resolve().parent.parent / "assets" / "scene.xml"
_INSTALLED_SCENE = Path(__file__).resolve().parent / "assets" / "scene.xml"

JOINTS = ("master_hinge", "hand_slide", "slave_hinge", "body_slide")
PAIRS = {"h": ("hand_pad", "master_tip"), "e": ("slave_tip", "body_underside")}
# both contact pairs face +z in the rest pose (pad top face, underside plate): the normal to use
# while the signed distance is exactly 0 and MuJoCo's normal sensor reads 0
_REST_NORMAL = (0.0, 0.0, 1.0)


def scene_path() -> Path:
    for path in (SCENE, _INSTALLED_SCENE):
        if path.exists():
            return path
    raise FileNotFoundError(f"MJCF scene not found at {SCENE}: reinstall teleop_mj from its source tree")


class LiftPlant:
    """MuJoCo model + data of one run, with the true plant of the scenario."""

    def __init__(self, scenario, *, xml: Path | None = None):
        self.scenario = scenario
        self.model = m = mujoco.MjModel.from_xml_path(str(xml or scene_path()))
        self.data = mujoco.MjData(m)
        self.dt = m.opt.timestep = scenario.sim.dt
        m.opt.gravity[:] = (0.0, 0.0, -scenario.body.g)
        body_id = m.body("body").id
        m.body_mass[body_id] = scenario.body.M_e
        m.body_mass[m.body("hand").id] = scenario.operator.M_h
        for name in ("body_foot_left", "body_foot_right"):
            m.geom(name).solref[:] = (scenario.body.floor_timeconst, 1.0)
        self.ideal = scenario.plant.kinematics == "ideal"

        self.dof = {j: int(m.jnt_dofadr[m.joint(j).id]) for j in JOINTS}
        if sorted(self.dof.values()) != list(range(m.nv)) or m.nu != 2:
            raise ValueError(f"{xml}: expected exactly the joints {JOINTS} and two motors")
        self.act = (m.actuator("tau_m").id, m.actuator("tau_s").id)
        self.sensor = {m.sensor(i).name: (int(m.sensor_adr[i]), int(m.sensor_dim[i])) for i in range(m.nsensor)}

        # link inertia about each hinge, so armature = a(t) - link inertia gives exactly a(t)
        m.dof_armature[:] = 0.0
        mujoco.mj_forward(m, self.data)
        full = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, self.data, full)
        self.link_inertia = {j: float(full[self.dof[j], self.dof[j]]) for j in ("master_hinge", "slave_hinge")}
        # world-fixed hinge pivots and axes, and the lever lengths l = pivot-to-tip distance at q = 0
        self.pivot = {j: tuple(self.data.joint(j).xanchor) for j in ("master_hinge", "slave_hinge")}
        self.axis = {j: tuple(self.data.joint(j).xaxis) for j in ("master_hinge", "slave_hinge")}
        self.l_m = float(np.linalg.norm(self.data.site("master_tip_site").xpos - self.data.joint("master_hinge").xanchor))
        self.l_s = float(np.linalg.norm(self.data.site("slave_tip_site").xpos - self.data.joint("slave_hinge").xanchor))
        self.reset()

    # ------------------------------------------------------------------ set-up
    def reset(self) -> None:
        """Rest state of Sect. 4.1: all at 0, body settled on the floor, both contacts just touching."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        self._set_inertia(0.0)
        # let the body settle into MuJoCo's soft floor (levers and hand held, no contact law)
        settle = max(0.1, 50 * self.scenario.body.floor_timeconst)
        for _ in range(int(round(settle / self.dt))):
            mujoco.mj_step(m, d)
            d.qvel[:] = 0.0
            for j in ("master_hinge", "hand_slide", "slave_hinge"):
                d.qpos[self.dof[j]] = 0.0
        d.qvel[:] = 0.0
        d.time = 0.0
        mujoco.mj_forward(m, d)
        sd = d.sensordata
        # zero of s_e and of both contact gaps: the rest pose counts as "just touching"
        self.s_e0 = float(d.qpos[self.dof["body_slide"]])
        self.gap0 = {k: float(sd[self.sensor[f"gap_{k}"][0]]) for k in PAIRS}
        self.normal_last = {k: _REST_NORMAL for k in PAIRS}
        d.warning.number[:] = 0  # the settling phase is not part of the run
        self.k = 0
        self.t = 0.0
        mujoco.mj_step1(m, d)
        self.sense()

    def _set_inertia(self, t: float) -> None:
        p, n = self.scenario.plant, self.scenario.nominal
        arm = self.model.dof_armature
        arm[self.dof["master_hinge"]] = n.a_mn * (1.0 + p.da_m * math.cos(math.pi * t)) - self.link_inertia["master_hinge"]
        arm[self.dof["slave_hinge"]] = n.a_sn * (1.0 + p.da_s * math.cos(math.pi * t)) - self.link_inertia["slave_hinge"]

    def true_inertia(self, t: float) -> tuple[float, float]:
        """(a_m(t), a_s(t)) of Sect. 4.1 [kg m^2]."""
        p, n = self.scenario.plant, self.scenario.nominal
        return n.a_mn * (1.0 + p.da_m * math.cos(math.pi * t)), n.a_sn * (1.0 + p.da_s * math.cos(math.pi * t))

    # ------------------------------------------------------------------ per step
    def sense(self) -> None:
        """Read state k (after mj_step1) and compute every force that acts over the next step.

        Sets attributes: q_m, dq_m, q_s, dq_s, s_h, ds_h, s_e, ds_e, s_h_ref, f_h, f_e,
        contact_h, contact_e, and the joint forces ``qfrc`` to apply.
        """
        sd = self.data.sensordata.tolist()
        S = self.sensor
        q_m, dq_m = sd[S["q_m"][0]], sd[S["dq_m"][0]]
        q_s, dq_s = sd[S["q_s"][0]], sd[S["dq_s"][0]]
        s_h, ds_h = sd[S["s_h"][0]], sd[S["ds_h"][0]]
        s_e, ds_e = sd[S["s_e"][0]] - self.s_e0, sd[S["ds_e"][0]]
        c = self.scenario.contact
        if self.ideal:
            f_h, gen_m, gen_h, self.contact_h = _ideal_pair(s_h - self.l_m * q_m, ds_h - self.l_m * dq_m,
                                                            c.K_h, c.D_h, self.l_m, -1.0)
            f_e, gen_s, gen_e, self.contact_e = _ideal_pair(self.l_s * q_s - s_e, self.l_s * dq_s - ds_e,
                                                            c.K_e, c.D_e, self.l_s, 1.0)
        else:
            # hand pad (geom1) pushes the master tip (geom2) along the pad's normal
            P_h, gen_m, gen_h, self.contact_h = self._geometric_pair(sd, "h", "master_hinge", dq_m, ds_h, c.K_h, c.D_h)
            # slave tip (geom1) pushes the body's underside (geom2)
            P_e, gen_s, gen_e, self.contact_e = self._geometric_pair(sd, "e", "slave_hinge", dq_s, ds_e, c.K_e, c.D_e)
            f_h, f_e = -P_h, P_e

        t = self.t
        p, n, op = self.scenario.plant, self.scenario.nominal, self.scenario.operator
        tau_ext = p.tau_ext * math.sin(2.0 * math.pi * t)
        b_m = (n.b_mn_q * q_m + n.b_mn_dq * dq_m) * (1.0 + p.db_m * math.sin(math.pi * t))
        g_m = n.g_mn * (1.0 + p.dg_m * math.sin(q_m))
        b_s = (n.b_sn_q * q_s + n.b_sn_dq * dq_s) * (1.0 + p.db_s * math.cos(2.0 * math.pi * t))
        g_s = n.g_sn * (1.0 + p.dg_s * math.sin(q_s))
        qfrc = [0.0] * 4
        qfrc[self.dof["master_hinge"]] = gen_m - b_m - g_m - tau_ext
        qfrc[self.dof["slave_hinge"]] = gen_s - b_s - g_s - tau_ext
        qfrc[self.dof["hand_slide"]] = gen_h + muscle_force(op, t, s_h, ds_h, f_h)
        qfrc[self.dof["body_slide"]] = gen_e
        self.qfrc = qfrc
        self.q_m, self.dq_m, self.q_s, self.dq_s = q_m, dq_m, q_s, dq_s
        self.s_h, self.ds_h, self.s_e, self.ds_e = s_h, ds_h, s_e, ds_e
        self.f_h, self.f_e = f_h, f_e
        self.s_h_ref = desired_path(op, t)[0]

    def _geometric_pair(self, sd, key, hinge, dq, ds_slide, K, D):
        """Eqs. (2)-(3) between geom1 (on the lever for "e", on the hand for "h") and geom2.

        Returns (P, generalized force on the hinge, on the slide, in contact); P >= 0 is the push.
        """
        S = self.sensor
        gap = sd[S[f"gap_{key}"][0]]
        a = S[f"normal_{key}"][0]
        nx, ny, nz = sd[a], sd[a + 1], sd[a + 2]
        if nx == 0.0 and ny == 0.0 and nz == 0.0:
            nx, ny, nz = self.normal_last[key]
        elif gap < 0.0:  # MuJoCo's normal points from geom1's nearest point to geom2's: flips on penetration
            nx, ny, nz = -nx, -ny, -nz
        self.normal_last[key] = (nx, ny, nz)
        delta = self.gap0[key] - gap  # penetration, > 0 in contact ("s_h > s_m", "s_s > s_e")
        if delta <= 0.0:
            return 0.0, 0.0, 0.0, False
        a = S[f"fromto_{key}"][0]
        cx, cy, cz = 0.5 * (sd[a] + sd[a + 3]), 0.5 * (sd[a + 1] + sd[a + 4]), 0.5 * (sd[a + 2] + sd[a + 5])
        px, py, pz = self.pivot[hinge]
        ax, ay, az = self.axis[hinge]
        rx, ry, rz = cx - px, cy - py, cz - pz
        # lever point velocity w x r, w = dq * axis; the slide moves along +z
        vx, vy, vz = dq * (ay * rz - az * ry), dq * (az * rx - ax * rz), dq * (ax * ry - ay * rx)
        lever_is_geom1 = key == "e"
        # rate of separation of geom2 from geom1 along n
        if lever_is_geom1:
            v_sep = ds_slide * nz - (vx * nx + vy * ny + vz * nz)
        else:
            v_sep = (vx * nx + vy * ny + vz * nz) - ds_slide * nz
        P = K * delta - D * v_sep
        if P <= 0.0:  # a contact cannot pull
            return 0.0, 0.0, 0.0, True
        # force on geom2 is +P n, on geom1 -P n; generalized force = axis . (r x F) on the hinge
        sign_lever = -1.0 if lever_is_geom1 else 1.0
        Fx, Fy, Fz = sign_lever * P * nx, sign_lever * P * ny, sign_lever * P * nz
        gen_hinge = ax * (ry * Fz - rz * Fy) + ay * (rz * Fx - rx * Fz) + az * (rx * Fy - ry * Fx)
        gen_slide = -sign_lever * P * nz
        return P, gen_hinge, gen_slide, True

    def advance(self, tau_m: float, tau_s: float) -> None:
        """Apply the motor torques and the forces of ``sense``; integrate to the next state; sense it."""
        m, d = self.model, self.data
        d.ctrl[:] = (tau_m, tau_s)
        d.qfrc_applied[:] = self.qfrc
        mujoco.mj_step2(m, d)
        self.k += 1
        self.t = self.k * self.dt
        self._set_inertia(self.t)
        mujoco.mj_step1(m, d)
        self.sense()

    def warnings(self) -> dict[str, int]:
        """MuJoCo warnings raised since reset, by name."""
        return {mujoco.mjtWarning(i).name: int(n) for i, n in enumerate(self.data.warning.number) if n}


def _ideal_pair(delta: float, ddelta: float, K: float, D: float, l: float, side: float):
    """Eqs. (2)-(3) with s = l q: returns (paper-signed force, hinge torque, slide force, in contact).

    side = -1 for the hand (f_h = -push, pushes the master up, the hand down), +1 for the body
    (f_e = +push, pushes the slave down, the body up).
    """
    if delta <= 0.0:
        return 0.0, 0.0, 0.0, False
    P = max(K * delta + D * ddelta, 0.0)
    return side * P, -side * P * l, side * P, True
