"""The compiled engine's loop: state in float arrays, the laws of teleop_mj.laws compiled in by numba.

The functions here are decorated with ``njit`` (numba, ``cache=True``, keyed on the laws' sources by
teleop_mj.engine.jitcache): the compiled engine (teleop_mj.engine.compiled) calls them inside MuJoCo's
control callback. They hold no equation of their own: each step calls the same functions of
teleop_mj.laws (plant, operator, observer, tsm, torque_map, rig) that the Python engine calls, and
only moves the state between those functions and the arrays below; the classic architectures' sites
and their TDPA ports are teleop_mj.engine.site_kernels, called from the two-site path of ``control``.
tests/test_engine.py (test_engine_arch.py) holds ``control_step`` equal to the Python engine bit for bit
on every method (architecture), kinematics, noise and channel combination the compiled engine covers
(teleop_mj.laws says what keeps the bits equal).

Layouts: ``P`` holds a run's constants (the laws' namedtuples as blocks of their fields, rebuilt by
name here: ``Law(*block(P, P_LAW, N_LAW))``), ``S`` the loop's state, ``LS`` one row per control law
(one centralised, or one per site over the channel), ``EXC`` the plant's table of the operator's
excitation (teleop_mj.physics.operator.Blocks, row k at EXC[3 (k % R):][:3], R = P[P_EXC]); the index names below
say what each holds.
``block`` reads a block as n straight loads, which LLVM keeps in registers and drops where a field
is unused: rebuilding the namedtuples every step then costs what reading ``P[k]`` by hand did.
"""

from __future__ import annotations

import math

from teleop_mj.engine import plugin_kernels
from teleop_mj.engine import site_kernels as sites
from teleop_mj.engine.jit import block, njit, numba  # noqa: F401 (numba: teleop_mj.engine.compiled asks)
from teleop_mj.laws import channel as channel_law
from teleop_mj.laws import observer as observer_law
from teleop_mj.laws import operator as operator_law
from teleop_mj.laws import plant as plant_law
from teleop_mj.laws import rig as rig_law
from teleop_mj.laws import tsm as tsm_law


def _layout(*names_sizes):
    """Consecutive indices for (name, size) pairs: {name: start}, total length."""
    at, out = 0, {}
    for name, size in names_sizes:
        out[name] = at
        at += size
    return out, at


NOISE_SLOTS = 2  # noise blocks held at once (a chunk of steps spans at most two)

# ---- P: constants of a run; the laws' constants as blocks of their namedtuples' fields (rebuilt by name below)
N_CONTACT, N_GEOMETRY = len(plant_law.Contact._fields), len(plant_law.Geometry._fields)
N_PIVOT, N_TERMS, N_INERTIA = len(plant_law.Pivot._fields), len(plant_law.Terms._fields), len(plant_law.Inertia._fields)
N_HAND, N_PATH = len(operator_law.Hand._fields), len(operator_law.Path._fields)
N_LAW, N_SPEC = len(tsm_law.Law._fields), len(observer_law.Spec._fields)
LAW_TAU_MAX = tsm_law.Law._fields.index("tau_max")
OBS_WIDTH = observer_law.WIDTH  # an observer's gains, z and eps (teleop_mj.laws.observer)
_P, P_SIZE = _layout(("DT", 1), ("N", 1), ("L", 1), ("DECIM", 1), ("NOISY", 1), ("TWO", 1), ("APPLIED", 1),
                     ("CONTACT", N_CONTACT), ("GEOMETRY", N_GEOMETRY), ("PIVOT_M", N_PIVOT), ("PIVOT_S", N_PIVOT),
                     ("TERMS", N_TERMS), ("INERTIA", N_INERTIA), ("HAND", N_HAND), ("PATH", N_PATH),
                     ("NOISE_BLOCK", 1), ("LAW", N_LAW), ("OBS_P", N_SPEC), ("OBS_F", N_SPEC), ("LP", OBS_WIDTH),
                     ("LF", OBS_WIDTH), ("PERIOD", 1), ("DELAY", 1), ("SITE_M", sites.SITE_SIZE),
                     ("SITE_S", sites.SITE_SIZE), ("PLUGIN", plugin_kernels.WIDTH), ("EXC", 1))
P_DT, P_N, P_L, P_DECIM, P_NOISY, P_TWO = (_P[k] for k in ("DT", "N", "L", "DECIM", "NOISY", "TWO"))
P_APPLIED = _P["APPLIED"]  # the two sites are AppliedSite halves (the causal splits), else PaperSite
P_CONTACT, P_GEOMETRY, P_PIVOT_M, P_PIVOT_S, P_TERMS, P_INERTIA, P_HAND, P_PATH = (
    _P[k] for k in ("CONTACT", "GEOMETRY", "PIVOT_M", "PIVOT_S", "TERMS", "INERTIA", "HAND", "PATH"))
P_NOISE_BLOCK = _P["NOISE_BLOCK"]
P_LAW, P_OBS_P, P_OBS_F, P_LP, P_LF = (_P[k] for k in ("LAW", "OBS_P", "OBS_F", "LP", "LF"))
P_PERIOD, P_DELAY = _P["PERIOD"], _P["DELAY"]
# the classic architectures' sites (teleop_mj.engine.site_kernels): P[P_SITE_M] is the master's kind, 0 for the
# paper's sites; their states in LS[0] (master), LS[1] (slave) from LS_SITE on
P_SITE_M, P_SITE_S = _P["SITE_M"], _P["SITE_S"]
P_PLUGIN = _P["PLUGIN"]  # a user's compiled law: its addresses (teleop_mj.engine.plugin_kernels), else zeros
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
                     ("APP_M", 1), ("APP_S", 1))
S_K, S_MODE, S_STOP, S_ROWS, S_OPEN, S_T = (_S[k] for k in ("K", "MODE", "STOP", "ROWS", "OPEN", "T"))
S_Q_M, S_DQ_M, S_Q_S, S_DQ_S, S_F_H, S_F_E, S_C_H, S_C_E = (
    _S[k] for k in ("Q_M", "DQ_M", "Q_S", "DQ_S", "F_H", "F_E", "C_H", "C_E"))
S_S_H, S_DS_H, S_S_E, S_DS_E, S_S_REF, S_QFRC, S_N_H, S_N_E, S_COS_PI_T = (
    _S[k] for k in ("S_H", "DS_H", "S_E", "DS_E", "S_REF", "QFRC", "N_H", "N_E", "COS_PI_T"))
S_TAU_M, S_TAU_S, S_TV_M, S_TV_S, S_N_SAT = (_S[k] for k in ("TAU_M", "TAU_S", "TV_M", "TV_S", "N_SAT"))
S_LOST_NZ, S_LOST_Q, S_LOST_SV = (_S[k] for k in ("LOST_NZ", "LOST_Q", "LOST_SV"))
S_APP_M, S_APP_S = _S["APP_M"], _S["APP_S"]  # the torques applied (TAU_M, TAU_S computed D = P[DELAY] steps before)
# sim.compute_delay's ring (teleop_mj.laws.rig.compute_delay): S is S_SIZE + RING_WIDTH D long
S_RING, RING_WIDTH = S_SIZE, 2
MODE_RUN, MODE_SENSE = 0.0, 1.0  # MODE_SENSE: only sense the state (the run's final state, before checks)
STOP_NONE, STOP_RANGE, STOP_LOST_HAND, STOP_LOST_BODY = 0.0, 1.0, 2.0, 3.0

# ---- LS: one control law's state (BilateralTSM + its two observers' buffers; for a deferred update, the
# step's observer inputs v_P, v_F, its (q_m, q_s) and the torques it computed)
_LS, LS_SIZE = _layout(("FORCE_LOOP", 1), ("U_P", 1), ("U_F", 1), ("D_P_HAT", 1), ("D_F_HAT", 1), ("SAT", 1),
                       ("XP", 2 * OBS_WIDTH), ("XF", 2 * OBS_WIDTH), ("V_P", 1), ("V_F", 1), ("Q_M", 1), ("Q_S", 1),
                       ("TAU_M", 1), ("TAU_S", 1), ("E_F_LP", 1))
LS_FORCE_LOOP, LS_U_P, LS_U_F, LS_D_P_HAT, LS_D_F_HAT, LS_SAT, LS_XP, LS_XF = (
    _LS[k] for k in ("FORCE_LOOP", "U_P", "U_F", "D_P_HAT", "D_F_HAT", "SAT", "XP", "XF"))
LS_V_P, LS_V_F, LS_Q_M, LS_Q_S, LS_TAU_M, LS_TAU_S = (_LS[k] for k in ("V_P", "V_F", "Q_M", "Q_S", "TAU_M", "TAU_S"))
LS_E_F_LP = _LS["E_F_LP"]  # the e_F low-pass's state (tsm.T_eF > 0)
LS_SITE = LS_XP  # an architecture's site keeps its state where the paper's observers would (u_P .. stay 0)
assert LS_SITE + sites.ROW_SIZE <= LS_SIZE and sites.PAYLOAD <= 5

LOG_WIDTH = 22  # len(teleop_mj.result.LOG_COLUMNS); + 6 NEXT_COLUMNS when decimated
PAYLOAD = 5  # (q, dq, f, contact, the torque applied the step before) per packet; PaperSite sends the first 4
assert PAYLOAD <= channel_law.PAYLOAD_MAX


def net_width(applied: bool) -> int:
    """len(TwoSites.NETWORK_COLUMNS) for two PaperSite (AppliedSite) halves: 6 + both payloads."""
    return 6 + 2 * (PAYLOAD if applied else PAYLOAD - 1)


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


# ------------------------------------------------------------------ the controller (teleop_mj.laws.tsm, observer)
@njit
def _observer(P, ls, at, gains, x):
    """(spec, gains, state) of the observer whose spec is P[at:], gains P[gains:] and state ls[x:] (z, eps)."""
    w = OBS_WIDTH
    return (observer_law.Spec(*block(P, at, N_SPEC)), block(P, gains, w),
            (block(ls, x, w), block(ls, x + w, w)))


@njit
def _store(ls, x, state):
    """Store an observer's state (z, eps) at ls[x:] (unpacked: a tuple indexed at run time is slow in numba)."""
    z, e = state
    ls[x], ls[x + 1], ls[x + 2], ls[x + 3], ls[x + 4], ls[x + 5], ls[x + 6], ls[x + 7] = z
    x += OBS_WIDTH
    ls[x], ls[x + 1], ls[x + 2], ls[x + 3], ls[x + 4], ls[x + 5], ls[x + 6], ls[x + 7] = e


@njit
def law_reset(P, ls):
    """BilateralTSM.reset: observers at 0, no force loop, outputs 0."""
    ls[:] = 0.0
    for at, gains, x in ((P_OBS_P, P_LP, LS_XP), (P_OBS_F, P_LF, LS_XF)):
        spec, L, _ = _observer(P, ls, at, gains, x)
        if spec.present:
            _store(ls, x, observer_law.reset(spec, L, 0.0))


@njit
def law_step(P, ls, q_m, dq_m, q_s, dq_s, f_h, f_e, contact_h, contact_e, defer):
    """BilateralTSM.step on one measurement: returns (tau_m, tau_s); u_P, u_F, d_hats, saturated in ls
    (defer: the observers' update left to ``law_observe``, its inputs kept in ls)."""
    spec_P, L_P, state_P = _observer(P, ls, P_OBS_P, P_LP, LS_XP)
    spec_F, L_F, state_F = _observer(P, ls, P_OBS_F, P_LF, LS_XF)
    (tau_m, tau_s, u_P, u_F, d_P_hat, d_F_hat, sat, force_loop, _, _, _, _, state_P, state_F, v_P, v_F,
     e_F_lp) = tsm_law.step(
        tsm_law.Law(*block(P, P_LAW, N_LAW)), spec_P, L_P, state_P, spec_F, L_F, state_F,
        ls[LS_FORCE_LOOP] != 0.0, ls[LS_E_F_LP], q_m, dq_m, q_s, dq_s, f_h, f_e, contact_h, contact_e, defer)
    _store(ls, LS_XP, state_P)
    _store(ls, LS_XF, state_F)
    ls[LS_FORCE_LOOP] = 1.0 if force_loop else 0.0
    ls[LS_E_F_LP] = e_F_lp
    ls[LS_U_P], ls[LS_U_F], ls[LS_D_P_HAT], ls[LS_D_F_HAT] = u_P, u_F, d_P_hat, d_F_hat
    ls[LS_SAT] = 1.0 if sat else 0.0
    if defer:
        ls[LS_V_P], ls[LS_V_F], ls[LS_Q_M], ls[LS_Q_S], ls[LS_TAU_M], ls[LS_TAU_S] = v_P, v_F, q_m, q_s, tau_m, tau_s
    return tau_m, tau_s


@njit
def law_observe(P, ls, dtau_m, dtau_s):
    """BilateralTSM.observe: the update law_step(defer=True) left, its torques corrected by dtau."""
    spec_P, L_P, state_P = _observer(P, ls, P_OBS_P, P_LP, LS_XP)
    spec_F, L_F, state_F = _observer(P, ls, P_OBS_F, P_LF, LS_XF)
    state_P, state_F = tsm_law.observe(
        tsm_law.Law(*block(P, P_LAW, N_LAW)), spec_P, L_P, state_P, spec_F, L_F, state_F,
        ls[LS_FORCE_LOOP] != 0.0, ls[LS_V_P], ls[LS_V_F], dtau_m, dtau_s, ls[LS_Q_M], ls[LS_Q_S])
    _store(ls, LS_XP, state_P)
    _store(ls, LS_XF, state_F)


# ------------------------------------------------------------------ the loop: one physics step
@njit
def in_range(S, tau_m, tau_s):
    """teleop_mj.laws.rig.in_range on the state in S: what teleop_mj.engine.step.check_state accepts."""
    return rig_law.in_range(S[S_Q_M], S[S_Q_S], S[S_S_H], S[S_S_E], S[S_DQ_M], S[S_DQ_S], S[S_F_H], S[S_F_E],
                            tau_m, tau_s)


@njit
def control(P, S, LS, LOG, NET, NOISE, RF, RB, j):
    """Control step j: close the open decimated row, the measurement, the controller (or the two sites
    and their channel: RF, RB the forward and backward links' states, teleop_mj.laws.channel), the range
    check, the log. False when the state left the rig's range."""
    decim = P[P_DECIM] != 0.0
    width = LOG_WIDTH + (6 if decim else 0)
    q_m, dq_m, q_s, dq_s, f_h, f_e = S[S_Q_M], S[S_DQ_M], S[S_Q_S], S[S_DQ_S], S[S_F_H], S[S_F_E]
    if decim and S[S_OPEN] != 0.0:  # close the row logged at the previous control step
        at = (int(S[S_ROWS]) - 1) * width + LOG_WIDTH
        LOG[at], LOG[at + 1], LOG[at + 2], LOG[at + 3], LOG[at + 4], LOG[at + 5] = dq_m, dq_s, f_h, f_e, q_m, q_s
        S[S_OPEN] = 0.0
    c_h, c_e = S[S_C_H] != 0.0, S[S_C_E] != 0.0
    mq_m, mdq_m, mq_s, mdq_s, mf_h, mf_e = q_m, dq_m, q_s, dq_s, f_h, f_e
    if P[P_NOISY] != 0.0:
        block = int(P[P_NOISE_BLOCK])
        w = ((j // block) % NOISE_SLOTS * block + j % block) * 6
        mq_m, mdq_m, mq_s, mdq_s, mf_h, mf_e = rig_law.measured(q_m, dq_m, q_s, dq_s, f_h, f_e, NOISE, w)
    prev_m, prev_s = S[S_TAU_M], S[S_TAU_S]
    two = P[P_TWO] != 0.0
    arch = P[P_SITE_M] != 0.0
    have_m = have_s = False
    applied = P[P_APPLIED] != 0.0
    rq_s = rdq_s = rf_e = rc_e = rt_s = rq_m = rdq_m = rf_h = rc_h = rt_m = 0.0
    halves = two and P[P_PLUGIN + plugin_kernels.FN] != 0.0  # a user's compiled halves (plugin_kernels.halves)
    if halves:
        tau_m, tau_s, sat = plugin_kernels.halves(P, P_PLUGIN, RF, RB, j, S[S_T], mq_m, mdq_m, mf_h, c_h, mq_s, mdq_s,
                                                  mf_e, c_e)
        have_m, have_s = channel_law.held_step(RB) >= 0, channel_law.held_step(RF) >= 0
    elif two:  # TwoSites: send, carry (teleop_mj.laws.channel), compute each site's half
        if arch:  # a classic architecture's packets (site_kernels.send); its halves' torques below
            channel_law.push(RF, j, sites.send(P, P_SITE_M, LS[0], LS_SITE, mq_m, mdq_m, mf_h))
            channel_law.push(RB, j, sites.send(P, P_SITE_S, LS[1], LS_SITE, mq_s, mdq_s, mf_e))
        else:  # each packet also carries the torque its site applied at the previous step (AppliedSite.send)
            channel_law.push(RF, j, (mq_m, mdq_m, mf_h, 1.0 if c_h else 0.0, prev_m))
            channel_law.push(RB, j, (mq_s, mdq_s, mf_e, 1.0 if c_e else 0.0, prev_s))
        channel_law.pull(RB, j)
        channel_law.pull(RF, j)
        # a packet held at the master (from the slave), at the slave: its payload, else the other site at rest
        have_m, have_s = channel_law.held_step(RB) >= 0, channel_law.held_step(RF) >= 0
        h = channel_law.HELD
        if have_m:
            rq_s, rdq_s, rf_e, rc_e, rt_s = RB[h], RB[h + 1], RB[h + 2], RB[h + 3], RB[h + 4]
        if have_s:
            rq_m, rdq_m, rf_h, rc_h, rt_m = RF[h], RF[h + 1], RF[h + 2], RF[h + 3], RF[h + 4]
        if arch:
            tau_m, sat_m = sites.step(P, P_SITE_M, LS[0], LS_SITE, mq_m, mdq_m, mf_h, have_m, (rq_s, rdq_s, rf_e, rc_e))
            tau_s, sat_s = sites.step(P, P_SITE_S, LS[1], LS_SITE, mq_s, mdq_s, mf_e, have_s, (rq_m, rdq_m, rf_h, rc_h))
            sat = 1.0 if (sat_m != 0.0 or sat_s != 0.0) else 0.0
        else:
            if applied and j > 0:  # AppliedSite.step: the deferred update, with the other site's applied torque
                law_observe(P, LS[0], 0.0, rt_s - LS[0, LS_TAU_S])
                law_observe(P, LS[1], rt_m - LS[1, LS_TAU_M], 0.0)
            tau_m, _ = law_step(P, LS[0], mq_m, mdq_m, rq_s, rdq_s, mf_h, rf_e, c_h, rc_e > 0.5, applied)
            _, tau_s = law_step(P, LS[1], rq_m, rdq_m, mq_s, mdq_s, rf_h, mf_e, rc_h > 0.5, c_e, applied)
            # each site applies only its own row: a step saturates where an applied torque was clipped (PaperSite)
            lim = P[P_LAW + LAW_TAU_MAX]
            sat = 1.0 if ((LS[0, LS_SAT] != 0.0 and abs(tau_m) >= lim)
                          or (LS[1, LS_SAT] != 0.0 and abs(tau_s) >= lim)) else 0.0
    elif P[P_PLUGIN + plugin_kernels.FN] != 0.0:  # a user's compiled law: its logged outputs where law_step's go
        tau_m, tau_s = plugin_kernels.step(P, P_PLUGIN, LS[0, LS_U_P:LS_SAT + 1], S[S_T], mq_m, mdq_m, mq_s, mdq_s,
                                           mf_h, mf_e, c_h, c_e)
        sat = LS[0, LS_SAT]
    else:
        tau_m, tau_s = law_step(P, LS[0], mq_m, mdq_m, mq_s, mdq_s, mf_h, mf_e, c_h, c_e, False)
        sat = LS[0, LS_SAT]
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
        ls = LS[0]
        vals = (S[S_T], S[S_S_H], S[S_S_REF], q_m, dq_m, q_s, dq_s, S[S_S_E], S[S_DS_E], f_h, f_e,
                ls[LS_U_P], ls[LS_U_F], tau_m, tau_s, ls[LS_D_P_HAT], ls[LS_D_F_HAT], S[S_C_H], S[S_C_E], sat,
                S[S_APP_M], S[S_APP_S])
        for i in range(LOG_WIDTH):
            LOG[at + i] = vals[i]
        if two:
            npay = PAYLOAD if applied else PAYLOAD - 1
            at = row * (plugin_kernels.net_width(P, P_PLUGIN) if halves
                        else sites.net_width(P[P_SITE_M], P[P_SITE_S]) if arch else 6 + 2 * npay)
            period, nan = P[P_PERIOD], math.nan
            NET[at] = float(channel_law.age_steps(RB, j)) * period if have_m else nan
            NET[at + 1] = float(channel_law.age_steps(RF, j)) * period if have_s else nan
            NET[at + 2], NET[at + 3] = RB[channel_law.ARRIVED], RF[channel_law.ARRIVED]
            NET[at + 4], NET[at + 5] = RF[channel_law.LOST_NOW], RB[channel_law.LOST_NOW]
            rx = (rq_s, rdq_s, rf_e, rc_e, rt_s, rq_m, rdq_m, rf_h, rc_h, rt_m)
            if halves:
                plugin_kernels.log_rx(P, P_PLUGIN, NET, at + 6, RF, RB, have_m, have_s)
            elif arch:
                sites.log(P, P_SITE_M, P_SITE_S, LS[0], LS[1], LS_SITE, NET, at + 6, have_m, rx[:4], have_s, rx[5:9])
            else:
                for i in range(2 * npay):
                    k = i if i < npay else i - npay + PAYLOAD  # the first npay of each site's payload
                    NET[at + 6 + i] = rx[k] if (have_m if i < npay else have_s) else nan
        S[S_ROWS] = row + 1
        S[S_OPEN] = 1.0 if decim else 0.0
    return True


@njit
def control_step(P, S, LS, LOG, NET, NOISE, RF, RB, EXC, sens, ctrl, qfrc, arm):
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
    if k % N == 0 and not control(P, S, LS, LOG, NET, NOISE, RF, RB, k // N):
        ctrl[0] = ctrl[1] = 0.0
        qfrc[:] = 0.0
        return
    ctrl[0], ctrl[1] = S[S_APP_M], S[S_APP_S]
    for i in range(4):
        qfrc[i] = S[S_QFRC + i]
    S[S_K] = k + 1
    set_inertia(P, S, arm, k + 1)
