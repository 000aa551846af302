"""The compiled engine's loop: state in float arrays, the plant's laws compiled in by numba, the controller
called through the addresses of its blocks.

The functions here are decorated with ``njit`` (numba, ``cache=True``, keyed on LOOP_SOURCES by
teleop_mj.engine.jitcache): the compiled engine (teleop_mj.engine.compiled) calls them inside MuJoCo's
control callback. They hold no equation of their own: each step senses with teleop_mj.laws (plant,
operator, rig, channel), the same functions the Python engine calls, and runs the controller's blocks
(teleop_mj.engine.plugin_kernels: one C function per block, a centralised law or two site halves, each
compiled and cached on its own). The loop reaches no controller's law: it compiles once, and an edit to a
law recompiles only the blocks reaching it. tests/test_engine.py (test_engine_arch.py, test_snapshot.py)
hold ``control_step`` equal to the Python engine bit for bit on every controller, kinematics, noise and
channel combination (teleop_mj.laws says what keeps the bits equal).

Layouts: ``P`` holds a run's constants (the laws' namedtuples as blocks of their fields, rebuilt by
name here: ``Contact(*block(P, P_CONTACT, N_CONTACT))``; the blocks' addresses), ``S`` the loop's state,
``EXC`` the plant's table of the operator's excitation (teleop_mj.physics.operator.Blocks, row k at
EXC[3 (k % R):][:3], R = P[P_EXC]); the index names below say what each holds.
``block`` reads a block as n straight loads, which LLVM keeps in registers and drops where a field
is unused: rebuilding the namedtuples every step then costs what reading ``P[k]`` by hand did.
"""

from __future__ import annotations

from teleop_mj.engine import plugin_kernels as blocks
from teleop_mj.engine.jit import block, njit, numba  # noqa: F401 (numba: teleop_mj.engine.compiled asks)
from teleop_mj.laws import operator as operator_law
from teleop_mj.laws import plant as plant_law
from teleop_mj.laws import rig as rig_law


def _layout(*names_sizes):
    """Consecutive indices for (name, size) pairs: {name: start}, total length."""
    at, out = 0, {}
    for name, size in names_sizes:
        out[name] = at
        at += size
    return out, at


NOISE_SLOTS = 2  # noise blocks held at once (a chunk of steps spans at most two)
NOISE_WIDTH = 6  # draws per control step: q_m, dq_m, q_s, dq_s, f_h, f_e (teleop_mj.engine.step.Sensors.block)

# ---- P: constants of a run; the laws' constants as blocks of their namedtuples' fields (rebuilt by name below)
N_CONTACT, N_GEOMETRY = len(plant_law.Contact._fields), len(plant_law.Geometry._fields)
N_PIVOT, N_TERMS, N_INERTIA = len(plant_law.Pivot._fields), len(plant_law.Terms._fields), len(plant_law.Inertia._fields)
N_HAND, N_PATH = len(operator_law.Hand._fields), len(operator_law.Path._fields)
_P, P_SIZE = _layout(("DT", 1), ("N", 1), ("L", 1), ("DECIM", 1), ("NOISY", 1), ("TWO", 1),
                     ("CONTACT", N_CONTACT), ("GEOMETRY", N_GEOMETRY), ("PIVOT_M", N_PIVOT), ("PIVOT_S", N_PIVOT),
                     ("TERMS", N_TERMS), ("INERTIA", N_INERTIA), ("HAND", N_HAND), ("PATH", N_PATH),
                     ("NOISE_BLOCK", 1), ("PERIOD", 1), ("DELAY", 1), ("BLOCKS", blocks.WIDTH), ("EXC", 1))
P_DT, P_N, P_L, P_DECIM, P_NOISY, P_TWO = (_P[k] for k in ("DT", "N", "L", "DECIM", "NOISY", "TWO"))
P_CONTACT, P_GEOMETRY, P_PIVOT_M, P_PIVOT_S, P_TERMS, P_INERTIA, P_HAND, P_PATH = (
    _P[k] for k in ("CONTACT", "GEOMETRY", "PIVOT_M", "PIVOT_S", "TERMS", "INERTIA", "HAND", "PATH"))
P_NOISE_BLOCK = _P["NOISE_BLOCK"]
P_PERIOD, P_DELAY = _P["PERIOD"], _P["DELAY"]
# the controller's blocks (teleop_mj.engine.plugin_kernels): the addresses of the centralised law's C function, or
# of the two halves', their constants and states, and what each half declares (payload, log, energy)
P_BLOCKS = _P["BLOCKS"]
P_EXC = _P["EXC"]  # operator.excitation on: the ring's rows R (EXC[3 (k % R):][:3] is (x, dx, ddx) at step k), else 0


def put(P, block: str, values) -> None:
    """Write a law's namedtuple of constants into its block of P (the kernels rebuild it by name)."""
    at = _P[block]
    P[at:at + len(values)] = values


# ---- S: the loop's state (the plant's sensed state k, torques held, counters, why it stopped)
_S, S_SIZE = _layout(("K", 1), ("MODE", 1), ("STOP", 1), ("ROWS", 1), ("OPEN", 1), ("T", 1), ("Q_M", 1),
                     ("DQ_M", 1), ("Q_S", 1), ("DQ_S", 1), ("F_H", 1), ("F_E", 1), ("C_H", 1), ("C_E", 1),
                     ("S_H", 1), ("DS_H", 1), ("S_E", 1), ("DS_E", 1), ("S_REF", 1), ("QFRC", 4), ("N_H", 3),
                     ("N_E", 3), ("COS_PI_T", 1), ("TAU_M", 1), ("TAU_S", 1), ("TV_M", 1), ("TV_S", 1), ("N_SAT", 1),
                     ("LOST_NZ", 1), ("LOST_Q", 1), ("LOST_SV", 1),
                     ("APP_M", 1), ("APP_S", 1), ("U_P", 1), ("U_F", 1), ("D_P_HAT", 1), ("D_F_HAT", 1))
S_K, S_MODE, S_STOP, S_ROWS, S_OPEN, S_T = (_S[k] for k in ("K", "MODE", "STOP", "ROWS", "OPEN", "T"))
S_Q_M, S_DQ_M, S_Q_S, S_DQ_S, S_F_H, S_F_E, S_C_H, S_C_E = (
    _S[k] for k in ("Q_M", "DQ_M", "Q_S", "DQ_S", "F_H", "F_E", "C_H", "C_E"))
S_S_H, S_DS_H, S_S_E, S_DS_E, S_S_REF, S_QFRC, S_N_H, S_N_E, S_COS_PI_T = (
    _S[k] for k in ("S_H", "DS_H", "S_E", "DS_E", "S_REF", "QFRC", "N_H", "N_E", "COS_PI_T"))
S_TAU_M, S_TAU_S, S_TV_M, S_TV_S, S_N_SAT = (_S[k] for k in ("TAU_M", "TAU_S", "TV_M", "TV_S", "N_SAT"))
S_LOST_NZ, S_LOST_Q, S_LOST_SV = (_S[k] for k in ("LOST_NZ", "LOST_Q", "LOST_SV"))
S_APP_M, S_APP_S = _S["APP_M"], _S["APP_S"]  # the torques applied (TAU_M, TAU_S computed D = P[DELAY] steps before)
# what the controller's latest step logs (the centralised law's, or the master half's): u_P, u_F, d_P_hat, d_F_hat
S_U_P, S_U_F, S_D_P_HAT, S_D_F_HAT = (_S[k] for k in ("U_P", "U_F", "D_P_HAT", "D_F_HAT"))
# sim.compute_delay's ring (teleop_mj.laws.rig.compute_delay): S is S_SIZE + RING_WIDTH D long
S_RING, RING_WIDTH = S_SIZE, 2
MODE_RUN, MODE_SENSE = 0.0, 1.0  # MODE_SENSE: only sense the state (the run's final state, before checks)
STOP_NONE, STOP_RANGE, STOP_LOST_HAND, STOP_LOST_BODY = 0.0, 1.0, 2.0, 3.0

LOG_WIDTH = 22  # len(teleop_mj.result.LOG_COLUMNS); + NEXT_WIDTH NEXT_COLUMNS when decimated
NEXT_WIDTH = 6


# ------------------------------------------------------------------ the plant (teleop_mj.laws.plant, operator)
@njit
def sense(P, S, sens, EXC):
    """LiftPlant.sense on the sensordata of state k: the contact law, the plant terms and the operator
    (the joint forces S[QFRC] that act over the next step). False when a contact pair was lost."""
    contact = plant_law.Contact(*block(P, P_CONTACT, N_CONTACT))
    geom = plant_law.Geometry(*block(P, P_GEOMETRY, N_GEOMETRY))
    terms = plant_law.Terms(*block(P, P_TERMS, N_TERMS))
    hand = operator_law.Hand(*block(P, P_HAND, N_HAND))
    path = operator_law.Path(*block(P, P_PATH, N_PATH))
    pivot_m = plant_law.Pivot(*block(P, P_PIVOT_M, N_PIVOT))
    pivot_s = plant_law.Pivot(*block(P, P_PIVOT_S, N_PIVOT))
    t = S[S_T]
    if P[P_EXC] != 0.0:
        e = 3 * (int(S[S_K]) % int(P[P_EXC]))
        s_r, ds_r, dds_r = operator_law.excited_path(path, t, EXC[e], EXC[e + 1], EXC[e + 2])
    else:
        s_r, ds_r, dds_r = operator_law.base_path(path, t)
    (lost, q_m, dq_m, q_s, dq_s, s_h, ds_h, s_e, ds_e, f_h, f_e, c_h, c_e, n_h, n_e, qfrc) = plant_law.sense(
        contact, geom, terms, hand, pivot_m, pivot_s, sens, (S[S_N_H], S[S_N_H + 1], S[S_N_H + 2]),
        (S[S_N_E], S[S_N_E + 1], S[S_N_E + 2]), t, S[S_COS_PI_T], s_r, ds_r, dds_r)
    S[S_N_H], S[S_N_H + 1], S[S_N_H + 2] = n_h
    S[S_N_E], S[S_N_E + 1], S[S_N_E + 2] = n_e
    if lost != plant_law.LOST_NONE:
        S[S_STOP] = STOP_LOST_HAND if lost == plant_law.LOST_HAND else STOP_LOST_BODY
        S[S_LOST_NZ] = n_h[2] if lost == plant_law.LOST_HAND else n_e[2]
        S[S_LOST_Q] = q_m if lost == plant_law.LOST_HAND else q_s
        S[S_LOST_SV] = s_h if lost == plant_law.LOST_HAND else s_e
        return False
    for i in range(4):
        S[S_QFRC + i] = qfrc[i]
    S[S_Q_M], S[S_DQ_M], S[S_Q_S], S[S_DQ_S], S[S_F_H], S[S_F_E] = q_m, dq_m, q_s, dq_s, f_h, f_e
    S[S_C_H] = 1.0 if c_h else 0.0
    S[S_C_E] = 1.0 if c_e else 0.0
    S[S_S_H], S[S_DS_H], S[S_S_E], S[S_DS_E], S[S_S_REF] = s_h, ds_h, s_e, ds_e, s_r
    return True


@njit
def set_inertia(P, S, arm, k):
    """LiftPlant._set_inertia at t = k dt: the armature that makes each hinge's inertia a(t)."""
    inertia = plant_law.Inertia(*block(P, P_INERTIA, N_INERTIA))
    t = k * P[P_DT]
    S[S_T] = t
    S[S_COS_PI_T] = c = plant_law.cos_pi(t)
    arm[0], arm[2] = plant_law.armature(inertia, c)


# ------------------------------------------------------------------ the loop: one physics step
@njit
def in_range(S, tau_m, tau_s):
    """teleop_mj.laws.rig.in_range on the state in S: what teleop_mj.engine.step.check_state accepts."""
    return rig_law.in_range(S[S_Q_M], S[S_Q_S], S[S_S_H], S[S_S_E], S[S_DQ_M], S[S_DQ_S], S[S_F_H], S[S_F_E],
                            tau_m, tau_s)


@njit
def control(P, S, LOG, NET, NOISE, RF, RB, j):
    """Control step j: close the open decimated row, the measurement, the controller's blocks (the centralised
    law, or the two halves and their channel: RF, RB the forward and backward links' states,
    teleop_mj.laws.channel), the range check, the log. False when the state left the rig's range."""
    decim = P[P_DECIM] != 0.0
    width = LOG_WIDTH + (NEXT_WIDTH if decim else 0)
    q_m, dq_m, q_s, dq_s, f_h, f_e = S[S_Q_M], S[S_DQ_M], S[S_Q_S], S[S_DQ_S], S[S_F_H], S[S_F_E]
    if decim and S[S_OPEN] != 0.0:  # close the row logged at the previous control step
        at = (int(S[S_ROWS]) - 1) * width + LOG_WIDTH
        LOG[at], LOG[at + 1], LOG[at + 2], LOG[at + 3], LOG[at + 4], LOG[at + 5] = dq_m, dq_s, f_h, f_e, q_m, q_s
        S[S_OPEN] = 0.0
    c_h, c_e = S[S_C_H] != 0.0, S[S_C_E] != 0.0
    mq_m, mdq_m, mq_s, mdq_s, mf_h, mf_e = q_m, dq_m, q_s, dq_s, f_h, f_e
    if P[P_NOISY] != 0.0:
        nb = int(P[P_NOISE_BLOCK])
        w = ((j // nb) % NOISE_SLOTS * nb + j % nb) * NOISE_WIDTH
        mq_m, mdq_m, mq_s, mdq_s, mf_h, mf_e = rig_law.measured(q_m, dq_m, q_s, dq_s, f_h, f_e, NOISE, w)
    prev_m, prev_s = S[S_TAU_M], S[S_TAU_S]
    two = P[P_TWO] != 0.0
    t = S[S_T]
    have_m = have_s = False
    if two:  # each half sends, the links carry, each half steps on what it holds (teleop_mj.engine.plugin_kernels)
        r_m, r_s, have_m, have_s = blocks.halves(P, P_BLOCKS, RF, RB, j, t, mq_m, mdq_m, mf_h, c_h, mq_s, mdq_s,
                                                 mf_e, c_e)
        tau_m, tau_s = r_m[0], r_s[0]
        sat = 1.0 if (r_m[1] != 0.0 or r_s[1] != 0.0) else 0.0
        S[S_U_P], S[S_U_F], S[S_D_P_HAT], S[S_D_F_HAT] = r_m[2], r_m[3], r_m[4], r_m[5]  # the master's, as TwoSites
    else:
        r = blocks.step(P, P_BLOCKS, t, mq_m, mdq_m, mq_s, mdq_s, mf_h, mf_e, c_h, c_e)
        tau_m, tau_s, sat = r[0], r[1], r[6]  # OUTPUTS: tau_m, tau_s, u_P, u_F, d_P_hat, d_F_hat, saturated
        S[S_U_P], S[S_U_F], S[S_D_P_HAT], S[S_D_F_HAT] = r[2], r[3], r[4], r[5]
    if decim:  # what the decimated log cannot tell afterwards: every control step counts
        S[S_TV_M] += abs(tau_m - prev_m)
        S[S_TV_S] += abs(tau_s - prev_s)
        S[S_N_SAT] += sat
    S[S_TAU_M], S[S_TAU_S] = tau_m, tau_s
    S[S_APP_M], S[S_APP_S] = rig_law.compute_delay(S, S_RING, int(P[P_DELAY]), j, tau_m, tau_s)
    if not in_range(S, tau_m, tau_s):
        S[S_STOP] = STOP_RANGE
        return False
    if j % int(P[P_L]) == 0:
        row = int(S[S_ROWS])
        at = row * width
        vals = (t, S[S_S_H], S[S_S_REF], q_m, dq_m, q_s, dq_s, S[S_S_E], S[S_DS_E], f_h, f_e,
                S[S_U_P], S[S_U_F], tau_m, tau_s, S[S_D_P_HAT], S[S_D_F_HAT], S[S_C_H], S[S_C_E], sat,
                S[S_APP_M], S[S_APP_S])
        for i in range(LOG_WIDTH):
            LOG[at + i] = vals[i]
        if two:
            blocks.network_row(P, P_BLOCKS, NET, row, RF, RB, j, P[P_PERIOD], have_m, have_s)
        S[S_ROWS] = row + 1
        S[S_OPEN] = 1.0 if decim else 0.0
    return True


@njit
def control_step(P, S, LOG, NET, NOISE, RF, RB, EXC, sens, ctrl, qfrc, arm):
    """One physics step k, called where mj_step1 ends (state k sensed, before actuation): sense, control
    every N-th step, set this step's ctrl and qfrc_applied and the next step's armature.

    After a stop (S[STOP] != 0) the step is inert (no torque, no plant forces) until Python, between
    chunks of steps, ends the run. In MODE_SENSE only the state is sensed."""
    if S[S_MODE] == MODE_SENSE:
        if S[S_STOP] == STOP_NONE:
            sense(P, S, sens, EXC)
        return
    if S[S_STOP] != STOP_NONE or not sense(P, S, sens, EXC):
        ctrl[0] = ctrl[1] = 0.0
        qfrc[:] = 0.0
        return
    k = int(S[S_K])
    N = int(P[P_N])
    if k % N == 0 and not control(P, S, LOG, NET, NOISE, RF, RB, k // N):
        ctrl[0] = ctrl[1] = 0.0
        qfrc[:] = 0.0
        return
    ctrl[0], ctrl[1] = S[S_APP_M], S[S_APP_S]
    for i in range(4):
        qfrc[i] = S[S_QFRC + i]
    S[S_K] = k + 1
    set_inertia(P, S, arm, k + 1)
