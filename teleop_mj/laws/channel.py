"""One direction of the network channel: which packet the receiver holds at each control step.

A packet sent at control step j (sequence number seq, 0, 1, 2, ... in the order sent; a packet is due
every EVERY-th step) is lost or arrives at step j + lag, lag = steps(delay + J) its delay plus its jitter J
rounded up to whole control steps, in [BASE, SPAN] = [steps(delay), steps(delay + jitter)]. The receiver
keeps the packet with the newest seq received so far and holds it until a newer one arrives; an older
packet that arrives after a newer one is dropped (counted as dropped_late, on arrival). Where several
packets arrive at one step they are taken in the order sent, each kept one counted, as a queue ordered
by (arrival, seq) would deliver them.

The state of a link is one float array ``L`` (``array('d')`` in the Python engine's
teleop_mj.network.channel.Link, a numpy view of the same buffer in the compiled kernels):

    L[SEQ] packets sent (the next seq), L[LOST_N], L[DROPPED] (dropped late), L[KEPT] (received and kept),
    L[ARRIVED] (1: a newer packet arrived at the latest pull), L[LOST_NOW] (1: the packet of the latest
    push was lost), L[HELD_STEP] (send step of the held packet, -1 before the first), BASE, SPAN, EVERY,
    FLOATS (payload floats carried, <= PAYLOAD_MAX), RANDOM (1: J drawn per packet, 0: J = 0), DELAY [s],
    PERIOD [s], and the layout's N = SPAN + 1, WIDTH = 1 + FLOATS and offsets QUEUE, RING, DRAWS
    L[HELD:HELD + FLOATS]      the held packet's payload
    L[HIST + lag]              kept packets by lag, lag = 0..SPAN (the realised delays, exactly)
    queue, SPAN + 1 slots      slot a % (SPAN + 1): (first, last) send step of the packets arriving at step a
                               (-1: none), a list in the order sent, linked through the ring
    ring, SPAN + 1 slots       slot j % (SPAN + 1): (send step of the next packet with the same arrival, -1
                               at the end; FLOATS payload floats) of the packet sent at j
    draws, 2 blocks of BLOCK   packet seq's jitter J [s] at ``draw_at(L, seq)``, LOST for a lost one

The API (every function jitable: numba compiles it into the kernels, Python calls it as it is):

    size(delay, jitter, period, floats, random) -> len(L)
    init(L, delay, jitter, period, every, floats, random): no packet sent or held
    push(L, j, payload): at step j, send ``payload`` (a tuple of <= FLOATS floats; () carries none) if due
    pull(L, j) -> True when a newer packet arrived at j; the held one's payload is then L[HELD:]
    held_step(L) -> the held packet's send step (-1: none);  age_steps(L, j) -> j - held_step (-1: none)
    draw_at(L, seq) -> where packet seq's draw goes: the caller (Link.fill) writes the random draws there,
    a block of BLOCK ahead of the packets that use them (the two blocks alternate)

Contract: at every control step j = 0, 1, 2, ... in order, push then pull (a pull takes the packets
arriving exactly at j). Both take a few operations per packet whatever the jitter: a packet arrives
within SPAN steps of its sending, so SPAN + 1 slots of each kind are never overrun. Both engines draw
the draws from the same generator (teleop_mj.network.channel.Link.fill), so a seed gives the same
packets in both.

A site half of the compiled engine, per step: ``push(RF, j, (its payload floats))`` on its outgoing
link, ``pull(RB, j)`` on its incoming one, then its remote values are L[HELD + i] if held_step(L) >= 0.
"""

from __future__ import annotations

import math

from teleop_mj.laws import jitable

# every function here is jitable(inline="never"): numba's own inlining drops the second of two inlined calls
# whose arguments hold a conditional expression (teleop_mj.laws.jitable), the kernels' payloads do

PAYLOAD_MAX = 8  # the most floats a packet carries in the state (the compiled site halves send <= this)
BLOCK = 4096  # packets' draws made at a time
LOST = -1.0  # the draw of a lost packet

SEQ, LOST_N, DROPPED, KEPT, ARRIVED, LOST_NOW, HELD_STEP, BASE, SPAN, EVERY, FLOATS, RANDOM, DELAY, PERIOD = range(14)
N, WIDTH, QUEUE, RING, DRAWS = range(14, 19)  # the layout: span + 1 slots, a ring slot's width, where each part starts
HELD = 19  # the held packet's payload
HIST = HELD + PAYLOAD_MAX  # kept packets by lag
SLOT_HEAD = 1  # a ring slot: the next packet's send step, then the payload


@jitable(inline="never")
def steps(delay, period):
    """A delay [s] as whole control steps, rounded up (a packet cannot arrive before it is due); the
    relative 1e-9 absorbs the rounding of delay / period (3 ms / 1 ms is 3 steps, not 4)."""
    n = delay / period
    return max(0, math.ceil(n - 1e-9 * max(1.0, n)))


@jitable(inline="never")
def size(delay, jitter, period, floats, random):
    """The length of a link's state: header, held payload, histogram, queue, ring, the draws if random."""
    span = steps(delay + jitter, period)
    return HIST + (span + 1) * (3 + SLOT_HEAD + floats) + (2 * BLOCK if random else 0)


@jitable(inline="never")
def init(L, delay, jitter, period, every, floats, random):
    """No packet sent or held; a packet every ``every`` steps, delayed by delay plus its jitter (random: drawn
    per packet, in [0, jitter]), carrying ``floats`` payload floats."""
    for i in range(len(L)):
        L[i] = 0.0
    n = steps(delay + jitter, period) + 1
    L[HELD_STEP] = -1.0
    L[BASE], L[SPAN], L[EVERY], L[FLOATS] = steps(delay, period), n - 1, every, floats
    L[RANDOM] = 1.0 if random else 0.0
    L[DELAY], L[PERIOD] = delay, period
    queue = HIST + n
    L[N], L[WIDTH], L[QUEUE], L[RING] = n, SLOT_HEAD + floats, queue, queue + 2 * n
    L[DRAWS] = queue + 2 * n + n * (SLOT_HEAD + floats)
    for s in range(2 * n):  # no packet on its way
        L[queue + s] = -1.0


@jitable(inline="never")
def draw_at(L, seq):
    """The index of packet seq's draw in the alternating blocks of draws."""
    return int(L[DRAWS]) + (seq // BLOCK) % 2 * BLOCK + seq % BLOCK


@jitable(inline="never")
def push(L, j, payload):
    """Send ``payload`` at step j if a packet is due: lost, or queued for step j + lag."""
    L[LOST_NOW] = 0.0
    if j % int(L[EVERY]) != 0:
        return
    seq = int(L[SEQ])
    L[SEQ] = seq + 1.0
    lag = int(L[BASE])
    if L[RANDOM] != 0.0:
        J = L[int(L[DRAWS]) + (seq // BLOCK) % 2 * BLOCK + seq % BLOCK]  # draw_at, written out (a call a step)
        if J < 0.0:
            L[LOST_N] += 1.0
            L[LOST_NOW] = 1.0
            return
        lag = steps(L[DELAY] + J, L[PERIOD])
    n, width, ring = int(L[N]), int(L[WIDTH]), int(L[RING])
    at = ring + (j % n) * width
    L[at] = -1.0  # the last of its arrival step's list so far
    i = at + SLOT_HEAD
    for x in payload:
        L[i] = x
        i += 1
    q = int(L[QUEUE]) + 2 * ((j + lag) % n)
    if L[q] < 0.0:
        L[q] = j
    else:
        L[ring + (int(L[q + 1]) % n) * width] = j
    L[q + 1] = j


@jitable(inline="never")
def pull(L, j):
    """Receive at step j: the packets arriving now, in the order sent; keep each one newer than the held
    one, drop the others as late. True when a newer packet arrived (its payload then at L[HELD:])."""
    L[ARRIVED] = 0.0
    n = int(L[N])
    q = int(L[QUEUE]) + 2 * (j % n)
    i = int(L[q])
    if i < 0:
        return False
    L[q] = L[q + 1] = -1.0  # the slot is free for the packets arriving at j + n
    ring, width = int(L[RING]), int(L[WIDTH])
    held = int(L[HELD_STEP])
    newest = -1
    while i >= 0:
        at = ring + (i % n) * width
        if i < held:
            L[DROPPED] += 1.0  # overtaken by a newer packet: stale
        else:
            held, newest = i, at
            L[KEPT] += 1.0
            L[HIST + j - i] += 1.0
        i = int(L[at])
    if newest < 0:
        return False
    L[HELD_STEP] = held
    L[ARRIVED] = 1.0
    for k in range(int(L[FLOATS])):
        L[HELD + k] = L[newest + SLOT_HEAD + k]
    return True


@jitable(inline="never")
def held_step(L):
    """The send step of the packet held (-1 before the first)."""
    return int(L[HELD_STEP])


@jitable(inline="never")
def age_steps(L, j):
    """How many steps old the held packet is at step j (-1 before the first)."""
    h = int(L[HELD_STEP])
    return -1 if h < 0 else j - h
