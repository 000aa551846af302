"""A passivity layer at the teleoperator's physical ports: the energy observer and controller of one site (one
step: ``observe``, then ``control``). docs/passivity_layer.md derives it.

Ryu, Kwon and Hannaford 2004 (passivity observer and controller in the time domain); Artigas et al. 2011 and
Ryu, Artigas and Preusche 2010 (the delayed two-port split into one observer per port, each side's input
energy travelling with its packets).

The two-port is the whole teleoperator (levers, motors, controller halves, channel) between the hand and the
body. The power into it, in master-scaled watts (the ideal teleoperator has P_h = alpha beta P_e):

    master port: p = -f_h ds_m_tip            (the hand's power P_h; f_h <= 0 pressing up)
    slave port:  p = -alpha beta f_e ds_s_tip (minus the scaled power the slave tip gives the body)

so E_2port = sum of p T over both ports. Each port splits its p into input (p > 0) and output (p < 0) and sums
them, E_in, E_out >= 0, counting the current sample first (``observe``, before the packet is sent). Each site
sends its E_in; the port has been passive while

    W = E_in_there (as received) - E_out_here >= 0,

and W_m, W_s >= 0 give E_2port >= W_m + W_s >= 0, since a received E_in is never newer than the true one.

W has no E_pc term (unlike TDPA's channel port, teleop_mj.laws.passivity): the ports here are physical, so the
controller's dissipation shows in the measured E_out itself. W grows only by the other side's input, so a
deficit stays until it arrives: the controller acts while W < 0 in each sample where the port gives energy
out (p < 0), as a motor damping tau_pc = -b dq with

    b = -W / (scale T dq^2)    [N m s/rad] (the deficit dissipated in one period at this velocity),

capped so the motor can apply it: b <= b_max (``b_max``: a fraction of the lever's a_n / T; a larger explicit
damper flips the lever's velocity each period) and |tau_law + tau_pc| <= tau_max. E_pc books the dissipation
applied (scale b dq^2 T); ``capped`` marks a step where the cap kept b below the deficit's.

The velocity at the port is the tip's: ds = l cos(q) dq on the lever's arc (``sine`` = 1), l dq on the
paper's kinematics.
"""

from __future__ import annotations

import math
from collections import namedtuple

from teleop_mj.laws import jitable

TINY = 1e-14  # dq^2 [rad^2/s^2] below which the damper cannot dissipate

# T [s] the control period; l [m] the lever; scale: 1 at the master, alpha beta at the slave; sine: 1.0 when the
# tip moves on the lever's arc; b_max [N m s/rad] (inf: no cap); tau_max [N m]; act: 1.0 when the controller acts
Port = namedtuple("Port", ("T", "l", "scale", "sine", "b_max", "tau_max", "act"))
# E_in, E_out [J, master scale] up to this sample; p [W] this sample's power; E_pc [J] the dissipation applied;
# W [J] this step's balance; damping b [N m s/rad] applied; capped 1.0 when a cap kept b below the deficit's
State = namedtuple("State", ("E_in", "E_out", "p", "E_pc", "W", "damping", "capped"))
ZERO = State(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@jitable
def power(c, q, dq, f):
    """The power into the two-port at this port [W, master scale] from the site's reading (q, dq, its force)."""
    ds = c.l * math.cos(q) * dq if c.sine != 0.0 else c.l * dq
    return -c.scale * f * ds


@jitable
def observe(c, s, q, dq, f):
    """The observer: this sample's power counted into E_in or E_out, before the packet carries E_in."""
    p = power(c, q, dq, f)
    E_in = s.E_in + p * c.T if p > 0.0 else s.E_in
    E_out = s.E_out - p * c.T if p < 0.0 else s.E_out
    return State(E_in, E_out, p, s.E_pc, s.W, s.damping, s.capped)


@jitable
def control(c, s, E_in_there, dq, tau):
    """The controller, after ``observe``: (tau_pc, new state). E_in_there: the other port's E_in as received;
    dq, tau: this lever's velocity and the law's torque this step."""
    W = E_in_there - s.E_out
    b = 0.0
    capped = 0.0
    E_pc = s.E_pc
    dq2 = dq * dq
    if c.act != 0.0 and W < 0.0 and s.p < 0.0 and dq2 > TINY:
        want = -W / (c.scale * c.T * dq2)
        room = (c.tau_max + tau if dq > 0.0 else c.tau_max - tau) / abs(dq)  # the motor's headroom against dq
        cap = c.b_max if c.b_max < room else room
        if cap < 0.0:
            cap = 0.0
        b = cap if cap < want else want
        capped = 1.0 if want > cap else 0.0
        E_pc += c.scale * b * dq2 * c.T
    return -b * dq, State(s.E_in, s.E_out, s.p, E_pc, W, b, capped)
