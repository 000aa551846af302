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

JOINTS = ("master_hinge", "hand_slide", "slave_hinge", "body_slide")
# sensors of assets/lift_robot.xml, in their order in sensordata (checked at load)
SENSORS = ("q_m", "dq_m", "q_s", "dq_s", "s_h", "ds_h", "s_e", "ds_e",
           "gap_h", "normal_h", "fromto_h", "gap_e", "normal_e", "fromto_e")
# both contact pairs face +z in the rest pose (pad top face, underside plate): the normal to use
# while the signed distance is exactly 0 and MuJoCo's normal sensor reads 0
_REST_NORMAL = (0.0, 0.0, 1.0)


def scene_path() -> Path:
    if not SCENE.exists():
        raise FileNotFoundError(f"MJCF scene not found at {SCENE}: install teleop_mj editable from its source"
                                " tree (pip install -e .)")
    return SCENE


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
        if [self.dof[j] for j in JOINTS] != list(range(m.nv)) or m.nu != 2:
            raise ValueError(f"{xml or SCENE}: expected exactly the joints {JOINTS}, in this order, and two motors")
        if (m.actuator("tau_m").id, m.actuator("tau_s").id) != (0, 1):
            raise ValueError(f"{xml or SCENE}: expected the motors tau_m, tau_s in this order")

        # link inertia about each hinge, so armature = a(t) - link inertia gives exactly a(t)
        m.dof_armature[:] = 0.0
        mujoco.mj_forward(m, self.data)
        full = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, self.data, full)
        self.link_inertia = {j: float(full[self.dof[j], self.dof[j]]) for j in ("master_hinge", "slave_hinge")}
        # world-fixed hinge pivots and axes, and the lever lengths l = pivot-to-tip distance at q = 0
        self.pivot_m = (*self.data.joint("master_hinge").xanchor, *self.data.joint("master_hinge").xaxis)
        self.pivot_s = (*self.data.joint("slave_hinge").xanchor, *self.data.joint("slave_hinge").xaxis)
        self.l_m = float(np.linalg.norm(self.data.site("master_tip_site").xpos - self.data.joint("master_hinge").xanchor))
        self.l_s = float(np.linalg.norm(self.data.site("slave_tip_site").xpos - self.data.joint("slave_hinge").xanchor))
        self._cache()
        self.reset()

    # ------------------------------------------------------------------ set-up
    def reset(self) -> None:
        """Rest state of Sect. 4.1: all at 0, body settled on the floor, both contacts just touching."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        self.t = 0.0
        self._set_inertia()
        # let the body settle into MuJoCo's soft floor (levers and hand held, no contact law)
        settle = max(0.1, 50 * self.scenario.body.floor_timeconst)
        held = [self.dof[j] for j in ("master_hinge", "hand_slide", "slave_hinge")]
        for _ in range(int(round(settle / self.dt))):
            mujoco.mj_step(m, d)
            d.qvel[held] = 0.0
            d.qpos[held] = 0.0
        d.qvel[:] = 0.0
        d.time = 0.0
        mujoco.mj_forward(m, d)
        # zero of s_e and of both contact gaps: the rest pose counts as "just touching"
        self.s_e0 = float(d.sensor("s_e").data[0])
        self.gap0_h = float(d.sensor("gap_h").data[0])
        self.gap0_e = float(d.sensor("gap_e").data[0])
        self.normal_h = self.normal_e = _REST_NORMAL
        d.warning.number[:] = 0  # the settling phase is not part of the run
        self.k = 0
        mujoco.mj_step1(m, d)
        self.sense()

    def _set_inertia(self) -> None:
        """Armature for the current time self.t, so each hinge's inertia is exactly a(t)."""
        self._cos_pi_t = cos_pi_t = math.cos(math.pi * self.t)
        arm = self.model.dof_armature
        arm[self._dof_m] = self._a_mn * (1.0 + self._da_m * cos_pi_t) - self._link_m
        arm[self._dof_s] = self._a_sn * (1.0 + self._da_s * cos_pi_t) - self._link_s

    def true_inertia(self, t: float) -> tuple[float, float]:
        """(a_m(t), a_s(t)) of Sect. 4.1 [kg m^2]."""
        c = math.cos(math.pi * t)
        return self._a_mn * (1.0 + self._da_m * c), self._a_sn * (1.0 + self._da_s * c)

    def _cache(self) -> None:
        """Copy the parameters the hot path reads into plain attributes (and check the sensor layout)."""
        sc, m = self.scenario, self.model
        names = [m.sensor(i).name for i in range(m.nsensor)]
        if names != list(SENSORS):
            raise ValueError(f"MJCF sensors are {names}: teleop_mj.plant reads them in the order {list(SENSORS)}")
        if [int(m.sensor_dim[i]) for i in range(m.nsensor)] != [1] * 8 + [1, 3, 6] * 2:
            raise ValueError("MJCF sensor dimensions differ from joint sensors (1) and distance/normal/fromto (1/3/6)")
        self._dof_m, self._dof_s = self.dof["master_hinge"], self.dof["slave_hinge"]
        self._link_m, self._link_s = self.link_inertia["master_hinge"], self.link_inertia["slave_hinge"]
        p, n = sc.plant, sc.nominal
        self._a_mn, self._a_sn, self._da_m, self._da_s = n.a_mn, n.a_sn, p.da_m, p.da_s

    # ------------------------------------------------------------------ per step
    def sense(self) -> None:
        """Read state k (after mj_step1) and compute every force that acts over the next step.

        Sets attributes: q_m, dq_m, q_s, dq_s, s_h, ds_h, s_e, ds_e, s_h_ref, f_h, f_e,
        contact_h, contact_e, and the joint forces ``qfrc`` to apply.
        """
        (q_m, dq_m, q_s, dq_s, s_h, ds_h, s_e, ds_e,
         gap_h, nhx, nhy, nhz, h1x, h1y, h1z, h2x, h2y, h2z,
         gap_e, nex, ney, nez, e1x, e1y, e1z, e2x, e2y, e2z) = self.data.sensordata.tolist()
        s_e -= self.s_e0
        c = self.scenario.contact
        if self.ideal:
            f_h, gen_m, gen_h, self.contact_h = _ideal_pair(s_h - self.l_m * q_m, ds_h - self.l_m * dq_m,
                                                            c.K_h, c.D_h, self.l_m, -1.0)
            f_e, gen_s, gen_e, self.contact_e = _ideal_pair(self.l_s * q_s - s_e, self.l_s * dq_s - ds_e,
                                                            c.K_e, c.D_e, self.l_s, 1.0)
        else:
            # hand pad (geom1) pushes the master tip (geom2); slave tip (geom1) pushes the body (geom2)
            self.normal_h = n_h = _normal(gap_h, nhx, nhy, nhz, self.normal_h)
            self.normal_e = n_e = _normal(gap_e, nex, ney, nez, self.normal_e)
            P_h, gen_m, gen_h, self.contact_h = _geometric_pair(
                self.gap0_h - gap_h, n_h, 0.5 * (h1x + h2x), 0.5 * (h1y + h2y), 0.5 * (h1z + h2z),
                self.pivot_m, dq_m, ds_h, c.K_h, c.D_h, 1.0)
            P_e, gen_s, gen_e, self.contact_e = _geometric_pair(
                self.gap0_e - gap_e, n_e, 0.5 * (e1x + e2x), 0.5 * (e1y + e2y), 0.5 * (e1z + e2z),
                self.pivot_s, dq_s, ds_e, c.K_e, c.D_e, -1.0)
            f_h, f_e = -P_h, P_e

        t = self.t
        p, n, op = self.scenario.plant, self.scenario.nominal, self.scenario.operator
        sin_pi_t = math.sin(math.pi * t)
        cos_2pi_t = 2.0 * self._cos_pi_t * self._cos_pi_t - 1.0
        tau_ext = p.tau_ext * 2.0 * sin_pi_t * self._cos_pi_t  # sin(2 pi t)
        b_m = (n.b_mn_q * q_m + n.b_mn_dq * dq_m) * (1.0 + p.db_m * sin_pi_t)
        g_m = n.g_mn * (1.0 + p.dg_m * math.sin(q_m))
        b_s = (n.b_sn_q * q_s + n.b_sn_dq * dq_s) * (1.0 + p.db_s * cos_2pi_t)
        g_s = n.g_sn * (1.0 + p.dg_s * math.sin(q_s))
        # operator, eq. (4): the muscles add (lambda_h - 1) f_h to the impedance; the contact adds f_h
        s_r, ds_r, dds_r = desired_path(op, t)
        muscle = op.M_h * dds_r + op.k_h * (ds_r - ds_h) + op.b_h * (s_r - s_h) + (op.lambda_h - 1.0) * f_h
        # joint order of JOINTS: master_hinge, hand_slide, slave_hinge, body_slide
        self.qfrc = (gen_m - b_m - g_m - tau_ext, gen_h + muscle, gen_s - b_s - g_s - tau_ext, gen_e)
        self.q_m, self.dq_m, self.q_s, self.dq_s = q_m, dq_m, q_s, dq_s
        self.s_h, self.ds_h, self.s_e, self.ds_e = s_h, ds_h, s_e, ds_e
        self.f_h, self.f_e = f_h, f_e
        self.s_h_ref = s_r

    def advance(self, tau_m: float, tau_s: float) -> None:
        """Apply the motor torques and the forces of ``sense``; integrate to the next state; sense it."""
        m, d = self.model, self.data
        d.ctrl[:] = (tau_m, tau_s)
        d.qfrc_applied[:] = self.qfrc
        mujoco.mj_step2(m, d)
        self.k += 1
        self.t = self.k * self.dt
        self._set_inertia()
        mujoco.mj_step1(m, d)
        self.sense()

    def warnings(self) -> dict[str, int]:
        """MuJoCo warnings raised since reset, by name."""
        return {mujoco.mjtWarning(i).name: int(n) for i, n in enumerate(self.data.warning.number) if n}


def _normal(gap: float, nx: float, ny: float, nz: float, last: tuple) -> tuple[float, float, float]:
    """Unit normal from geom1 to geom2 while separated (MuJoCo's normal sensor flips on penetration)."""
    if nx == 0.0 and ny == 0.0 and nz == 0.0:  # exactly touching: MuJoCo has no normal
        return last
    if gap < 0.0:
        return -nx, -ny, -nz
    return nx, ny, nz


def _geometric_pair(delta, n, cx, cy, cz, pivot_axis, dq, ds, K, D, lever_side):
    """Eqs. (2)-(3) between geom1 and geom2 of a pair from MuJoCo's geometry.

    delta: penetration (> 0 in contact, i.e. s_h > s_m or s_s > s_e); n: unit normal geom1 -> geom2;
    (cx, cy, cz): contact point (midpoint of the nearest points); pivot_axis: the lever's world-fixed
    hinge (px, py, pz, ax, ay, az); dq: hinge rate; ds: rate of the vertical slide on the other side.
    lever_side = +1 when the lever carries geom2 (hand pair), -1 when it carries geom1 (body pair).
    Returns (P >= 0 the push, generalized force on the hinge, on the slide, in contact).
    """
    if delta <= 0.0:
        return 0.0, 0.0, 0.0, False
    nx, ny, nz = n
    px, py, pz, ax, ay, az = pivot_axis
    rx, ry, rz = cx - px, cy - py, cz - pz
    # velocity of the lever's material point at the contact: w x r, w = dq * axis
    v_lever = dq * ((ay * rz - az * ry) * nx + (az * rx - ax * rz) * ny + (ax * ry - ay * rx) * nz)
    # rate at which geom2 separates from geom1 along n
    v_sep = lever_side * (v_lever - ds * nz)
    P = K * delta - D * v_sep
    if P <= 0.0:  # a contact cannot pull
        return 0.0, 0.0, 0.0, True
    # +P n on geom2, -P n on geom1; on the hinge: axis . (r x F)
    Fx, Fy, Fz = lever_side * P * nx, lever_side * P * ny, lever_side * P * nz
    gen_hinge = ax * (ry * Fz - rz * Fy) + ay * (rz * Fx - rx * Fz) + az * (rx * Fy - ry * Fx)
    return P, gen_hinge, -lever_side * P * nz, True


def _ideal_pair(delta: float, ddelta: float, K: float, D: float, l: float, side: float):
    """Eqs. (2)-(3) with s = l q: returns (paper-signed force, hinge torque, slide force, in contact).

    side = -1 for the hand (f_h = -push, pushes the master up, the hand down), +1 for the body
    (f_e = +push, pushes the slave down, the body up).
    """
    if delta <= 0.0:
        return 0.0, 0.0, 0.0, False
    P = max(K * delta + D * ddelta, 0.0)
    return side * P, -side * P * l, side * P, True
