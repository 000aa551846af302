"""A user's compiled law (teleop_mj.control.plugins.CompiledLaw) inside the compiled engine.

The user's ``step(c, x, m)`` is compiled once into a C function of a fixed signature,

    void plugin(const double *constants, double *state, const double *measurement, double *outputs)

(a numba ``cfunc`` wrapping it: the constants rebuilt from their flat floats into the user's (nested)
tuple, the state an array over ``state``, the measurement a teleop_mj.control.plugins.Reading), and the
kernels call it through its address, which the run stores in P's PLUGIN block with those of its
constants and state. The engine's cached callback therefore never depends on the plugin: one cache
serves every plugin, and the plugin's code is cached on its own, keyed on its sources (``key``).
"""

from __future__ import annotations

import hashlib
import inspect
import math
import sys
import time
import types as pytypes
from pathlib import Path

import numpy as np

from teleop_mj.control.plugins import OUTPUTS, REMOTE_MAX, CompiledHalf, Local, Reading, half_outputs, outputs
from teleop_mj.engine import jitcache
from teleop_mj.engine.jit import njit, numba
from teleop_mj.laws import channel as channel_law

# P's PLUGIN block: the addresses of the compiled step, its flat constants and its state (0: no plugin); for
# two CompiledHalf, the master's at MASTER, the slave's at SLAVE, and their payloads' lengths
FN, CONSTANTS, STATE = 0, 1, 2
MASTER, SLAVE, N_M, N_S = 0, 3, 6, 7
WIDTH = 8
N_READING, N_OUT = len(Reading._fields), len(OUTPUTS)
# a half's C function reads (mode: 0 send, 1 step; Local's fields; got; the remote payload, REMOTE_MAX floats)
# and writes its payload (send) or (tau, saturated) (step) into REMOTE_MAX floats
HALF_SEND, HALF_STEP, HALF_GOT, HALF_REMOTE = 0.0, 1.0, 1 + len(Local._fields), 2 + len(Local._fields)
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
    def step(P, at, out, t, q_m, dq_m, q_s, dq_s, f_h, f_e, contact_h, contact_e):
        """The user's compiled law on one measurement: (tau_m, tau_s); u_P, u_F, d_P_hat, d_F_hat and
        saturated into out[0:5]."""
        r = call(int(P[at + FN]), int(P[at + CONSTANTS]), int(P[at + STATE]),
                 (t, q_m, dq_m, q_s, dq_s, f_h, f_e, 1.0 if contact_h else 0.0, 1.0 if contact_e else 0.0), N_OUT)
        out[0], out[1], out[2], out[3], out[4] = r[2], r[3], r[4], r[5], r[6]
        return r[0], r[1]

    @overload(half_outputs)
    def _half_outputs(r):  # numba: a torque, or (tau, saturated)
        if isinstance(r, types.BaseTuple) and len(r) == 2:
            return lambda r: (r[0], r[1])
        if isinstance(r, (types.Float, types.Integer)):
            return lambda r: (r, 0.0)
        return None

    @njit
    def half_send(P, at, t, q, dq, f, contact):
        """A CompiledHalf's send(): its payload, REMOTE_MAX floats (those past its PAYLOAD are 0)."""
        z = 0.0
        return call(int(P[at + FN]), int(P[at + CONSTANTS]), int(P[at + STATE]),
                    (HALF_SEND, t, q, dq, f, 1.0 if contact else 0.0, z, z, z, z, z, z, z, z, z), REMOTE_MAX)

    @njit
    def half_step(P, at, t, q, dq, f, contact, remote, got):
        """A CompiledHalf's step(): (tau, saturated) from its remote payload (REMOTE_MAX floats) and got."""
        r = call(int(P[at + FN]), int(P[at + CONSTANTS]), int(P[at + STATE]),
                 (HALF_STEP, t, q, dq, f, 1.0 if contact else 0.0, 1.0 if got else 0.0) + remote, 2)
        return r[0], r[1]
    @njit
    def held(L):
        """The payload a link holds (teleop_mj.laws.channel), REMOTE_MAX floats (zeros before the first)."""
        h = channel_law.HELD
        return L[h], L[h + 1], L[h + 2], L[h + 3], L[h + 4], L[h + 5], L[h + 6], L[h + 7]

    @njit
    def halves(P, at, RF, RB, j, t, q_m, dq_m, f_h, c_h, q_s, dq_s, f_e, c_e):
        """TwoSites.step on two CompiledHalf: each sends, the links carry (RF master -> slave, RB back), each
        steps on what it holds: (tau_m, tau_s, saturated)."""
        channel_law.push(RF, j, half_send(P, at + MASTER, t, q_m, dq_m, f_h, c_h))
        channel_law.push(RB, j, half_send(P, at + SLAVE, t, q_s, dq_s, f_e, c_e))
        channel_law.pull(RB, j)
        channel_law.pull(RF, j)
        tau_m, sat_m = half_step(P, at + MASTER, t, q_m, dq_m, f_h, c_h, held(RB), channel_law.held_step(RB) >= 0)
        tau_s, sat_s = half_step(P, at + SLAVE, t, q_s, dq_s, f_e, c_e, held(RF), channel_law.held_step(RF) >= 0)
        return tau_m, tau_s, 1.0 if (sat_m != 0.0 or sat_s != 0.0) else 0.0

    @njit
    def net_width(P, at):
        """len(TwoSites.NETWORK_COLUMNS) of two CompiledHalf: 6 + both payloads."""
        return 6 + int(P[at + N_M]) + int(P[at + N_S])

    @njit
    def log_rx(P, at, NET, row, RF, RB, have_m, have_s):
        """The remote payloads as received into NET[row:] (TwoSites.network_row): the slave's (at the master),
        then the master's (at the slave); nan before the first."""
        n_m, n_s, h = int(P[at + N_M]), int(P[at + N_S]), channel_law.HELD
        for i in range(n_s):
            NET[row + i] = RB[h + i] if have_m else math.nan
        for i in range(n_m):
            NET[row + n_s + i] = RF[h + i] if have_s else math.nan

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


def _half_wrapper(user_send, user_step, read, n_state, n_send, n_remote):
    """The C function around a CompiledHalf's send and step (mode HALF_SEND or HALF_STEP in its input)."""
    def half(c_ptr, x_ptr, i_ptr, o_ptr):
        c = read(c_ptr)
        x = carray(x_ptr, n_state)
        local = Local(i_ptr[1], i_ptr[2], i_ptr[3], i_ptr[4], i_ptr[5] != 0.0)
        if i_ptr[0] == HALF_SEND:
            store(o_ptr, user_send(c, x, local), n_send)
        else:
            tau, sat = half_outputs(user_step(c, x, local, load(i_ptr, HALF_REMOTE, n_remote), i_ptr[HALF_GOT] != 0.0))
            o_ptr[0] = tau
            o_ptr[1] = 1.0 if sat else 0.0
    return half


# ------------------------------------------------------------------ the cache key: the plugin's sources
def sources(fn) -> list[Path]:
    """The source files of ``fn`` and of every function and module it reaches through its globals (the
    plugin's file, what it imports from teleop_mj.laws, a helper file of the user's), sorted."""
    seen: set[int] = set()
    files: set[Path] = set()

    def visit(obj):
        obj = getattr(obj, "py_func", obj)  # a numba dispatcher: its Python function
        if id(obj) in seen:
            return
        seen.add(id(obj))
        if isinstance(obj, pytypes.ModuleType):
            f = getattr(obj, "__file__", None)
            if f and not _installed(f):
                files.add(Path(f).resolve())
                for v in list(vars(obj).values()):
                    if isinstance(v, pytypes.FunctionType) or hasattr(v, "py_func"):
                        visit(v)
            return
        if not isinstance(obj, pytypes.FunctionType):
            return
        f = inspect.getsourcefile(obj)
        if f is None or _installed(f):
            return
        files.add(Path(f).resolve())
        code, g = obj.__code__, obj.__globals__
        names = set(code.co_names)
        for const in code.co_consts:  # nested functions and comprehensions
            if isinstance(const, pytypes.CodeType):
                names |= set(const.co_names)
        for name in names:
            if name in g:
                visit(g[name])
        for cell in obj.__closure__ or ():
            try:
                visit(cell.cell_contents)
            except ValueError:  # an empty cell
                pass

    visit(fn)
    return sorted(files)


def _installed(f: str) -> bool:
    """A file of the standard library or of a third-party package (numpy, numba): not the user's code."""
    p = str(Path(f).resolve())
    return "site-packages" in p and "teleop_mj" not in p or p.startswith(sys.base_prefix + "/lib")


def _functions(plugin) -> tuple:
    """The user's functions a plugin compiles: (step,) of a CompiledLaw, (send, step) of a CompiledHalf."""
    if isinstance(plugin, CompiledHalf):
        return plugin.send_fn, plugin.law.step_fn
    return (plugin.step_fn,)


def key(plugin) -> str:
    """sha256 (16 hex digits) of what a plugin's compiled code is made of: its functions' sources (and theirs,
    ``sources``), teleop_mj/control/plugins.py (the form), the engine's key (teleop_mj.engine.jitcache.KEY: the laws and the kernels), the functions'
    names, the constants' types, the state's length and, for a half, the payloads' lengths."""
    h = hashlib.sha256(jitcache.KEY.encode())
    h.update(Path(inspect.getfile(Reading)).read_bytes())  # the form itself: Reading, Local (control/plugins.py)
    law = plugin.law if isinstance(plugin, CompiledHalf) else plugin
    fns = [getattr(f, "py_func", f) for f in _functions(plugin)]
    for path in sorted({p for f in fns for p in sources(f)}):
        h.update(f"{path}\0".encode())
        h.update(path.read_bytes())
    h.update(f"{[f.__qualname__ for f in fns]}\0{numba.typeof(law.constants)}\0{len(law.state)}".encode())
    if isinstance(plugin, CompiledHalf):
        h.update(f"\0half {len(plugin.PAYLOAD)} {len(plugin.remote_zeros)}".encode())
    return h.hexdigest()[:16]


_COMPILED: dict = {}


def compile(plugin):
    """(the C function of a CompiledLaw or a CompiledHalf, {"plugin_jit": "compiled" | "cached" | "loaded", "plugin_key": key,
    "plugin_compile_s": seconds to compile or load it}), memoised in the process; ValueError (one line naming the plugin's file and what to fix) when numba
    cannot compile it."""
    from teleop_mj.progress import compiling

    t0 = time.perf_counter()
    k = key(plugin)
    if k in _COMPILED:
        return _COMPILED[k], {"plugin_jit": "loaded", "plugin_key": k, "plugin_compile_s": 0.0}
    law = plugin.law if isinstance(plugin, CompiledHalf) else plugin
    with compiling(f"the compiled plugin {Path(law.file).name}", key=k, cache=jitcache.cache_dir()):
        cf = _compile(plugin, k)
    return cf, {"plugin_jit": "cached" if cf.cache_hits else "compiled", "plugin_key": k,
                "plugin_compile_s": time.perf_counter() - t0}


def _compile(plugin, k: str):
    """compile's work: numba's C function of ``plugin`` (key ``k``), from its cache or compiled, memoised."""
    from numba.core import caching, errors
    from numba.core.ccallback import CFunc

    law = plugin.law if isinstance(plugin, CompiledHalf) else plugin
    read = _constants_reader(numba.typeof(law.constants))
    jitted = [f if hasattr(f, "py_func") else numba.njit(error_model="numpy")(f) for f in _functions(plugin)]
    if isinstance(plugin, CompiledHalf):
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
        fn = _half_wrapper(*jitted, read, len(law.state), n, len(plugin.remote_zeros))
    else:
        fn = _wrapper(*jitted, read, len(law.state))

    class PluginCache(caching.FunctionCache):
        """numba's cache of this plugin's C function: its own files, named and keyed by ``key``."""

        def __init__(self, py_func):
            super().__init__(py_func)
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


def compile_error(plugin, exc) -> str:
    """One line: which plugin's functions numba cannot compile, where, why, and what to do."""
    import re

    text = str(exc)
    fns = [getattr(f, "py_func", f) for f in _functions(plugin)]
    file = inspect.getsourcefile(fns[-1])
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
