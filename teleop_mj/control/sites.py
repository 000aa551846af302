"""Two sites: a bilateral controller as a master half and a slave half joined by a channel.

Each half reads its own site's sensors now (a ``LocalReading``) and the other site's only as last
received through the channel. Per control step j, ``TwoSites.step``:

1. each half puts its packet's payload together from its local reading (``send``);
2. the links carry them (``teleop_mj.network.channel.Link``: delay, jitter, loss, rate);
3. each half computes its own motor torque from its local reading and the newest payload it holds
   (``step``; ``None`` before the first packet arrives).

Sending before computing makes a zero-delay link a wire: both halves see the other's reading of the
same step, so a split controller reproduces the centralised one exactly.

A site half is any object with

    side: "master" | "slave"
    PAYLOAD: tuple[str, ...]                              # names of the payload entries it sends
    reset() -> None
    send(local: LocalReading) -> tuple[float, ...]        # len(PAYLOAD) floats
    step(local: LocalReading, remote: tuple | None) -> float   # its motor torque [N m], within limits
    saturated: float                                      # 1.0 when its torque was clipped this step

and optionally ``LOG`` (names) with ``log_values()`` (floats) for signals of its own, and ``W`` [J],
the energy balance its passivity observer sees at its port (``teleop_mj.network.passivity``).
``TwoSites`` is itself a controller of teleop_mj.control.controller's kind: the loop needs nothing else.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from teleop_mj.control import tsm_blocks
from teleop_mj.control.controller import BilateralTSM
from teleop_mj.control.diagram import network_columns
from teleop_mj.control.form import pair
from teleop_mj.control.tsm_blocks import applied_correction, site_saturated
from teleop_mj.measurement import Measurement


@dataclass(slots=True)
class LocalReading:
    """One site's own sensors at a control step: its lever's encoder [rad, rad/s], its force sensor [N]
    (f_h at the master, f_e at the slave, the paper's signs), its contact switch."""

    t: float = 0.0
    q: float = 0.0
    dq: float = 0.0
    f: float = 0.0
    contact: bool = False


class TwoSites:
    """Master half + forward link (master -> slave) + slave half + backward link (slave -> master)."""

    def __init__(self, master, slave, *, forward, backward, name: str):
        if getattr(master, "side", None) != "master" or getattr(slave, "side", None) != "slave":
            raise ValueError(f"{name}: TwoSites needs a master half and a slave half (side = 'master', 'slave')")
        self.master, self.slave, self.forward, self.backward, self.name = master, slave, forward, backward, name
        if hasattr(master, "remote_zeros") and hasattr(slave, "remote_zeros"):  # two CompiledHalf: joined
            pair(master, slave)
        self.local_m, self.local_s = LocalReading(), LocalReading()
        self.NETWORK_COLUMNS = network_columns(master, slave)  # the layout the diagram gives both engines
        self.reset()

    def reset(self) -> None:
        for x in (self.master, self.slave, self.forward, self.backward):
            x.reset()
        self.j = 0
        self.rx_m = self.rx_s = None
        self.u_P = self.u_F = self.d_P_hat = self.d_F_hat = self.saturated = 0.0

    def step(self, m: Measurement) -> tuple[float, float]:
        j, lm, ls = self.j, self.local_m, self.local_s
        lm.t, lm.q, lm.dq, lm.f, lm.contact = m.t, m.q_m, m.dq_m, m.f_h, m.contact_h
        ls.t, ls.q, ls.dq, ls.f, ls.contact = m.t, m.q_s, m.dq_s, m.f_e, m.contact_e
        self.forward.push(j, m.t, self.master.send(lm))
        self.backward.push(j, m.t, self.slave.send(ls))
        at_m, at_s = self.backward.pull(j), self.forward.pull(j)
        self.rx_m = None if at_m is None else at_m.payload
        self.rx_s = None if at_s is None else at_s.payload
        tau_m = self.master.step(lm, self.rx_m)
        tau_s = self.slave.step(ls, self.rx_s)
        # the loop's logged controller state: the master half's, where it has one
        for name in ("u_P", "u_F", "d_P_hat", "d_F_hat"):
            setattr(self, name, getattr(self.master, name, 0.0))
        self.saturated = 1.0 if (self.master.saturated or self.slave.saturated) else 0.0
        self.j = j + 1
        return tau_m, tau_s

    def network_row(self) -> tuple:
        """This step's values of NETWORK_COLUMNS (remote payloads as received: nan before the first)."""
        j = self.j - 1
        f, b = self.forward, self.backward
        rx_m = self.rx_m if self.rx_m is not None else (math.nan,) * len(self.slave.PAYLOAD)
        rx_s = self.rx_s if self.rx_s is not None else (math.nan,) * len(self.master.PAYLOAD)
        row = (b.age(j), f.age(j), float(b.arrived), float(f.arrived), float(f.lost_now), float(b.lost_now),
               *rx_m, *rx_s)
        logged = [_logged(h) for h in (self.master, self.slave)]
        for values, _ in logged:
            row += values
        if logged[0][1] is not None and logged[1][1] is not None:
            row += (logged[0][1] + logged[1][1],)
        return row

    def channel_stats(self) -> dict:
        return {"forward": self.forward.stats(), "backward": self.backward.stats()}

    def links(self) -> tuple:
        """(forward, backward): the channel's two links (teleop_mj.network.channel.Link)."""
        return self.forward, self.backward

    def compiled(self):
        """(master, slave) in the compiled form (teleop_mj.control.form.CompiledHalf), or None when a half has
        none (a user's Python half)."""
        halves = [getattr(h, "compiled", lambda: None)() for h in (self.master, self.slave)]
        if None in halves:
            return None
        return pair(*halves)


def _logged(half) -> tuple:
    """(a half's own network columns' values, its energy balance W or None): a CompiledHalf's log(c, x) (W last
    with energy), a Python half's log_values() and W."""
    log = getattr(half, "log_fn", None)
    if log is not None:
        values = tuple(float(v) for v in log(half.constants, half.state))
        n = len(half.log_names)
        return values[:n], (values[n] if half.energy else None)
    values = tuple(half.log_values()) if hasattr(half, "log_values") else ()
    return values, (half.W if hasattr(half, "W") else None)


class PaperSite:
    """One site's half of the paper's controller (``endob``, ``ndob``, ``baseline``).

    Each site runs the whole law (errors e_P, e_F, both observers, u_P, u_F of eqs. (19)-(28)) on its
    local reading now and the remote one as received, then applies its own row of the torque map (14).
    Each site sends (q, dq, f, contact) of its lever. Before the first packet it assumes the other site
    at rest (0, 0, 0, no contact).
    """

    def __init__(self, side: str, law: BilateralTSM):
        if side not in ("master", "slave"):
            raise ValueError(f"PaperSite side {side!r}: must be 'master' or 'slave'")
        self.side, self.law = side, law
        self.PAYLOAD = ("q_m", "dq_m", "f_h", "contact_h") if side == "master" else ("q_s", "dq_s", "f_e", "contact_e")
        self._m = Measurement()
        self.reset()

    def reset(self) -> None:
        self.law.reset()
        self.u_P = self.u_F = self.d_P_hat = self.d_F_hat = self.saturated = 0.0

    def send(self, local: LocalReading) -> tuple:
        return (local.q, local.dq, local.f, 1.0 if local.contact else 0.0)

    def step(self, local: LocalReading, remote: tuple | None) -> float:
        q, dq, f, contact = remote[:4] if remote is not None else (0.0, 0.0, 0.0, 0.0)
        m = self._m
        m.t = local.t
        if self.side == "master":
            m.q_m, m.dq_m, m.f_h, m.contact_h = local.q, local.dq, local.f, local.contact
            m.q_s, m.dq_s, m.f_e, m.contact_e = q, dq, f, contact > 0.5
        else:
            m.q_s, m.dq_s, m.f_e, m.contact_e = local.q, local.dq, local.f, local.contact
            m.q_m, m.dq_m, m.f_h, m.contact_h = q, dq, f, contact > 0.5
        law = self.law
        tau_m, tau_s = law.step(m)
        self.u_P, self.u_F, self.d_P_hat, self.d_F_hat = law.u_P, law.u_F, law.d_P_hat, law.d_F_hat
        tau = tau_m if self.side == "master" else tau_s
        # saturated: this site's applied torque was clipped (not the other row, which it never applies)
        self.saturated = 1.0 if law.saturated and site_saturated(law.saturated, tau, law.tau_max) else 0.0
        return tau

    def compiled(self):
        """This half in the compiled form (teleop_mj.control.tsm_blocks.half), at reset."""
        return tsm_blocks.half(self, applied=False)


# the causal splits: controller name -> the paper's method it splits (baseline has no observer: its split is
# already causal, so it has no variant)
SPLITS = {
    "endob-applied": ("endob", "endob split across the sites, each site's observers fed the torques both sites"
                               " really applied (the other's as received)"),
    "ndob-applied": ("ndob", "ndob split likewise (AppliedSite)"),
}


class AppliedSite(PaperSite):
    """A PaperSite whose observers see only inputs real at its site (``endob-applied``, ``ndob-applied``).

    Each site also sends the torque it applied at its previous control step (it sends before it computes:
    a wire needs the other's reading of the same step). The observers' update of step i (eq. 20) waits for
    step i + 1: then the site holds the other site's applied torque of the step whose reading it paired
    with at step i, and feeds the virtual input of its own applied torque and that one (the law's own
    inputs, corrected by the other's applied torque less this site's idea of it: teleop_mj.laws.tsm.observe).
    The pairing is exact when a packet arrives every step over a constant delay; under loss, jitter or a
    lower packet rate the site uses the newest torque it holds. Before the first packet the other site is
    at rest with no torque.
    """

    def __init__(self, side: str, law: BilateralTSM):
        if not law.defer:
            raise ValueError("AppliedSite needs a law whose observers' update is deferred (make_controller(defer=True))")
        super().__init__(side, law)
        self.PAYLOAD = (*self.PAYLOAD, "tau_m" if side == "master" else "tau_s")

    def reset(self) -> None:
        super().reset()
        self.tau = 0.0
        self.stepped = False

    def send(self, local: LocalReading) -> tuple:
        return (local.q, local.dq, local.f, 1.0 if local.contact else 0.0, self.tau)

    def step(self, local: LocalReading, remote: tuple | None) -> float:
        law = self.law
        if self.stepped:
            law.observe(*applied_correction(self.side == "master", remote[4] if remote is not None else 0.0,
                                            law.tau_m, law.tau_s))
        self.tau = tau = PaperSite.step(self, local, remote)
        self.stepped = True
        return tau

    def compiled(self):
        return tsm_blocks.half(self, applied=True)
