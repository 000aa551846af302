"""A scripted haptic device standing in for the master site of a live session (docs/sites.md).

    teleop-mj site slave --controller pp --bind 127.0.0.1:47002 --peer 127.0.0.1:47001 --set sim.control_dt=0.001
    python scripts/site_device.py --bind 127.0.0.1:47001 --peer 127.0.0.1:47002 --control-dt 0.001 --duration 10

What a device's bridge does, written with the standard library only (struct, socket, json), from the byte
layout of docs/sites.md and nothing of teleop_mj: so a bridge in C or C++ can follow it line by line.
The device is position-commanded, as a haptic device in a position-force loop is: it sends its tip's
position and velocity and the energy its port has put into the channel (s_m, ds_m, E_in_m: the `pp`
master's payload) and receives the slave's coupling force f_c, which a real device would display to the
hand (as -beta f_c, the force scale of the slave's HELLO). Here its tip follows a script: up by --lift m over the
first 40 % of the session (a C2 smoother step), held, and back down over the last 30 %. With alpha = 0.2
the slave is asked to lift its tip five times as far, which lifts the 80 kg body.

Handshake (docs/sites.md): HELLO every 50 ms until the slave's HELLO; then START with a start time 0.5 s
ahead on this clock until the slave's READY echoes it; then a DATA datagram every control step from the
start time on; at the end a BYE (``"trace": false``: a device keeps no trace to exchange).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import select
import socket
import struct
import sys
import time

MAGIC, VERSION = b"TMJL", 1
HELLO, START, READY, DATA, BYE = 1, 2, 3, 4, 5
MASTER = 0
HEADER = struct.Struct("<4sBBBBIIqdddd")  # 56 bytes, docs/sites.md


def boot_id() -> str:  # teleop_mj.live.peer.boot_id's twin: a device's bridge needs only the standard library
    try:
        with open("/proc/sys/kernel/random/boot_id", encoding="ascii") as f:
            return f.read().strip()
    except OSError:
        return ""


class Device:
    def __init__(self, bind, peer, control_dt: float):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(bind)
        self.sock.setblocking(False)
        self.peer, self.T = peer, control_dt
        self.session = random.SystemRandom().randrange(1, 2**32)
        self.echo_wall, self.echo_at = math.nan, 0.0  # the newest slave datagram's wall_sent, our receipt
        self.f_c = 0.0  # the newest force received
        self.newest_step = -1
        self.received = 0
        self.messages: list[tuple[int, dict]] = []

    def send(self, kind: int, *, n_or_body=b"", seq=0, step=-1, t_sent=0.0, floats=()):
        t = time.monotonic()
        hold = t - self.echo_at if math.isfinite(self.echo_wall) else 0.0
        head = HEADER.pack(MAGIC, VERSION, kind, MASTER, len(floats), self.session, seq, step, t_sent, t,
                           self.echo_wall, hold)
        body = struct.pack(f"<{len(floats)}d", *floats) if kind == DATA else n_or_body
        try:
            self.sock.sendto(head + body, self.peer)
        except OSError:
            pass

    def message(self, kind: int, info: dict):
        self.send(kind, n_or_body=json.dumps(info).encode("utf-8"))

    def read(self, until: float) -> None:
        """Read the slave's datagrams until our clock reaches ``until``."""
        while True:
            left = until - time.monotonic()
            if left > 0:
                select.select([self.sock], [], [], left)
            while True:
                try:
                    buf = self.sock.recv(65536)
                except (BlockingIOError, ConnectionRefusedError):
                    break
                if len(buf) < HEADER.size:
                    continue
                magic, version, kind, side, n, session, seq, step, t_sent, wall, _, _ = HEADER.unpack_from(buf)
                if magic != MAGIC or version != VERSION or side != 1:
                    continue
                self.echo_wall, self.echo_at = wall, time.monotonic()
                if kind == DATA and session == self.session and len(buf) == HEADER.size + 8 * n:
                    self.received += 1
                    if step > self.newest_step:  # the newest wins; an overtaken packet is dropped
                        self.newest_step = step
                        self.f_c = struct.unpack_from(f"<{n}d", buf, HEADER.size)[0]
                elif kind != DATA:
                    self.messages.append((kind, json.loads(buf[HEADER.size:].decode("utf-8") or "{}")))
            if left <= 0:
                return

    def pop(self, kind: int) -> list[dict]:
        out = [m for k, m in self.messages if k == kind]
        self.messages = [(k, m) for k, m in self.messages if k != kind]
        return out


def smoother(u: float) -> tuple[float, float]:
    """w = 6u^5 - 15u^4 + 10u^3 on [0, 1] and dw/du."""
    u = min(1.0, max(0.0, u))
    return u**3 * (u * (6 * u - 15) + 10), 30 * u**2 * (u - 1) ** 2


def script(t: float, duration: float, lift: float) -> tuple[float, float]:
    """The device tip's (s_m, ds_m): up over the first 40 %, held, down over the last 30 %."""
    rise, fall = 0.4 * duration, 0.3 * duration
    w1, d1 = smoother(t / rise)
    w2, d2 = smoother((t - (duration - fall)) / fall)
    return lift * (w1 - w2), lift * (d1 / rise - d2 / fall)


def address(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    return host, int(port)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--bind", required=True, help="this device's UDP address HOST:PORT")
    p.add_argument("--peer", required=True, help="the slave site's UDP address HOST:PORT")
    p.add_argument("--control-dt", type=float, default=1e-3, help="control period [s]: the slave's sim.control_dt")
    p.add_argument("--duration", type=float, default=10.0, help="session length [s]")
    p.add_argument("--lift", type=float, default=0.045, help="how far the device tip rises [m] (default 0.045)")
    p.add_argument("--wait", type=float, default=30.0, help="how long to wait for the slave [s]")
    args = p.parse_args(argv)
    dev = Device(address(args.bind), address(args.peer), args.control_dt)
    hello = {"protocol": VERSION, "side": "master", "controller": "pp", "control_dt": args.control_dt,
             "packet_every": 1, "duration": args.duration, "payload": ["s_m", "ds_m", "E_in_m"], "expects": ["f_c", "E_in_s"],
             "trace": False, "boot_id": boot_id(), "pid": os.getpid()}
    deadline = time.monotonic() + args.wait
    slave_hello, start = None, math.nan
    while True:  # the handshake
        t = time.monotonic()
        if t > deadline:
            print(f"site_device: no answer from the slave at {args.peer} in {args.wait:g} s", file=sys.stderr)
            return 2
        dev.message(HELLO, hello)
        if slave_hello is not None:
            if not start > t + 0.1:
                start = t + 0.5
            dev.message(START, {"start_wall": start})
        dev.read(t + 0.05)
        for h in dev.pop(HELLO):
            slave_hello = h
            if h.get("controller") != "pp" or h.get("expects") != hello["payload"]:
                print(f"site_device: the slave runs {h.get('controller')!r} expecting {h.get('expects')}; this"
                      f" device speaks pp ({', '.join(hello['payload'])} -> {', '.join(hello['expects'])})",
                      file=sys.stderr)
                return 2
        if any(r.get("start_wall") == start for r in dev.pop(READY)):
            break
    n = int(round(args.duration / args.control_dt))
    f_max, E_in, beta = 0.0, 0.0, float(slave_hello["beta"])
    for j in range(n):  # one DATA per control step, paced on this clock
        due = start + j * args.control_dt
        dev.read(due)
        s_m, ds_m = script(j * args.control_dt, args.duration, args.lift)
        dev.send(DATA, seq=j, step=j, t_sent=j * args.control_dt, floats=(s_m, ds_m, E_in))
        # the port's power into the channel, P = F v with F = beta f_c (master scale): its input part summed
        # after sending, so a packet carries the energy up to the step before (docs/network.md, TDPA)
        E_in += max(0.0, beta * dev.f_c * ds_m) * args.control_dt
        f_max = max(f_max, abs(dev.f_c))
        if dev.pop(BYE):
            break
    end = time.monotonic() + 2.0
    report = None
    while time.monotonic() < end and report is None:  # BYE until the slave's own BYE answers
        dev.message(BYE, {"reason": "done", "message": "", "sent": n, "steps": n, "trace": False})
        dev.read(time.monotonic() + 0.05)
        for b in dev.pop(BYE):
            report = b.get("received")
    print(f"site_device: {n} steps sent, {dev.received} packets received, max |f_c| {f_max:.1f} N"
          + (f"; the slave received {report['received']} of {report['sent']}" if report else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
