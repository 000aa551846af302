"""The operator of Sect. 4.1: its desired path s_h^r and the hand's impedance, eq. (4)."""

from __future__ import annotations

import math
from collections import namedtuple

from teleop_mj.laws import jitable

# eq. (4): hand mass, impedance stiffness and damping, lambda_h - 1 (the contact itself supplies f_h)
Hand = namedtuple("Hand", ("M_h", "k_h", "b_h", "lambda_h1"))
# the paper's path (any object with these attributes, e.g. teleop_mj.params.Operator)
Path = namedtuple("Path", ("s_ref_amp", "t_turn", "cycles"))


@jitable
def path_end(path):
    """When the paper's path ends [s]: ``cycles`` cycles of 2 t_turn (up, then down); then s_h^r = 0."""
    return 2 * path.t_turn * path.cycles


@jitable
def base_path(path, t):
    """(s_h^r, ds_h^r, dds_h^r) of the paper: A (1 - e^-t) before t_turn, A (1 - e^(t - 2 t_turn))
    until 2 t_turn, repeated ``cycles`` times, then 0.

    Continuous everywhere; its slope flips sign at each turn (the blip in the errors at t = 5 s).
    """
    A, T, cycles = path.s_ref_amp, path.t_turn, path.cycles
    if cycles > 1 and t < path_end(path):
        t = math.fmod(t, 2 * T)
    if t < T:
        e = A * math.exp(-t)
        return A - e, e, -e
    if t < 2 * T:
        e = A * math.exp(t - 2 * T)
        return A - e, -e, -e
    return 0.0, 0.0, 0.0


@jitable
def muscle_force(hand, s_r, ds_r, dds_r, s_h, ds_h, f_h):
    """The muscles' force on the hand, eq. (4) less the contact's own f_h:
    M_h dds_h^r + k_h (ds_h^r - ds_h) + b_h (s_h^r - s_h) + (lambda_h - 1) f_h."""
    return hand.M_h * dds_r + hand.k_h * (ds_r - ds_h) + hand.b_h * (s_r - s_h) + hand.lambda_h1 * f_h


@jitable
def excited_path(path, t, x, dx, ddx):
    """(s_h^r, ds_h^r, dds_h^r): the paper's path plus the excitation (x, dx, ddx) of
    teleop_mj.physics.operator.Excitation (its derivatives too, so eq. (4)'s feedforward stays consistent)."""
    s, ds, dds = base_path(path, t)
    return s + x, ds + dx, dds + ddx
