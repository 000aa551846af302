"""One live site's end of the network: its UDP socket, the clocks, the start-up handshake, what arrived.

Clocks: every time here is ``time.monotonic()`` of this process (CLOCK_MONOTONIC: on one host both sites
read the same clock, so a one-way delay is wall_recv - wall_sent exactly). Across two hosts the peer's
clock is offset by theta (peer minus ours): every datagram echoes the newest one it answers (echo_wall,
echo_hold), which is a round trip as NTP counts it: with t1 = echo_wall (our send), t3 = wall_sent (the
peer's), t4 our receipt, the round trip is delta = (t4 - t1) - echo_hold and theta = ((t3 - echo_hold - t1)
+ (t3 - t4)) / 2, exact when the two ways take equally long. ``Clock`` keeps the sample of the smallest
delta (the least queued). Two sites on one host (the same /proc boot id) use theta = 0 and report the
estimate only as a check.

Received DATA: ``Inbox`` holds each packet from its arrival until the control step that takes it (the first
step whose drain comes after its arrival and not before the step it was sent at: a peer running ahead is not
read from the future), then applies the receive law of teleop_mj.laws.channel to what arrives at a step:
in the order sent, a packet newer than the held one replaces it, an older one is dropped late. The lag (steps
from sending to that step) of every packet is the session's trace (teleop_mj.network.trace).
"""

from __future__ import annotations

import heapq
import math
import random
import select
import socket
import struct
import time
from dataclasses import dataclass, field

import numpy as np

from teleop_mj.live import datagram as D

now = time.monotonic
HELLO_EVERY = 0.05  # s between HELLOs (and STARTs) until the peer answers
START_IN = 0.5  # s from the master's START to the session's first control step
RECV_MAX = 65536
SO_TIMESTAMPNS = 35  # Linux: the kernel stamps each datagram's arrival (CLOCK_REALTIME, struct timespec)


class HandshakeError(ValueError):
    """The peer did not answer, or answered with a session this site cannot run (bad input: exit 2)."""


def free_ports(n: int) -> list[int]:
    """n UDP ports free on 127.0.0.1 just now (for tests and benchmarks that start two sites)."""
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(n)]
    for s in socks:
        s.bind(("127.0.0.1", 0))
    ports = [s.getsockname()[1] for s in socks]
    for s in socks:
        s.close()
    return ports


def boot_id() -> str:
    """This host's boot id: two sites that give the same one read the same monotonic clock."""
    try:
        with open("/proc/sys/kernel/random/boot_id", encoding="ascii") as f:
            return f.read().strip()
    except OSError:
        return ""


def address(text: str, what: str) -> tuple[str, int]:
    """HOST:PORT as (host, port); a ValueError naming ``what`` (--bind, --peer) otherwise."""
    host, colon, port = text.rpartition(":")
    if not colon or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ValueError(f"{what} {text!r}: expected HOST:PORT, e.g. 127.0.0.1:47001")
    if what == "--peer" and int(port) == 0:
        raise ValueError(f"{what} {text!r}: the peer's port must be given (not 0)")
    return host.strip("[]"), int(port)


def quieter_timers() -> None:
    """Ask Linux for 1 us timer slack (the default 50 us makes every wait of the pacing up to 50 us late)."""
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(29, 1000, 0, 0, 0)  # PR_SET_TIMERSLACK, ns
    except (OSError, AttributeError):
        pass


@dataclass
class Clock:
    """The peer's clock offset theta (peer minus ours) [s] from the round trips of the echoes."""

    same_host: bool = False
    best_rtt: float = math.inf
    estimate: float = math.nan  # theta of the best round trip
    samples: int = 0

    def sample(self, d: D.Datagram, t4: float) -> None:
        if not math.isfinite(d.echo_wall):
            return
        rtt = (t4 - d.echo_wall) - d.echo_hold
        self.samples += 1
        if rtt < self.best_rtt:
            self.best_rtt = rtt
            self.estimate = ((d.wall_sent - d.echo_hold - d.echo_wall) + (d.wall_sent - t4)) / 2

    @property
    def theta(self) -> float:
        """The offset used: 0 on one host, else the estimate (0 before any round trip)."""
        return 0.0 if self.same_host or not math.isfinite(self.estimate) else self.estimate

    def stats(self) -> dict:
        return {"same_host": self.same_host, "offset_used_s": self.theta, "offset_estimate_s": self.estimate,
                "best_round_trip_s": self.best_rtt if self.samples else None, "round_trips": self.samples,
                "method": "one host: the same CLOCK_MONOTONIC (offset 0)" if self.same_host else
                          "NTP-style offset of the smallest round trip among the datagrams' echoes"}


@dataclass
class Arrival:
    seq: int
    step: int
    t_sent: float
    wall_sent: float
    wall_recv: float  # the kernel's arrival stamp in our monotonic clock (where it gives one, else wall_read)
    wall_read: float  # when this site read it off the socket
    payload: tuple


@dataclass
class Inbox:
    """Received DATA, taken by control steps under the receive law; the lags and statistics."""

    packets: dict = field(default_factory=dict)  # seq -> Arrival, every distinct packet received
    pending: list = field(default_factory=list)  # a heap of (step sent, seq) arrived, not yet taken
    taken_at: dict = field(default_factory=dict)  # seq -> the control step that took it
    held: Arrival | None = None
    arrived: bool = False
    kept: int = 0
    dropped_late: int = 0
    duplicates: int = 0

    def add(self, a: Arrival) -> None:
        if a.seq in self.packets:
            self.duplicates += 1
            return
        self.packets[a.seq] = a
        heapq.heappush(self.pending, (a.step, a.seq))

    def take(self, j: int) -> None:
        """Control step j takes the packets that arrived and were sent at j or before, in the order sent (a
        heap: a peer running far ahead leaves many packets waiting, and a step looks only at the due ones)."""
        self.arrived = False
        pending = self.pending
        while pending and pending[0][0] <= j:
            a = self.packets[heapq.heappop(pending)[1]]
            self.taken_at[a.seq] = j
            if self.held is None or a.step > self.held.step:
                self.held, self.arrived = a, True
                self.kept += 1
            else:
                self.dropped_late += 1

    def lags(self, sent: int) -> np.ndarray:
        """The lag in steps of packets 0 .. sent - 1 (-1: never taken, lost)."""
        out = np.full(sent, -1, dtype=np.int32)
        for seq, j in self.taken_at.items():
            if seq < sent:
                out[seq] = j - self.packets[seq].step
        return out

    def stats(self, sent: int | None, theta: float, period: float) -> dict:
        """Per-packet one-way delays (wall_recv - (wall_sent - theta)), their jitter, losses, lags."""
        n_sent = sent if sent is not None else (max(self.packets) + 1 if self.packets else 0)
        d = np.array([a.wall_recv - (a.wall_sent - theta) for a in self.packets.values()])
        read = np.array([a.wall_read - (a.wall_sent - theta) for a in self.packets.values()])
        lags = self.lags(n_sent)
        taken = lags[lags >= 0]
        out = {"sent": n_sent, "sent_known": sent is not None, "received": len(self.packets),
               "lost": n_sent - len(self.packets), "lost_fraction": (n_sent - len(self.packets)) / n_sent if n_sent else 0.0,
               "kept": self.kept, "dropped_late": self.dropped_late, "duplicates": self.duplicates}
        if d.size:
            order = np.array(sorted(self.packets))
            dd = np.array([self.packets[s].wall_recv - (self.packets[s].wall_sent - theta) for s in order])
            out.update({"delay_mean_s": float(d.mean()), "delay_min_s": float(d.min()),
                        "delay_p50_s": float(np.percentile(d, 50)), "delay_p99_s": float(np.percentile(d, 99)),
                        "delay_max_s": float(d.max()), "jitter_std_s": float(d.std()),
                        # RFC 3550's interarrival jitter: mean |change of the delay| between consecutive packets
                        "jitter_mean_abs_diff_s": float(np.abs(np.diff(dd)).mean()) if dd.size > 1 else 0.0,
                        # to when the site read it: plus the time it was busy stepping, or waiting for a CPU
                        "read_delay_mean_s": float(read.mean()), "read_delay_p99_s": float(np.percentile(read, 99))})
        if taken.size:
            out.update({"lag_mean_steps": float(taken.mean()), "lag_max_steps": int(taken.max()),
                        "lag_histogram": {int(k): int(v) for k, v in zip(*np.unique(taken, return_counts=True))},
                        "lag_delay_mean_s": float(taken.mean() * period)})
        return out


class Endpoint:
    """The site's UDP socket to one peer: send, and read what arrived (the peer's only, decoded). Datagrams are
    taken from any source address (a bridge behind NAT may send from another port): the session id and the
    sender's side select them."""

    def __init__(self, bind: tuple[str, int], peer: tuple[str, int], side: str):
        self.side = D.SIDES.index(side)
        family = socket.AF_INET6 if ":" in bind[0] else socket.AF_INET
        try:  # a host name once, not at every sendto
            self.peer = socket.getaddrinfo(peer[0], peer[1], family, socket.SOCK_DGRAM)[0][4][:2]
        except (socket.gaierror, UnicodeError) as exc:
            raise ValueError(f"--peer {peer[0]}:{peer[1]}: cannot resolve the host ({exc})") from None
        self.sock = socket.socket(family, socket.SOCK_DGRAM)
        try:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            self.sock.bind(bind)
        except OSError as exc:
            self.sock.close()
            raise ValueError(f"--bind {bind[0]}:{bind[1]}: cannot bind ({exc.strerror or exc})") from None
        self.sock.setblocking(False)
        try:
            self.sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
            self.stamps = True
        except OSError:
            self.stamps = False
        self.session = 0
        self.clock = Clock()
        self.inbox = Inbox()
        self.messages: dict[int, list[D.Datagram]] = {}  # non-DATA datagrams by kind, in arrival order
        self.malformed = self.foreign = 0
        self.last_heard = math.nan  # our clock when the peer's last datagram arrived
        self.echo_wall, self.echo_at = math.nan, 0.0  # the newest peer datagram's wall_sent, our receipt

    @property
    def bound(self) -> tuple[str, int]:
        return self.sock.getsockname()[:2]

    def close(self) -> None:
        self.sock.close()

    def send(self, buf: bytes) -> None:
        try:
            self.sock.sendto(buf, self.peer)
        except (BlockingIOError, ConnectionRefusedError, OSError):
            pass  # UDP: a datagram the network (or a peer not yet bound) drops is a lost one

    def echo(self, t: float) -> tuple[float, float]:
        """(echo_wall, echo_hold) for a datagram sent at our time t."""
        return self.echo_wall, (t - self.echo_at) if math.isfinite(self.echo_wall) else 0.0

    def message(self, kind: int, info: dict) -> None:
        t = now()
        self.send(D.message(kind, self.side, self.session, info, wall_sent=t, echo_wall=self.echo(t)[0],
                            echo_hold=self.echo(t)[1]))

    def drain(self) -> None:
        """Read every datagram waiting on the socket."""
        sock, side, stamps = self.sock, 1 - self.side, self.stamps
        offset = time.time() - now()  # realtime minus monotonic, for the kernel's stamps
        while True:
            try:
                buf, anc, _, _ = sock.recvmsg(RECV_MAX, 64)
            except (BlockingIOError, InterruptedError):
                return
            except ConnectionRefusedError:  # an ICMP port-unreachable of an earlier send: the peer is not up yet
                continue
            t = now()
            arrived = t
            if stamps and anc and anc[0][1] == SO_TIMESTAMPNS and len(anc[0][2]) >= 16:
                sec, ns = struct.unpack_from("qq", anc[0][2])
                arrived = min(t, sec + 1e-9 * ns - offset)
            try:
                d = D.decode(buf)
            except D.Malformed:
                self.malformed += 1
                continue
            if d.side != side or (self.session and d.session and d.session != self.session):
                self.foreign += 1  # our own side's, or another session's (a stale process)
                continue
            self.last_heard = t
            self.clock.sample(d, arrived)
            self.echo_wall, self.echo_at = d.wall_sent, arrived
            if d.kind == D.DATA:
                if self.session and d.session == self.session:
                    self.inbox.add(Arrival(d.seq, d.step, d.t_sent, d.wall_sent, arrived, t, d.payload))
                else:
                    self.foreign += 1
            else:
                self.messages.setdefault(d.kind, []).append(d)

    def wait(self, until: float) -> None:
        """Read datagrams as they arrive until our clock reaches ``until``."""
        sock = self.sock
        while True:
            left = until - now()
            if left <= 0:
                break
            ready, _, _ = select.select([sock], [], [], left)
            if ready:
                self.drain()
        self.drain()

    def pop(self, kind: int) -> list[D.Datagram]:
        """The received messages of ``kind``, removed from the queue."""
        return self.messages.pop(kind, [])


def handshake(ep: Endpoint, hello: dict, check, *, wait_s: float, start_in: float = START_IN) -> tuple[float, dict]:
    """Both sites HELLO until each has the other's (``check(peer_hello)`` raises on a session it cannot run);
    the master then STARTs (its first control step at its clock X) until the slave is READY. Returns (X in
    our clock, the peer's HELLO)."""
    side = D.SIDES[ep.side]
    deadline = now() + wait_s
    if side == "master":
        ep.session = random.SystemRandom().randrange(1, 2**32)
    hello = {**hello, "boot_id": boot_id()}
    peer_hello, start, next_send = None, math.nan, 0.0
    while True:
        t = now()
        if t > deadline:
            what = "no HELLO" if peer_hello is None else "no READY" if side == "master" else "no START"
            raise HandshakeError(f"--peer {ep.peer[0]}:{ep.peer[1]}: {what} from the {D.SIDES[1 - ep.side]} site"
                                 f" within {wait_s:g} s (is it running, with --peer pointing here,"
                                 f" {ep.bound[0]}:{ep.bound[1]}?)")
        if t >= next_send:
            ep.message(D.HELLO, hello)
            if side == "master" and peer_hello is not None:
                if not start > t + 0.1:  # a START the slave has not confirmed in time: a later one
                    start = t + start_in
                ep.message(D.START, {"start_wall": start})
            next_send = t + HELLO_EVERY
        ep.wait(min(next_send, deadline))
        for d in ep.pop(D.HELLO):
            if peer_hello is None:
                peer_hello = d.info()
                try:
                    check(peer_hello)
                except HandshakeError:
                    ep.message(D.HELLO, hello)  # so the peer sees what we are and refuses too
                    raise
                ep.clock.same_host = bool(hello["boot_id"]) and peer_hello.get("boot_id") == hello["boot_id"]
                next_send = 0.0
        if side == "master":
            ready = [d.info() for d in ep.pop(D.READY) if d.session == ep.session]
            if peer_hello is not None and any(r.get("start_wall") == start for r in ready):
                break
        else:
            starts = [d for d in ep.pop(D.START) if d.session]
            if starts and peer_hello is not None:
                d = starts[-1]
                ep.session = d.session
                start = d.info()["start_wall"] - ep.clock.theta  # the master's clock in ours
                ep.message(D.READY, {"start_wall": d.info()["start_wall"]})
                # answer further STARTs (a READY lost) until the session starts
                while now() < start - 1e-3:
                    ep.wait(min(start - 1e-3, now() + HELLO_EVERY))
                    for d2 in ep.pop(D.START):
                        if d2.session == ep.session:
                            start = d2.info()["start_wall"] - ep.clock.theta
                            ep.message(D.READY, {"start_wall": d2.info()["start_wall"]})
                break
    ep.pop(D.HELLO)
    return start, peer_hello
