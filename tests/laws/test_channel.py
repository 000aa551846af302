"""The channel's receive law (teleop_mj.laws.channel) against the slow, obvious queue it replaced.

``QueueLink`` is the heapq link the project had before the law was written once for both engines: a
priority queue of (arrival step, seq, packet), newest seq wins, older arrivals dropped. It draws from
the generator exactly as teleop_mj.network.channel.Link does, so on random schedules (delays, jitter,
loss, packet rates, periods) the two must hold the same packet at every step and count the same.
"""

import heapq
import math

import numpy as np
import pytest

from teleop_mj.laws import channel as law
from teleop_mj.network.channel import Link


class QueueLink:
    """The reference: every packet in a heap until it arrives (no ring, no bounds, no histogram)."""

    def __init__(self, *, delay, jitter, loss, every, period, rng):
        self.delay, self.jitter, self.loss, self.every, self.period, self.rng = delay, jitter, loss, every, period, rng
        self.queue, self.draws, self.seq = [], [], 0
        self.held = None  # (seq, step sent, payload)
        self.arrived = self.lost_now = False
        self.sent = self.lost = self.dropped_late = 0
        self.delays = []

    def steps(self, delay):
        n = delay / self.period
        return max(0, math.ceil(n - 1e-9 * max(1.0, n)))

    def draw(self):
        if not self.draws:
            u = self.rng.random((4096, 2))
            self.draws = list(zip((u[:, 0] * self.jitter).tolist(), (u[:, 1] < self.loss).tolist()))[::-1]
        return self.draws.pop()

    def push(self, j, payload):
        self.lost_now = False
        if j % self.every:
            return
        seq, self.seq = self.seq, self.seq + 1
        self.sent += 1
        arrival = j + self.steps(self.delay)
        if self.jitter > 0 or self.loss > 0:
            jitter, lost = self.draw()
            if lost:
                self.lost += 1
                self.lost_now = True
                return
            if jitter:
                arrival = j + self.steps(self.delay + jitter)
        heapq.heappush(self.queue, (arrival, seq, j, payload))

    def pull(self, j):
        self.arrived = False
        while self.queue and self.queue[0][0] <= j:
            _, seq, sent, payload = heapq.heappop(self.queue)
            if self.held is not None and seq < self.held[0]:
                self.dropped_late += 1
                continue
            self.held = (seq, sent, payload)
            self.arrived = True
            self.delays.append(j - sent)
        return self.held


def _schedule(rng):
    """A random link: period, delay and jitter in steps (fractional), loss, packet rate."""
    period = float(rng.choice([1e-4, 1e-3, 2.5e-4]))
    delay = float(rng.choice([0.0, rng.uniform(0, 12), float(rng.integers(0, 12))])) * period
    jitter = float(rng.choice([0.0, rng.uniform(0, 15), 3.0])) * period
    loss = float(rng.choice([0.0, rng.uniform(0, 0.6)]))
    return dict(delay=delay, jitter=jitter, loss=loss, every=int(rng.integers(1, 5)), period=period)


@pytest.mark.parametrize("case", range(40))
def test_the_link_holds_what_the_queue_holds_at_every_step(case):
    rng = np.random.default_rng([case, 99])
    kw = _schedule(rng)
    ref, link = QueueLink(**kw, rng=np.random.default_rng(case)), Link(**kw, rng=np.random.default_rng(case))
    for j in range(3000):
        ref.push(j, (float(j), -float(j)))
        link.push(j, j * kw["period"], (float(j), -float(j)))
        want, got = ref.pull(j), link.pull(j)
        assert (want is None) == (got is None), (j, kw)
        if want is not None:
            assert got.payload == want[2] and got.step_sent == want[1] and got.seq == want[0], (j, kw)
            assert link.age(j) == (j - want[1]) * kw["period"], (j, kw)
        else:
            assert math.isnan(link.age(j))
        assert (link.arrived, link.lost_now) == (ref.arrived, ref.lost_now), (j, kw)
    assert (link.sent, link.lost, link.dropped_late) == (ref.sent, ref.lost, ref.dropped_late), kw
    assert link.lags() == sorted(ref.delays), kw
    st = link.stats()
    if ref.delays:
        assert st["delay_max_s"] == max(ref.delays) * kw["period"]
        assert st["delay_mean_s"] == pytest.approx(np.mean(ref.delays) * kw["period"], rel=1e-12)


def test_the_random_cases_reorder_lose_and_hold():
    """The schedules above reach every branch: late drops, losses, several arrivals in one step."""
    late = lost = multi = 0
    for case in range(40):
        rng = np.random.default_rng([case, 99])
        kw = _schedule(rng)
        ref = QueueLink(**kw, rng=np.random.default_rng(case))
        for j in range(3000):
            ref.push(j, ())
            n = len(ref.delays)
            ref.pull(j)
            multi += len(ref.delays) - n > 1
        late, lost = late + (ref.dropped_late > 0), lost + (ref.lost > 0)
    assert late >= 5 and lost >= 5 and multi > 0


def _law_run(L, n, floats):
    """Push (j, 2j, ...) at every step j; the held payload's first float (nan: none) and age at each step."""
    out = np.zeros((n, 2))
    for j in range(n):
        law.push(L, j, tuple(float(j * (i + 1)) for i in range(floats)))
        law.pull(L, j)
        out[j, 0] = L[law.HELD] if law.held_step(L) >= 0 else math.nan
        out[j, 1] = law.age_steps(L, j)
    return out


def test_the_state_carries_the_payload_floats_of_the_held_packet():
    """What the compiled site halves use: the payload in the state, copied out of the ring on arrival (a held
    packet older than the ring is still readable)."""
    link = Link(delay=3e-3, jitter=2e-3, loss=0.4, every=2, period=1e-3, rng=np.random.default_rng(8))
    link.reset(floats=law.PAYLOAD_MAX)
    ref = QueueLink(delay=3e-3, jitter=2e-3, loss=0.4, every=2, period=1e-3, rng=np.random.default_rng(8))
    L = link.state
    old = 0
    for j in range(2000):
        payload = tuple(float(j * 10 + i) for i in range(law.PAYLOAD_MAX))
        ref.push(j, payload)
        link.fill(j)
        law.push(L, j, payload)
        law.pull(L, j)
        want = ref.pull(j)
        if want is None:
            assert law.held_step(L) == -1
        else:
            assert tuple(L[law.HELD:law.HELD + law.PAYLOAD_MAX]) == want[2] and law.held_step(L) == want[1], j
            old = max(old, j - want[1])
    assert old > int(L[law.SPAN]) + 1  # a packet held longer than the ring is long


def _two_links(A, B, n):
    """Two links side by side as the kernels run them: both pushes (payloads holding a conditional expression,
    as the kernels' contact flags), both pulls; each held payload's floats and age at each step."""
    out = np.zeros((n, 8))
    for j in range(n):
        c = j % 3 == 0
        law.push(A, j, (float(j), 1.0 if c else 0.0, float(2 * j)))
        law.push(B, j, (-float(j), 0.0 if c else 1.0, float(3 * j)))
        law.pull(B, j)
        law.pull(A, j)
        for k, L in ((0, A), (4, B)):
            h = law.HELD
            out[j, k], out[j, k + 1], out[j, k + 2], out[j, k + 3] = L[h], L[h + 1], L[h + 2], law.age_steps(L, j)
    return out


def test_the_compiled_law_is_the_python_law():
    """numba compiles the same source into the kernels: on the same draws, the same states bit for bit. Two
    links in one compiled function, as in the kernels: numba's inlining once dropped the second one's push."""
    numba = pytest.importorskip("numba")
    compiled = numba.njit(_two_links)
    for seed in range(3):
        made = [Link(delay=2e-3 * (1 + k % 2), jitter=4e-3, loss=0.2, every=1 + seed, period=1e-3,
                     rng=np.random.default_rng([seed, k % 2])) for k in range(4)]
        for x in made:
            x.reset(floats=3)
            x.fill(5000)
        want = _two_links(made[0].state, made[1].state, 5000)
        got = compiled(*(np.frombuffer(x.state, dtype=np.float64) for x in made[2:]), 5000)
        assert np.array_equal(want, got)
        assert made[0].state == made[2].state and made[1].state == made[3].state  # every count, the histogram
        assert made[3].stats()["lost"] > 0 and (seed or made[3].stats()["dropped_late"] > 0)


def test_a_plugin_payload_stays_a_python_object():
    """The Python engine's link keeps what a site sends as it is (any length, any type)."""
    link = Link(delay=1e-3, jitter=0.0, loss=0.0, every=1, period=1e-3)
    payload = tuple(range(law.PAYLOAD_MAX + 4)) + ("x",)
    link.push(0, 0.0, payload)
    assert link.pull(0) is None
    link.push(1, 1e-3, ())
    assert link.pull(1).payload is payload


def test_a_payload_wider_than_the_state_is_refused():
    link = Link(delay=0.0, jitter=0.0, loss=0.0, every=1, period=1e-3)
    with pytest.raises(ValueError, match="at most 8 floats"):
        link.reset(floats=law.PAYLOAD_MAX + 1)


# ------------------------------------------------------------------ the receive and hold rules, by hand
def _link(delay, jitter=0.0, *, period=1e-3, every=1, random=False):
    from array import array

    L = array("d", [0.0]) * law.size(delay, jitter, period, 1, random)
    law.init(L, delay, jitter, period, every, 1, random)
    return L


def test_a_fixed_delay_is_rounded_up_and_the_packet_held_until_a_newer_one():
    """2.5 control periods: each packet arrives 3 steps after it was sent (never early), and is held (age 3, 4,
    ...) until the next one arrives; every 2nd step a packet: the ages run 3, 4, 3, 4."""
    L = _link(2.5e-3, every=2)
    got = []
    for j in range(12):
        law.push(L, j, (float(j),))
        arrived = law.pull(L, j)
        got.append((arrived, law.held_step(L), law.age_steps(L, j), L[law.HELD] if law.held_step(L) >= 0 else None))
    assert [g[1] for g in got] == [-1, -1, -1, 0, 0, 2, 2, 4, 4, 6, 6, 8]
    assert [g[2] for g in got] == [-1, -1, -1, 3, 4, 3, 4, 3, 4, 3, 4, 3]
    assert [g[0] for g in got] == [False, False, False] + [True, False] * 4 + [True]
    assert all(g[3] == g[1] for g in got if g[1] >= 0)  # the payload is the held packet's
    assert law.steps(3e-3, 1e-3) == 3 and law.steps(3.0001e-3, 1e-3) == 4  # a whole delay is not rounded up


def test_an_overtaken_packet_is_dropped_on_arrival_and_a_lost_one_never_arrives():
    """Jitter draws by hand: packet 0 takes 5 steps, packet 1 one step, packet 2 is lost, packet 3 two steps.
    Packet 1 is held from step 2; packet 0, arriving at step 5, is older: dropped late; packet 3 arrives at
    step 5 too, after it in the order sent, and is kept (newer). Packets 4-6 are lost."""
    L = _link(0.0, 5e-3, random=True)
    for seq, J in enumerate((5e-3, 1e-3, law.LOST, 2e-3, law.LOST, law.LOST, law.LOST)):
        L[law.draw_at(L, seq)] = J
    held = []
    for j in range(7):
        law.push(L, j, (10.0 + j,))
        law.pull(L, j)
        held.append(law.held_step(L))
        if j == 2:
            assert L[law.LOST_NOW] == 1.0
    assert held == [-1, -1, 1, 1, 1, 3, 3] and L[law.HELD] == 13.0
    assert (L[law.LOST_N], L[law.DROPPED]) == (4.0, 1.0)
    # kept packets by their realised delay in steps: packet 1 (1 step), packet 3 (2 steps)
    assert L[law.HIST + 1] == 1.0 and L[law.HIST + 2] == 1.0 and L[law.KEPT] == 2.0
