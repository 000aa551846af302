"""Wave variables (Niemeyer and Slotine 1991, 2004): a power pair (F, v) as two waves.

With wave impedance b > 0 [N s/m] and, at a port, the force F the site exerts on the channel and the
velocity v at which it moves into it (power P = F v into the channel):

    u = (b v + F) / sqrt(2 b)     the wave the port sends into the channel
    w = (b v - F) / sqrt(2 b)     the wave it receives back

so that u^2 - w^2 = 2 F v: what a wave carries is power, (u^2 - w^2) / 2 = F v. A channel that only
delays the waves (u arrives at the other end T later, w likewise back) stores the energy of the waves
in transit, the integral of (u^2 + w^2) / 2 over the last T, which is never negative: the channel is
passive for any constant delay T.

The two ends solve the transform for what they do not know:

* master end (velocity in, force out): F = b v - sqrt(2 b) w, u = sqrt(2 b) v - w;
* slave end (force in, velocity out), with the slave's force F_s on the channel taken as the force
  the channel must exert to move the slave (its load): v = (sqrt(2 b) u - F_s) / b,
  w = u - sqrt(2 / b) F_s. There the power out of the channel is F_s v = (u^2 - w^2) / 2.

Pure functions of floats, jitable (teleop_mj.laws); units are the channel's (teleop_mj.laws.architectures:
master-side N, m/s). teleop_mj.network.wave checks the impedance a scenario sets.
"""

from __future__ import annotations

import math

from teleop_mj.laws import jitable


@jitable
def waves(F: float, v: float, b: float) -> tuple[float, float]:
    """(u, w) of a port's force F and velocity v."""
    r = math.sqrt(2.0 * b)
    return (b * v + F) / r, (b * v - F) / r


@jitable
def power_pair(u: float, w: float, b: float) -> tuple[float, float]:
    """(F, v) of the waves (u, w): the inverse of ``waves``."""
    r = math.sqrt(2.0 * b)
    return r * (u - w) / 2.0, r * (u + w) / (2.0 * b)


@jitable
def master_end(v: float, w: float, b: float) -> tuple[float, float]:
    """Master end: from its velocity v and the wave w received, (F, u): the force it feels, the wave it sends."""
    r = math.sqrt(2.0 * b)
    return b * v - r * w, r * v - w


@jitable
def slave_end(u: float, F_s: float, b: float) -> tuple[float, float]:
    """Slave end: from the wave u received and its load F_s, (v, w): the velocity it is commanded, the wave back."""
    r = math.sqrt(2.0 * b)
    return (r * u - F_s) / b, u - (2.0 / r) * F_s
