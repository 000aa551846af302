"""Your own controller: a factory named on the command line, or installed as a plugin.

A controller spec that is not a built-in name is one of

    some.module:factory        a module on the Python path
    path/to/file.py:factory    a Python file
    name                       an installed plugin: an entry point of the group ``teleop_mj.controllers``

The factory is called once per run as

    factory(scenario, *, l_m, l_s, dt)

with the resolved teleop_mj.scenario.Scenario, the rig's lever lengths l_m, l_s [m] (pivot to tip)
and the control period dt [s]. It returns either

* a controller: ``reset()`` and ``step(m: Measurement) -> (tau_m, tau_s)`` [N m], which sees both
  sites at once (teleop_mj.control.controller.Measurement); it runs only on a wire
  (channel.* all zero); or
* two site halves ``(master, slave)`` (the contract in teleop_mj.control.sites), which run over the
  scenario's channel.

TDPA (``passivity.tdpa = true``) runs on a user's site halves only if both declare a power port:
``PORT_KIND`` ("impedance": the half receives a force; "admittance": it receives a velocity or position
command), ``port(local, remote) -> (F, v)``, the force and velocity at its channel port, in the master's
units, so that F v is the power entering the channel from that site, and ``step(local, remote, pc)``
applying the passivity controller's damping pc (impedance: F + pc v; admittance: v + pc F). Halves
without one are refused (exit 2): TDPA is never silently skipped.

A third form compiles: the factory returns a ``CompiledLaw(step, constants, state)``, a centralised law whose
``step(c, x, m)`` numba can compile (module docstring of teleop_mj.engine.plugin_kernels, and
scripts/compiled_plugin_example.py). It runs inside the compiled engine (a C function the kernels call),
and on the Python engine as the step's Python function, with the same bits:

* ``c``, the constants: a tuple or namedtuple of numbers (float, int, bool), nested as you like; read only;
* ``x``, the state: a 1-d float64 array (``state`` is its initial value, restored by ``reset``), which the
  step updates in place;
* ``m``, a ``Reading`` (t, q_m, dq_m, q_s, dq_s, f_h, f_e, contact_h, contact_e), the Measurement's fields;
* it returns ``(tau_m, tau_s)`` or ``OUTPUTS``, ``(tau_m, tau_s, u_P, u_F, d_P_hat, d_F_hat, saturated)``.

Two compiled site halves, ``(CompiledHalf("master", send, step, constants, state, payload), CompiledHalf("slave",
...))``, run over the channel in the compiled engine: ``send(c, x, local) -> payload`` and ``step(c, x,
local, remote, got) -> tau`` or ``(tau, saturated)`` (``local`` a Local, ``remote`` the other half's payload as
last received, zeros while ``got`` is False); docs/plugins.md.

Decorate the step with ``numba.njit`` or ``teleop_mj.laws.jitable`` (or leave it plain: it is compiled as
it is), and its helpers likewise; the laws of teleop_mj.laws are at hand. It must not raise (a compiled
step cannot): a non-finite torque ends the run as diverged on both engines. The compiled code is cached,
keyed on the step's source files (teleop_mj.engine.plugin_kernels.key). A step numba cannot compile is
refused before the run (exit 2) unless sim.engine = python.

Optional attributes are logged when present: ``name``, ``u_P``, ``u_F``, ``d_P_hat``, ``d_F_hat``,
``saturated`` (otherwise 0). The loop clips nothing: limit your torques to teleop.tau_max yourself.
A factory or controller that cannot be loaded, lacks a method or returns the wrong kind of thing is
refused before the run (ValueError: exit 2). One that returns the wrong shape, a non-finite torque,
or raises during the run stops it (ControllerError: status "failed", exit 4, partial results kept).
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import math
import sys
from collections import namedtuple
from importlib import metadata
from pathlib import Path

from teleop_mj.control.form import (OUTPUTS, REMOTE_MAX, CompiledHalf, CompiledLaw, ControllerError,  # noqa: F401
                                    Local, Reading, checked_payload, flatten, half_outputs, outputs, pair)

GROUP = "teleop_mj.controllers"


def installed() -> dict[str, metadata.EntryPoint]:
    """The installed plugins: entry points of the group teleop_mj.controllers, by name."""
    return {ep.name: ep for ep in metadata.entry_points(group=GROUP)}


def is_spec(name: str) -> bool:
    return ":" in name or name in installed()


def load_factory(spec: str):
    """The factory named by ``spec`` (see the module docstring); ValueError naming what is wrong."""
    plugins = installed()
    if spec in plugins:
        try:
            factory = plugins[spec].load()
        except Exception as exc:  # a plugin that cannot import is the user's bug, not ours
            raise ValueError(f"controller plugin {spec!r} ({plugins[spec].value}) cannot be loaded:"
                             f" {type(exc).__name__}: {exc}") from None
        return _callable(spec, factory)
    where, colon, attr = spec.rpartition(":")
    if not colon or not where or not attr:
        raise ValueError(f"controller {spec!r}: give a built-in name, an installed plugin, module:factory or"
                         " file.py:factory (see `teleop-mj controllers`)")
    if where.endswith(".py"):
        path = Path(where)
        if not path.is_file():
            raise ValueError(f"controller {spec!r}: no such file {where}")
        # a name stable across processes: numba's cache of a compiled plugin finds the module by it
        mod_name = f"teleop_mj_user_{hashlib.sha256(str(path.resolve()).encode()).hexdigest()[:16]}"
        try:
            spec_ = importlib.util.spec_from_file_location(mod_name, path)
            module = importlib.util.module_from_spec(spec_)
            sys.modules[mod_name] = module
            spec_.loader.exec_module(module)
        except Exception as exc:
            raise ValueError(f"controller {spec!r}: {where} cannot be imported: {type(exc).__name__}: {exc}") from None
    else:
        try:
            module = importlib.import_module(where)
        except Exception as exc:
            raise ValueError(f"controller {spec!r}: module {where!r} cannot be imported:"
                             f" {type(exc).__name__}: {exc}") from None
    if not hasattr(module, attr):
        raise ValueError(f"controller {spec!r}: {where} has no attribute {attr!r}")
    return _callable(spec, getattr(module, attr))


def _callable(spec: str, factory):
    if not callable(factory):
        raise ValueError(f"controller {spec!r}: {type(factory).__name__} object is not callable: name a factory"
                         " function factory(scenario, *, l_m, l_s, dt)")
    return factory


def make(spec: str, scenario, *, l_m: float, l_s: float, dt: float):
    """Call the factory and check what it returns: a checked controller, or two checked site halves."""
    factory = load_factory(spec)
    try:
        made = factory(scenario, l_m=l_m, l_s=l_s, dt=dt)
    except Exception as exc:
        raise ValueError(f"controller {spec!r}: the factory raised {type(exc).__name__}: {exc}") from exc
    if isinstance(made, tuple):
        if len(made) != 2:
            raise ValueError(f"controller {spec!r}: the factory returned a tuple of {len(made)}: return one"
                             " controller or two site halves (master, slave)")
        if all(isinstance(h, CompiledHalf) for h in made):  # the compiled form: as it is on both engines
            master, slave = made
            if (master.side, slave.side) != ("master", "slave"):
                raise ValueError(f"controller {spec!r}: the factory returned halves of sides {master.side!r},"
                                 f" {slave.side!r}: return (master, slave)")
            return pair(master, slave)
        return tuple(CheckedHalf(spec, h, side) for h, side in zip(made, ("master", "slave")))
    if isinstance(made, CompiledLaw):
        made.spec = spec
        return made
    return CheckedController(spec, made)


def _require(spec: str, obj, methods: tuple[str, ...], what: str) -> None:
    missing = [m for m in methods if not callable(getattr(obj, m, None))]
    if missing:
        raise ValueError(f"controller {spec!r}: the {what} {type(obj).__name__} lacks {', '.join(missing)}()"
                         " (see teleop_mj.control.plugins)")


class CheckedController:
    """A user's centralised controller, its every output checked (finite, two numbers)."""

    def __init__(self, spec: str, inner):
        _require(spec, inner, ("reset", "step"), "controller")
        self.spec, self.inner = spec, inner
        self.name = str(getattr(inner, "name", spec))
        self.u_P = self.u_F = self.d_P_hat = self.d_F_hat = self.saturated = 0.0

    def reset(self) -> None:
        try:
            self.inner.reset()
        except Exception as exc:
            raise ValueError(f"controller {self.spec!r}: reset() raised {type(exc).__name__}: {exc}") from None

    def step(self, m) -> tuple[float, float]:
        try:
            out = self.inner.step(m)
        except Exception as exc:
            raise ControllerError(m.t, f"controller {self.spec!r}: step() raised {type(exc).__name__}: {exc}") from exc
        tau = _two_floats(out)
        if tau is None:
            raise ControllerError(m.t, f"controller {self.spec!r}: step() returned {out!r}: expected two finite"
                                       " torques (tau_m, tau_s) in N m")
        inner = self.inner
        self.u_P = getattr(inner, "u_P", 0.0)
        self.u_F = getattr(inner, "u_F", 0.0)
        self.d_P_hat = getattr(inner, "d_P_hat", 0.0)
        self.d_F_hat = getattr(inner, "d_F_hat", 0.0)
        self.saturated = float(getattr(inner, "saturated", 0.0))
        return tau


def _two_floats(out):
    try:
        a, b = out
        a, b = float(a), float(b)
    except (TypeError, ValueError):
        return None
    return (a, b) if math.isfinite(a) and math.isfinite(b) else None


class CheckedHalf:
    """A user's site half (teleop_mj.control.sites), its payloads and torques checked."""

    def __init__(self, spec: str, inner, side: str):
        _require(spec, inner, ("reset", "send", "step"), f"{side} half")
        if getattr(inner, "side", side) != side:
            raise ValueError(f"controller {spec!r}: the {side} half says side = {inner.side!r}: return (master, slave)")
        payload = getattr(inner, "PAYLOAD", None)
        if not isinstance(payload, tuple) or not all(isinstance(p, str) for p in payload):
            raise ValueError(f"controller {spec!r}: the {side} half needs PAYLOAD, a tuple of the names of what it sends")
        self.spec, self.inner, self.side, self.PAYLOAD = spec, inner, side, payload
        self.saturated = 0.0
        for name in ("u_P", "u_F", "d_P_hat", "d_F_hat"):
            setattr(self, name, 0.0)

    def reset(self) -> None:
        self.inner.reset()

    def send(self, local) -> tuple:
        return checked_payload(self.spec, self.side, local.t, len(self.PAYLOAD), lambda: self.inner.send(local))

    def step(self, local, remote) -> float:
        return self.checked_step(local, remote)

    def checked_step(self, local, *args) -> float:
        """The inner half's step(local, *args), its torque checked and its logged attributes copied."""
        try:
            tau = float(self.inner.step(local, *args))
        except Exception as exc:
            raise ControllerError(local.t, f"controller {self.spec!r}: {self.side} step() failed:"
                                           f" {type(exc).__name__}: {exc}") from exc
        if not math.isfinite(tau):
            raise ControllerError(local.t, f"controller {self.spec!r}: {self.side} step() returned {tau}: expected a"
                                           " finite torque in N m")
        inner = self.inner
        self.saturated = float(getattr(inner, "saturated", 0.0))
        for name in ("u_P", "u_F", "d_P_hat", "d_F_hat"):
            setattr(self, name, getattr(inner, name, 0.0))
        return tau


def with_tdpa(spec: str, halves: tuple, *, period: float, a_max: float = 0.0) -> tuple:
    """A user's two checked halves wrapped in TDPA (teleop_mj.network.passivity), or ValueError when a half
    declares no power port (the contract in the module docstring). ``a_max`` > 0 caps an impedance
    port's damping at a_max m / T only where the half gives its tip mass ``m_tip`` [kg]; else uncapped."""
    from teleop_mj.network.passivity import TDPA

    out = []
    for h in halves:
        inner = getattr(h, "inner", h)  # a CompiledHalf is not wrapped (and declares no port)
        kind = getattr(inner, "PORT_KIND", None)
        missing = [n for n in ("port", "step") if not callable(getattr(inner, n, None))]
        if kind not in ("impedance", "admittance") or missing:
            raise ValueError(f"passivity.tdpa = true with controller {spec!r}: its {h.side} half declares no power"
                             " port (PORT_KIND 'impedance' or 'admittance', port(local, remote) -> (F, v), step(local,"
                             " remote, pc); see teleop_mj.control.plugins): set passivity.tdpa = false or add one")
        m = getattr(inner, "m_tip", None)
        cap = a_max * m / period if (a_max > 0 and isinstance(m, (int, float)) and m > 0) else None
        out.append(TDPA(PortedHalf(h), period=period, a_max=cap))
    return tuple(out)


class PortedHalf(CheckedHalf):
    """A checked user's half with a power port, as TDPA wants it (port -> p_in, p_out, F, v; step with pc)."""

    def __init__(self, checked: CheckedHalf):
        vars(self).update(vars(checked))  # the checks were made: its spec, inner, side, PAYLOAD, logged state
        self.PORT_KIND = checked.inner.PORT_KIND

    def port(self, local, remote) -> tuple:
        from teleop_mj.network.passivity import split

        try:
            Fv = _two_floats(self.inner.port(local, remote))
        except Exception as exc:
            raise ControllerError(local.t, f"controller {self.spec!r}: {self.side} port() failed:"
                                           f" {type(exc).__name__}: {exc}") from exc
        if Fv is None:
            raise ControllerError(local.t, f"controller {self.spec!r}: {self.side} port() must return two finite"
                                           " numbers (F [N], v [m/s])")
        return split(*Fv)

    def step(self, local, remote, pc: float = 0.0) -> float:
        return self.checked_step(local, remote, pc)
