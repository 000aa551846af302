"""The classic architectures (pp, pf, 4ch, wave) with TDPA on n-DOF arms, per DOF: site halves over vectors.

GROUNDWORK (docs/robots.md, "Over a network"): teleop_mj.engine.arm_network runs these on its own loop; the
engines, the registry and the command line do not take arms yet.

A half here is k copies of one scalar half of teleop_mj.laws.architectures, one per axis, each with its own
constants (``law.Half``) and state: the equations are the lever's, called per axis, never rewritten. An axis
is a joint of two alike arms (n_m = n_s, joint i of the master paired with joint i of the slave: joint space,
``joint_constants``) or any coordinate a caller maps the same way. Per axis the scalar half sees its own
coordinate (the joint's angle from the rest pose), its rate and its "force sensor" (the contact's joint
torque, (J^T f)_i), and returns its torque; the arm's nominal compensation (the bias forces c_n(q, dq)) and the
motors' limits are the caller's, so the per-axis constants have no compensation and no limit of their own.

TDPA: one passivity observer per port, not one per axis (``AxesTDPA``): the port's power is F . v summed over
the axes (teleop_mj.laws.passivity.axes), its controller's one damping acts on every axis
(teleop_mj.laws.passivity.step), and each axis's half applies it to its own pair, as the lever's half does.
Each packet carries the axes' payloads (axis by axis) and the port's E_in. No drift compensation here.
"""

from __future__ import annotations

import math

import numpy as np

from teleop_mj.laws import architectures as law
from teleop_mj.laws import passivity as tdpa_law
from teleop_mj.network.passivity import PassivityPort

# architecture -> (master kind, slave kind) of teleop_mj.laws.architectures
KINDS = {"pp": ("fm", "pp_slave"), "pf": ("fm", "pf_slave"), "4ch": ("four_master", "four_slave"),
         "wave": ("wave_master", "wave_slave")}
STATES = {"fm": law.ForceMaster, "pp_slave": law.Tracking, "pf_slave": law.Tracking,
          "four_master": law.FourChannel, "four_slave": law.FourChannel, "wave_master": law.WaveMaster,
          "wave_slave": law.WaveSlave}
# floats a kind sends per axis (its <kind>_send's payload)
WIDTH = {"fm": 2, "pp_slave": 1, "pf_slave": 1, "four_master": 3, "four_slave": 3, "wave_master": 1,
         "wave_slave": 1}
ADMITTANCE = ("pp_slave", "pf_slave", "wave_slave")  # the ports whose site receives a command
# the scalar half's fields that are per-joint gains here (the rest: shared, or fixed by joint space)
GAINS = ("K_s", "D_s", "K_m", "D_m", "B_m", "b", "m_tip")


def joint_constants(side, *, alpha, beta, period, K_s, D_s, K_m, D_m, B_m, b, m_tip, k_ff=1.0, C_2=1.0,
                    C_3=1.0, z=0.0, a_filter=2e-3) -> tuple:
    """One ``law.Half`` per joint of ``side``: joint coordinates (l = 1: the angle is the coordinate, a joint
    torque the "tip force"), no compensation and no limit of its own (the caller adds c_n and clips); the gains
    K_s ... m_tip are per joint (sequences of n floats), the scalings alpha, beta and the rest shared."""
    n = len(K_s)
    per = [np.broadcast_to(np.asarray(x, dtype=float), (n,)) for x in (K_s, D_s, K_m, D_m, B_m, b, m_tip)]
    out = []
    for i in range(n):
        Ks, Ds, Km, Dm, Bm, bi, mt = (float(x[i]) for x in per)
        out.append(law.Half(1.0 if side == "master" else 0.0, 1.0, 0.0, 0.0, 0.0, math.inf, float(alpha),
                            float(beta), float(period), mt, Ks, Ds, Km, Dm, Bm, float(k_ff), float(C_2),
                            float(C_3), float(z), float(a_filter), bi))
    return tuple(out)


def joint_gains(gains, J_m, J_s, M_m, M_s, alpha, beta) -> dict:
    """Per-joint gains of alike arms from the lever's tip gains ``gains`` (the scenario's [coupling],
    teleop_mj.params.Coupling, N/m and N s/m at a tip): a tip gain G seen through joint i alone is G (J^T J)_ii, the joint's
    squared lever arm at the rest pose (J_m, J_s: the task Jacobians there; M_m, M_s: the joint-space mass
    matrices, whose diagonals are the 4ch Z terms' masses). The wave impedance follows the lever's rule
    b ~ beta D_s / alpha per joint. Returns the keyword arguments of ``joint_constants``."""
    lm = np.einsum("ki,ki->i", J_m, J_m)
    ls = np.einsum("ki,ki->i", J_s, J_s)
    D_s = gains.D_s * ls
    return {"K_s": gains.K_s * ls, "D_s": D_s, "K_m": gains.K_m * lm, "D_m": gains.D_m * lm, "B_m": gains.B_m * lm,
            "b": beta * D_s / alpha, "k_ff": gains.k_ff, "C_2": gains.C_2, "C_3": gains.C_3, "z": gains.z,
            "a_filter": gains.a_filter, "m_tip_m": np.diag(M_m).copy(), "m_tip_s": np.diag(M_s).copy()}


class AxesHalf:
    """k scalar halves of one kind, one per axis: ``send``, ``port``, ``step`` over vectors (q, dq, f of k floats;
    the other side's payload as received: its kind's floats axis by axis, None before the first packet)."""

    def __init__(self, side: str, kind: str, constants: tuple, other: str):
        if side not in ("master", "slave"):
            raise ValueError(f"AxesHalf side {side!r}: must be 'master' or 'slave'")
        self.side, self.kind, self.c, self.k = side, kind, tuple(constants), len(constants)
        self.STATE = STATES[kind]
        self.width, self.rx_width = WIDTH[kind], WIDTH[other]
        self.PORT_KIND = "admittance" if kind in ADMITTANCE else "impedance"
        self._send, self._port, self._step = (getattr(law, f"{kind}_{x}") for x in ("send", "port", "step"))
        self._rx0 = (0.0,) * self.rx_width
        self.reset()

    def reset(self) -> None:
        self.s = [law.zero(self.STATE)] * self.k
        self.saturated = 0.0

    def _rx(self, remote, a):
        return self._rx0 if remote is None else tuple(remote[a * self.rx_width:(a + 1) * self.rx_width])

    def send(self, q, dq, f) -> tuple:
        out = ()
        for a in range(self.k):
            payload, self.s[a] = self._send(self.c[a], self.s[a], float(q[a]), float(dq[a]), float(f[a]))
            out += tuple(payload)
        return out

    def port(self, q, dq, f, remote):
        """The axes' (p_in, p_out, F, v), each a list of k floats (a 4ch half computes its controller force here)."""
        have = remote is not None
        cols = ([], [], [], [])
        for a in range(self.k):
            *pair, self.s[a] = self._port(self.c[a], self.s[a], float(q[a]), float(dq[a]), float(f[a]), have,
                                          self._rx(remote, a))
            for col, x in zip(cols, pair):
                col.append(x)
        return cols

    def step(self, q, dq, f, remote, pc: float = 0.0) -> np.ndarray:
        """The axes' torques (after ``port`` this step), TDPA's damping ``pc`` on every axis."""
        have = remote is not None
        tau = np.zeros(self.k)
        for a in range(self.k):
            tau[a], self.s[a] = self._step(self.c[a], self.s[a], float(q[a]), float(dq[a]), float(f[a]), have,
                                           self._rx(remote, a), pc, 0.0)
        self.saturated = 1.0 if any(s.saturated for s in self.s) else 0.0
        return tau

    def applied(self, q, dq, f, remote, pc: float) -> float:
        """phi: the share of the damping ``pc`` every axis's motor applies (teleop_mj.laws.passivity.applied per
        axis, the smallest: that damping on every axis is then within each axis's limit, so the dissipation booked
        is the one applied); the state is left as it is (after ``port`` this step)."""
        have = remote is not None
        phi = 1.0
        for a in range(self.k):
            cu, args = law.unlimited(self.c[a]), (float(q[a]), float(dq[a]), float(f[a]), have, self._rx(remote, a))
            tau_0 = self._step(cu, self.s[a], *args, 0.0, 0.0)[0]
            tau_pc = self._step(cu, self.s[a], *args, pc, 0.0)[0]
            phi = min(phi, tdpa_law.applied(tau_0, tau_pc, self.c[a].tau_max))
        return phi


class AxesTDPA:
    """A vector half with one passivity observer (and, with ``act``, controller) at its port: power F . v over
    the axes (teleop_mj.laws.passivity.axes; a wave port keeps its u . u / 2, w . w / 2 split). Appends its E_in
    to the half's payload; ``W`` [J] is the port's balance (E_net = W_m + W_s)."""

    def __init__(self, half: AxesHalf, *, period: float, act: bool = True, a_max: float = math.inf,
                 dv_max: float = math.inf):
        self.half, self.side, self.k = half, half.side, half.k
        self.natural = 1.0 if half.kind.startswith("wave") else 0.0
        self.port = PassivityPort(half.PORT_KIND, period=period, a_max=a_max, dv_max=dv_max, act=act)
        self.reset()

    def reset(self) -> None:
        self.half.reset()
        self.port.reset()

    @property
    def W(self) -> float:
        return self.port.state.W

    @property
    def saturated(self) -> float:
        return self.half.saturated

    def send(self, q, dq, f) -> tuple:
        return (*self.half.send(q, dq, f), self.port.state.E_in)

    def step(self, q, dq, f, remote) -> np.ndarray:
        inner, E_there = (None, 0.0) if remote is None else (remote[:-1], remote[-1])
        p_in, p_out, F, v = self.half.port(q, dq, f, inner)
        P_in, P_out, F_n, v_n = tdpa_law.axes(p_in, p_out, F, v, self.natural)
        pc = self.port.step(P_in, P_out, F_n, v_n, E_there)
        if self.port.state.booked > 0.0:  # only the dissipation the motors apply stays booked (the lever's rule)
            self.port.state = tdpa_law.book(self.port.state, self.half.applied(q, dq, f, inner, pc))
            pc = self.port.state.damping
        return self.half.step(q, dq, f, inner, pc)


def make_arm_sites(name: str, constants_m: tuple, constants_s: tuple, *, period: float, tdpa: bool = True):
    """(master, slave) of architecture ``name`` on k axes (per-axis constants of ``joint_constants``), each in
    its passivity port: observers always (E_net logged), controllers with ``tdpa``."""
    if name not in KINDS:
        raise ValueError(f"unknown architecture {name!r} for arms: choose one of {', '.join(KINDS)}")
    if len(constants_m) != len(constants_s):
        raise ValueError(f"{name} per axis needs as many master as slave axes ({len(constants_m)} and"
                         f" {len(constants_s)}): joint space needs alike arms, n_m = n_s")
    km, ks = KINDS[name]
    return (AxesTDPA(AxesHalf("master", km, constants_m, ks), period=period, act=tdpa),
            AxesTDPA(AxesHalf("slave", ks, constants_s, km), period=period, act=tdpa))
