"""The datagrams two live sites exchange over UDP (docs/sites.md is the reference a device bridge codes from).

Every datagram is a 56-byte header, little-endian, then a body:

    offset size  type     field
    0      4     bytes    magic b"TMJL"
    4      1     uint8    version (VERSION = 1)
    5      1     uint8    kind: HELLO 1, START 2, READY 3, DATA 4, BYE 5, TRACE 6, ACK 7
    6      1     uint8    sender: 0 master, 1 slave
    7      1     uint8    n: DATA: payload floats (<= N_MAX); else 0
    8      4     uint32   session id (the master's; 0 in a slave's HELLO before it knows it)
    12     4     uint32   seq: DATA the packet's sequence number 0, 1, ...; TRACE and ACK the chunk; else 0
    16     8     int64    step: DATA the control step j it was sent at; else -1
    24     8     float64  t_sent: the sender's simulated time j T [s] (DATA), else 0
    32     8     float64  wall_sent: the sender's monotonic clock when it sent this [s]
    40     8     float64  echo_wall: wall_sent of the newest datagram the sender received from the peer (nan: none)
    48     8     float64  echo_hold: the sender's time from receiving that datagram to sending this one [s]
    56     ...   body     DATA: n float64 (the payload, in the order of the sender's PAYLOAD names);
                          HELLO, START, READY, BYE: UTF-8 JSON; TRACE: int32 lags; ACK: empty

``decode`` refuses (Malformed) anything else: a short datagram, another magic or version, an unknown kind or
side, a DATA whose length is not 56 + 8 n, a body that is not JSON where JSON is due.
"""

from __future__ import annotations

import json
import math
import struct
from dataclasses import dataclass

MAGIC = b"TMJL"
VERSION = 1
HELLO, START, READY, DATA, BYE, TRACE, ACK = range(1, 8)
KINDS = {HELLO: "HELLO", START: "START", READY: "READY", DATA: "DATA", BYE: "BYE", TRACE: "TRACE", ACK: "ACK"}
JSON_KINDS = (HELLO, START, READY, BYE)
SIDES = ("master", "slave")
HEADER = struct.Struct("<4sBBBBIIqdddd")
HEADER_SIZE = HEADER.size  # 56
N_MAX = 32  # payload floats a DATA datagram may carry
TRACE_CHUNK = 2048  # lags per TRACE datagram (8 KiB body)


class Malformed(ValueError):
    """A datagram that is not one of ours: counted and ignored by the receiver."""


@dataclass(frozen=True, slots=True)
class Datagram:
    kind: int
    side: int  # 0 master, 1 slave
    session: int
    seq: int = 0
    step: int = -1
    t_sent: float = 0.0
    wall_sent: float = 0.0
    echo_wall: float = math.nan
    echo_hold: float = 0.0
    payload: tuple = ()  # DATA: the floats
    body: bytes = b""  # other kinds: the raw body (JSON text, int32 lags)

    def info(self) -> dict:
        """The JSON body of a HELLO, START, READY or BYE."""
        return json.loads(self.body.decode("utf-8")) if self.body else {}


assert HEADER_SIZE == 56


def encode(d: Datagram) -> bytes:
    """The bytes of ``d``."""
    n = len(d.payload) if d.kind == DATA else 0
    if n > N_MAX:
        raise ValueError(f"a DATA datagram carries at most {N_MAX} floats, not {n}")
    head = HEADER.pack(MAGIC, VERSION, d.kind, d.side, n, d.session & 0xFFFFFFFF, d.seq & 0xFFFFFFFF, d.step,
                       d.t_sent, d.wall_sent, d.echo_wall, d.echo_hold)
    if d.kind == DATA:
        return head + struct.pack(f"<{n}d", *d.payload)
    return head + d.body


def data(side: int, session: int, seq: int, step: int, t_sent: float, wall_sent: float, echo_wall: float,
         echo_hold: float, payload: tuple) -> bytes:
    """A DATA datagram's bytes (the hot path: no Datagram object)."""
    n = len(payload)
    return (HEADER.pack(MAGIC, VERSION, DATA, side, n, session, seq, step, t_sent, wall_sent, echo_wall, echo_hold)
            + struct.pack(f"<{n}d", *payload))


def message(kind: int, side: int, session: int, info: dict, *, wall_sent: float, echo_wall: float = math.nan,
            echo_hold: float = 0.0) -> bytes:
    """A HELLO, START, READY or BYE with the JSON body ``info``."""
    return encode(Datagram(kind, side, session, wall_sent=wall_sent, echo_wall=echo_wall, echo_hold=echo_hold,
                           body=json.dumps(info, separators=(",", ":")).encode("utf-8")))


def decode(buf: bytes) -> Datagram:
    """The Datagram in ``buf``; Malformed when it is not a valid one."""
    if len(buf) < HEADER_SIZE:
        raise Malformed(f"{len(buf)} bytes: shorter than the {HEADER_SIZE}-byte header")
    magic, version, kind, side, n, session, seq, step, t_sent, wall, echo, hold = HEADER.unpack_from(buf)
    if magic != MAGIC:
        raise Malformed(f"magic {magic!r}, not {MAGIC!r}")
    if version != VERSION:
        raise Malformed(f"version {version}, this end speaks {VERSION}")
    if kind not in KINDS:
        raise Malformed(f"unknown kind {kind}")
    if side > 1:
        raise Malformed(f"sender {side}: must be 0 (master) or 1 (slave)")
    body = bytes(buf[HEADER_SIZE:])
    if kind == DATA:
        if n > N_MAX or len(body) != 8 * n:
            raise Malformed(f"DATA of n = {n} floats with a {len(body)}-byte body (need {8 * n})")
        return Datagram(kind, side, session, seq, step, t_sent, wall, echo, hold, struct.unpack(f"<{n}d", body))
    if n:
        raise Malformed(f"{KINDS[kind]} with n = {n}: only DATA carries floats")
    if kind in JSON_KINDS and body:
        try:
            if not isinstance(json.loads(body.decode("utf-8")), dict):
                raise ValueError("not an object")
        except ValueError as exc:  # UnicodeDecodeError and JSONDecodeError are ValueErrors
            raise Malformed(f"{KINDS[kind]} body is not a JSON object: {exc}") from None
    if kind == TRACE and len(body) % 4:
        raise Malformed(f"TRACE body of {len(body)} bytes: not int32 lags")
    return Datagram(kind, side, session, seq, step, t_sent, wall, echo, hold, (), body)
