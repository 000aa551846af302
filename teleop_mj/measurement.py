"""One control step's sensor readings, the value the plant senses and a controller reads.

Below both: the plant (teleop_mj.physics) makes a Measurement and the controllers (teleop_mj.control)
read one, so neither imports the other for it.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(slots=True)
class Measurement:
    """One step's sensor readings: encoders [rad, rad/s], force sensors [N], contact switches."""

    t: float = 0.0
    q_m: float = 0.0
    dq_m: float = 0.0
    q_s: float = 0.0
    dq_s: float = 0.0
    f_h: float = 0.0
    f_e: float = 0.0
    contact_h: bool = False
    contact_e: bool = False
