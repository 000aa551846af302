"""The MuJoCo plant: the lift robot of assets/scene.xml driven by the paper's physics.

The only module (with the renderers) that touches MjData. Every physics step it

* sets each hinge's armature so the joint inertia is exactly the true a_m(t), a_s(t);
* applies b, g and tau_ext of Sect. 4.1 as joint forces (the levers are gravity-compensated, so
  eq. (1) is exactly their dynamics);
* computes the contact law, eqs. (2)-(3), between hand and master tip and between slave tip and
  body from MuJoCo's geometry (signed distance and nearest points of the named geoms, read from
  the geom-distance sensors), and applies it equal and opposite at the contact point (as the
  generalized forces J^T F on the joints of both sides);
* applies the operator's muscle force, eq. (4), on the hand's slide.

The floor under the body is MuJoCo's own contact; the body's weight is MuJoCo's gravity.

``kinematics="ideal"`` replaces the lever geometry in the contact law by the paper's s = l q
(penetration s_h - l_m q_m, force acting at lever arm l), for comparison with the paper's model.

The step is split (mj_step1 / mj_step2) so the forces of state k act over the step from k:
``sense()`` reads state k into ``self.state`` (a Measurement), the controller runs, ``advance()``
integrates to k + 1 and senses it.
"""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np

from teleop_mj.laws import plant as law
from teleop_mj.laws.operator import Hand, base_path, excited_path
from teleop_mj.laws.plant import LOST_BODY, LOST_HAND, LOST_NORMAL_Z
from teleop_mj.laws.rig import BOUNDS
from teleop_mj.measurement import Measurement
from teleop_mj.physics import geometry
from teleop_mj.physics.operator import excitation_of

SCENE = Path(__file__).resolve().parents[2] / "assets" / "scene.xml"

JOINTS = ("master_hinge", "hand_slide", "slave_hinge", "body_slide")
# sensors of assets/lift_robot.xml, in their order in sensordata (checked at load)
SENSORS = ("q_m", "dq_m", "q_s", "dq_s", "s_h", "ds_h", "s_e", "ds_e", "gap_h", "fromto_h", "gap_e", "fromto_e")
SENSOR_DIMS = (1, 1, 1, 1, 1, 1, 1, 1, 1, 6, 1, 6)
# the rig's range: (low, high, unit, what leaving it means); a state outside it has diverged (the bounds and
# the check are teleop_mj.laws.rig's)
_MEANING = {
    "q_m": ("rad", "the master lever ran away (unstable control or gains)"),
    "q_s": ("rad", "the slave lever ran away (unstable control or gains)"),
    "s_h": ("m", "the operator's hand ran away (operator parameters)"),
    "s_e": ("m", "the body left its guide rail (a huge slave force, or it fell through the floor)"),
    "dq_m": ("rad/s", "the master lever spins (unstable control, or dt too coarse)"),
    "dq_s": ("rad/s", "the slave lever spins (unstable control, or dt too coarse)"),
    "f_h": ("N", "the hand contact force blew up (dt too coarse for K_h?)"),
    "f_e": ("N", "the body contact force blew up (dt too coarse for K_e?)"),
    "tau_m": ("N m", "the master torque is not a number"),
    "tau_s": ("N m", "the slave torque is not a number"),
}
RANGE = {name: (*bounds, *_MEANING[name]) for name, bounds in BOUNDS.items()}
# both contact pairs face +z in the rest pose (pad top face, underside plate): the normal to use
# while the signed distance is exactly 0 and the nearest points coincide
_REST_NORMAL = (0.0, 0.0, 1.0)
# pair -> (tip geom, block geom, name of the depth it holds in teleop_mj.physics.geometry)
PAIRS = {"hand": ("master_tip", "hand_pad", "HAND_DEPTH"), "body": ("slave_tip", "body_underside", "BODY_DEPTH")}


class ContactLost(Exception):
    """A geometric contact pair left the geometry eqs. (2)-(3) are computed from (see geometry.py)."""

    def __init__(self, t: float, pair: str, depth: float, normal_z: float, holds: float, lever_q: float):
        tip, block, _ = PAIRS[pair]
        angle = math.degrees(math.acos(max(-1.0, min(1.0, normal_z))))
        if normal_z < -LOST_NORMAL_Z or depth >= holds - 1e-3:  # flipped, or deep: not a slide off the side
            why = (f"{tip} went through {block} (it holds {holds:.3g} m): the force was too large for the"
                   f" contact stiffness (lower teleop.tau_max or the load, stiffen the contact, or use"
                   f" plant.kinematics = ideal)")
        else:
            why = (f"{tip} slid off the side of {block} at {'q_m' if pair == 'hand' else 'q_s'} = {lever_q:.3g} rad: the lever swung"
                   f" too far (unstable control or gains, or dt too coarse)")
        super().__init__(
            f"diverged at t = {t:.4f} s: the {pair} contact was lost ({tip} {depth:.4g} m into {block}, the"
            f" contact normal {angle:.0f} deg from vertical): {why}")
        self.t, self.pair, self.depth, self.normal_z = t, pair, depth, normal_z


def scene_path() -> Path:
    if not SCENE.exists():
        raise FileNotFoundError(f"MJCF scene not found at {SCENE}: install teleop_mj editable from its source"
                                " tree (pip install -e .)")
    return SCENE


class LiftPlant:
    """MuJoCo model + data of one run, with the true plant of the scenario.

    After ``sense()``: ``state`` holds the true encoder and force-sensor readings of state k;
    ``s_h, ds_h, s_e, ds_e, s_h_ref`` the operator's and body's positions; ``qfrc`` the joint
    forces (in JOINTS order) that act over the next step besides the motors.
    """

    def __init__(self, scenario, *, xml: Path | None = None):
        self.scenario = scenario
        path = xml or scene_path()
        self.model = m = mujoco.MjModel.from_xml_path(str(path))
        self.data = d = mujoco.MjData(m)
        self.dt = m.opt.timestep = scenario.sim.dt
        m.opt.gravity[:] = (0.0, 0.0, -scenario.body.g)
        m.body_mass[m.body("body").id] = scenario.body.M_e
        m.body_mass[m.body("hand").id] = scenario.operator.M_h
        for name in ("body_foot_left", "body_foot_right"):
            m.geom(name).solref[:] = (scenario.body.floor_timeconst, 1.0)
        self.ideal = scenario.plant.kinematics == "ideal"
        # how the points the contact law acts at move: the sites at l sin q, or the paper's l q (Result's *_tip)
        self.tip_map = "linear" if self.ideal else "sine"
        # the motors' limit is the scenario's (the controller clips to it too): MuJoCo must not clip lower
        m.actuator_ctrlrange[:] = (-scenario.teleop.tau_max, scenario.teleop.tau_max)

        # access by name, checked once; the hot path then unpacks sensordata in this order
        if [int(m.jnt_dofadr[m.joint(j).id]) for j in JOINTS] != list(range(m.nv)):
            raise ValueError(f"{path}: expected exactly the joints {JOINTS}, in this order")
        if m.nu != 2 or (m.actuator("tau_m").id, m.actuator("tau_s").id) != (0, 1):
            raise ValueError(f"{path}: expected exactly the motors tau_m, tau_s, in this order")
        sensors = [(m.sensor(i).name, int(m.sensor_dim[i])) for i in range(m.nsensor)]
        if sensors != list(zip(SENSORS, SENSOR_DIMS)):
            raise ValueError(f"{path}: sensors are {sensors}; teleop_mj.physics.plant reads {list(zip(SENSORS, SENSOR_DIMS))}")

        # link inertia about each hinge, so armature = a(t) - link inertia gives exactly a(t)
        m.dof_armature[:] = 0.0
        mujoco.mj_forward(m, d)
        full = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, full)
        self._link_m, self._link_s = float(full[0, 0]), float(full[2, 2])
        # world-fixed hinge pivots and axes; lever lengths l = pivot-to-tip distance at q = 0
        jm, js = d.joint("master_hinge"), d.joint("slave_hinge")
        self.pivot_m = law.Pivot(*(float(x) for x in (*jm.xanchor, *jm.xaxis)))
        self.pivot_s = law.Pivot(*(float(x) for x in (*js.xanchor, *js.xaxis)))
        self.l_m = float(np.linalg.norm(d.site("master_tip_site").xpos - jm.xanchor))
        self.l_s = float(np.linalg.norm(d.site("slave_tip_site").xpos - js.xanchor))
        self.depth_holds = self._check_contact_geometry(path)

        # the hot path's views and constants
        self._sensordata, self._ctrl, self._qfrc = d.sensordata, d.ctrl, d.qfrc_applied
        self._armature = m.dof_armature
        p, n = scenario.plant, scenario.nominal
        # the laws' constants (teleop_mj.laws.plant, operator), by name; geometry is set by reset()
        self.inertia = law.Inertia(n.a_mn, n.a_mn * p.da_m, self._link_m, n.a_sn, n.a_sn * p.da_s, self._link_s)
        c, op = scenario.contact, scenario.operator
        self._operator = op
        # operator.excitation's (x, dx, ddx) at every step of the run, read by both engines (physics.operator)
        self.excitation = None
        if op.excitation != "none":
            self.excitation = excitation_of(op).table(self.dt, int(round(scenario.sim.duration / self.dt)) + 1)
        self.contact = law.Contact(c.K_h, c.D_h, c.K_e, c.D_e)
        self.terms = law.Terms(p.tau_ext, n.b_mn_q, n.b_mn_dq, p.db_m, n.g_mn, p.dg_m,
                               n.b_sn_q, n.b_sn_dq, p.db_s, n.g_sn, p.dg_s)
        self.hand = Hand(op.M_h, op.k_h, op.b_h, op.lambda_h - 1.0)
        self.state = Measurement()
        self.reset()

    # ------------------------------------------------------------------ set-up
    def _check_contact_geometry(self, path) -> dict[str, float]:
        """The depths the model's contact geoms hold, as teleop_mj.physics.geometry (which the scenario
        checks up front) says: {pair: metres}."""
        m, out = self.model, {}
        for pair, (tip, block, name) in PAIRS.items():
            holds = geometry.depth_holds(tuple(m.geom(block).size), float(m.geom(tip).size[0]))
            if abs(holds - getattr(geometry, name)) > 1e-9:
                raise ValueError(f"{path}: {block} and {tip} hold a penetration of {holds:g} m, but"
                                 f" teleop_mj.physics.geometry.{name} says {getattr(geometry, name):g} m")
            out[pair] = holds
        if max(abs(self.l_m - geometry.L_M), abs(self.l_s - geometry.L_S)) > 1e-9:
            raise ValueError(f"{path}: lever lengths {self.l_m:g}, {self.l_s:g} m; teleop_mj.physics.geometry"
                             f" says {geometry.L_M:g}, {geometry.L_S:g} m")
        return out

    def reset(self) -> None:
        """Rest state of Sect. 4.1: all at 0, body settled on the floor, both contacts just touching."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        self.k, self.t = 0, 0.0
        self._set_inertia()
        # let the body settle into MuJoCo's soft floor (levers and hand held, no contact law)
        settle = max(0.1, 50 * self.scenario.body.floor_timeconst)
        held = [0, 1, 2]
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
        self.geometry = law.Geometry(self.ideal, self.l_m, self.l_s, self.gap0_h, self.gap0_e, self.s_e0)
        d.warning.number[:] = 0  # the settling phase is not part of the run
        mujoco.mj_step1(m, d)
        self.sense()

    def _set_inertia(self) -> None:
        """Armature for the current time self.t, so each hinge's inertia is exactly a(t)."""
        self._cos_pi_t = c = law.cos_pi(self.t)
        arm = self._armature
        arm[0], arm[2] = law.armature(self.inertia, c)

    def true_inertia(self, t: float) -> tuple[float, float]:
        """(a_m(t), a_s(t)) of Sect. 4.1 [kg m^2]."""
        return law.true_inertia(self.inertia, law.cos_pi(t))

    # ------------------------------------------------------------------ per step
    def sense(self) -> None:
        """Read state k (after mj_step1) and compute every force that acts over the next step."""
        st, t = self.state, self.t
        if self.excitation is None:
            s_r, ds_r, dds_r = base_path(self._operator, t)
        else:
            s_r, ds_r, dds_r = excited_path(self._operator, t, *self._excitation_row(self.k))
        out = law.sense(self.contact, self.geometry, self.terms, self.hand, self.pivot_m, self.pivot_s,
                        self._sensordata.tolist(), self.normal_h, self.normal_e, t, self._cos_pi_t, s_r, ds_r, dds_r)
        if out[0]:  # a lost pair: the state stays the last one sensed
            self._lost(out)
        (_, st.q_m, st.dq_m, st.q_s, st.dq_s, self.s_h, self.ds_h, self.s_e, self.ds_e, st.f_h, st.f_e,
         st.contact_h, st.contact_e, self.normal_h, self.normal_e, self.qfrc) = out
        st.t, self.s_h_ref = t, s_r

    def _excitation_row(self, k: int) -> tuple[float, float, float]:
        """The excitation at step k: the run's table, computed on past sim.duration (a Gymnasium episode)."""
        table = self.excitation
        row = table[k] if k < len(table) else excitation_of(self._operator).table(self.dt, 1, k)[0]
        x, dx, ddx = row.tolist()
        return x, dx, ddx

    def _lost(self, out) -> None:
        """Raise ContactLost for the pair whose normal left the vertical (teleop_mj.laws.plant.sense's ``out``),
        with its true penetration."""
        lost, q_m, _, q_s, _, s_h, _, s_e = out[:8]
        self.normal_h, self.normal_e = out[13], out[14]
        if lost == LOST_HAND:
            raise self.contact_lost(self.t, LOST_HAND, q_m, s_h, self.normal_h[2])
        assert lost == LOST_BODY
        raise self.contact_lost(self.t, LOST_BODY, q_s, s_e, self.normal_e[2])

    def contact_lost(self, t: float, lost: int, q: float, s: float, normal_z: float) -> ContactLost:
        """The ContactLost of pair ``lost`` (LOST_HAND or LOST_BODY) at t, its lever at q and its slide at s
        (s_h or s_e), with the tip's true penetration into its block (the compiled engine's too)."""
        if lost == LOST_HAND:
            return ContactLost(t, "hand", s - self.l_m * math.sin(q), normal_z, self.depth_holds["hand"], q)
        return ContactLost(t, "body", self.l_s * math.sin(q) - s, normal_z, self.depth_holds["body"], q)

    def advance(self, tau_m: float, tau_s: float) -> None:
        """Apply the motor torques and the forces of ``sense``; integrate to the next state; sense it."""
        m, d = self.model, self.data
        self._ctrl[:] = (tau_m, tau_s)
        self._qfrc[:] = self.qfrc
        mujoco.mj_step2(m, d)
        self.k += 1
        self.t = self.k * self.dt
        self._set_inertia()
        mujoco.mj_step1(m, d)
        self.sense()

    def warnings(self) -> dict[str, int]:
        """MuJoCo warnings raised since reset, by name."""
        return {mujoco.mjtWarning(i).name: int(n) for i, n in enumerate(self.data.warning.number) if n}
