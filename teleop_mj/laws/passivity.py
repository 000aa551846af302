"""Time-domain passivity (TDPA): the passivity observer and controller of one channel port, one step (``step``).

Ryu, Kwon and Hannaford 2004; Artigas et al. 2011 (the energy each side puts in travels with its packets).

Port energies. At each port the power entering the channel from that site, P = F v, is split into its
input part (P > 0) and output part (P < 0); each is summed: E_in, E_out >= 0 [J]. (A site half may split
differently where its channel has a natural split: a wave port counts u^2 / 2 in and w^2 / 2 out.)
Each side sends its E_in with every packet. The channel has been passive, as seen at this port, while

    W = E_in_there (as received) - E_out_here + E_pc_here >= 0

with E_pc the energy this port's passivity controller has dissipated so far. Since the E_in received
is never newer than the true one, W_master + W_slave >= 0 implies the two-port (channel + controllers)
has generated no energy: ``W`` of both halves is what TwoSites logs as E_net.

Timing (the standard observer: Hannaford and Ryu 2002; Ryu, Artigas and Preusche 2010, the delayed
two-port). A packet sent at step k is put together before the step's torques are computed, so it carries
E_in up to step k - 1. This side's own output is counted up to and including step k: the current sample's
F(k) v(k) enters W before the controller chooses its damping, which then dissipates the whole deficit in
the same step. So an uncapped controller leaves W >= 0 after every step (to rounding) wherever it can act.
On a zero-delay link the other side's E_in of step k arrives one step later than this side's output of
step k: at each rise of the output power the controller dissipates that one sample's increment (its W then
returns to >= 0 with the next packet), so TDPA acts, slightly, even on a wire.

Controllers (only while W < 0, and only the deficit):
* impedance type (the port's site receives a force): F <- F + a v, a = -W / (T v^2) [N s/m], at most
  ``a_max``;
* admittance type (the port's site receives a velocity or position command, e.g. a PD-tracking
  slave): v <- v + c F, c = -W / (T F^2) [m/(N s)], with |c F| at most ``dv_max`` [m/s]. The command the
  slave tracks then drifts from the master's position (``drift_tau`` > 0 pulls it back, below).
Both add exactly the dissipated energy a v^2 T (c F^2 T) to E_pc; nothing acts when v (F) is ~0.

Caps. The deficit is never dropped: W is a running balance, so what a capped controller could not
dissipate in one step stays in W and is dissipated in the next steps. What a cap does is let that
remainder grow while the port keeps generating energy faster than the capped controller dissipates
it; then W < 0 persists and passivity is not guaranteed. ``capped`` is 1 in each step where the
controller wanted more than its cap: the loop logs it, the metrics count it and teleop_mj.health warns.
(With W < 0 and v or F ~ 0 the controller cannot act; that deficit also waits in W.) ``a_max = inf``, ``dv_max = inf`` are uncapped.

The motor's limit (``applied``, ``book``). The damping acts through the half's motor torque, clipped to
tau_max. Before the half applies it, ``applied`` reads the half's torques before the clip with and without
the damping, tau_pc and tau_0: where tau_pc is within the limit the motor applies the damping whole (phi = 1);
else only the share phi = (clip(tau_pc) - clip(tau_0)) / (tau_pc - tau_0) of its torque gets through. ``book``
then keeps phi of the damping: the half applies phi x damping (the same torque, the clip's, wherever tau_0
is within the limit, so an admittance half's command drift takes only the yield that acted) and E_pc books
phi of the dissipation. The rest, (1 - phi) x booked, stays in W: ``carried``, the deficit the clip left
after this step, which the controller asks for again in the next steps; the loop logs it and
teleop_mj.health warns when it grows past one period's port energy.

Drift compensation (``drift_tau`` > 0, admittance ports whose half keeps a ``drift``: pp, pf). The
yields c F accumulate into an offset of the slave's command from the master's position. As in the
energy-bounded drift compensators of the TDPA literature (Chawda, Van Quang, O'Malley and Ryu 2014;
reviewed and extended by Coelho et al. 2019, "Multi-DoF Time Domain Passivity Approach based Drift
Compensation for Telemanipulation"), the port spends energy it has in surplus (W > 0) to move the
command back; here a proportional pull dv_d = -drift / drift_tau, its energy F dv_d T never more than
W (so W stays >= 0; a dv_d that dissipates is always taken). It enters E_pc as -F dv_d T.

The law: ``step(c, s, ...)`` with the port's constants ``c`` (``Port``: admittance 1.0 / impedance 0.0,
the period T, the caps, act, drift_tau) and its state ``s`` (``State``), both namedtuples of floats,
returns the new state; jitable (teleop_mj.laws), so the Python engine's classes
(teleop_mj.network.passivity) and the compiled engine's blocks (teleop_mj.control.tdpa_blocks) run
this one source.
"""

from __future__ import annotations

import math
from collections import namedtuple

from teleop_mj.laws import jitable

TINY = 1e-14  # v^2 [m^2/s^2] or F^2 [N^2] below which the controller cannot dissipate (v ~ 0)

# admittance: 1.0 for an admittance port (the site receives a command), 0.0 for impedance; act: 1.0 when the
# controller acts (else observer only); a_max [N s/m], dv_max [m/s] (inf: no cap); drift_tau [s] (0: none)
Port = namedtuple("Port", ("admittance", "T", "a_max", "dv_max", "act", "drift_tau"))
# E_in [J] summed to the previous step (what the next packet carries); E_out, E_pc [J] to this step; W [J] the
# balance after this step's controller; damping: a [N s/m] or c [m/(N s)] applied this step; capped: 1.0 when
# the cap kept it from the whole deficit; dv_drift [m/s]: this step's drift-compensating velocity; booked [J]:
# this step's dissipation in E_pc; carried [J]: the deficit the motor's clip left in W after this step
State = namedtuple("State", ("E_in", "E_out", "E_pc", "W", "damping", "capped", "dv_drift", "booked",
                             "carried"))
ZERO = State(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@jitable
def step(c, s, p_in, p_out, F, v, E_in_there, drift):
    """This step's port: power in and out [W] (both >= 0), its force and velocity, the other side's E_in as
    received, and the half's command drift [m] (used with drift_tau > 0). The new state: its ``damping`` is
    what the half applies now (0 unless the channel is in deficit), ``dv_drift`` the drift correction."""
    T = c.T
    E_pc = s.E_pc
    E_out = s.E_out + p_out * T  # the current sample counted before the controller acts
    W = E_in_there - E_out + E_pc
    pc = dv_d = booked = 0.0
    capped = False
    if W < 0.0 and c.act != 0.0:
        x2 = F * F if c.admittance != 0.0 else v * v
        if x2 > TINY:  # else the deficit waits for the port to move (it stays in W)
            want = -W / (T * x2)
            cap = c.dv_max / math.sqrt(x2) if c.admittance != 0.0 else c.a_max
            pc = cap if cap < want else want
            capped = want > cap
            booked = pc * x2 * T
            E_pc += booked
    elif c.drift_tau > 0.0 and c.act != 0.0 and drift != 0.0:
        dv_d = -drift / c.drift_tau
        work = F * dv_d * T  # energy the correction takes from the port's surplus
        if work > W:
            dv_d *= W / work
        E_pc -= F * dv_d * T
    return State(s.E_in + p_in * T, E_out, E_pc, E_in_there - E_out + E_pc, pc, 1.0 if capped else 0.0, dv_d,
                 booked, 0.0)


@jitable
def applied(tau_0, tau_pc, tau_max):
    """phi: the fraction of the damping's torque the motor applies, from the half's torques before the clip
    without (tau_0) and with (tau_pc) the damping; 1 where tau_pc is within the limit (or the damping moves no
    torque)."""
    d = tau_pc - tau_0
    if d == 0.0 or -tau_max <= tau_pc <= tau_max:
        return 1.0
    return (min(max(tau_pc, -tau_max), tau_max) - min(max(tau_0, -tau_max), tau_max)) / d


@jitable
def book(s, phi):
    """The state with the damping the motor applies, phi x damping, and only that share of this step's
    dissipation in E_pc and W; the rest carried (it stays out of E_pc: W is lower by it)."""
    if phi >= 1.0 or s.booked == 0.0:
        return s
    lost = (1.0 - phi) * s.booked
    return State(s.E_in, s.E_out, s.E_pc - lost, s.W - lost, phi * s.damping, s.capped, s.dv_drift,
                 s.booked - lost, lost)


@jitable
def split(F, v):
    """A port's (p_in, p_out, F, v) from its power pair: P = F v split by sign."""
    p = F * v
    return (p, 0.0, F, v) if p > 0.0 else (0.0, -p, F, v)


@jitable
def axes(p_in, p_out, F, v, natural):
    """One port over k axes (a multi-DOF channel, one observer per port): the axes' (p_in, p_out, F, v), as
    each axis's half gives them, made into the port's (p_in, p_out, |F|, |v|) for ``step``. Its power is the
    sum over the axes, F . v: the net power split by its sign, or with ``natural`` the axes' own splits summed
    (a wave port's u . u / 2 in, w . w / 2 out). ``step``'s damping then acts on every axis alike: an impedance
    port's F + a v dissipates a |v|^2 T, an admittance port's v + c F dissipates c |F|^2 T, what ``step`` adds
    to E_pc with x^2 = |v|^2 or |F|^2; its caps bound a and |c F|. For k = 1 this is the scalar port."""
    P_in = 0.0
    P_out = 0.0
    F2 = 0.0
    v2 = 0.0
    for a in range(len(F)):
        P_in += p_in[a]
        P_out += p_out[a]
        F2 += F[a] * F[a]
        v2 += v[a] * v[a]
    if natural == 0.0:
        P = P_in - P_out
        P_in, P_out = (P, 0.0) if P > 0.0 else (0.0, -P)
    return P_in, P_out, math.sqrt(F2), math.sqrt(v2)
