"""A channel trace: what a live session's network did to every packet, replayed offline (``channel.trace``).

A live session (teleop_mj.live) records, per direction, each packet's lag: the number of the receiver's
control steps from the step it was sent at to the step that first held it (the receiver's drain before its
torque), or LOST when it never arrived. Replayed, the lag is the packet's delay in
teleop_mj.laws.channel's own terms (delay 0 plus a "jitter" of lag x T, a whole number of steps), so the
receive law (newest wins, late drops, ages) runs unchanged on both engines: teleop_mj.network.channel.Link
writes the trace into its draws where it would write random ones.

trace.npz (numpy's npz, little-endian arrays):

    version   int64 ()          TRACE_VERSION
    period    float64 ()        the session's control period T [s]
    every     int64 ()          control steps between packets (channel.rate_hz = 1 / (every T))
    forward   int32 (n_f,)      master -> slave, packet seq 0, 1, ...: lag in steps >= 0, or -1 (LOST)
    backward  int32 (n_b,)      slave -> master, the same
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

TRACE_VERSION = 1
LOST = -1  # a packet that never arrived


@dataclass(frozen=True)
class Trace:
    period: float
    every: int
    forward: np.ndarray  # int32 lags by seq, LOST for a lost packet
    backward: np.ndarray

    def seconds(self, direction: str) -> float:
        """How much session time the direction's packets cover [s]."""
        return len(getattr(self, direction)) * self.every * self.period


def save(path: Path, trace: Trace) -> None:
    """Write ``trace`` to ``path`` (a .npz)."""
    with open(path, "wb") as f:
        np.savez(f, version=np.int64(TRACE_VERSION), period=np.float64(trace.period), every=np.int64(trace.every),
                 forward=np.asarray(trace.forward, dtype=np.int32), backward=np.asarray(trace.backward, dtype=np.int32))


def load(path: str | Path) -> Trace:
    """The trace in ``path``; a ValueError naming channel.trace when it is missing or not a trace."""
    where = f"channel.trace = {str(path)!r}"
    try:
        npz = np.load(path, allow_pickle=False)
        if not hasattr(npz, "files"):
            raise ValueError("a single array, not an npz")
    except (OSError, EOFError, ValueError) as exc:  # missing, unreadable, not numpy's (np.load: "pickled data")
        raise ValueError(f"{where}: cannot be read as a trace.npz ({exc.__class__.__name__}: {exc})") from None
    with npz:
        missing = [k for k in ("version", "period", "every", "forward", "backward") if k not in npz.files]
        if missing:
            raise ValueError(f"{where}: not a channel trace (it lacks {', '.join(missing)}): give the trace.npz"
                             " a live session wrote (teleop-mj site ... --out DIR writes DIR/trace.npz)")
        version = int(npz["version"])
        if version != TRACE_VERSION:
            raise ValueError(f"{where}: trace version {version}; this teleop_mj reads version {TRACE_VERSION}")
        tr = Trace(float(npz["period"]), int(npz["every"]), npz["forward"].astype(np.int32),
                   npz["backward"].astype(np.int32))
    for name in ("forward", "backward"):
        lags = getattr(tr, name)
        if lags.ndim != 1 or (lags.size and lags.min() < LOST):
            raise ValueError(f"{where}: {name} must be one lag >= 0 (or -1, lost) per packet")
    if not (tr.period > 0 and math.isfinite(tr.period)) or tr.every < 1:
        raise ValueError(f"{where}: period {tr.period!r} s, every {tr.every!r}: not a session's")
    return tr


def for_run(path: str, *, period: float, every: int, packets: int) -> Trace:
    """The trace ``path`` checked against a run: its control period and packet rate, and enough packets for
    the run's ``packets`` in each direction (a ValueError naming channel.trace and the fix otherwise)."""
    tr = load(path)
    where = f"channel.trace = {path!r}"
    if abs(tr.period - period) > 1e-9 * period:
        raise ValueError(f"{where} was recorded at a control period of {tr.period:g} s, this run's is {period:g} s:"
                         f" set sim.control_dt = {tr.period:g} (the live session's)")
    if tr.every != every:
        raise ValueError(f"{where} was recorded with a packet every {tr.every} control steps, this run sends one every"
                         f" {every}: set channel.rate_hz = {1.0 / (tr.every * tr.period):g}")
    short = min(len(tr.forward), len(tr.backward))
    if short < packets:
        raise ValueError(f"{where} holds {short} packets ({short * every * period:g} s) in its shorter direction;"
                         f" this run sends {packets}: set sim.duration to at most {short * every * period:g} s")
    return tr
