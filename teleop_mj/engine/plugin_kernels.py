"""The controller's blocks inside the compiled engine: every CompiledLaw and CompiledHalf (teleop_mj.control.form),
the built-in controllers' (teleop_mj.control.tsm_blocks, tdpa_blocks) and a user's plugin alike.

A block's functions are compiled into one C function of a fixed signature,

    void block(const double *constants, double *state, const double *input, double *outputs)

(a numba ``cfunc`` wrapping them: the constants rebuilt from their flat floats into the block's (nested)
tuple, the state an array over ``state``, the input a Reading, or a half's mode and Local and remote
payload), and the engine's loop calls it through its address, which the run stores in P's BLOCKS block
with those of its constants and state. The loop's cached callback therefore never depends on a controller:
it is compiled once, and each block is compiled on its own (``compile``), cached on the sources it
reaches (``key``): an edit to a law recompiles only the blocks that reach it.

``halves`` and ``network_row`` are the two-site wiring: send, carry, step, and the network's logged row,
its widths declared by the halves (payload, log, energy: P's N_M, N_S, LOG_M, LOG_S, ENERGY).
"""

from __future__ import annotations

import hashlib
import inspect
import math
import time
from pathlib import Path

import numpy as np

from teleop_mj.control.form import (HALF_OUTPUTS, OUTPUTS, REMOTE_MAX, Local, Reading, half_outputs,
                                    outputs)
from teleop_mj.engine import jitcache
from teleop_mj.engine.jit import njit, numba
from teleop_mj.engine.jitcache import sources
from teleop_mj.laws import channel as channel_law

# P's BLOCKS block: the addresses of a block's C function, its flat constants and its state: the centralised
# law's at MASTER, or the master half's at MASTER and the slave's at SLAVE; what the halves declare: their
# payloads' lengths N_M, N_S, their own network columns LOG_M, LOG_S, ENERGY 1 when both log their port's W
FN, CONSTANTS, STATE = 0, 1, 2
MASTER, SLAVE, N_M, N_S, LOG_M, LOG_S, ENERGY = 0, 3, 6, 7, 8, 9, 10
WIDTH = 11
# a network row's first columns, whatever the halves: rx_age_m, rx_age_s, arrived_m, arrived_s, lost_ms, lost_sm
NET_FIXED = 6
N_READING, N_OUT, N_HALF_OUT = len(Reading._fields), len(OUTPUTS), len(HALF_OUTPUTS)
# a half's C function reads (mode: 0 send, 1 step, 2 log; Local's fields; got; the remote payload, REMOTE_MAX
# floats) and writes its payload (send), HALF_OUTPUTS (step) or its log values and W (log), REMOTE_MAX floats
HALF_SEND, HALF_STEP, HALF_LOG = 0.0, 1.0, 2.0
HALF_GOT, HALF_REMOTE = 1 + len(Local._fields), 2 + len(Local._fields)
N_HALF_IN = HALF_REMOTE + REMOTE_MAX
assert REMOTE_MAX == channel_law.PAYLOAD_MAX == 8  # held() reads 8 floats

if numba is not None:  # else only the Python engine runs a CompiledLaw (its step's Python function)
    from llvmlite import ir
    from numba import carray, types
    from numba.core import cgutils
    from numba.extending import intrinsic, overload

    @intrinsic
    def call(typingctx, fn, c, x, m, n_out):
        """fn(c, x, &m, &out) for the addresses fn, c, x (int64), the inputs m (a tuple of floats) and n_out (a
        literal) outputs: the outputs' tuple, through two stack buffers."""
        if not (isinstance(m, types.UniTuple) and m.dtype == types.float64 and isinstance(n_out, types.IntegerLiteral)):
            return None
        n_in, count = m.count, n_out.literal_value
        out_t = types.UniTuple(types.float64, count)

        def codegen(context, builder, signature, args):
            dbl = ir.DoubleType()
            fnty = ir.FunctionType(ir.VoidType(), [dbl.as_pointer()] * 4)
            mbuf = cgutils.alloca_once(builder, ir.ArrayType(dbl, n_in))
            obuf = cgutils.alloca_once(builder, ir.ArrayType(dbl, count))
            zero = ir.Constant(ir.IntType(32), 0)
            for i in range(n_in):
                at = builder.gep(mbuf, [zero, ir.Constant(ir.IntType(32), i)])
                builder.store(builder.extract_value(args[3], i), at)
            ptr = [builder.inttoptr(a, dbl.as_pointer()) for a in args[1:3]]
            builder.call(builder.inttoptr(args[0], fnty.as_pointer()),
                         [*ptr, builder.bitcast(mbuf, dbl.as_pointer()), builder.bitcast(obuf, dbl.as_pointer())])
            vals = [builder.load(builder.gep(obuf, [zero, ir.Constant(ir.IntType(32), i)])) for i in range(count)]
            return context.make_tuple(builder, out_t, vals)

        return out_t(types.int64, types.int64, types.int64, m, n_out), codegen

    @intrinsic
    def store(typingctx, ptr, tup, n):
        """ptr[i] = float(tup[i]) for every item of a tuple of numbers (bools and ints cast as numba casts),
        which must be n (a literal) long: a half's send() returns what its PAYLOAD names."""
        if not isinstance(tup, types.BaseTuple) or not isinstance(n, types.IntegerLiteral):
            return None
        if len(tup) != n.literal_value:  # compile() names the mismatch first
            return None

        def codegen(context, builder, signature, args):
            for i, ty in enumerate(signature.args[1].types):
                v = context.cast(builder, builder.extract_value(args[1], i), ty, types.float64)
                builder.store(v, builder.gep(args[0], [ir.Constant(ir.IntType(64), i)]))
            return context.get_dummy_value()

        return types.void(types.CPointer(types.float64), tup, n), codegen

    @intrinsic
    def load(typingctx, ptr, at, n):
        """(ptr[at], ..., ptr[at + n - 1]), n a literal."""
        if not isinstance(n, types.IntegerLiteral):
            return None
        tup = types.UniTuple(types.float64, n.literal_value)

        def codegen(context, builder, signature, args):
            start = context.cast(builder, args[1], signature.args[1], types.int64)
            vals = [builder.load(builder.gep(args[0], [builder.add(start, ir.Constant(ir.IntType(64), i))]))
                    for i in range(n.literal_value)]
            return context.make_tuple(builder, tup, vals)

        return tup(types.CPointer(types.float64), at, n), codegen

    @overload(outputs)
    def _outputs(r):  # numba: (tau_m, tau_s) or the seven OUTPUTS, told apart by the tuple's length when typing
        if isinstance(r, types.BaseTuple) and len(r) == 2:
            return lambda r: (r[0], r[1], 0.0, 0.0, 0.0, 0.0, 0.0)
        if isinstance(r, types.BaseTuple) and len(r) == N_OUT:
            return lambda r: r
        return None

    @njit
    def step(P, at, t, q_m, dq_m, q_s, dq_s, f_h, f_e, contact_h, contact_e):
        """The centralised law's block on one measurement: the seven OUTPUTS (saturated 1.0 or 0.0)."""
        return call(int(P[at + FN]), int(P[at + CONSTANTS]), int(P[at + STATE]),
                    (t, q_m, dq_m, q_s, dq_s, f_h, f_e, 1.0 if contact_h else 0.0, 1.0 if contact_e else 0.0), N_OUT)

    @overload(half_outputs)
    def _half_outputs(r):  # numba: a torque, (tau, saturated), or the six HALF_OUTPUTS
        if isinstance(r, types.BaseTuple) and len(r) == N_HALF_OUT:
            return lambda r: (r[0], r[1], r[2], r[3], r[4], r[5])
        if isinstance(r, types.BaseTuple) and len(r) == 2:
            return lambda r: (r[0], r[1], 0.0, 0.0, 0.0, 0.0)
        if isinstance(r, (types.Float, types.Integer)):
            return lambda r: (r, 0.0, 0.0, 0.0, 0.0, 0.0)
        return None

    @njit
    def half_send(P, at, t, q, dq, f, contact):
        """A CompiledHalf's send(): its payload, REMOTE_MAX floats (those past its PAYLOAD are 0)."""
        z = 0.0
        return call(int(P[at + FN]), int(P[at + CONSTANTS]), int(P[at + STATE]),
                    (HALF_SEND, t, q, dq, f, 1.0 if contact else 0.0, z, z, z, z, z, z, z, z, z), REMOTE_MAX)

    @njit
    def half_step(P, at, t, q, dq, f, contact, remote, got):
        """A CompiledHalf's step(): HALF_OUTPUTS from its remote payload (REMOTE_MAX floats) and got."""
        return call(int(P[at + FN]), int(P[at + CONSTANTS]), int(P[at + STATE]),
                    (HALF_STEP, t, q, dq, f, 1.0 if contact else 0.0, 1.0 if got else 0.0) + remote, N_HALF_OUT)

    @njit
    def half_log(P, at):
        """A CompiledHalf's log(): its network columns' values and W, REMOTE_MAX floats (those past them 0)."""
        return call(int(P[at + FN]), int(P[at + CONSTANTS]), int(P[at + STATE]), (HALF_LOG,), REMOTE_MAX)
    @njit
    def held(L):
        """The payload a link holds (teleop_mj.laws.channel), REMOTE_MAX floats (zeros before the first)."""
        h = channel_law.HELD
        return L[h], L[h + 1], L[h + 2], L[h + 3], L[h + 4], L[h + 5], L[h + 6], L[h + 7]

    @njit
    def halves(P, at, RF, RB, j, t, q_m, dq_m, f_h, c_h, q_s, dq_s, f_e, c_e):
        """TwoSites.step on two halves: each sends, the links carry (RF master -> slave, RB back), each steps on
        what it holds: (the master's HALF_OUTPUTS, the slave's, a packet held at the master, at the slave)."""
        channel_law.push(RF, j, half_send(P, at + MASTER, t, q_m, dq_m, f_h, c_h))
        channel_law.push(RB, j, half_send(P, at + SLAVE, t, q_s, dq_s, f_e, c_e))
        channel_law.pull(RB, j)
        channel_law.pull(RF, j)
        have_m, have_s = channel_law.held_step(RB) >= 0, channel_law.held_step(RF) >= 0
        r_m = half_step(P, at + MASTER, t, q_m, dq_m, f_h, c_h, held(RB), have_m)
        r_s = half_step(P, at + SLAVE, t, q_s, dq_s, f_e, c_e, held(RF), have_s)
        return r_m, r_s, have_m, have_s

    @njit
    def net_width(P, at):
        """len(TwoSites.NETWORK_COLUMNS) of two halves: 6, both payloads as received, both halves' own columns,
        E_net when both log their port's energy."""
        return (NET_FIXED + int(P[at + N_M]) + int(P[at + N_S]) + int(P[at + LOG_M]) + int(P[at + LOG_S])
                + int(P[at + ENERGY]))

    @njit
    def network_row(P, at, NET, row, RF, RB, j, period, have_m, have_s):
        """TwoSites.network_row into row ``row`` of NET: the held packets' ages (nan before the first), arrivals
        and losses, the remote payloads as received (the slave's at the master, then the master's at the slave;
        nan before the first), each half's own columns (log), and E_net = W_m + W_s."""
        nan = math.nan
        k = row * net_width(P, at)
        NET[k] = float(channel_law.age_steps(RB, j)) * period if have_m else nan
        NET[k + 1] = float(channel_law.age_steps(RF, j)) * period if have_s else nan
        NET[k + 2], NET[k + 3] = RB[channel_law.ARRIVED], RF[channel_law.ARRIVED]
        NET[k + 4], NET[k + 5] = RF[channel_law.LOST_NOW], RB[channel_law.LOST_NOW]
        k += NET_FIXED
        n_m, n_s, h = int(P[at + N_M]), int(P[at + N_S]), channel_law.HELD
        for i in range(n_s):
            NET[k + i] = RB[h + i] if have_m else nan
        k += n_s
        for i in range(n_m):
            NET[k + i] = RF[h + i] if have_s else nan
        k += n_m
        energy = P[at + ENERGY] != 0.0
        W = 0.0
        for side, n_log in ((MASTER, int(P[at + LOG_M])), (SLAVE, int(P[at + LOG_S]))):
            if n_log or energy:
                v = half_log(P, at + side)
                for i in range(n_log):
                    NET[k + i] = v[i]
                k += n_log
                if energy:  # W_m + W_s, in that order
                    W = v[n_log] if side == MASTER else W + v[n_log]
        if energy:
            NET[k] = W

# ------------------------------------------------------------------ the constants: read from their flat floats
def _constants_reader(ty):
    """An intrinsic read(ptr) -> the constants of numba type ``ty`` from their flat floats at ptr."""
    @intrinsic
    def read(typingctx, ptr):
        def codegen(context, builder, signature, args):
            at = [0]

            def build(t):
                if isinstance(t, types.BaseTuple):
                    return context.make_tuple(builder, t, [build(s) for s in t.types])
                v = builder.load(builder.gep(args[0], [ir.Constant(ir.IntType(64), at[0])]))
                at[0] += 1
                return context.cast(builder, v, types.float64, t)

            return build(ty)

        return ty(types.CPointer(types.float64)), codegen

    return read


def _wrapper(user_step, read, n_state):
    """The C function around the user's step (module level factory, no globals of the plugin: the cache key
    is ``key``, not this closure's contents)."""
    def plugin(c_ptr, x_ptr, m_ptr, o_ptr):
        c = read(c_ptr)
        x = carray(x_ptr, n_state)
        m = carray(m_ptr, N_READING)
        r = outputs(user_step(c, x, Reading(m[0], m[1], m[2], m[3], m[4], m[5], m[6], m[7] != 0.0, m[8] != 0.0)))
        o = carray(o_ptr, N_OUT)
        o[0], o[1], o[2], o[3], o[4], o[5], o[6] = r[0], r[1], r[2], r[3], r[4], r[5], 1.0 if r[6] else 0.0
    return plugin


def no_log(c, x):
    """The log of a half without network columns of its own."""
    return ()


def _half_wrapper(user_send, user_step, user_log, read, n_state, n_send, n_remote, n_log):
    """The C function around a CompiledHalf's send, step and log (mode HALF_SEND, HALF_STEP or HALF_LOG)."""
    def half(c_ptr, x_ptr, i_ptr, o_ptr):
        c = read(c_ptr)
        x = carray(x_ptr, n_state)
        if i_ptr[0] == HALF_SEND:
            store(o_ptr, user_send(c, x, Local(i_ptr[1], i_ptr[2], i_ptr[3], i_ptr[4], i_ptr[5] != 0.0)), n_send)
        elif i_ptr[0] == HALF_STEP:
            r = half_outputs(user_step(c, x, Local(i_ptr[1], i_ptr[2], i_ptr[3], i_ptr[4], i_ptr[5] != 0.0),
                                       load(i_ptr, HALF_REMOTE, n_remote), i_ptr[HALF_GOT] != 0.0))
            o_ptr[0] = r[0]
            o_ptr[1] = 1.0 if r[1] else 0.0
            o_ptr[2], o_ptr[3], o_ptr[4], o_ptr[5] = r[2], r[3], r[4], r[5]
        else:
            store(o_ptr, user_log(c, x), n_log)
    return half


def _functions(plugin) -> tuple:
    """The functions a block compiles: (step,) of a CompiledLaw, (send, step, log) of a CompiledHalf."""
    if plugin.BLOCK == "half":
        return plugin.send_fn, plugin.law.step_fn, plugin.log_fn or no_log
    return (plugin.step_fn,)


# what every block's C function is made of besides its own functions: the form (Reading, Local), the moves
# (block, store), this wrapper and the constants' reader, jitable
ABI = ("control/form.py", "control/arrays.py", "engine/plugin_kernels.py", "laws/__init__.py")


def key(plugin) -> str:
    """sha256 (16 hex digits) of what a block's compiled code is made of: its functions' sources (and theirs,
    teleop_mj.engine.jitcache.sources), the ABI files, the functions' names, the constants' types, the state's
    length and, for a half, the payloads' and its log's lengths. Nothing else: an edit elsewhere (another law,
    the loop) leaves it."""
    law = plugin.law if plugin.BLOCK == "half" else plugin
    fns = [getattr(f, "py_func", f) for f in _functions(plugin)]
    files = sorted({p for f in fns for p in sources(f)} | {jitcache.PACKAGE / f for f in ABI})
    h = hashlib.sha256(jitcache.digest(files).encode())
    h.update(f"{[f.__qualname__ for f in fns]}\0{numba.typeof(law.constants)}\0{len(law.state)}".encode())
    if plugin.BLOCK == "half":
        h.update(f"\0half {len(plugin.PAYLOAD)} {len(plugin.remote_zeros)} {_n_log(plugin)}".encode())
    return h.hexdigest()[:16]


def _n_log(half) -> int:
    return len(half.log_names) + half.energy


_COMPILED: dict = {}
_FIRST: dict = {}  # key -> the compile's info, until a run has reported it


def compile(plugin, *, ahead: bool = False):
    """(the C function of a CompiledLaw or a CompiledHalf, {"plugin_jit": "compiled" | "cached" | "loaded",
    "plugin_key": key, "plugin_compile_s": seconds to compile or load it}), memoised in the process; ValueError
    (one line naming the plugin's file and what to fix) when numba cannot compile it. ``ahead``: compiled
    before its run (engine.check), whose first call here then reports this compile instead of a load."""
    from teleop_mj.progress import compiling

    t0 = time.perf_counter()
    k = key(plugin)
    if k in _COMPILED:  # compiled earlier in this process: its first run reports that compile (a CLI's check
        # or warm compiles before the run), later ones a load
        first = _FIRST.get(k) if ahead else _FIRST.pop(k, None)
        return _COMPILED[k], first or {"plugin_jit": "loaded", "plugin_key": k, "plugin_compile_s": 0.0}
    law = plugin.law if plugin.BLOCK == "half" else plugin
    what = "a controller block" if law.file.startswith(str(Path(__file__).parents[1])) else "the compiled plugin"
    name = f"{getattr(plugin, 'name', '')}, {plugin.side}" if plugin.BLOCK == "half" else getattr(plugin, "name", "")
    with compiling(f"{what} {name} ({Path(law.file).name})", key=k, cache=jitcache.cache_dir()):
        cf = _compile(plugin, k)
    info = {"plugin_jit": "cached" if cf.cache_hits else "compiled", "plugin_key": k,
            "plugin_compile_s": time.perf_counter() - t0}
    if ahead:  # compiled before its run (engine.check): that run reports it
        _FIRST[k] = info
    return cf, info


def _compile(plugin, k: str):
    """compile's work: numba's C function of ``plugin`` (key ``k``), from its cache or compiled, memoised."""
    from numba.core import caching, errors
    from numba.core.ccallback import CFunc

    law = plugin.law if plugin.BLOCK == "half" else plugin
    read = _constants_reader(numba.typeof(law.constants))
    jitted = [f if hasattr(f, "py_func") else numba.njit(error_model="numpy")(f) for f in _functions(plugin)]
    if plugin.BLOCK == "half":
        n = len(plugin.PAYLOAD)
        try:  # what send() returns, typed as the C function will call it: PAYLOAD's length, else a clear line
            args = (numba.typeof(law.constants), types.Array(types.float64, 1, "C"),
                    numba.typeof(Local(0.0, 0.0, 0.0, 0.0, False)))
            jitted[0].compile(args)
            out = jitted[0].overloads[args].signature.return_type
        except errors.NumbaError as exc:
            raise ValueError(compile_error(plugin, exc)) from exc
        if not isinstance(out, types.BaseTuple) or len(out) != n:
            got = f"{len(out)} values" if isinstance(out, types.BaseTuple) else f"a {out}"
            raise ValueError(f"compiled plugin {law.file}: the {plugin.side} half's"
                             f" {getattr(plugin.send_fn, '__qualname__', 'send')}() returns {got} where its PAYLOAD"
                             f" names {n} ({', '.join(plugin.PAYLOAD)}): return a tuple of {n} numbers")
        fn = _half_wrapper(*jitted, read, len(law.state), n, len(plugin.remote_zeros), _n_log(plugin))
    else:
        fn = _wrapper(*jitted, read, len(law.state))
    where = _writable(jitcache.blocks_dir())

    class PluginCache(caching.FunctionCache):
        """numba's cache of this block's C function: its own files, named and keyed by ``key``."""

        def __init__(self, py_func):
            super().__init__(py_func)
            self._cache_path = str(where)
            self._cache_file = caching.IndexDataCacheFile(cache_path=self._cache_path, filename_base=f"plugin-{k}",
                                                          source_stamp=k)

        def _index_key(self, sig, codegen):
            return sig, codegen.magic_tuple(), k

        def load_overload(self, sig, target_context):
            try:
                return super().load_overload(sig, target_context)
            except ImportError:  # the entry names the plugin's module, not importable here: compile afresh
                return None

    sig = types.void(*[types.CPointer(types.float64)] * 4)
    cf = CFunc(fn, (sig.args, sig.return_type), {}, {"error_model": "numpy", "nopython": True})
    cf._cache = PluginCache(fn)
    try:
        cf.compile()
    except errors.NumbaError as exc:
        raise ValueError(compile_error(plugin, exc)) from exc
    _COMPILED[k] = cf
    return cf


def _writable(path: Path) -> Path:
    """``path``, created; else ~/.cache/teleop_mj/blocks when it cannot be."""
    for p in (path, Path.home() / ".cache" / "teleop_mj" / "blocks"):
        try:
            p.mkdir(parents=True, exist_ok=True)
            return p
        except OSError:
            continue
    return path


def compile_error(plugin, exc) -> str:
    """One line: which plugin's functions numba cannot compile, where, why, and what to do."""
    import re

    text = str(exc)
    fns = [getattr(f, "py_func", f) for f in _functions(plugin) if f is not no_log]
    file = inspect.getsourcefile(fns[-1] if len(fns) < 3 else fns[1])  # the step's
    where = ""
    for m in re.finditer(r'File "([^"]+)", line (\d+)', text):
        if Path(m.group(1)).resolve() == Path(file).resolve():
            where = f" (line {m.group(2)})"
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    at = next((i for i, ln in enumerate(lines) if not ln.startswith(("Failed in", "During:", "File ", "^", "<source"))
               and "pipeline" not in ln), None)
    why = type(exc).__name__ if at is None else lines[at]
    if at is not None and why.endswith("signature:") and at + 1 < len(lines):  # numba's ">>> f(types)" next
        why = f"{why} {lines[at + 1].lstrip('> ')}"
    names = " / ".join(f"{f.__qualname__}()" for f in fns)
    return (f"compiled plugin {file}{where}: numba cannot compile {names}: {why[:300]}; write it with floats, tuples"
            " and the float state array only (no Python objects; helpers decorated with teleop_mj.laws.jitable or"
            " numba.njit), or run it on the Python engine (--set sim.engine=python)")
