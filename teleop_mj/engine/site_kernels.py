"""The compiled engine's classic-architecture sites: each site's half (pp, pf, 4ch, wave; master or slave)
with its TDPA port, dispatched by kind inside the two-site path of teleop_mj.engine.kernels.control.

No equation lives here: a half is the three functions of its kind in teleop_mj.laws.architectures
(send, port, step) and its port teleop_mj.laws.passivity.step, called in the order
teleop_mj.network.passivity.TDPA calls them (send before the step's torques; then port, the passivity
step with the other side's E_in as received, the half's step with the damping). Both engines thus run
one source; tests/test_engine_arch.py holds them equal bit for bit.

Layouts, beside kernels': a site's constants are one block of P (``SITE``: its kind, its half's
``Half``, its port's ``Port``), its state part of its LS row from offset ``x`` (``ROW``: the port's
``State``, then its half's state namedtuple); a packet is its half's payload then E_in (at most
``PAYLOAD`` floats). Every half and port starts at zeros (the classes' reset).
"""

from __future__ import annotations

import math

from teleop_mj.engine.jit import block, njit, padded, store
from teleop_mj.laws import architectures as arch
from teleop_mj.laws import passivity as tdpa

# the half kinds (teleop_mj.control.architectures: each class's KIND); 0 is the paper's sites (kernels)
KINDS = {"fm": 1.0, "pf_slave": 2.0, "pp_slave": 3.0, "four_master": 4.0, "four_slave": 5.0, "wave_master": 6.0,
         "wave_slave": 7.0}
FM, PF_SLAVE, PP_SLAVE, FOUR_MASTER, FOUR_SLAVE, WAVE_MASTER, WAVE_SLAVE = KINDS.values()
N_HALF, N_PORT, N_PS = len(arch.Half._fields), len(tdpa.Port._fields), len(tdpa.State._fields)
N_FM, N_TRACK, N_FOUR = len(arch.ForceMaster._fields), len(arch.Tracking._fields), len(arch.FourChannel._fields)
N_WAVE_M, N_WAVE_S = len(arch.WaveMaster._fields), len(arch.WaveSlave._fields)
# P's block of a site: kind, Half, Port; a row's: the port's State, then the half's state
SITE_HALF, SITE_PORT = 1, 1 + N_HALF
SITE_SIZE = SITE_PORT + N_PORT
ROW_HALF = N_PS
ROW_STATE = max(N_FM, N_TRACK, N_FOUR, N_WAVE_M, N_WAVE_S)  # a half's state, padded to the widest
ROW_SIZE = ROW_HALF + ROW_STATE
PAYLOAD = 4  # the widest packet: 4ch's (position, velocity, force) and E_in
F_C, DRIFT = arch.Tracking._fields.index("F_c"), arch.Tracking._fields.index("drift")
assert all(s._fields[0] == "F_c" for s in (arch.ForceMaster, arch.FourChannel, arch.WaveMaster, arch.WaveSlave))
PS_E_IN, PS_W = tdpa.State._fields.index("E_in"), tdpa.State._fields.index("W")
# the port's logged fields, in TDPA.LOG's order after the half's own
PS_LOG = tuple(tdpa.State._fields.index(n) for n in ("E_in", "E_out", "damping", "capped", "carried"))


def put(P, at: int, half) -> None:
    """Write a TDPA-wrapped half (teleop_mj.network.passivity.TDPA of a teleop_mj.control.architectures
    half) into its site's block of P at ``at``."""
    P[at] = KINDS[half.half.KIND]
    P[at + SITE_HALF:at + SITE_PORT] = half.half.c
    P[at + SITE_PORT:at + SITE_SIZE] = half.port.constants


@njit
def payload_size(kind):
    """Floats a site of this kind sends: its half's payload and E_in."""
    return 3 if kind == FM else (4 if kind == FOUR_MASTER or kind == FOUR_SLAVE else 2)


@njit
def received(kind):
    """Floats of the other side's payload a half of this kind reads; E_in follows them in the packet."""
    return 2 if kind == PF_SLAVE or kind == PP_SLAVE else (3 if kind == FOUR_MASTER or kind == FOUR_SLAVE else 1)


@njit
def log_size(kind):
    """Its network columns: F_c (and drift: pp, pf slaves), then E_in, E_out, damping, capped, carried."""
    return (2 if kind == PF_SLAVE or kind == PP_SLAVE else 1) + len(PS_LOG)


@njit
def net_width(kind_m, kind_s):
    """len(TwoSites.NETWORK_COLUMNS) for these two sites: 6, both payloads, both logs, E_net."""
    return 6 + payload_size(kind_m) + payload_size(kind_s) + log_size(kind_m) + log_size(kind_s) + 1


# ---- one dispatch by kind per law function; what comes back is made kind-free (every state padded to the
# row's width, a packet with E_in after the payload) so that one path serves every kind
@njit
def _sent(r, E_in):
    """<kind>_send's (payload, s) as (packet: payload, E_in, zeros to PAYLOAD floats; padded s)."""
    return padded(r[0] + (E_in,), PAYLOAD), padded(r[1], ROW_STATE)


@njit
def _ported(r):
    """<kind>_port's (p_in, p_out, F, v, s) as (p_in, p_out, F, v, padded s)."""
    return r[0], r[1], r[2], r[3], padded(r[4], ROW_STATE)


@njit
def _stepped(r):
    """<kind>_step's (tau, s) as (tau, saturated, padded s)."""
    return r[0], r[1].saturated, padded(r[1], ROW_STATE)


@njit
def _send(kind, c, row, h, q, dq, f, E_in):
    if kind == FM:
        return _sent(arch.fm_send(c, arch.ForceMaster(*block(row, h, N_FM)), q, dq, f), E_in)
    if kind == PF_SLAVE:
        return _sent(arch.pf_slave_send(c, arch.Tracking(*block(row, h, N_TRACK)), q, dq, f), E_in)
    if kind == PP_SLAVE:
        return _sent(arch.pp_slave_send(c, arch.Tracking(*block(row, h, N_TRACK)), q, dq, f), E_in)
    if kind == FOUR_MASTER or kind == FOUR_SLAVE:
        return _sent(arch.four_send(c, arch.FourChannel(*block(row, h, N_FOUR)), q, dq, f), E_in)
    if kind == WAVE_MASTER:
        return _sent(arch.wave_master_send(c, arch.WaveMaster(*block(row, h, N_WAVE_M)), q, dq, f), E_in)
    return _sent(arch.wave_slave_send(c, arch.WaveSlave(*block(row, h, N_WAVE_S)), q, dq, f), E_in)


@njit
def _port(kind, c, row, h, q, dq, f, have, rx):
    if kind == FM:
        return _ported(arch.fm_port(c, arch.ForceMaster(*block(row, h, N_FM)), q, dq, f, have, rx))
    if kind == PF_SLAVE or kind == PP_SLAVE:
        return _ported(arch.tracking_port(c, arch.Tracking(*block(row, h, N_TRACK)), q, dq, f, have, rx))
    if kind == FOUR_MASTER:
        return _ported(arch.four_master_port(c, arch.FourChannel(*block(row, h, N_FOUR)), q, dq, f, have, rx))
    if kind == FOUR_SLAVE:
        return _ported(arch.four_slave_port(c, arch.FourChannel(*block(row, h, N_FOUR)), q, dq, f, have, rx))
    if kind == WAVE_MASTER:
        return _ported(arch.wave_master_port(c, arch.WaveMaster(*block(row, h, N_WAVE_M)), q, dq, f, have, rx))
    return _ported(arch.wave_slave_port(c, arch.WaveSlave(*block(row, h, N_WAVE_S)), q, dq, f, have, rx))


@njit
def _step(kind, c, row, h, q, dq, f, have, rx, pc, dv):
    if kind == FM:
        return _stepped(arch.fm_step(c, arch.ForceMaster(*block(row, h, N_FM)), q, dq, f, have, rx, pc, dv))
    if kind == PF_SLAVE:
        return _stepped(arch.pf_slave_step(c, arch.Tracking(*block(row, h, N_TRACK)), q, dq, f, have, rx, pc, dv))
    if kind == PP_SLAVE:
        return _stepped(arch.pp_slave_step(c, arch.Tracking(*block(row, h, N_TRACK)), q, dq, f, have, rx, pc, dv))
    if kind == FOUR_MASTER or kind == FOUR_SLAVE:
        return _stepped(arch.four_step(c, arch.FourChannel(*block(row, h, N_FOUR)), q, dq, f, have, rx, pc, dv))
    if kind == WAVE_MASTER:
        return _stepped(arch.wave_master_step(c, arch.WaveMaster(*block(row, h, N_WAVE_M)), q, dq, f, have, rx, pc,
                                              dv))
    return _stepped(arch.wave_slave_step(c, arch.WaveSlave(*block(row, h, N_WAVE_S)), q, dq, f, have, rx, pc, dv))


# ---- a site: TDPA.send and TDPA.step on the half of its kind
@njit
def send(P, at, row, x, q, dq, f):
    """The site's packet (its half's payload, E_in, zeros after): TDPA.send."""
    h = x + ROW_HALF
    packet, s = _send(P[at], arch.Half(*block(P, at + SITE_HALF, N_HALF)), row, h, q, dq, f, row[x + PS_E_IN])
    store(row, h, s)
    return packet


@njit
def step(P, at, row, x, q, dq, f, have, rx):
    """The site's torque from the packet it holds (``rx``: payload then E_in; ``have`` False before the
    first; the half's law reads the payload's entries only): TDPA.step. Returns (tau, saturated); the
    half's and port's new states in the row."""
    kind, c, h = P[at], arch.Half(*block(P, at + SITE_HALF, N_HALF)), x + ROW_HALF
    p_in, p_out, F, v, s = _port(kind, c, row, h, q, dq, f, have, rx)
    store(row, h, s)
    E_there = rx[received(kind)] if have else 0.0
    drift = s[DRIFT] if kind == PF_SLAVE or kind == PP_SLAVE else 0.0
    ps = tdpa.step(tdpa.Port(*block(P, at + SITE_PORT, N_PORT)), tdpa.State(*block(row, x, N_PS)), p_in, p_out, F,
                   v, E_there, drift)
    if ps.booked > 0.0:  # only the dissipation the motor applies stays booked (tdpa.book)
        cu = arch.unlimited(c)
        ps = tdpa.book(ps, tdpa.applied(_step(kind, cu, row, h, q, dq, f, have, rx, 0.0, ps.dv_drift)[0],
                                        _step(kind, cu, row, h, q, dq, f, have, rx, ps.damping, ps.dv_drift)[0],
                                        c.tau_max))
    tau, sat, s = _step(kind, c, row, h, q, dq, f, have, rx, ps.damping, ps.dv_drift)
    store(row, h, s)
    store(row, x, ps)
    return tau, sat


@njit
def log(P, at_m, at_s, row_m, row_s, x, NET, k, have_m, rx_m, have_s, rx_s):
    """TwoSites.network_row from column k on: the payloads as received (nan before the first), each half's
    F_c (and drift), its port's E_in, E_out, damping, capped, carried, and E_net = W_m + W_s."""
    nan = math.nan
    for n, have, rx in ((payload_size(P[at_s]), have_m, rx_m), (payload_size(P[at_m]), have_s, rx_s)):
        for i in range(n):
            NET[k + i] = rx[i] if have else nan
        k += n
    for at, row in ((at_m, row_m), (at_s, row_s)):
        NET[k] = row[x + ROW_HALF + F_C]
        k += 1
        if P[at] == PF_SLAVE or P[at] == PP_SLAVE:
            NET[k] = row[x + ROW_HALF + DRIFT]
            k += 1
        for i in PS_LOG:
            NET[k] = row[x + i]
            k += 1
    NET[k] = row_m[x + PS_W] + row_s[x + PS_W]

