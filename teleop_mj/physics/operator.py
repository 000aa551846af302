"""Operator hand, eq. (4), and its desired path s_h^r (Sect. 4.1), with an optional excitation.

In the stable reading of MODEL_NOTES the net operator term on the hand is lambda_h f_h: the hand
yields to the force it feels. The hand's total force is therefore

    M_h dds_h = M_h dds_h^r + k_h (ds_h^r - ds_h) + b_h (s_h^r - s_h) + lambda_h f_h

of which the contact itself supplies f_h (f_h <= 0 while pressing: the master pushes the hand
down); the muscles supply the rest (teleop_mj.physics.plant applies it on the hand's slide).

``operator.excitation`` adds a small known signal x(t) to s_h^r, and its derivatives to ds_h^r and
dds_h^r, so the feedforward of eq. (4) stays consistent: without contact the hand follows
s_h^r + x exactly. It drives the transparency measurements (teleop_mj.analysis.transparency).

Both engines read the excitation from one table, ``Excitation.table``: (x, dx, ddx) at the physics steps
k (t = k dt), computed by numpy TABLE_BLOCK steps at a time as the run reaches them (``Blocks``:
teleop_mj.physics.plant keeps it, the compiled engine reads the same ring of blocks), so memory stays flat
on a run of any length. Evaluated per step it cost 16 us (numpy, 30 lines) in Python and 1.3 us compiled;
the table costs ~2 us per step once, and reading it costs nothing in either engine.
"""

from __future__ import annotations

import math

import numpy as np

from teleop_mj.laws import operator as operator_law
from teleop_mj.params import Operator

PEAK_SAMPLES_PER_LINE = 64  # samples per period and line when the multisine's peak is computed
TABLE_BLOCK = 8192  # steps of Excitation.table computed at once
RING = 2  # blocks held at once (the compiled engine's chunk of steps spans at most two)


# the paper's path, teleop_mj.laws.operator.base_path(op, t) (op: an Operator, or any object with its names)
base_path = operator_law.base_path


def desired_path(op: Operator, t: float) -> tuple[float, float, float]:
    """(s_h^r, ds_h^r, dds_h^r) at any t: the paper's path plus ``operator.excitation`` (none by default).
    The engines read the excitation from ``Excitation.table`` instead (the same values, to rounding)."""
    if op.excitation == "none":
        return base_path(op, t)
    return operator_law.excited_path(op, t, *excitation_of(op)(t))


# one Excitation per Operator value, kept with the value so that an id is never reused while cached
_CACHE: dict[int, tuple[Operator, "Excitation"]] = {}


def excitation_of(op: Operator) -> "Excitation":
    """The (cached) Excitation of ``op``: built once per scenario, evaluated every physics step."""
    hit = _CACHE.get(id(op))
    if hit is None or hit[0] is not op:
        if len(_CACHE) > 64:
            _CACHE.clear()
        hit = _CACHE[id(op)] = (op, Excitation(op))
    return hit[1]


def multisine_lines(f_lo: float, f_hi: float) -> np.ndarray:
    """Line frequencies [Hz] of the multisine: every multiple k f_lo up to f_hi (period 1 / f_lo)."""
    return f_lo * np.arange(1, int(math.floor(f_hi / f_lo * (1 + 1e-12))) + 1)


def schroeder_phases(n: int) -> np.ndarray:
    """Schroeder's phases -pi k (k - 1) / n, k = 1..n: a flat-spectrum multisine of low crest factor,
    deterministic (no seed)."""
    k = np.arange(1, n + 1)
    return -math.pi * k * (k - 1) / n


def smoother_step(u: float) -> tuple[float, float, float]:
    """w = 6u^5 - 15u^4 + 10u^3 on [0, 1] and its first two derivatives in u: a C2 fade."""
    if u <= 0.0:
        return 0.0, 0.0, 0.0
    if u >= 1.0:
        return 1.0, 0.0, 0.0
    return (u**3 * (u * (6 * u - 15) + 10), 30 * u**2 * (u - 1) ** 2, 60 * u * (2 * u**2 - 3 * u + 1))


class Excitation:
    """x(t), dx, ddx [m, m/s, m/s^2] of ``operator.excitation``, faded in from exc_t0 over exc_fade.

    multisine: lines at k exc_f_lo (k = 1..K, K exc_f_lo <= exc_f_hi) of amplitude ~ 1/k (equal
    velocity per line: through the hand's impedance M_h s + k_h + b_h / s that is a nearly equal
    force per line over 1-20 Hz), Schroeder phases, scaled so the sum's peak over one period is
    exc_amp. Periodic with period 1 / exc_f_lo
    once faded in, so a record of whole periods has no leakage.
    chirp: exc_amp sin(2 pi (f_lo tau + (f_hi - f_lo) tau^2 / (2 T))), tau = t - exc_t0, T = exc_sweep,
    faded in and out over exc_fade, 0 after the sweep.
    """

    def __init__(self, op: Operator):
        self.kind, self.t0, self.fade = op.excitation, op.exc_t0, op.exc_fade
        self.f_lo, self.f_hi, self.amp, self.sweep = op.exc_f_lo, op.exc_f_hi, op.exc_amp, op.exc_sweep
        if self.kind == "multisine":
            self.lines = multisine_lines(self.f_lo, self.f_hi)
            self.omega = 2 * math.pi * self.lines
            self.phase = schroeder_phases(len(self.lines))
            u = np.linspace(0.0, 1.0 / self.f_lo, PEAK_SAMPLES_PER_LINE * len(self.lines), endpoint=False)
            unit = np.sin(np.outer(u, self.omega) + self.phase) @ (self.lines[0] / self.lines)
            self.line_amp = self.amp / np.abs(unit).max()  # amplitude of the lowest line
            self._a = self.line_amp * self.lines[0] / self.lines
            self._aw = self._a * self.omega
            self._aw2 = self._aw * self.omega

    def window(self, tau: float) -> tuple[float, float, float]:
        """Fade (w, dw/dt, ddw/dt^2) at tau = t - exc_t0."""
        end = self.sweep if self.kind == "chirp" else math.inf
        if tau < 0.0 or tau >= end:
            return 0.0, 0.0, 0.0
        if self.fade == 0.0:
            return 1.0, 0.0, 0.0
        u = min(tau, end - tau) / self.fade
        sign = 1.0 if tau <= end - tau else -1.0  # the fade-out runs the fade-in backwards
        w, dw, ddw = smoother_step(u)
        return w, sign * dw / self.fade, ddw / self.fade**2

    def signal(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The unfaded excitation and its derivatives at the times tau = t - exc_t0 (an array); the
        multisine's lines summed in order, one at a time (the same bits whatever the array's length)."""
        if self.kind == "multisine":
            x, dx, ddx = np.zeros(len(tau)), np.zeros(len(tau)), np.zeros(len(tau))
            for a, aw, aw2, omega, phase in zip(self._a, self._aw, self._aw2, self.omega, self.phase):
                theta = omega * tau + phase
                s = np.sin(theta)
                x += a * s
                dx += aw * np.cos(theta)
                ddx -= aw2 * s
            return x, dx, ddx
        rate = (self.f_hi - self.f_lo) / self.sweep  # Hz/s
        theta = 2 * math.pi * (self.f_lo * tau + 0.5 * rate * tau * tau)
        w = 2 * math.pi * (self.f_lo + rate * tau)  # instantaneous angular frequency
        s, c = np.sin(theta), np.cos(theta)
        A = self.amp
        return A * s, A * w * c, A * (2 * math.pi * rate * c - w * w * s)

    def at(self, t: np.ndarray) -> np.ndarray:
        """(x, dx, ddx) at the times t (an array): rows of shape (len(t), 3), faded by ``window``."""
        tau = np.asarray(t, dtype=float) - self.t0
        out = np.zeros((len(tau), 3))
        end = self.sweep if self.kind == "chirp" else math.inf
        inside = (tau >= 0.0) & (tau < end)
        full = inside & (np.minimum(tau, end - tau) >= self.fade)  # the window is (1, 0, 0) there
        W = np.zeros((len(tau), 3))
        W[full, 0] = 1.0
        for i in np.flatnonzero(inside & ~full):  # the fades: a few rows, the scalar window
            W[i] = self.window(float(tau[i]))
        on = np.flatnonzero(W.any(axis=1))
        if len(on):
            (w, dw, ddw), (x, dx, ddx) = W[on].T, self.signal(tau[on])
            out[on, 0], out[on, 1], out[on, 2] = w * x, dw * x + w * dx, ddw * x + 2 * dw * dx + w * ddx
        return out

    def table(self, dt: float, n: int, k0: int = 0) -> np.ndarray:
        """(x, dx, ddx) at the physics steps k = k0 .. k0 + n - 1 (t = k dt, as the plant's clock): what both
        engines read. Built TABLE_BLOCK steps at a time, so the temporaries stay small."""
        out = np.empty((n, 3))
        for j in range(0, n, TABLE_BLOCK):
            k = np.arange(k0 + j, k0 + min(n, j + TABLE_BLOCK), dtype=float)
            out[j:j + len(k)] = self.at(k * dt)
        return out

    def __call__(self, t: float) -> tuple[float, float, float]:
        x, dx, ddx = self.at(np.array([t]))[0].tolist()
        return x, dx, ddx


class Blocks:
    """``Excitation.table`` a block of TABLE_BLOCK steps at a time, in a ring of RING blocks: step k's row is
    ``ring[k % len(ring)]`` once its block is filled (``row`` fills it for the Python engine; the compiled
    engine calls ``ahead`` before each chunk of steps). The same rows as one table of the whole run: each block
    is the table's, computed from its first step (k0 = a multiple of TABLE_BLOCK) as the whole table was."""

    def __init__(self, excitation: Excitation, dt: float):
        self.excitation, self.dt = excitation, dt
        self.ring = np.zeros((RING * TABLE_BLOCK, 3))
        self.held = [-1] * RING  # the block in each slot

    def fill(self, block: int) -> None:
        slot = block % RING
        if self.held[slot] != block:
            self.ring[slot * TABLE_BLOCK:(slot + 1) * TABLE_BLOCK] = self.excitation.table(
                self.dt, TABLE_BLOCK, block * TABLE_BLOCK)
            self.held[slot] = block

    def ahead(self, k0: int, k1: int) -> None:
        """Fill the blocks of steps k0..k1 (at most RING blocks apart)."""
        for block in range(k0 // TABLE_BLOCK, k1 // TABLE_BLOCK + 1):
            self.fill(block)

    def row(self, k: int) -> tuple[float, float, float]:
        """(x, dx, ddx) at step k."""
        self.fill(k // TABLE_BLOCK)
        x, dx, ddx = self.ring[k % len(self.ring)].tolist()
        return x, dx, ddx
