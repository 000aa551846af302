"""The rig around the plant's equations: its sensors' noise, the computation delay before its motors,
and the range its signals must stay within (a state outside it has diverged).

Both engines call these (the Python loop through teleop_mj.engine.step and teleop_mj.engine.loop, the
compiled kernels directly); the bounds are module constants, which numba freezes into the kernels
(teleop_mj.engine.jitcache keys the cache on this file, so an edited bound compiles afresh).
"""

from __future__ import annotations

from teleop_mj.laws import jitable

# the rig's range [lo, hi], bounds included; teleop_mj.physics.plant.RANGE adds each one's unit and meaning
Q_M_LO, Q_M_HI = -1.5, 1.5  # rad
Q_S_LO, Q_S_HI = -1.5, 1.5  # rad
S_H_LO, S_H_HI = -1.0, 1.0  # m
S_E_LO, S_E_HI = -0.05, 2.0  # m
DQ_M_LO, DQ_M_HI = -1e3, 1e3  # rad/s
DQ_S_LO, DQ_S_HI = -1e3, 1e3  # rad/s
F_H_LO, F_H_HI = -1e6, 0.0  # N (the hand can only press)
F_E_LO, F_E_HI = 0.0, 1e6  # N (the body can only be pushed)
TAU_M_LO, TAU_M_HI = -1e6, 1e6  # N m
TAU_S_LO, TAU_S_HI = -1e6, 1e6  # N m
BOUNDS = {"q_m": (Q_M_LO, Q_M_HI), "q_s": (Q_S_LO, Q_S_HI), "s_h": (S_H_LO, S_H_HI), "s_e": (S_E_LO, S_E_HI),
          "dq_m": (DQ_M_LO, DQ_M_HI), "dq_s": (DQ_S_LO, DQ_S_HI), "f_h": (F_H_LO, F_H_HI), "f_e": (F_E_LO, F_E_HI),
          "tau_m": (TAU_M_LO, TAU_M_HI), "tau_s": (TAU_S_LO, TAU_S_HI)}  # in_range's order


@jitable
def in_range(q_m, q_s, s_h, s_e, dq_m, dq_s, f_h, f_e, tau_m, tau_s):
    """Every signal within the rig's range, bounds included. NaN fails every comparison: out of range too."""
    return (Q_M_LO <= q_m <= Q_M_HI and Q_S_LO <= q_s <= Q_S_HI and S_H_LO <= s_h <= S_H_HI
            and S_E_LO <= s_e <= S_E_HI and DQ_M_LO <= dq_m <= DQ_M_HI and DQ_S_LO <= dq_s <= DQ_S_HI
            and F_H_LO <= f_h <= F_H_HI and F_E_LO <= f_e <= F_E_HI
            and TAU_M_LO <= tau_m <= TAU_M_HI and TAU_S_LO <= tau_s <= TAU_S_HI)


@jitable
def measured(q_m, dq_m, q_s, dq_s, f_h, f_e, w, at):
    """What the sensors read: the true q_m, dq_m, q_s, dq_s, f_h, f_e plus the noise draws w[at:at + 6]."""
    return (q_m + w[at], dq_m + w[at + 1], q_s + w[at + 2], dq_s + w[at + 3], f_h + w[at + 4], f_e + w[at + 5])


@jitable
def compute_delay(ring, at, D, j, tau_m, tau_s):
    """sim.compute_delay: the torques computed at control step j reach the motors at step j + D (0 until the
    first arrives). ``ring[at:at + 2 D]`` holds the pairs computed at steps j - D .. j - 1 (pair j % D is
    step j - D's, then j's). Returns the torques the motors apply at step j."""
    if D == 0:
        return tau_m, tau_s
    i = at + 2 * (j % D)
    a_m, a_s = ring[i], ring[i + 1]
    ring[i], ring[i + 1] = tau_m, tau_s
    return a_m, a_s
