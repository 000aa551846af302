"""The classic architectures' halves with their TDPA port in the compiled form (teleop_mj.control.form): one
block per half kind (fm, pf_slave, pp_slave, four_master, four_slave, wave_master, wave_slave), compiled on
its own and called by the compiled engine through its address; the Python engine's TDPA
(teleop_mj.network.passivity) runs the same two functions, ``send`` and ``step``, on a list of the state: TDPA's
order is written here once.

No equation lives here: a half is the three functions of its kind in teleop_mj.laws.architectures (send, port,
step) and its port teleop_mj.laws.passivity.step, called in TDPA's order (teleop_mj.network.passivity.TDPA):
the packet is the half's payload and the port's E_in, put together before the step's torques; then the half's
port (the power pair), the passivity step with the other side's E_in as received, the booking of the share of
its damping the clipped motor applies (teleop_mj.laws.passivity.book), the half's step with that damping.

Constants: ``Site`` (the half's ``Half``, the port's ``Port``). State ``x``: the port's ``State``, then the
half's state of its kind. Log: the half's F_c (and drift: the pp, pf slaves), the port's E_in, E_out, damping,
capped, carried (TDPA.LOG's order), and W last (TwoSites' E_net = W_m + W_s).
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np

from teleop_mj.control.arrays import block, store
from teleop_mj.control.form import CompiledHalf
from teleop_mj.laws import architectures as arch
from teleop_mj.laws import passivity as tdpa

Site = namedtuple("Site", ("half", "port"))
N_PS = len(tdpa.State._fields)
PS_E_IN, PS_E_OUT, PS_DAMPING, PS_CAPPED, PS_CARRIED, PS_W = (
    tdpa.State._fields.index(n) for n in ("E_in", "E_out", "damping", "capped", "carried", "W"))
F_C, DRIFT = 0, arch.Tracking._fields.index("drift")
STATES = {"fm": arch.ForceMaster, "pf_slave": arch.Tracking, "pp_slave": arch.Tracking,
          "four_master": arch.FourChannel, "four_slave": arch.FourChannel, "wave_master": arch.WaveMaster,
          "wave_slave": arch.WaveSlave}
TRACKING = ("pf_slave", "pp_slave")  # the slaves whose command drifts (F_c and drift logged)


def log_plain(c, x):
    """F_c, E_in, E_out, damping, capped, carried, W."""
    return x[N_PS + F_C], x[PS_E_IN], x[PS_E_OUT], x[PS_DAMPING], x[PS_CAPPED], x[PS_CARRIED], x[PS_W]


def log_tracking(c, x):
    """F_c, drift, E_in, E_out, damping, capped, carried, W."""
    return (x[N_PS + F_C], x[N_PS + DRIFT], x[PS_E_IN], x[PS_E_OUT], x[PS_DAMPING], x[PS_CAPPED], x[PS_CARRIED],
            x[PS_W])


def functions(kind: str):
    """(send, step, log) of the half kind ``kind`` with its port, in TDPA's order."""
    STATE = STATES[kind]
    n = len(STATE._fields)
    send_law, port_law, step_law = (getattr(arch, f"{kind}_{x}") for x in ("send", "port", "step"))
    drift_at = N_PS + DRIFT if kind in TRACKING else -1

    def send(c, x, local):
        payload, s = send_law(c.half, STATE(*block(x, N_PS, n)), local.q, local.dq, local.f)
        E_in = x[PS_E_IN]
        store(x, N_PS, s)
        return payload + (E_in,)

    def step(c, x, local, remote, got):
        q, dq, f = local.q, local.dq, local.f
        p_in, p_out, F, v, s = port_law(c.half, STATE(*block(x, N_PS, n)), q, dq, f, got, remote)
        store(x, N_PS, s)
        E_there = remote[len(remote) - 1] if got else 0.0  # the other side's E_in, after its payload
        drift = x[drift_at] if drift_at >= 0 else 0.0
        ps = tdpa.step(c.port, tdpa.State(*block(x, 0, N_PS)), p_in, p_out, F, v, E_there, drift)
        if ps.booked > 0.0:  # only the dissipation the motor applies stays booked (tdpa.book)
            cu, s0 = arch.unlimited(c.half), STATE(*block(x, N_PS, n))
            ps = tdpa.book(ps, tdpa.applied(step_law(cu, s0, q, dq, f, got, remote, 0.0, ps.dv_drift)[0],
                                            step_law(cu, s0, q, dq, f, got, remote, ps.damping, ps.dv_drift)[0],
                                            c.half.tau_max))
        tau, s = step_law(c.half, STATE(*block(x, N_PS, n)), q, dq, f, got, remote, ps.damping, ps.dv_drift)
        store(x, N_PS, s)
        store(x, 0, ps)
        return tau, s.saturated

    for fn, what in ((send, "send"), (step, "step")):  # each kind's own name: its block's cache key
        fn.__name__ = fn.__qualname__ = f"tdpa_{kind}_{what}"
    return send, step, log_tracking if kind in TRACKING else log_plain


_FUNCTIONS: dict = {}


def half(t) -> CompiledHalf:
    """A TDPA-wrapped half of teleop_mj.control.architectures (teleop_mj.network.passivity.TDPA) as a
    CompiledHalf, its state at reset (zeros)."""
    kind = t.half.KIND
    if kind not in _FUNCTIONS:
        _FUNCTIONS[kind] = functions(kind)
    send, step, log = _FUNCTIONS[kind]
    x = np.zeros(N_PS + len(STATES[kind]._fields))
    return CompiledHalf(t.side, send, step, Site(t.half.c, t.port.constants), x, tuple(t.PAYLOAD),
                        name=f"tdpa_{kind}", log=log, log_names=tuple(t.LOG), energy=True)
