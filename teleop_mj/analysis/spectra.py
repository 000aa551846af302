"""Welch cross-spectra and the H1 frequency-response estimator, in numpy.

Welch: the record is cut into segments of ``nperseg`` samples (``overlap`` of them shared), each
detrended (linear) and windowed; the one-sided spectra are the averages of conj(X) Y over the
segments, scaled to a density (units^2 / Hz). For the estimator only ratios matter, so the scaling
cancels; it is kept for the density's own sake.

H1: with u the input (velocity) and y the output (force), H = S_uy / S_uu and the coherence
gamma^2 = |S_uy|^2 / (S_uu S_yy) in [0, 1]: 1 where y is a linear function of u, lower where noise,
nonlinearity or too little excitation enter. A point with gamma^2 < COHERENCE_MIN is marked
unreliable (``FRF.reliable``) and left out of the figures.

Periodic excitation (a multisine of period nperseg / fs) is analysed best with the boxcar window, no
overlap and a constant detrend: every line falls on a bin and nothing leaks. Hann with 50 % overlap
and a linear detrend suits a chirp or a drifting record.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

COHERENCE_MIN = 0.9  # below this the estimate is reported as unreliable


def window(name: str, n: int) -> np.ndarray:
    """A periodic window of n samples: "hann" or "boxcar"."""
    if name == "boxcar":
        return np.ones(n)
    if name == "hann":
        return 0.5 - 0.5 * np.cos(2 * np.pi * np.arange(n) / n)
    raise ValueError(f"window {name!r}: choose hann or boxcar")


def _detrend(seg: np.ndarray, kind: str) -> np.ndarray:
    """Remove each row's mean ("constant") or least-squares line ("linear": a slow drift), or nothing."""
    if kind == "none":
        return seg
    if kind == "constant":
        return seg - seg.mean(axis=-1, keepdims=True)
    if kind != "linear":
        raise ValueError(f"detrend {kind!r}: choose linear, constant or none")
    n = seg.shape[-1]
    u = np.arange(n) - (n - 1) / 2.0
    mean = seg.mean(axis=-1, keepdims=True)
    slope = (seg @ u)[..., None] / (u @ u)
    return seg - mean - slope * u


def segments(x: np.ndarray, nperseg: int, overlap: float) -> np.ndarray:
    """(n_segments, nperseg) view of x; the tail that fills no whole segment is dropped."""
    x = np.asarray(x, dtype=float)
    if not 0 <= overlap < 1:
        raise ValueError(f"overlap = {overlap!r}: must be in [0, 1)")
    if nperseg < 2 or len(x) < nperseg:
        raise ValueError(f"record of {len(x)} samples is shorter than one segment of {nperseg}")
    step = max(1, int(round(nperseg * (1 - overlap))))
    starts = np.arange(0, len(x) - nperseg + 1, step)
    return np.stack([x[s:s + nperseg] for s in starts])


@dataclass(frozen=True)
class Spectra:
    """One-sided Welch spectra of an input u and an output y: S_uu, S_yy (real), S_uy = E[conj(U) Y]."""

    f: np.ndarray  # Hz
    S_uu: np.ndarray
    S_yy: np.ndarray
    S_uy: np.ndarray
    n_segments: int


def welch(u, y, fs: float, nperseg: int, *, window_name: str = "hann", overlap: float = 0.5,
          detrend: str = "linear") -> Spectra:
    """Welch auto- and cross-spectral densities of u and y sampled at fs [Hz].

    A linear detrend suits a windowed record with drift; on whole periods of a periodic signal it
    would bias the lines (a sine over a period correlates with a ramp): use "constant" there.
    """
    u, y = np.asarray(u, dtype=float), np.asarray(y, dtype=float)
    if u.shape != y.shape:
        raise ValueError(f"u and y differ in length ({len(u)} and {len(y)} samples)")
    w = window(window_name, nperseg)
    U = np.fft.rfft(_detrend(segments(u, nperseg, overlap), detrend) * w, axis=-1)
    Y = np.fft.rfft(_detrend(segments(y, nperseg, overlap), detrend) * w, axis=-1)
    scale = 1.0 / (fs * (w @ w))
    one_sided = np.full(U.shape[-1], 2.0)
    one_sided[0] = 1.0
    if nperseg % 2 == 0:
        one_sided[-1] = 1.0
    k = scale * one_sided
    return Spectra(f=np.fft.rfftfreq(nperseg, 1.0 / fs),
                   S_uu=k * (np.abs(U) ** 2).mean(axis=0), S_yy=k * (np.abs(Y) ** 2).mean(axis=0),
                   S_uy=k * (np.conj(U) * Y).mean(axis=0), n_segments=U.shape[0])


@dataclass(frozen=True)
class FRF:
    """A frequency response H(f) = Y / U (H1) with its coherence."""

    f: np.ndarray  # Hz
    H: np.ndarray  # complex
    coherence: np.ndarray  # gamma^2 in [0, 1]

    @property
    def magnitude(self) -> np.ndarray:
        return np.abs(self.H)

    @property
    def phase_deg(self) -> np.ndarray:
        return np.degrees(np.angle(self.H))

    def reliable(self, threshold: float = COHERENCE_MIN) -> np.ndarray:
        """True where the coherence is at least ``threshold``."""
        return self.coherence >= threshold

    def at(self, mask: np.ndarray) -> "FRF":
        return FRF(f=self.f[mask], H=self.H[mask], coherence=self.coherence[mask])


def h1(u, y, fs: float, nperseg: int, *, window_name: str = "hann", overlap: float = 0.5,
       detrend: str = "linear") -> FRF:
    """H1 estimate of y / u: S_uy / S_uu, with the coherence |S_uy|^2 / (S_uu S_yy)."""
    sp = welch(u, y, fs, nperseg, window_name=window_name, overlap=overlap, detrend=detrend)
    tiny = np.finfo(float).tiny
    H = sp.S_uy / np.maximum(sp.S_uu, tiny)
    coh = np.abs(sp.S_uy) ** 2 / np.maximum(sp.S_uu * sp.S_yy, tiny)
    if sp.n_segments == 1:  # one segment: gamma^2 is 1 by construction and says nothing
        coh = np.full_like(coh, np.nan)
    return FRF(f=sp.f, H=H, coherence=np.clip(coh, 0.0, 1.0))


def ratio(a: FRF, b: FRF) -> FRF:
    """a / b on a shared frequency grid; its coherence is the lesser of the two (both must hold)."""
    if a.f.shape != b.f.shape or not np.allclose(a.f, b.f):
        raise ValueError("the two responses are on different frequency grids")
    with np.errstate(divide="ignore", invalid="ignore"):
        return FRF(f=a.f, H=a.H / b.H, coherence=np.minimum(a.coherence, b.coherence))
