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
import sys
import time
import types as pytypes
from pathlib import Path

import numpy as np

from teleop_mj.control.plugins import OUTPUTS, Reading, outputs

# P's PLUGIN block: the addresses of the compiled step, the flat constants and the state (0: no plugin)
FN, CONSTANTS, STATE = 0, 1, 2
WIDTH = 3
N_READING, N_OUT = len(Reading._fields), len(OUTPUTS)

try:
    import numba
    from llvmlite import ir
    from numba import carray, types
    from numba.core import cgutils
    from numba.extending import intrinsic, overload

    from teleop_mj.engine import jitcache

    jitcache.install()
    njit = numba.njit(cache=True, error_model="numpy")

    @intrinsic
    def call(typingctx, fn, c, x, m):
        """fn(c, x, &m, &out) for the addresses fn, c, x (int64) and the measurement m (a tuple of
        N_READING floats): the N_OUT outputs, through two stack buffers."""
        if not (isinstance(m, types.UniTuple) and m.count == N_READING):
            return None
        out_t = types.UniTuple(types.float64, N_OUT)

        def codegen(context, builder, signature, args):
            dbl = ir.DoubleType()
            fnty = ir.FunctionType(ir.VoidType(), [dbl.as_pointer()] * 4)
            mbuf = cgutils.alloca_once(builder, ir.ArrayType(dbl, N_READING))
            obuf = cgutils.alloca_once(builder, ir.ArrayType(dbl, N_OUT))
            zero = ir.Constant(ir.IntType(32), 0)
            for i in range(N_READING):
                at = builder.gep(mbuf, [zero, ir.Constant(ir.IntType(32), i)])
                builder.store(builder.extract_value(args[3], i), at)
            ptr = [builder.inttoptr(a, dbl.as_pointer()) for a in args[1:3]]
            builder.call(builder.inttoptr(args[0], fnty.as_pointer()),
                         [*ptr, builder.bitcast(mbuf, dbl.as_pointer()), builder.bitcast(obuf, dbl.as_pointer())])
            vals = [builder.load(builder.gep(obuf, [zero, ir.Constant(ir.IntType(32), i)])) for i in range(N_OUT)]
            return context.make_tuple(builder, out_t, vals)

        return out_t(types.int64, types.int64, types.int64, m), codegen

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
                 (t, q_m, dq_m, q_s, dq_s, f_h, f_e, 1.0 if contact_h else 0.0, 1.0 if contact_e else 0.0))
        out[0], out[1], out[2], out[3], out[4] = r[2], r[3], r[4], r[5], r[6]
        return r[0], r[1]
except ImportError:  # without numba only the Python engine runs a CompiledLaw (its step's Python function)
    numba = None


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


def key(law) -> str:
    """sha256 (16 hex digits) of what the plugin's compiled code is made of: its step's sources (and theirs,
    ``sources``), the engine's key (teleop_mj.engine.jitcache.KEY: the laws and the kernels), the step's
    name, the constants' types and the state's length."""
    h = hashlib.sha256(jitcache.KEY.encode())
    for path in sources(law.py_step):
        h.update(f"{path}\0".encode())
        h.update(path.read_bytes())
    h.update(f"{law.py_step.__qualname__}\0{numba.typeof(law.constants)}\0"
             f"{len(law.state)}".encode())
    return h.hexdigest()[:16]


_COMPILED: dict = {}


def compile(law):
    """(the compiled step of a CompiledLaw, {"plugin_jit": "compiled" | "cached" | "loaded", "plugin_key": key,
    "plugin_compile_s": seconds to compile or load it}), memoised in the process; ValueError (one line naming the plugin's file and what to fix) when numba
    cannot compile it."""
    from numba.core import caching, errors
    from numba.core.ccallback import CFunc

    t0 = time.perf_counter()
    k = key(law)
    if k in _COMPILED:
        return _COMPILED[k], {"plugin_jit": "loaded", "plugin_key": k, "plugin_compile_s": 0.0}
    ty = numba.typeof(law.constants)
    dispatcher = law.step_fn if hasattr(law.step_fn, "py_func") else numba.njit(error_model="numpy")(law.step_fn)
    fn = _wrapper(dispatcher, _constants_reader(ty), len(law.state))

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
        raise ValueError(compile_error(law, exc)) from exc
    _COMPILED[k] = cf
    return cf, {"plugin_jit": "cached" if cf.cache_hits else "compiled", "plugin_key": k,
                "plugin_compile_s": time.perf_counter() - t0}


def compile_error(law, exc) -> str:
    """One line: which plugin's step numba cannot compile, where, why, and what to do."""
    import re

    text = str(exc)
    file = inspect.getsourcefile(law.py_step)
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
    return (f"compiled plugin {file}{where}: numba cannot compile {law.py_step.__qualname__}(): {why[:300]}; write the"
            " step with floats, tuples and the float state array only (no Python objects; helpers decorated with"
            " teleop_mj.laws.jitable or numba.njit), or run it on the Python engine (--set sim.engine=python)")
