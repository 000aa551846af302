"""The classic bilateral architectures' halves, pp, pf, 4ch, wave: each half's equations, written once.

Coordinates. Each half works at its lever's tip with the nominal kinematics: s = l q, ds = l dq, and a
tip force F [N] (positive up) is the motor torque l F. Every half adds its own side's nominal
compensation b_n(q, dq) + g_n (teleop_mj.params.Nominal), which cancels the levers' nominal negative
stiffness and damping, and the master a local damper B_m (the true b_m is up to 10 % off the nominal
one and time-varying). Torques are clipped to tau_max (``saturated`` = 1).

Channel units. What crosses the channel is expressed at the master's scale: a slave position or velocity
times alpha, a slave force times beta (s_m = alpha s_s and f_h = -beta f_e are the transparent ideal).
So a transparent channel is lossless, and port powers and energies [J] are master-side: the slave's tip
power times alpha beta. (The slave's motor supplies the rest: 1 / (alpha beta) = 125 x at lift's
scaling.) Transparency target: Z_t = (beta / alpha) Z_e.

What each half sends (payload names) and does; the power pair for TDPA (teleop_mj.network.passivity):

* ``pf`` (position-force): master sends (s_m, ds_m); slave sends (f_e,), its force sensor. The slave
  PD-tracks s_m / alpha with K_s, D_s and feeds its measured f_e forward (k_ff); the master displays
  -beta f_e as received. Pair: effort beta f_e (slave -> master), flow ds_m (master -> slave).
* ``pp`` (position-position): master sends (s_m, ds_m); slave sends (f_c,), the force of a PD spring
  K_s, D_s between s_m / alpha and s_s, which it also applies to its own lever; the master feels
  -beta f_c. In the master's coordinates this is a PD coupling master -> alpha s_s with gains
  (beta / alpha) K_s, (beta / alpha) D_s: the force ratio f_h = -beta f_e holds statically and
  s_m - alpha s_s = alpha f_e / K_s (both checked in tests). The sent f_c is computed from the last
  master position received before this step (the packet is put together before the torque), so
  at zero delay the master's force lags one control step behind the slave's spring.
* ``4ch`` (Lawrence 1993): each side sends (position, velocity, force sensor). Forces at the tips,
  with Z_m = m_m s, Z_s = m_s s the compensated levers (tip masses m = a_n / l^2) and C_m, C_s local PD
  controllers (K_m + D_m / s, K_s + D_s / s acting on velocities):
      master F_cm = -C_m v_m - C_4 alpha v_s - C_2 beta f_e + C_6 F_h
      slave  F_cs = -C_s v_s + C_1 v_m / alpha + C_3 F_h / beta + C_5' f_e   (F_h = -f_h, the hand's push)
  with the transparent choice C_1 = Z_s + C_s, C_4 = -(Z_m + C_m), C_2 = 1 + C_6, C_3 = 1 + C_5
  (Lawrence's C_5 acts on the environment's force on the slave, -f_e, so C_5' = -C_5 = 1 - C_3 here:
  C_3 = 1 uses the hand force alone, C_3 = 0 the slave's own sensor alone). The Z terms are the remote
  tip accelerations times the local tip mass, from the received velocities by differences, low-pass
  filtered (a_filter); ``z`` scales them. Pair: each side's controller force and tip velocity (the
  4ch channel is no pure power pair: TDPA watches F_cm, v_m and beta F_cs, alpha v_s and can act at
  zero delay while the coupling stores and returns energy).
* ``wave`` (position-force over wave variables, Niemeyer and Slotine; teleop_mj.laws.wave): the
  master sends u = sqrt(2 b) ds_m - w, feels F = b ds_m - sqrt(2 b) w; the slave sends
  w = u - sqrt(2 / b) beta f_e and PD-tracks (the integral of v_sd) / alpha, v_sd = (sqrt(2 b) u -
  beta f_e) / b, feeding f_e forward. A wave half puts its outgoing wave together in ``send`` from its
  local reading and the wave received by the previous step (a zero-delay link delivers in a step only
  what was sent before computing), and keeps to that same pair for its own force or command: the wave
  loop has one control step of delay each way at zero link delay. Passive for any constant delay; the
  slave's command drifts from s_m / alpha (no drift compensation). Pair: the waves (u^2 / 2 in,
  w^2 / 2 out at the master; w^2 / 2 in, u^2 / 2 out at the slave).

Before the first packet a half takes the other side at rest (zeros). Ports: masters are of impedance
type (they receive a force); the pp, pf and wave slaves of admittance type (they receive a position
command: TDPA makes the command yield, c f, and integrates that drift); the 4ch slave of impedance type.

The law. Every half kind has three jitable functions (teleop_mj.laws) of its constants ``c`` (``Half``, one
namedtuple for every kind), its state ``s`` (a namedtuple of floats of its kind, F_c and saturated first)
and its site's reading (q, dq, f); ``rx`` is the other side's payload as received (without TDPA's E_in)
and ``have`` False before the first packet (then rx is zeros and the other side is taken at rest):

    <kind>_send(c, s, q, dq, f) -> (payload, s)
    <kind>_port(c, s, q, dq, f, have, rx) -> (p_in, p_out, F, v, s)   # the power pair TDPA watches
    <kind>_step(c, s, q, dq, f, have, rx, pc, dv_drift) -> (tau, s)   # pc: TDPA's damping of this step

The kinds: fm (pp, pf master), pf_slave, pp_slave, four_master, four_slave, wave_master, wave_slave.
teleop_mj.control.architectures wraps them as site halves for the Python engine, and
teleop_mj.control.tdpa_blocks calls them in the compiled engine (one block per kind).
"""

from __future__ import annotations

import math
from collections import namedtuple

from teleop_mj.laws import jitable
from teleop_mj.laws import passivity as tdpa
from teleop_mj.laws import wave

# one half's constants: master (1.0, else 0.0), its lever l [m], nominal compensation b_n(q, dq) + g_n
# (b_q, b_dq, g_n), tau_max, the scalings alpha, beta, the control period T, the nominal tip mass m_tip =
# a_n / l^2, and the gains (teleop_mj.params.Coupling; b: wave.b)
Half = namedtuple("Half", ("master", "l", "b_q", "b_dq", "g_n", "tau_max", "alpha", "beta", "T", "m_tip",
                           "K_s", "D_s", "K_m", "D_m", "B_m", "k_ff", "C_2", "C_3", "z", "a_filter", "b"))
# the states, F_c (the coupling force on this tip [N], logged) and saturated (its torque clipped) first
ForceMaster = namedtuple("ForceMaster", ("F_c", "saturated"))
# drift [m, channel units]: TDPA's accumulated yield of the command; x_rx, v_rx the master's position and
# velocity last received; F_sent the force sent at this step [N, channel units]
Tracking = namedtuple("Tracking", ("F_c", "saturated", "drift", "x_rx", "v_rx", "F_sent"))
# x_rx, v_rx, f_rx: the other side's payload last received; v_prev: the remote velocity [m/s, channel
# units] at the previous step; acc: its filtered difference [m/s^2]; F_cf: this step's controller force
FourChannel = namedtuple("FourChannel", ("F_c", "saturated", "x_rx", "v_rx", "f_rx", "v_prev", "acc", "F_cf"))
# w_held: the wave received by the previous step; u, F, v: this step's wave sent, force felt, tip velocity
WaveMaster = namedtuple("WaveMaster", ("F_c", "saturated", "w_held", "u", "F", "v"))
# u_held: the wave received by the previous step; w, F_s, v_sd: this step's wave sent, load, velocity
# command; x_sd [m, channel units]: the integrated command
WaveSlave = namedtuple("WaveSlave", ("F_c", "saturated", "u_held", "w", "F_s", "v_sd", "x_sd"))


def constants(side, *, l_m, l_s, alpha, beta, period, tau_max, nominal, gains, b) -> Half:
    """A half's constants on ``side`` from the nominal parameters (teleop_mj.params.Nominal), ``gains``
    (teleop_mj.params.Coupling) and the wave impedance ``b`` (wave.b)."""
    n, g = nominal, gains
    master = side == "master"
    l, a_n, bq, bdq, gn = ((l_m, n.a_mn, n.b_mn_q, n.b_mn_dq, n.g_mn) if master
                           else (l_s, n.a_sn, n.b_sn_q, n.b_sn_dq, n.g_sn))
    return Half(1.0 if master else 0.0, l, bq, bdq, gn, tau_max, alpha, beta, period, a_n / l**2,
                g.K_s, g.D_s, g.K_m, g.D_m, g.B_m, g.k_ff, g.C_2, g.C_3, g.z, g.a_filter, b)


@jitable
def unlimited(c):
    """The half's constants without the torque limit: its step's torque before the clip (TDPA books only the
    dissipation the motor applies, teleop_mj.laws.passivity.book)."""
    return Half(c.master, c.l, c.b_q, c.b_dq, c.g_n, math.inf, c.alpha, c.beta, c.T, c.m_tip, c.K_s, c.D_s, c.K_m,
                c.D_m, c.B_m, c.k_ff, c.C_2, c.C_3, c.z, c.a_filter, c.b)


def zero(state):
    """A state type's reset: every field 0 (the other side at rest, nothing received, no drift)."""
    return state(*(0.0,) * len(state._fields))


@jitable
def torque(c, q, dq, F_tip):
    """The motor torque of a tip force F_tip with the side's nominal compensation, clipped to tau_max:
    (tau, saturated)."""
    tau = c.b_q * q + c.b_dq * dq + c.g_n + c.l * F_tip
    lim = c.tau_max
    if tau > lim or tau < -lim:
        return (lim if tau > lim else -lim), 1.0
    return tau, 0.0


# ---- pp / pf master: sends (s_m, ds_m), feels -beta x the force received (f_e for pf, f_c for pp)
@jitable
def fm_send(c, s, q, dq, f):
    return (c.l * q, c.l * dq), s


@jitable
def fm_port(c, s, q, dq, f, have, rx):
    F = c.beta * rx[0] if have else 0.0
    p_in, p_out, F, v = tdpa.split(F, c.l * dq)
    return p_in, p_out, F, v, s


@jitable
def fm_step(c, s, q, dq, f, have, rx, pc, dv_drift):
    v = c.l * dq
    F = c.beta * rx[0] if have else 0.0
    F_c = -(F + pc * v)
    tau, sat = torque(c, q, dq, F_c - c.B_m * v)
    return tau, ForceMaster(F_c, sat)


# ---- pp / pf slave: PD-tracks the master's position / alpha, plus the TDPA drift; admittance port
@jitable
def pd(c, q, dq, x_ch, v_ch):
    """The slave's PD force towards the channel position and velocity x_ch, v_ch (master scale)."""
    a = c.alpha
    return c.K_s * (x_ch / a - c.l * q) + c.D_s * (v_ch / a - c.l * dq)


@jitable
def pf_slave_send(c, s, q, dq, f):
    return (f,), Tracking(s.F_c, s.saturated, s.drift, s.x_rx, s.v_rx, c.beta * f)


@jitable
def pp_slave_send(c, s, q, dq, f):
    f_c = pd(c, q, dq, s.x_rx + s.drift, s.v_rx)
    return (f_c,), Tracking(s.F_c, s.saturated, s.drift, s.x_rx, s.v_rx, c.beta * f_c)


@jitable
def tracking_port(c, s, q, dq, f, have, rx):
    p_in, p_out, F, v = tdpa.split(s.F_sent, -(rx[1] if have else 0.0))
    return p_in, p_out, F, v, s


@jitable
def tracking_step(c, s, q, dq, f, have, rx, pc, dv_drift, feedforward):
    """Either slave's torque; ``feedforward``: the pf slave's k_ff f_e (0.0 for pp)."""
    x_rx, v_rx = (rx[0], rx[1]) if have else (s.x_rx, s.v_rx)
    dv = -pc * s.F_sent + dv_drift  # TDPA's yield, and its drift compensation pulling it back
    drift = s.drift + dv * c.T
    F_c = pd(c, q, dq, x_rx + drift, v_rx + dv)
    tau, sat = torque(c, q, dq, F_c + feedforward)
    return tau, Tracking(F_c, sat, drift, x_rx, v_rx, s.F_sent)


@jitable
def pf_slave_step(c, s, q, dq, f, have, rx, pc, dv_drift):
    return tracking_step(c, s, q, dq, f, have, rx, pc, dv_drift, c.k_ff * f)


@jitable
def pp_slave_step(c, s, q, dq, f, have, rx, pc, dv_drift):
    return tracking_step(c, s, q, dq, f, have, rx, pc, dv_drift, 0.0)


pf_slave_port = pp_slave_port = tracking_port


# ---- 4ch: each side sends (position, velocity, force sensor); Lawrence's channels on the received ones
@jitable
def four_send(c, s, q, dq, f):
    return (c.l * q, c.l * dq, f), s


@jitable
def four_filter(c, s, have, rx):
    """The received payload held, and the remote tip acceleration's low-pass: (x, v, f received, v_prev, acc)."""
    x_rx, v_rx, f_rx = (rx[0], rx[1], rx[2]) if have else (s.x_rx, s.v_rx, s.f_rx)
    v = v_rx * (c.alpha if c.master != 0.0 else 1.0)  # remote velocity, channel units
    raw = (v - s.v_prev) / c.T
    acc = s.acc + c.T / (c.a_filter + c.T) * (raw - s.acc)
    return x_rx, v_rx, f_rx, v, acc


@jitable
def four_master_port(c, s, q, dq, f, have, rx):
    """The master's controller force F_cm (computed here, once a step) and its port (F_cm, v_m)."""
    x_s, v_s, f_e, v_prev, acc = four_filter(c, s, have, rx)
    a = c.alpha
    x, v = c.l * q, c.l * dq
    F_h = -f  # the hand's push, up
    F = (c.z * c.m_tip * acc + c.K_m * (a * x_s - x) + c.D_m * (a * v_s - v)
         - c.C_2 * c.beta * f_e + (c.C_2 - 1.0) * F_h)
    p_in, p_out, F_p, v_p = tdpa.split(-1.0 * F, 1.0 * c.l * dq)
    return p_in, p_out, F_p, v_p, FourChannel(s.F_c, s.saturated, x_s, v_s, f_e, v_prev, acc, F)


@jitable
def four_slave_port(c, s, q, dq, f, have, rx):
    """The slave's controller force F_cs (computed here, once a step) and its port (beta F_cs, alpha v_s)."""
    x_m, v_m, f_h, v_prev, acc = four_filter(c, s, have, rx)
    a, b = c.alpha, c.beta
    x, v = c.l * q, c.l * dq
    F = (c.z * c.m_tip * acc / a + c.K_s * (x_m / a - x) + c.D_s * (v_m / a - v)
         + c.C_3 * (-f_h) / b + (1.0 - c.C_3) * f)
    p_in, p_out, F_p, v_p = tdpa.split(-b * F, a * c.l * dq)
    return p_in, p_out, F_p, v_p, FourChannel(s.F_c, s.saturated, x_m, v_m, f_h, v_prev, acc, F)


@jitable
def four_step(c, s, q, dq, f, have, rx, pc, dv_drift):
    """Either side's torque from the controller force its ``port`` computed this step (F_cf)."""
    v = c.l * dq
    sf, sv = (1.0, 1.0) if c.master != 0.0 else (c.beta, c.alpha)
    F_c = s.F_cf - pc * sv * v / sf  # TDPA: channel force + a (channel velocity)
    tau, sat = torque(c, q, dq, F_c - (c.B_m if c.master != 0.0 else 0.0) * v)
    return tau, FourChannel(F_c, sat, s.x_rx, s.v_rx, s.f_rx, s.v_prev, s.acc, s.F_cf)


four_master_send = four_slave_send = four_send
four_master_step = four_slave_step = four_step


# ---- wave: the master sends u, feels F = b ds_m - sqrt(2 b) w (w received by the previous step)
@jitable
def wave_master_send(c, s, q, dq, f):
    v = c.l * dq
    F, u = wave.master_end(v, s.w_held, c.b)
    return (u,), WaveMaster(s.F_c, s.saturated, s.w_held, u, F, v)


@jitable
def wave_master_port(c, s, q, dq, f, have, rx):
    return 0.5 * s.u * s.u, 0.5 * s.w_held * s.w_held, s.F, s.v, s


@jitable
def wave_master_step(c, s, q, dq, f, have, rx, pc, dv_drift):
    v = c.l * dq
    F_c = -(s.F + pc * v)
    tau, sat = torque(c, q, dq, F_c - c.B_m * v)
    return tau, WaveMaster(F_c, sat, rx[0] if have else s.w_held, s.u, s.F, s.v)


# ---- wave slave: its controller force F_s (PD on the integrated command, plus k_ff f_e) is the load the
# channel moves; sends w = u - sqrt(2 / b) F_s and tracks v_sd = (sqrt(2 b) u - F_s) / b. F_s depends on
# v_sd through the PD's damping: the pair is solved in closed form (Niemeyer and Slotine's slave), which
# also terminates the channel in the PD's damping (b ~ beta D_s / alpha reflects little).
@jitable
def wave_slave_send(c, s, q, dq, f):
    a, be, b = c.alpha, c.beta, c.b
    r = math.sqrt(2.0 * b)
    e_x = s.x_sd / a - c.l * q
    rest = c.K_s * e_x + c.D_s * (r * s.u_held / (a * b) - c.l * dq) + c.k_ff * f
    F_s = be * rest / (1.0 + be * c.D_s / (a * b))
    v_sd, w = wave.slave_end(s.u_held, F_s, b)
    return (w,), WaveSlave(s.F_c, s.saturated, s.u_held, w, F_s, v_sd, s.x_sd)


@jitable
def wave_slave_port(c, s, q, dq, f, have, rx):
    return 0.5 * s.w * s.w, 0.5 * s.u_held * s.u_held, s.F_s, -s.v_sd, s


@jitable
def wave_slave_step(c, s, q, dq, f, have, rx, pc, dv_drift):
    a = c.alpha
    v_cmd = s.v_sd - pc * s.F_s
    F_c = c.K_s * (s.x_sd / a - c.l * q) + c.D_s * (v_cmd / a - c.l * dq)
    tau, sat = torque(c, q, dq, F_c + c.k_ff * f)
    return tau, WaveSlave(F_c, sat, rx[0] if have else s.u_held, s.w, s.F_s, s.v_sd, s.x_sd + v_cmd * c.T)
