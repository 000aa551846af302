"""The paper's equations, each written once, as plain functions of floats and tuples.

Both engines call these functions: the Python engine's classes (teleop_mj.physics.plant,
teleop_mj.control.controller, observer) call them as they are, and the compiled engine's kernels
(teleop_mj.engine.kernels) call the same source, which numba compiles into them: every function here
is decorated with ``jitable`` (``numba.extending.register_jitable``; the identity without numba).
Constants come in namedtuples (the same names in both engines), never in positional arrays.

Rules for a law here, so that both engines give the same bits: no numpy objects and no MuJoCo
(floats, tuples and, for the observers of any order, float sequences); math.sin, cos, exp and fmod
and ``x**p`` only (numba calls the same libm); keep each expression's operation order when editing
(numba neither contracts a*b+c into fma nor reassociates without fastmath, which is not used).
The slow, obvious references (teleop_mj.control.nominal.NominalModel, teleop_mj.engine.reference)
deliberately do not call the physical and control laws here: they are what the tests check them
against. (The reference runs in the engines' loop, teleop_mj.engine.loop, and so shares laws.rig:
the sensor noise, the computation delay and the range check, which are the loop's, not the plant's.)
"""

from __future__ import annotations

import math

try:
    import numba
    from numba.extending import overload, register_jitable

    def jitable(fn=None, *, inline="never"):
        """Mark ``fn`` as compilable into numba kernels; Python calls it unchanged. error_model="numpy": IEEE
        division, as the kernels (no zero checks, and no exception paths that keep numba from optimising).

        inline="never" (the default) leaves the inlining to LLVM, which inlines the same code at a fraction of
        the compile time: numba's own inlining ("always") re-types the whole callee at every call site (the
        paper's law took 17 s to compile that way, 3 s this way), and numba 0.68's miscompiles a function called
        twice in one kernel with a conditional expression (``x if c else y``) among its arguments (the second
        call is dropped; tests/test_channel_law.py holds the case). Floating point is the same either way: no
        fastmath, no contraction."""
        if fn is None:
            return lambda f: jitable(f, inline=inline)
        return register_jitable(error_model="numpy", inline=inline)(fn)

    @overload(math.fmod)
    def _fmod(x, y):  # numba lacks math.fmod; numpy's fmod is the same exact remainder
        import numpy as np

        return lambda x, y: np.fmod(x, y)

except ImportError:  # the Python engine runs without numba
    numba = None

    def jitable(fn=None, *, inline="never"):
        return (lambda f: f) if fn is None else fn
