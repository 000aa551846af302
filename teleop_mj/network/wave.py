"""Wave variables (Niemeyer and Slotine) for a scenario: the impedance check; the transforms themselves
are laws (teleop_mj.laws.wave, which documents them) and are re-exported here."""

from __future__ import annotations

import math

from teleop_mj.laws.wave import master_end, power_pair, slave_end, waves

__all__ = ["check_impedance", "master_end", "power_pair", "slave_end", "waves"]


def check_impedance(b: float) -> float:
    if not (isinstance(b, (int, float)) and math.isfinite(b) and b > 0):
        raise ValueError(f"wave impedance b = {b!r}: must be a finite number > 0 [N s/m] (set wave.b > 0)")
    return float(b)
