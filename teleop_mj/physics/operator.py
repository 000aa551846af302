"""Operator hand, eq. (4), and its desired path s_h^r (Sect. 4.1).

In the stable reading of MODEL_NOTES the net operator term on the hand is lambda_h f_h: the hand
yields to the force it feels. The hand's total force is therefore

    M_h dds_h = M_h dds_h^r + k_h (ds_h^r - ds_h) + b_h (s_h^r - s_h) + lambda_h f_h

of which the contact itself supplies f_h (f_h <= 0 while pressing: the master pushes the hand
down); the muscles supply the rest (teleop_mj.physics.plant applies it on the hand's slide).
"""

from __future__ import annotations

import math

from teleop_mj.params import Operator


def desired_path(op: Operator, t: float) -> tuple[float, float, float]:
    """(s_h^r, ds_h^r, dds_h^r): A (1 - e^-t) before t_turn, A (1 - e^(t - 2 t_turn)) until 2 t_turn,
    repeated ``cycles`` times, then 0.

    Continuous everywhere; its slope flips sign at each turn (the blip in the errors at t = 5 s).
    """
    A, T = op.s_ref_amp, op.t_turn
    if op.cycles > 1 and t < 2 * T * op.cycles:
        t = math.fmod(t, 2 * T)
    if t < T:
        e = A * math.exp(-t)
        return A - e, e, -e
    if t < 2 * T:
        e = A * math.exp(t - 2 * T)
        return A - e, -e, -e
    return 0.0, 0.0, 0.0
