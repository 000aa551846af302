"""Moves between a float array and registers for compiled blocks: ``block`` reads n floats as a tuple (a
namedtuple's fields), ``store`` writes a tuple back, ``padded`` widens a tuple with zeros. Compiled, numba
intrinsics (straight loads and stores, no bounds checks); called from Python (the Python engine runs the
built-in TDPA halves' block functions on a list), plain Python.

They live here, low, because both the engine's loop (teleop_mj.engine.kernels) and the controllers' compiled
blocks (teleop_mj.control.blocks) use them.
"""

from __future__ import annotations

def block(a, at, n):
    """(a[at], ..., a[at + n - 1]) as Python floats (a list's, or a numpy array's)."""
    return tuple(float(v) for v in a[at:at + n])


def store(a, at, tup):
    """a[at:at + len(tup)] = tup."""
    a[at:at + len(tup)] = tup


def padded(tup, n):
    """tup with zeros to n floats."""
    return (*tup, *(0.0,) * (n - len(tup)))


try:
    from llvmlite import ir
    from numba.core import types
    from numba.extending import intrinsic, overload

    @intrinsic
    def _block(typingctx, a, at, n):
        """(a[at], ..., a[at + n - 1]) of a C-contiguous 1-d array, n a literal: n loads, no bounds check.
        numba's to_fixed_tuple sets one item of the tuple per loop trip and copies the whole tuple each
        time (n^2 moves: 1225 for the law's 35 constants, most of law_step's time)."""
        if not (isinstance(a, types.Array) and a.ndim == 1 and a.layout == "C"
                and isinstance(n, types.IntegerLiteral) and isinstance(at, types.Integer)):
            return None
        count = n.literal_value
        tup = types.UniTuple(a.dtype, count)

        def codegen(context, builder, sig, args):
            data = context.make_array(sig.args[0])(context, builder, args[0]).data
            start = context.cast(builder, args[1], sig.args[1], types.intp)
            out = context.get_constant_undef(tup)
            for i in range(count):
                ptr = builder.gep(data, [builder.add(start, ir.Constant(start.type, i))])
                out = builder.insert_value(out, builder.load(ptr), i)
            return out

        return tup(a, at, n), codegen

    @intrinsic
    def _store(typingctx, a, at, tup):
        """a[at:at + len(tup)] = tup for a C-contiguous 1-d float array and a tuple of floats (a namedtuple's
        fields): len(tup) straight stores, no bounds check; the inverse of ``block``."""
        if not (isinstance(a, types.Array) and a.ndim == 1 and a.layout == "C" and isinstance(at, types.Integer)
                and isinstance(tup, types.BaseTuple) and all(t == a.dtype for t in tup.types)):
            return None
        count = len(tup.types)

        def codegen(context, builder, sig, args):
            data = context.make_array(sig.args[0])(context, builder, args[0]).data
            start = context.cast(builder, args[1], sig.args[1], types.intp)
            for i in range(count):
                ptr = builder.gep(data, [builder.add(start, ir.Constant(start.type, i))])
                builder.store(builder.extract_value(args[2], i), ptr)
            return context.get_dummy_value()

        return types.none(a, at, tup), codegen

    @intrinsic
    def _padded(typingctx, tup, n):
        """A tuple of floats (a namedtuple's fields) as n floats, zeros after its own; n a literal >= its length.
        Gives the states of different laws one type (a dispatch by kind returns any of them)."""
        if not (isinstance(tup, types.BaseTuple) and isinstance(n, types.IntegerLiteral)
                and all(t == types.float64 for t in tup.types) and n.literal_value >= len(tup.types)):
            return None
        count, have = n.literal_value, len(tup.types)
        out_t = types.UniTuple(types.float64, count)

        def codegen(context, builder, sig, args):
            out = context.get_constant_undef(out_t)
            zero = context.get_constant(types.float64, 0.0)
            for i in range(count):
                out = builder.insert_value(out, builder.extract_value(args[0], i) if i < have else zero, i)
            return out

        return out_t(tup, n), codegen

    @overload(block, prefer_literal=True)
    def _block_ov(a, at, n):
        return lambda a, at, n: _block(a, at, n)

    @overload(store)
    def _store_ov(a, at, tup):
        return lambda a, at, tup: _store(a, at, tup)

    @overload(padded, prefer_literal=True)
    def _padded_ov(tup, n):
        return lambda tup, n: _padded(tup, n)
except ImportError:  # Python alone
    pass
