"""The compiled engine: the whole closed loop inside MuJoCo's step, Python only between chunks.

A numba ``cfunc`` of signature ``void(const mjModel*, mjData*)`` is registered with
``mujoco.set_mjcb_control``. MuJoCo calls it inside ``mj_step`` after the position and velocity
stages and their sensors, before actuation: the point where ``mj_step1`` ends. There it runs
``kernels.control_step``: it senses state k (the plant's contact law and terms), runs the controller
every N-th step, writes the log into a bounded buffer (handed to the loop between chunks), and sets ``ctrl`` and ``qfrc_applied``
for this step and the armature for the next; the operator's excitation it reads from the plant's table,
as the Python engine does. That is the Python engine's mj_step1 / sense /
controller / mj_step2 split, step for step. The run advances in chunks
``mj_step(m, d, nstep=chunk)`` ending where the Python loop checks (every WARNING_CHECK steps):
between chunks Python hands over the next block of sensor noise and of the links' packet draws
(teleop_mj.network.channel.Link.fill; the kernels run teleop_mj.laws.channel on the links' own
states, so their counts are the links' statistics after the run), checks the stop flags set by the
compiled code (range divergence, a lost contact), stop requests and MuJoCo's warnings, and updates
the progress bar. The callback is always unregistered in ``finally``.

The callback finds the run's arrays through a table of addresses kept in a global of its own
compiled module (``_slot``): calling the cfunc with a null model pointer stores the table's
address, so nothing is baked into the cached machine code.
"""

from __future__ import annotations

import ctypes
import math
import threading
import time
import types as pytypes

import mujoco
import numpy as np

from teleop_mj.control import diagram
from teleop_mj.control.form import flatten
from teleop_mj.measurement import Measurement
from teleop_mj.engine import kernels as K
from teleop_mj.engine import plugin_kernels
from teleop_mj.engine.loop import Loop
from teleop_mj.engine.step import NOISE_BLOCK, WARNING_CHECK, Diverged, check_state, next_row
from teleop_mj.laws.operator import Path
from teleop_mj.laws.plant import LOST_BODY, LOST_HAND, cos_pi

# addresses of P, S, LOG, NET, NOISE, RF, RB, EXC, sensordata, ctrl, qfrc_applied, armature; their sizes; the mjData
_ARRAYS = 12
_TABLE = 2 * _ARRAYS + 1


if K.numba is not None:
    from llvmlite import ir
    from numba import carray, types
    from numba.extending import intrinsic

    @intrinsic
    def _slot(typingctx):
        """Pointer to an int64 global of the callback's own module (the table's address)."""
        def codegen(context, builder, signature, args):
            name = "teleop_mj_engine_table"
            gv = builder.module.globals.get(name)
            if gv is None:
                gv = ir.GlobalVariable(builder.module, ir.IntType(64), name)
                gv.linkage = "internal"
                gv.initializer = ir.Constant(ir.IntType(64), 0)
            return gv
        return types.CPointer(types.int64)(), codegen

    @intrinsic
    def _f64(typingctx, addr):
        def codegen(context, builder, signature, args):
            return builder.inttoptr(args[0], ir.PointerType(ir.DoubleType()))
        return types.CPointer(types.float64)(types.int64), codegen

    @intrinsic
    def _i64(typingctx, addr):
        def codegen(context, builder, signature, args):
            return builder.inttoptr(args[0], ir.PointerType(ir.IntType(64)))
        return types.CPointer(types.int64)(types.int64), codegen

    @intrinsic
    def _addr(typingctx, ptr):
        def codegen(context, builder, signature, args):
            return builder.ptrtoint(args[0], ir.IntType(64))
        return types.int64(types.voidptr), codegen


def _callback(m, d):
    """The body of the cfunc (module level, no closure: numba's cache key is then the same in every process)."""
    slot = _slot()
    if _addr(m) == 0:  # registration: d carries the table's address (0 to forget it)
        slot[0] = _addr(d)
        return
    a = slot[0]
    if a == 0:
        return
    tab = carray(_i64(a), 25)  # _TABLE
    if _addr(d) != tab[24]:  # another run's mjData (a Python-engine run in another thread): not ours
        return
    K.control_step(carray(_f64(tab[0]), tab[12]), carray(_f64(tab[1]), tab[13]), carray(_f64(tab[2]), tab[14]),
                   carray(_f64(tab[3]), tab[15]), carray(_f64(tab[4]), tab[16]), carray(_f64(tab[5]), tab[17]),
                   carray(_f64(tab[6]), tab[18]), carray(_f64(tab[7]), tab[19]), carray(_f64(tab[8]), tab[20]),
                   carray(_f64(tab[9]), tab[21]), carray(_f64(tab[10]), tab[22]), carray(_f64(tab[11]), tab[23]))


def _build_callback():
    return K.numba.cfunc(types.void(types.voidptr, types.voidptr), cache=True, error_model="numpy")(_callback)


_CALLBACK: dict = {}
_RUNNING = threading.Lock()


def callback():
    """(the cfunc, {"compile_s": seconds to compile it or load it from numba's cache in this process (0 once
    loaded), "jit": "compiled" | "cached" | "loaded", "jit_key": the hash of the sources it was compiled from
    (teleop_mj.engine.jitcache)})."""
    from teleop_mj.engine.jitcache import KEY, cache_dir
    from teleop_mj.progress import compiling

    if "cb" in _CALLBACK:
        return _CALLBACK["cb"], {"compile_s": 0.0, "jit": "loaded", "jit_key": KEY}
    t0 = time.perf_counter()
    with compiling("the compiled engine", key=KEY, cache=cache_dir()):  # says so; Ctrl-C, SIGTERM stop it
        _CALLBACK["cb"] = cb = _build_callback()
    return cb, {"compile_s": time.perf_counter() - t0, "jit": "cached" if cb.cache_hits else "compiled",
                "jit_key": KEY}


# ------------------------------------------------------------------ what the engine covers
def compiled_form(c) -> list:
    """The blocks a controller object runs as on the compiled engine: [a CompiledLaw] or [its two CompiledHalf]
    (its ``compiled()``, teleop_mj.control.form), or [] when it has none (a Python controller)."""
    make = getattr(c, "compiled", None)
    form = make() if callable(make) else None
    if form is None:
        return []
    return list(form) if isinstance(form, tuple) else [form]


def uncovered(scenario, controller, plant, made=None) -> str:
    """Why the compiled engine cannot run this, or "" when it can; ``made``: the controller built from
    ``controller``'s name (teleop_mj.engine.build), built here when not given."""
    from teleop_mj.control.registry import CONTROLLERS

    if K.numba is None:
        return "numba is not installed (pip install numba)"
    if not isinstance(controller, str):
        if getattr(controller, "compiled", lambda: None)() is not controller:
            return ("the controller is a Python object (a user's controller runs compiled only in the compiled form,"
                    " teleop_mj.control.form.CompiledLaw)")
    elif not compiled_form(made if made is not None else build_named(scenario, controller, plant)):
        if controller not in CONTROLLERS:
            return (f"controller {controller!r} is a Python plugin (its factory returns no CompiledLaw or CompiledHalf"
                    " pair: the compiled form is in teleop_mj/control/form.py)")
        return f"controller {controller!r} has no compiled form here"
    if plant is not None and plant.k != 0:
        return "the plant passed in has already advanced"
    return ""


def build_named(scenario, name: str, plant=None, seed: int = 0):
    from teleop_mj.control.registry import build
    from teleop_mj.physics.geometry import L_M, L_S

    l_m, l_s = (plant.l_m, plant.l_s) if plant is not None else (L_M, L_S)
    return build(name, scenario, l_m=l_m, l_s=l_s, dt=scenario.sim.steps_per_control * scenario.sim.dt, seed=seed)


# ------------------------------------------------------------------ the run
def _params(scenario, plant, controller, parts, compiled) -> np.ndarray:
    """P of a run of ``controller``; ``parts``: its blocks, ``compiled``: (C function, flat constants, state) of
    each."""
    sim = scenario.sim
    P = np.zeros(K.P_SIZE)
    P[K.P_DT], P[K.P_N], P[K.P_L] = plant.dt, sim.steps_per_control, sim.log_every
    P[K.P_DECIM] = sim.log_every > 1
    sn = scenario.sensors
    P[K.P_NOISY] = any((sn.q_noise, sn.dq_noise, sn.f_noise))
    P[K.P_TWO] = len(parts) == 2
    op = scenario.operator
    for block, values in (("CONTACT", plant.contact), ("GEOMETRY", plant.geometry), ("PIVOT_M", plant.pivot_m),
                          ("PIVOT_S", plant.pivot_s), ("TERMS", plant.terms), ("INERTIA", plant.inertia),
                          ("HAND", plant.hand), ("PATH", Path(op.s_ref_amp, op.t_turn, op.cycles))):
        K.put(P, block, values)
    P[K.P_NOISE_BLOCK] = NOISE_BLOCK
    PK, at = plugin_kernels, K.P_BLOCKS  # the blocks' C functions, constants and states; what the halves declare
    for side, (fn, flat, state) in zip((PK.MASTER, PK.SLAVE), compiled):
        P[at + side + PK.FN], P[at + side + PK.CONSTANTS], P[at + side + PK.STATE] = (
            fn.address, flat.ctypes.data, state.ctypes.data)
    if len(parts) == 2:  # the two-site path's sizes, from the run's diagram (teleop_mj.control.diagram)
        z = diagram.sizes(diagram.build(controller))
        P[at + PK.N_M], P[at + PK.N_S], P[at + PK.LOG_M], P[at + PK.LOG_S], P[at + PK.ENERGY] = (
            z["n_m"], z["n_s"], z["log_m"], z["log_s"], z["energy"])
    P[K.P_PERIOD] = sim.steps_per_control * sim.dt  # the control period the links count ages in
    P[K.P_DELAY] = sim.compute_delay
    P[K.P_EXC] = 0 if plant.excitation is None else len(plant.excitation.ring)
    return P


def simulate_compiled(scenario, controller, *, seed: int = 0, progress=None, plant=None, reason: str = "",
                      stream=None):
    """teleop_mj.engine.python.simulate_python on the compiled engine: the same Result, bit for bit.
    ``controller``: a name (built here) or an object in the compiled form (its ``compiled()``)."""
    from teleop_mj.errors import stop_requested
    from teleop_mj.physics.plant import LiftPlant

    cb, jit = callback()
    plant = plant or LiftPlant(scenario)
    sim = scenario.sim
    n_steps = int(round(sim.duration / sim.dt))
    N, L = sim.steps_per_control, sim.log_every
    c = build_named(scenario, controller, plant, seed) if isinstance(controller, str) else controller
    c.reset()
    parts = compiled_form(c)
    if not parts:
        raise ValueError(f"controller {getattr(c, 'name', c)!r} has no compiled form: run it on the Python engine")
    two = len(parts) == 2
    links = c.links() if two else ()  # their states carry the payload floats: the kernels run the law on them
    m, d = plant.model, plant.data
    compiled, blocks = [], []  # each block's C function, constants as flat floats and state (alive until the end)
    for part in parts:
        fn, info = plugin_kernels.compile(part)
        compiled.append((fn, np.array(flatten(part.constants) or [0.0]), part.state))
        blocks.append({"block": part.name, "side": getattr(part, "side", "both"), "jit": info["plugin_jit"],
                       "key": info["plugin_key"], "compile_s": info["plugin_compile_s"]})
        if not getattr(part.law if hasattr(part, "law") else part, "step_fn").__module__.startswith("teleop_mj."):
            jit = {**jit, **info}  # a user's plugin: named as such
    jit = {**jit, "compile_s": jit["compile_s"] + sum(b["compile_s"] for b in blocks), "blocks": blocks}

    P = _params(scenario, plant, c, parts, compiled)
    S = np.zeros(K.S_SIZE + K.RING_WIDTH * sim.compute_delay)  # the ring of sim.compute_delay at its end
    S[K.S_T], S[K.S_COS_PI_T] = plant.t, cos_pi(plant.t)  # as the plant's reset set it
    S[K.S_N_H:K.S_N_H + 3], S[K.S_N_E:K.S_N_E + 3] = plant.normal_h, plant.normal_e
    decimated = L > 1
    width = K.LOG_WIDTH + (K.NEXT_WIDTH if decimated else 0)
    n_rows = -(-(-(-n_steps // N)) // L)
    # a bounded log: one chunk of mj_step adds at most WARNING_CHECK rows, and the rows go to the loop (kept in
    # memory, or streamed to disk) once Loop.CHUNK are held
    cap = min(n_rows, Loop.CHUNK + WARNING_CHECK + 1)
    LOG = np.zeros(cap * width)
    net_width = int(plugin_kernels.net_width(P, K.P_BLOCKS)) if two else 0
    assert not two or net_width == len(c.NETWORK_COLUMNS), (net_width, c.NETWORK_COLUMNS)
    assert plugin_kernels.NET_FIXED == len(diagram.NET_FIXED)
    NET = np.zeros(cap * net_width if two else 1)
    noisy = P[K.P_NOISY] != 0.0
    NOISE = np.zeros(K.NOISE_SLOTS * NOISE_BLOCK * K.NOISE_WIDTH if noisy else 1)
    RF, RB = (np.frombuffer(link.state, dtype=np.float64) for link in links) if two else (np.zeros(1),) * 2
    # the plant's ring of excitation blocks (teleop_mj.physics.operator.Blocks), the one the Python engine reads
    EXC = np.zeros(3) if plant.excitation is None else plant.excitation.ring.reshape(-1)
    arrays = (P, S, LOG, NET, NOISE, RF, RB, EXC, d.sensordata, d.ctrl, d.qfrc_applied, m.dof_armature)
    for a in arrays:
        assert a.dtype == np.float64 and a.flags.c_contiguous
    table = np.array([a.ctypes.data for a in arrays] + [a.size for a in arrays] + [d._address], dtype=np.int64)
    assert len(arrays) == _ARRAYS and len(table) == _TABLE and d.sensordata.size == 22

    loop = Loop(scenario, plant, c, seed, progress=progress, stream=stream)  # the Python engine's noise, checks, ending
    noise = NOISE.reshape(-1, K.NOISE_WIDTH) if noisy else None
    drawn = 0  # noise blocks drawn so far, in the Python engine's order
    warn = d.warning

    def sense_final() -> None:
        """Sense the state the run stands in (the Python engine's last sense), unless a stop came first."""
        if S[K.S_STOP] == K.STOP_NONE:
            S[K.S_MODE] = K.MODE_SENSE
            mujoco.mj_step1(m, d)

    def raise_stop() -> None:
        code = S[K.S_STOP]
        if code == K.STOP_RANGE:
            st = Measurement(t=S[K.S_T], q_m=S[K.S_Q_M], dq_m=S[K.S_DQ_M], q_s=S[K.S_Q_S], dq_s=S[K.S_DQ_S],
                             f_h=S[K.S_F_H], f_e=S[K.S_F_E], contact_h=S[K.S_C_H] != 0.0,
                             contact_e=S[K.S_C_E] != 0.0)
            at = pytypes.SimpleNamespace(s_h=S[K.S_S_H], s_e=S[K.S_S_E], scenario=scenario)
            check_state(st, at, S[K.S_TAU_M], S[K.S_TAU_S], loop.hint)
            raise Diverged(st.t, "state", math.nan, "left the rig's range")  # not reached: check_state raised
        hand = code == K.STOP_LOST_HAND
        raise plant.contact_lost(S[K.S_T], LOST_HAND if hand else LOST_BODY, S[K.S_LOST_Q], S[K.S_LOST_SV],
                                 S[K.S_LOST_NZ])

    def keep_rows() -> None:
        """The complete rows logged so far to the loop; an open decimated row moves to the buffer's start."""
        n = int(S[K.S_ROWS])
        done = n - (1 if decimated and S[K.S_OPEN] != 0.0 else 0)
        loop.keep(LOG[: done * width].reshape(done, width), NET[: done * net_width].reshape(done, net_width)
                  if two else None)
        if done < n:
            LOG[:width] = LOG[done * width:n * width]
            if two:
                NET[:net_width] = NET[done * net_width:n * net_width]
        S[K.S_ROWS] = n - done

    def sync_plant() -> None:
        plant.k = int(S[K.S_K])
        plant.t = plant.k * plant.dt

    def interrupted() -> None:
        sense_final()
        sync_plant()

    k = 0
    wall0 = time.perf_counter()
    _RUNNING.acquire()  # MuJoCo's control callback is one per process: one compiled run at a time
    cb.ctypes(None, ctypes.c_void_p(table.ctypes.data))
    mujoco.set_mjcb_control(cb.ctypes)
    try:
        with loop.running(on_interrupt=interrupted):
            while k < n_steps:
                end = 1 if k == 0 else min(n_steps, k + WARNING_CHECK)  # ends where the Python loop checks
                for link in links:  # the draws of the packets this chunk sends (a block ahead at most)
                    link.fill(((end - 1) // N) // link.every)
                if noisy:
                    need = ((end - 1) // N) // NOISE_BLOCK
                    while drawn <= need:
                        slot = drawn % K.NOISE_SLOTS
                        noise[slot * NOISE_BLOCK:(slot + 1) * NOISE_BLOCK] = loop.sensors.block()
                        drawn += 1
                if plant.excitation is not None:  # the blocks of steps k..end (end: the state sensed last)
                    plant.excitation.ahead(k, end)
                mujoco.mj_step(m, d, nstep=end - k)
                if S[K.S_STOP] != K.STOP_NONE:
                    raise_stop()
                k = int(S[K.S_K])
                sync_plant()
                if S[K.S_ROWS] >= Loop.CHUNK:
                    keep_rows()
                if (k - 1) % WARNING_CHECK == 0:
                    if stop_requested() or warn.number.any():
                        sense_final()  # the Python loop sensed this state before its checks
                        if S[K.S_STOP] != K.STOP_NONE:
                            raise_stop()
                    loop.check(k - 1)
            sense_final()
            if S[K.S_STOP] != K.STOP_NONE:
                raise_stop()
    finally:
        mujoco.set_mjcb_control(None)
        cb.ctypes(None, None)
        _RUNNING.release()
    wall = time.perf_counter() - wall0
    sync_plant()
    rows_n = int(S[K.S_ROWS])
    rows = LOG[: rows_n * width].reshape(rows_n, width)
    _to_plant_state(plant, S)
    if decimated and S[K.S_OPEN] != 0.0:  # the last row: close it with the state the run ended in
        rows[-1, K.LOG_WIDTH:] = next_row(plant.state)
    net = None
    if two:  # the links' counts are in their states, which the kernels ran on
        net = NET[: rows_n * net_width].reshape(rows_n, net_width)
    loop.keep(rows, net)
    rows, net = loop.rows()
    return loop.result(rows, net, wall_s=wall, engine={"name": "compiled", "reason": reason, **jit},
                       totals=(S[K.S_TV_M], S[K.S_TV_S], S[K.S_N_SAT]))


def _to_plant_state(plant, S) -> None:
    """The plant's Python view of the state the run ended in (as after the Python engine's last sense)."""
    st = plant.state
    st.t, st.q_m, st.dq_m, st.q_s, st.dq_s = S[K.S_T], S[K.S_Q_M], S[K.S_DQ_M], S[K.S_Q_S], S[K.S_DQ_S]
    st.f_h, st.f_e, st.contact_h, st.contact_e = S[K.S_F_H], S[K.S_F_E], S[K.S_C_H] != 0.0, S[K.S_C_E] != 0.0
    plant.s_h, plant.ds_h, plant.s_e, plant.ds_e, plant.s_h_ref = (
        S[K.S_S_H], S[K.S_DS_H], S[K.S_S_E], S[K.S_DS_E], S[K.S_S_REF])
    plant.normal_h = tuple(S[K.S_N_H:K.S_N_H + 3])
    plant.normal_e = tuple(S[K.S_N_E:K.S_N_E + 3])
