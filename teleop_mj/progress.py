"""A progress bar on stderr, for terminals only (the CLI decides when to show one)."""

from __future__ import annotations

import sys
import time


class Progress:
    """``bar(frac)`` redraws ``label [#####.....]  42.0%  eta 3.1 s``; frac = 1 ends the line."""

    def __init__(self, label: str):
        self.label = label
        self.t0 = time.perf_counter()

    def __call__(self, frac: float) -> None:
        width = 30
        done = int(frac * width)
        elapsed = time.perf_counter() - self.t0
        eta = elapsed * (1 - frac) / frac if frac > 0 else 0.0
        sys.stderr.write(f"\r{self.label:<16} [{'#' * done}{'.' * (width - done)}] {frac * 100:5.1f}%  eta {eta:5.1f} s")
        if frac >= 1.0:
            sys.stderr.write("\n")
        sys.stderr.flush()


def wanted(quiet: bool) -> bool:
    return not quiet and sys.stderr.isatty()
