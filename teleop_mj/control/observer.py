"""Enhanced nonlinear disturbance observer (ENDOB), eqs. (19)-(20), Euler-discretised.

For a subsystem dy/dt = v + d(t) (y = de_P with v = u_P + f_1n, or y = e_F with v = u_F + f_2n)
the observer models d as a Taylor polynomial of order r (eq. 16) and estimates it as

    eps = z + L y,   d_hat = eps[0],   dz/dt = (A - L C) eps - L v

with A the r x r shift matrix, C = [1 0 ... 0]. Its error obeys de/dt = (A - L C) e - B d^(r),
whose characteristic polynomial is s^r + l^1 s^(r-1) + ... + l^r (eq. 23, Theorem 1). r = 1 is the
traditional NDOB.
"""

from __future__ import annotations

import math

import numpy as np


def binomial_gains(r: int, o: float) -> list[float]:
    """l^i = C(r, i) o^i: the coefficients of (s + o)^r, all r poles at -o (r = 3: 3o, 3o^2, o^3)."""
    if r < 1:
        raise ValueError(f"observer order r = {r}: must be >= 1")
    if not o > 0:
        raise ValueError(f"observer pole o = {o}: must be > 0")
    return [math.comb(r, i) * o**i for i in range(1, r + 1)]


def error_matrix(gains: list[float]) -> np.ndarray:
    """A_e = A - L C of eq. (22)."""
    r = len(gains)
    a = np.eye(r, k=1)
    a[:, 0] -= np.asarray(gains)
    return a


class ENDOB:
    """Observer state z (length r); ``estimate`` then ``update`` once per control step."""

    def __init__(self, gains: list[float], dt: float):
        gains = [float(g) for g in gains]
        if not gains:
            raise ValueError("ENDOB gains: need at least one gain (r >= 1)")
        if not dt > 0:
            raise ValueError(f"ENDOB dt = {dt}: must be > 0")
        poles = np.linalg.eigvals(error_matrix(gains))
        if not np.all(poles.real < 0):
            raise ValueError(f"ENDOB gains {gains}: s^r + l^1 s^(r-1) + ... + l^r is not Hurwitz (poles {poles})")
        # Euler on dz = A_e z + ...: stable only while every discrete pole 1 + dt*p is inside the unit circle
        if not np.all(np.abs(1 + dt * poles) < 1):
            raise ValueError(f"ENDOB gains {gains} with dt = {dt}: the Euler-discretised observer is unstable;"
                             " lower the pole o or the step dt (need dt * o < 2 for all poles)")
        self.L = gains
        self.r = len(gains)
        self.dt = dt
        self.z = [0.0] * self.r
        self.eps = [0.0] * self.r
        self.d_hat = 0.0

    def reset(self, y: float = 0.0) -> None:
        """Restart so that d_hat starts from 0 at the current output y (eps = 0)."""
        self.z = [-l * y for l in self.L]
        self.eps = [0.0] * self.r
        self.d_hat = 0.0

    def estimate(self, y: float) -> float:
        """d_hat from the current measured output y (eq. 19: eps = z + L y)."""
        self.eps = eps = [z + l * y for z, l in zip(self.z, self.L)]
        self.d_hat = eps[0]
        return eps[0]

    def update(self, v: float) -> None:
        """Advance z by one step with the input v = u + f_n actually applied over that step.

        Row i of dz = (A - L C) eps - L v is eps[i + 1] - l^i (eps[0] + v), with eps[r] = 0.
        """
        eps, dt = self.eps, self.dt
        w = eps[0] + v
        self.z = [z + dt * (e_next - l * w) for z, l, e_next in zip(self.z, self.L, eps[1:] + [0.0])]


class ENDOB3(ENDOB):
    """The same observer for r <= 3, unrolled: ~4x faster than the generic lists in the control loop.

    An order r < 3 is embedded in r = 3 with zero gains l^(r+1..3): its extra states start at 0 and
    stay exactly 0, so the arithmetic is that of the order-r observer. tests/test_observer.py
    compares it with ENDOB step by step.
    """

    def __init__(self, gains: list[float], dt: float):
        if not 1 <= len(gains) <= 3:
            raise ValueError(f"ENDOB3 gains {gains}: need 1 to 3 gains, use ENDOB for higher orders")
        super().__init__(gains, dt)
        self._L3 = (*self.L, 0.0, 0.0)[:3]

    z = property(lambda self: list(self._z[: self.r]), lambda self, z: setattr(self, "_z", (*z, 0.0, 0.0)[:3]))
    eps = property(lambda self: list(self._eps[: self.r]), lambda self, e: setattr(self, "_eps", (*e, 0.0, 0.0)[:3]))

    def estimate(self, y: float) -> float:
        z0, z1, z2 = self._z
        l0, l1, l2 = self._L3
        self._eps = (e0, _, _) = (z0 + l0 * y, z1 + l1 * y, z2 + l2 * y)
        self.d_hat = e0
        return e0

    def update(self, v: float) -> None:
        e0, e1, e2 = self._eps
        l0, l1, l2 = self._L3
        z0, z1, z2 = self._z
        dt = self.dt
        w = e0 + v
        self._z = (z0 + dt * (e1 - l0 * w), z1 + dt * (e2 - l1 * w), z2 - dt * l2 * w)


def make_observer(gains: list[float], dt: float) -> ENDOB:
    """The fastest exact implementation for these gains."""
    return ENDOB3(gains, dt) if len(gains) <= 3 else ENDOB(gains, dt)
