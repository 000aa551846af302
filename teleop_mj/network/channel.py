"""One direction of the network between the two sites, sampled at the control period.

A packet sent at control step j (time t_j) carries the sender's time stamp and a sequence number.
It is lost with probability ``loss`` (independently per packet), or arrives after the one-way delay
``delay`` plus a jitter J drawn uniformly from [0, ``jitter``]. In a sampled system a delay is a
whole number of control steps: the arrival step is j + ceil((delay + J) / T), T the control period,
so a delay of 0 is received in the same step (before the receiver computes its torque). The
receiver keeps the packet with the highest sequence number received so far and holds it until a
newer one arrives; an older packet that arrives late is dropped. A packet is sent every
``every``-th control step (``channel.rate_hz`` = control rate / every).

Randomness comes from the generator passed in (one per link, from the run's seed).
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np

_BLOCK = 4096  # packets' random draws made at a time


@dataclass(frozen=True, slots=True)
class Packet:
    seq: int  # 0, 1, 2, ... in the order sent
    t_sent: float  # the sender's time stamp [s]
    step_sent: int  # the control step it was sent at
    payload: tuple  # what the sending site put in it (floats)


class Link:
    """One direction of the channel: ``push`` what a site sends at step j, ``pull`` what the other holds at j."""

    def __init__(self, *, delay: float, jitter: float, loss: float, every: int, period: float,
                 rng: np.random.Generator | None = None):
        if delay < 0 or jitter < 0 or not 0 <= loss < 1 or every < 1 or not period > 0:
            raise ValueError(f"Link(delay={delay}, jitter={jitter}, loss={loss}, every={every}, period={period}):"
                             " need delay, jitter >= 0, 0 <= loss < 1, every >= 1, period > 0")
        if (jitter > 0 or loss > 0) and rng is None:
            raise ValueError("Link with jitter or loss needs a random generator (rng)")
        self.delay, self.jitter, self.loss, self.every, self.period = delay, jitter, loss, every, period
        self.rng = rng
        self._base = self.steps(delay)
        self.reset()

    def steps(self, delay: float) -> int:
        """A delay [s] as whole control steps, rounded up (a packet cannot arrive before it is due)."""
        n = delay / self.period
        return max(0, math.ceil(n - 1e-9 * max(1.0, n)))

    @property
    def ideal(self) -> bool:
        """No delay, jitter or loss, a packet every step: the link is a wire."""
        return self._base == 0 and self.jitter == 0 and self.loss == 0 and self.every == 1

    def reset(self) -> None:
        self._queue: list[tuple[int, int, Packet]] = []  # (arrival step, seq, packet)
        self._seq = 0
        self._draws: list[tuple[float, float]] = []
        self.held: Packet | None = None
        self.arrived = False  # a newer packet arrived at the latest pull
        self.lost_now = False  # the packet pushed at the latest push was lost
        self.sent = self.lost = self.dropped_late = 0
        self.delays: list[float] = []  # realised delay of every packet received and kept [s]

    def _draw(self) -> tuple[float, float]:
        if not self._draws:
            u = self.rng.random((_BLOCK, 2))
            self._draws = list(zip((u[:, 0] * self.jitter).tolist(), (u[:, 1] < self.loss).tolist()))[::-1]
        return self._draws.pop()

    def push(self, j: int, t: float, payload: tuple) -> None:
        """Send ``payload`` at control step j (time t) if a packet is due at j."""
        self.lost_now = False
        if j % self.every:
            return
        seq = self._seq
        self._seq += 1
        self.sent += 1
        arrival = j + self._base
        if self.rng is not None and (self.jitter > 0 or self.loss > 0):
            jitter, lost = self._draw()
            if lost:
                self.lost += 1
                self.lost_now = True
                return
            if jitter:
                arrival = j + self.steps(self.delay + jitter)
        heapq.heappush(self._queue, (arrival, seq, Packet(seq, t, j, payload)))

    def pull(self, j: int) -> Packet | None:
        """The newest packet received by step j (held from earlier steps), or None before the first."""
        q = self._queue
        self.arrived = False
        while q and q[0][0] <= j:
            _, seq, packet = heapq.heappop(q)
            if self.held is not None and seq < self.held.seq:
                self.dropped_late += 1  # overtaken by a newer packet: stale
                continue
            self.held = packet
            self.arrived = True
            self.delays.append((j - packet.step_sent) * self.period)
        return self.held

    def age(self, j: int) -> float:
        """How old the held packet is at step j [s] (nan before the first)."""
        return math.nan if self.held is None else (j - self.held.step_sent) * self.period

    def stats(self) -> dict:
        """Realised delays and losses (summary.json's `channel`)."""
        d = self.delays
        return {"sent": self.sent, "lost": self.lost, "dropped_late": self.dropped_late,
                "lost_fraction": self.lost / self.sent if self.sent else 0.0,
                "delay_mean_s": float(np.mean(d)) if d else None, "delay_max_s": float(np.max(d)) if d else None}
