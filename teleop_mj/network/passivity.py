"""Time-domain passivity (TDPA) at the two ports of the channel: ``PassivityPort`` (one port) and
``TDPA`` (a site half with its port).

The observer, the controllers, the caps, ``capped`` and the drift compensation are one law,
teleop_mj.laws.passivity, whose docstring gives the theory (port energies, timing, caps, drift);
``PassivityPort`` holds its constants and state and calls it, as the compiled engine's kernels do.
"""

from __future__ import annotations

import math

from teleop_mj.control import tdpa_blocks
from teleop_mj.laws import passivity as law
from teleop_mj.laws.passivity import TINY, applied, book, split

__all__ = ["TDPA", "TINY", "PassivityPort", "split"]


class PassivityPort:
    """Passivity observer + controller of one port (one control step per ``step``); its state's fields
    (E_in, E_out, E_pc, W, damping, capped, dv_drift: teleop_mj.laws.passivity.State) read as attributes."""

    def __init__(self, kind: str, *, period: float, a_max: float = math.inf, dv_max: float = math.inf,
                 act: bool = True, drift_tau: float = 0.0):
        if kind not in ("impedance", "admittance"):
            raise ValueError(f"passivity port kind {kind!r}: must be 'impedance' or 'admittance'")
        if not period > 0 or not a_max > 0 or not dv_max > 0 or not drift_tau >= 0:
            raise ValueError(f"PassivityPort(period={period}, a_max={a_max}, dv_max={dv_max}, drift_tau={drift_tau}):"
                             " period, a_max, dv_max must be > 0, drift_tau >= 0")
        self.kind, self.T, self.a_max, self.dv_max, self.act = kind, period, a_max, dv_max, act
        self.drift_tau = drift_tau
        self.constants = law.Port(1.0 if kind == "admittance" else 0.0, float(period), float(a_max), float(dv_max),
                                  1.0 if act else 0.0, float(drift_tau))
        self.reset()

    def reset(self) -> None:
        self.state = law.ZERO

    def __getattr__(self, name):
        state = self.__dict__.get("state")
        if state is not None and name in law.State._fields:
            return getattr(state, name)
        raise AttributeError(name)

    def step(self, p_in: float, p_out: float, F: float, v: float, E_in_there: float, drift: float = 0.0) -> float:
        """This step's port (teleop_mj.laws.passivity.step); returns the damping to apply now."""
        self.state = s = law.step(self.constants, self.state, p_in, p_out, F, v, E_in_there, drift)
        return s.damping


class TDPA:
    """A site half with a passivity observer (and, with ``act``, controller) at its channel port.

    The half must have ``PORT_KIND`` ("impedance" | "admittance"), ``port(local, remote) -> (p_in, p_out,
    F, v)`` and ``step(local, remote, pc)`` applying the damping ``pc``; for drift compensation an
    admittance half also keeps ``drift`` [m, channel units] and takes ``step(local, remote, pc, dv_drift)``.
    The wrapper appends its E_in to the half's payload (name ``E_in_m`` / ``E_in_s``) and logs E_in, E_out,
    the damping, ``capped`` and carried of its side. A half with ``free_torque(local, remote, pc, dv_drift)``
    (its torque before the clip, no state change; every built-in half) has only the dissipation its motor
    applies booked (teleop_mj.laws.passivity.book); without it the damping is booked as asked.
    """

    def __init__(self, half, *, period: float, act: bool = True, a_max: float | None = None,
                 dv_max: float | None = None, drift_tau: float = 0.0):
        if not hasattr(half, "port") or not hasattr(half, "PORT_KIND"):
            raise ValueError(f"passivity.tdpa: the {type(half).__name__} half has no power port (its channel"
                             " carries no force-velocity pair); set passivity.tdpa = false for it")
        self.half, self.side = half, half.side
        x = "_m" if half.side == "master" else "_s"
        self.PAYLOAD = (*half.PAYLOAD, f"E_in{x}")
        self.LOG = (*getattr(half, "LOG", ()), f"E_in{x}", f"E_out{x}", f"damping{x}", f"capped{x}", f"carried{x}")
        a = a_max if a_max is not None else getattr(half, "A_MAX", math.inf)
        dv = dv_max if dv_max is not None else getattr(half, "DV_MAX", math.inf)
        self.drift_comp = drift_tau > 0.0 and half.PORT_KIND == "admittance"
        if drift_tau > 0.0 and not (self.drift_comp and hasattr(half, "drift")):
            raise ValueError(f"passivity.drift_tau = {drift_tau:g}: the {half.side} half {type(half).__name__} has no"
                             " admittance port with a command drift (pp and pf slaves have one); set"
                             " passivity.drift_tau = 0")
        self.port = PassivityPort(half.PORT_KIND, period=period, a_max=a, dv_max=dv, act=act,
                                  drift_tau=drift_tau if self.drift_comp else 0.0)
        # a half of teleop_mj.laws.architectures: its block's send and step (teleop_mj.control.tdpa_blocks), the
        # ones the compiled engine runs, on a list of its state (the port's, then the half's): TDPA's order once
        self._block = tdpa_blocks.functions(half.KIND)[:2] if hasattr(half, "KIND") else None
        self.reset()

    def reset(self) -> None:
        self.half.reset()
        self.port.reset()
        self.saturated = 0.0
        if self._block is not None:
            self._c = tdpa_blocks.Site(self.half.c, self.port.constants)
            self._x = [*self.port.state, *self.half.s]

    def _views(self) -> None:
        """The port's and the half's namedtuples from the block's state (what log_values, W and a test read)."""
        x, n = self._x, len(law.State._fields)
        self.port.state = law.State(*x[:n])
        self.half.s = type(self.half.s)(*x[n:])

    @property
    def W(self) -> float:
        return self.port.state.W

    def __getattr__(self, name):  # u_P, u_F, ... of the half, where the loop asks for them
        if name == "half":
            raise AttributeError(name)
        return getattr(self.half, name)

    def send(self, local) -> tuple:
        if self._block is not None:
            payload = self._block[0](self._c, self._x, local)
            self._views()
            return payload
        return (*self.half.send(local), self.port.state.E_in)

    def step(self, local, remote: tuple | None) -> float:
        if self._block is not None:
            got = remote is not None
            tau, _ = self._block[1](self._c, self._x, local, tuple(remote) if got else (), got)
            self._views()
            self.saturated = self.half.saturated
            return tau
        # a user's half: its own port and step, in the same order
        inner, E_there = (None, 0.0) if remote is None else (remote[:-1], remote[-1])
        p_in, p_out, F, v = self.half.port(local, inner)
        pc = self.port.step(p_in, p_out, F, v, E_there, self.half.drift if self.drift_comp else 0.0)
        ps = self.port.state
        if ps.booked > 0.0 and hasattr(self.half, "free_torque"):  # the motor's clip: book what it applies
            tau_0 = self.half.free_torque(local, inner, 0.0, ps.dv_drift)
            self.port.state = book(ps, applied(tau_0, self.half.free_torque(local, inner, pc, ps.dv_drift),
                                               self.half.tau_max))
            pc = self.port.state.damping  # the share the motor applies
        tau = self.half.step(local, inner, pc, ps.dv_drift) if self.drift_comp else self.half.step(local, inner, pc)
        self.saturated = self.half.saturated
        return tau

    def compiled(self):
        """This half with its port in the compiled form (teleop_mj.control.tdpa_blocks.half), at reset; None for
        a half without a law of teleop_mj.laws.architectures (a user's Python half)."""
        if not hasattr(self.half, "KIND"):
            return None
        from teleop_mj.control import tdpa_blocks

        return tdpa_blocks.half(self)

    def log_values(self) -> tuple:
        inner = tuple(self.half.log_values()) if hasattr(self.half, "log_values") else ()
        p = self.port.state
        return (*inner, p.E_in, p.E_out, p.damping, p.capped, p.carried)
