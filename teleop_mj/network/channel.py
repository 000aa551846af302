"""One direction of the network between the two sites, sampled at the control period.

A packet sent at control step j (time t_j) carries the sender's time stamp and a sequence number.
It is lost with probability ``loss`` (independently per packet), or arrives after the one-way delay
``delay`` plus a jitter J drawn uniformly from [0, ``jitter``]. In a sampled system a delay is a
whole number of control steps: the arrival step is j + ceil((delay + J) / T), T the control period,
so a delay of 0 is received in the same step (before the receiver computes its torque). The
receiver keeps the packet with the highest sequence number received so far and holds it until a
newer one arrives; an older packet that arrives late is dropped. A packet is sent every
``every``-th control step (``channel.rate_hz`` = control rate / every).

The receive law (which packet arrives when, newest wins, the counts) is teleop_mj.laws.channel, on
the link's float state ``Link.state``; the compiled engine runs the same law on the same buffer.
Here are the random draws: each packet's jitter J [s], or its loss, from the generator passed in
(one per link, from the run's seed), ``BLOCK`` packets at a time (``fill``), and the payload objects
the Python engine's site halves send (kept here, so a plugin may send any floats).
"""

from __future__ import annotations

import math
from array import array
from dataclasses import dataclass

import numpy as np

from teleop_mj.laws import channel as law
from teleop_mj.network import trace

BLOCK = law.BLOCK  # packets' random draws made at a time


@dataclass(frozen=True, slots=True)
class Packet:
    seq: int  # 0, 1, 2, ... in the order sent
    t_sent: float  # the sender's time stamp [s]
    step_sent: int  # the control step it was sent at
    payload: tuple  # what the sending site put in it (floats)


class Link:
    """One direction of the channel: ``push`` what a site sends at step j, ``pull`` what the other holds at j
    (push, then pull, at every control step j = 0, 1, 2, ...)."""

    def __init__(self, *, delay: float, jitter: float, loss: float, every: int, period: float,
                 rng: np.random.Generator | None = None, trace: np.ndarray | None = None):
        if delay < 0 or jitter < 0 or not 0 <= loss < 1 or every < 1 or not period > 0:
            raise ValueError(f"Link(delay={delay}, jitter={jitter}, loss={loss}, every={every}, period={period}):"
                             " need delay, jitter >= 0, 0 <= loss < 1, every >= 1, period > 0")
        if (jitter > 0 or loss > 0) and rng is None:
            raise ValueError("Link with jitter or loss needs a random generator (rng)")
        if trace is not None:  # a live session's lags (teleop_mj.network.trace): J = lag T, SPAN the largest lag
            if delay or jitter or loss:
                raise ValueError("Link with a trace: its packets' delays and losses are the trace's (delay, jitter,"
                                 " loss must be 0)")
            trace = np.asarray(trace, dtype=np.int64)
            jitter = float(max(0, int(trace.max(initial=0)))) * period
        self.delay, self.jitter, self.loss, self.every, self.period = delay, jitter, loss, every, period
        self.rng, self.trace = rng, trace
        self.reset()

    def steps(self, delay: float) -> int:
        """A delay [s] as whole control steps, rounded up (a packet cannot arrive before it is due)."""
        return law.steps(delay, self.period)

    @property
    def ideal(self) -> bool:
        """No delay, jitter or loss, a packet every step: the link is a wire."""
        return self.steps(self.delay) == 0 and self.jitter == 0 and self.loss == 0 and self.every == 1

    @property
    def random(self) -> bool:
        """Each packet's lag is drawn (jitter or loss); else every packet arrives after ``steps(delay)``."""
        return self.trace is not None or (self.rng is not None and (self.jitter > 0 or self.loss > 0))

    def reset(self, floats: int = law.PAYLOAD_MAX) -> None:
        """No packet sent or held. ``floats``: payload floats the state itself carries (the compiled engine's
        site halves send into it; at most teleop_mj.laws.channel.PAYLOAD_MAX, the default, so that either engine
        runs a link as built); the Python engine's payloads stay Python objects here."""
        if not 0 <= floats <= law.PAYLOAD_MAX:
            raise ValueError(f"Link.reset(floats={floats}): a packet carries at most {law.PAYLOAD_MAX} floats")
        args = (self.delay, self.jitter, self.period)
        self.state = array("d", bytes(8 * law.size(*args, floats, self.random)))
        law.init(self.state, *args, self.every, floats, self.random)
        self._ring: list[Packet | None] = [None] * (self.steps(self.delay + self.jitter) + 1)
        self._drawn = 0  # packets whose draws were made
        self._random = self.random
        self.held: Packet | None = None

    def fill(self, seq: int) -> None:
        """Draw for every packet up to seq (whole blocks, in order; a no-op on a link without draws). Each
        block of BLOCK packets takes rng.random((BLOCK, 2)): the jitter's fraction of ``jitter``, the loss number."""
        while self._random and self._drawn <= seq:
            at = law.draw_at(self.state, self._drawn)
            draws = np.frombuffer(self.state, dtype=np.float64)[at:at + BLOCK]
            if self.trace is not None:  # the trace's lags as J = lag T (past its end: lost)
                lags = np.full(BLOCK, -1, dtype=np.int64)
                part = self.trace[self._drawn:self._drawn + BLOCK]
                lags[:len(part)] = part
                draws[:] = np.where(lags >= 0, lags * self.period, law.LOST)
            else:
                u = self.rng.random((BLOCK, 2))
                draws[:] = u[:, 0] * self.jitter
                draws[u[:, 1] < self.loss] = law.LOST
            self._drawn += BLOCK

    def push(self, j: int, t: float, payload: tuple) -> None:
        """Send ``payload`` at control step j (time t) if a packet is due at j."""
        L = self.state
        seq = int(L[law.SEQ])
        if self._random and seq >= self._drawn:
            self.fill(seq)
        law.push(L, j, ())
        if L[law.SEQ] != seq and not L[law.LOST_NOW]:
            self._ring[j % len(self._ring)] = Packet(seq, t, j, payload)

    def pull(self, j: int) -> Packet | None:
        """The newest packet received by step j (held from earlier steps), or None before the first."""
        if law.pull(self.state, j):
            self.held = self._ring[law.held_step(self.state) % len(self._ring)]
        return self.held

    def age(self, j: int) -> float:
        """How old the held packet is at step j [s] (nan before the first)."""
        n = law.age_steps(self.state, j)
        return math.nan if n < 0 else n * self.period

    # the counts, from the state (the same numbers whichever engine ran the link)
    arrived = property(lambda self: self.state[law.ARRIVED] != 0.0, doc="a newer packet arrived at the latest pull")
    lost_now = property(lambda self: self.state[law.LOST_NOW] != 0.0, doc="the packet of the latest push was lost")
    sent = property(lambda self: int(self.state[law.SEQ]), doc="packets sent")
    lost = property(lambda self: int(self.state[law.LOST_N]), doc="packets lost")
    dropped_late = property(lambda self: int(self.state[law.DROPPED]), doc="packets dropped, overtaken by a newer one")

    def lags(self) -> list[int]:
        """The realised delay of every packet received and kept, in whole control steps, smallest first."""
        L = self.state
        return [lag for lag in range(int(L[law.SPAN]) + 1) for _ in range(int(L[law.HIST + lag]))]

    @property
    def delays(self) -> list[float]:
        """The realised delay of every packet received and kept [s], smallest first."""
        return [lag * self.period for lag in self.lags()]

    def stats(self) -> dict:
        """Realised delays and losses (summary.json's `channel`), from whole step counts: the mean delay is
        (sum of the kept packets' lags) T / (their number), the same bits whichever engine ran the link."""
        L = self.state
        hist = [int(L[law.HIST + lag]) for lag in range(int(L[law.SPAN]) + 1)]
        kept = sum(hist)
        return {"sent": self.sent, "lost": self.lost, "dropped_late": self.dropped_late,
                "lost_fraction": self.lost / self.sent if self.sent else 0.0,
                "delay_mean_s": sum(lag * n for lag, n in enumerate(hist)) * self.period / kept if kept else None,
                "delay_max_s": max(lag for lag, n in enumerate(hist) if n) * self.period if kept else None}


def links(scenario, *, period: float, seed: int) -> tuple[Link, Link]:
    """(forward master -> slave, backward slave -> master) links of the scenario's channel, at the control
    period ``period`` [s].

    Each link draws from its own stream of the run's seed, so the sensor noise (seeded by ``seed``
    alone) is the same with or without a channel.
    """
    ch = scenario.channel
    every = packet_every(scenario)
    if ch.trace:  # a live session's delays and losses, packet by packet (teleop_mj.network.trace)
        sim = scenario.sim
        n_control = -(-int(round(sim.duration / sim.dt)) // sim.steps_per_control)  # ceil: the last may be short
        tr = trace.for_run(ch.trace, period=period, every=every, packets=-(-n_control // every))
        return (Link(delay=0.0, jitter=0.0, loss=0.0, every=every, period=period, trace=tr.forward),
                Link(delay=0.0, jitter=0.0, loss=0.0, every=every, period=period, trace=tr.backward))
    return (Link(delay=ch.delay, jitter=ch.jitter, loss=ch.loss, every=every, period=period,
                 rng=np.random.default_rng([seed, 1])),
            Link(delay=ch.back, jitter=ch.jitter, loss=ch.loss, every=every, period=period,
                 rng=np.random.default_rng([seed, 2])))


def packet_every(scenario) -> int:
    """Control steps between packets: control rate / channel.rate_hz (1 when rate_hz is 0)."""
    rate = scenario.channel.rate_hz
    if rate == 0:
        return 1
    return int(round(1.0 / (rate * scenario.sim.dt * scenario.sim.steps_per_control)))
