"""numba for the compiled engine's kernels: ``njit`` (cached, keyed on the sources each function reaches by
teleop_mj.engine.jitcache); ``block`` / ``store`` / ``padded`` (teleop_mj.control.arrays) move a namedtuple of
floats between a float array and registers. Without numba, a plain Python stand-in (the Python engine runs;
the compiled one says numba is missing).
"""

from __future__ import annotations

from teleop_mj.control.arrays import block, padded, store  # noqa: F401 (the kernels' moves)

try:
    import numba

    from teleop_mj.engine import jitcache

    jitcache.install()  # before the first njit(cache=True): the cache is keyed on the sources reached

    # error_model="numpy": IEEE division (no zero checks; none of the kernels divides by a possible 0)
    njit = numba.njit(cache=True, error_model="numpy")
except ImportError:  # the Python engine runs without numba; the compiled engine says it is missing
    numba = None

    def njit(fn):
        fn.py_func = fn
        return fn
