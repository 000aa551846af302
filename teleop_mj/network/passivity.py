"""Time-domain passivity (TDPA): passivity observers and controllers at the two ports of the channel.

Ryu, Kwon and Hannaford 2004; Artigas et al. 2011 (the energy each side puts in travels with its packets).

Port energies. At each port the power entering the channel from that site, P = F v, is split into its
input part (P > 0) and output part (P < 0); each is summed: E_in, E_out >= 0 [J]. (A site half may split
differently where its channel has a natural split: a wave port counts u^2 / 2 in and w^2 / 2 out.)
Each side sends its E_in with every packet. The channel has been passive, as seen at this port, while

    W = E_in_there (as received) - E_out_here + E_pc_here >= 0

with E_pc the energy this port's passivity controller has dissipated so far. Since the E_in received
is never newer than the true one, W_master + W_slave >= 0 implies the two-port (channel + controllers)
has generated no energy: ``W`` of both halves is what TwoSites logs as E_net.

Timing. A packet sent at step k is put together before the step's torques are computed, so it carries
E_in up to step k - 1; each side compares it with its own E_out up to step k - 1 too. On a zero-delay
link both sides thus account the same steps, and a channel that only carries a power pair
(an effort one way, a flow the other: ``pp``, ``pf``, ``wave``) shows W = 0 exactly: TDPA never acts.
A deficit found at step k is dissipated in step k (one control period late).

Controllers (only while W < 0, and only the deficit):
* impedance type (the port's site receives a force): F <- F + a v, a = -W / (T v^2) [N s/m], at most
  ``a_max`` (an explicit damper must stay stable at the control period);
* admittance type (the port's site receives a velocity or position command, e.g. a PD-tracking
  slave): v <- v + c F, c = -W / (T F^2) [m/(N s)], with |c F| at most ``dv_max`` [m/s]. The command the
  slave tracks then drifts from the master's position (no drift compensation here).
Both add exactly the dissipated energy a v^2 T (c F^2 T) to E_pc; nothing acts when v (F) is ~0.
"""

from __future__ import annotations

import math

TINY = 1e-14  # v^2 [m^2/s^2] or F^2 [N^2] below which the controller cannot dissipate (v ~ 0)


class PassivityPort:
    """Passivity observer + controller of one port (one control step per ``step``)."""

    def __init__(self, kind: str, *, period: float, a_max: float = math.inf, dv_max: float = math.inf,
                 act: bool = True):
        if kind not in ("impedance", "admittance"):
            raise ValueError(f"passivity port kind {kind!r}: must be 'impedance' or 'admittance'")
        if not period > 0 or not a_max > 0 or not dv_max > 0:
            raise ValueError(f"PassivityPort(period={period}, a_max={a_max}, dv_max={dv_max}): all must be > 0")
        self.kind, self.T, self.a_max, self.dv_max, self.act = kind, period, a_max, dv_max, act
        self.reset()

    def reset(self) -> None:
        self.E_in = self.E_out = self.E_pc = 0.0
        self.W = 0.0
        self.damping = 0.0  # a [N s/m] (impedance) or c [m/(N s)] (admittance) applied this step

    def step(self, p_in: float, p_out: float, F: float, v: float, E_in_there: float) -> float:
        """This step's port: power in and out [W] (both >= 0), its force and velocity, and the other side's
        E_in as received. Returns the damping to apply now (0 unless the channel is in deficit)."""
        T = self.T
        W = E_in_there - self.E_out + self.E_pc  # both energies up to the previous step
        pc = 0.0
        if W < 0.0 and self.act:
            if self.kind == "impedance":
                x2 = v * v
                if x2 > TINY:
                    pc = min(-W / (T * x2), self.a_max)
            else:
                x2 = F * F
                if x2 > TINY:
                    pc = min(-W / (T * x2), self.dv_max / math.sqrt(x2))
            self.E_pc += pc * x2 * T
        self.W = E_in_there - self.E_out + self.E_pc
        self.E_in += p_in * T
        self.E_out += p_out * T
        self.damping = pc
        return pc


def split(F: float, v: float) -> tuple[float, float, float, float]:
    """A port's (p_in, p_out, F, v) from its power pair: P = F v split by sign."""
    p = F * v
    return (p, 0.0, F, v) if p > 0.0 else (0.0, -p, F, v)


class TDPA:
    """A site half with a passivity observer (and, with ``act``, controller) at its channel port.

    The half must have ``PORT_KIND`` ("impedance" | "admittance"), ``port(local, remote) -> (p_in, p_out,
    F, v)`` and ``step(local, remote, pc)`` applying the damping ``pc``. The wrapper appends its E_in to
    the half's payload (name ``E_in_m`` / ``E_in_s``) and logs E_in, E_out and the damping of its side.
    """

    def __init__(self, half, *, period: float, act: bool = True, a_max: float | None = None,
                 dv_max: float | None = None):
        if not hasattr(half, "port") or not hasattr(half, "PORT_KIND"):
            raise ValueError(f"passivity.tdpa: the {type(half).__name__} half has no power port (its channel"
                             " carries no force-velocity pair); set passivity.tdpa = false for it")
        self.half, self.side = half, half.side
        x = "_m" if half.side == "master" else "_s"
        self.PAYLOAD = (*half.PAYLOAD, f"E_in{x}")
        self.LOG = (*getattr(half, "LOG", ()), f"E_in{x}", f"E_out{x}", f"damping{x}")
        a = a_max if a_max is not None else getattr(half, "A_MAX", math.inf)
        dv = dv_max if dv_max is not None else getattr(half, "DV_MAX", math.inf)
        self.port = PassivityPort(half.PORT_KIND, period=period, a_max=a, dv_max=dv, act=act)
        self.reset()

    def reset(self) -> None:
        self.half.reset()
        self.port.reset()
        self.saturated = 0.0

    @property
    def W(self) -> float:
        return self.port.W

    def __getattr__(self, name):  # u_P, u_F, ... of the half, where the loop asks for them
        if name == "half":
            raise AttributeError(name)
        return getattr(self.half, name)

    def send(self, local) -> tuple:
        return (*self.half.send(local), self.port.E_in)

    def step(self, local, remote: tuple | None) -> float:
        inner, E_there = (None, 0.0) if remote is None else (remote[:-1], remote[-1])
        p_in, p_out, F, v = self.half.port(local, inner)
        pc = self.port.step(p_in, p_out, F, v, E_there)
        tau = self.half.step(local, inner, pc)
        self.saturated = self.half.saturated
        return tau

    def log_values(self) -> tuple:
        inner = tuple(self.half.log_values()) if hasattr(self.half, "log_values") else ()
        p = self.port
        return (*inner, p.E_in, p.E_out, p.damping)
