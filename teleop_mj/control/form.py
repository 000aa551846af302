"""The compiled form of a controller block: what a numba-compiled law or site half reads, returns and keeps.

Every controller the compiled engine runs is in this form, the built-in ones included (their
``compiled()``: teleop_mj.control.blocks), and so is a user's compiled plugin (teleop_mj.control.plugins
says how a factory returns one):

* ``CompiledLaw(step, constants, state)``: a centralised law, ``step(c, x, m) -> (tau_m, tau_s)`` or
  ``OUTPUTS``, ``m`` a ``Reading``;
* ``CompiledHalf(side, send, step, constants, state, payload)``: one site's half over the channel,
  ``send(c, x, local) -> payload`` and ``step(c, x, local, remote, got) -> tau``, ``(tau, saturated)`` or
  ``HALF_OUTPUTS``; optionally ``log(c, x)``, the floats of its own network columns ``log_names`` (and,
  with ``energy``, its port's energy balance W last: TwoSites' E_net).

``c`` is a tuple or namedtuple of numbers (nested as you like), ``x`` a 1-d float64 array the step updates
in place. teleop_mj.engine.plugin_kernels compiles each block into one C function of its own, cached on
the sources it reaches, which the compiled engine's loop calls through its address.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np

# what a CompiledLaw's step reads (teleop_mj.control.controller.Measurement's fields) and returns
Reading = namedtuple("Reading", ("t", "q_m", "dq_m", "q_s", "dq_s", "f_h", "f_e", "contact_h", "contact_e"))
OUTPUTS = ("tau_m", "tau_s", "u_P", "u_F", "d_P_hat", "d_F_hat", "saturated")


def outputs(r) -> tuple:
    """A CompiledLaw step's return as the seven OUTPUTS: (tau_m, tau_s) gets zeros for the rest."""
    if len(r) == 2:
        return (r[0], r[1], 0.0, 0.0, 0.0, 0.0, 0.0)
    return r


def flatten(c) -> list[float]:
    """The constants' numbers in order (depth first), as floats; ValueError naming what is not a number."""
    out: list[float] = []

    def walk(v, where):
        if isinstance(v, tuple):
            for i, item in enumerate(v):
                walk(item, f"{where}.{v._fields[i]}" if hasattr(v, "_fields") else f"{where}[{i}]")
        elif isinstance(v, (bool, int, float, np.bool_, np.integer, np.floating)):
            f = float(v)
            if isinstance(v, (int, np.integer)) and not isinstance(v, bool) and int(f) != v:
                raise ValueError(f"constants{where} = {v} is an integer a float cannot hold exactly")
            out.append(f)
        else:
            raise ValueError(f"constants{where} is a {type(v).__name__}: the constants hold only numbers (float,"
                             " int, bool) in tuples or namedtuples")

    walk(c, "")
    return out


class CompiledLaw:
    """A user's centralised law in the compiled form (the module docstring): ``step(c, x, m)``, its constants
    and its state's initial value. On the Python engine ``step(measurement)`` runs the step's Python function."""

    BLOCK = "law"  # what the engine compiles it as (teleop_mj.engine.plugin_kernels)

    def __init__(self, step, constants, state, *, name: str = ""):
        self.step_fn = step
        self.py_step = getattr(step, "py_func", step)  # a numba dispatcher's Python function
        if not callable(self.py_step) or not hasattr(self.py_step, "__code__"):
            raise ValueError(f"CompiledLaw: step is a {type(step).__name__}: give a function step(c, x, m)")
        if not isinstance(constants, tuple):
            raise ValueError(f"CompiledLaw: constants is a {type(constants).__name__}: give a tuple or namedtuple of"
                             " numbers")
        flatten(constants)  # ValueError naming a constant that is not a number
        x0 = np.asarray(state, dtype=np.float64)
        if x0.ndim != 1:
            raise ValueError(f"CompiledLaw: state has shape {x0.shape}: give a 1-d array of floats")
        self.constants, self.state0 = constants, x0.copy()
        self.state = x0.copy()
        self.name = name or self.py_step.__name__
        self.u_P = self.u_F = self.d_P_hat = self.d_F_hat = self.saturated = 0.0

    @property
    def file(self) -> str:
        return self.py_step.__code__.co_filename

    def compiled(self):
        return self

    def reset(self) -> None:
        self.state[:] = self.state0
        self.u_P = self.u_F = self.d_P_hat = self.d_F_hat = self.saturated = 0.0

    def step(self, m) -> tuple[float, float]:
        """The Python engine's step: the step's Python function on this Measurement."""
        try:
            r = outputs(self.py_step(self.constants, self.state, Reading(m.t, m.q_m, m.dq_m, m.q_s, m.dq_s, m.f_h,
                                                                         m.f_e, m.contact_h, m.contact_e)))
            tau_m, tau_s = float(r[0]), float(r[1])
            self.u_P, self.u_F, self.d_P_hat, self.d_F_hat = float(r[2]), float(r[3]), float(r[4]), float(r[5])
            self.saturated = float(r[6])
        except Exception as exc:  # the compiled form has no exceptions: on the Python engine they stop the run
            raise ControllerError(m.t, f"controller {self.name!r}: step() of {self.file} raised"
                                       f" {type(exc).__name__}: {exc}") from exc
        return tau_m, tau_s


# what a CompiledHalf reads of its own site (teleop_mj.control.sites.LocalReading's fields)
Local = namedtuple("Local", ("t", "q", "dq", "f", "contact"))
REMOTE_MAX = 8  # the most floats a CompiledHalf sends (teleop_mj.laws.channel's PAYLOAD_MAX)


# what a half's step may return in full: its torque, saturated, and the controller state the log shows (u_P,
# u_F, d_P_hat, d_F_hat: the master half's are logged, as TwoSites logs them)
HALF_OUTPUTS = ("tau", "saturated", "u_P", "u_F", "d_P_hat", "d_F_hat")


def half_outputs(r) -> tuple:
    """A CompiledHalf step's return as (tau, saturated): a lone torque has saturated 0."""
    if isinstance(r, tuple):
        return r[0], r[1]
    return r, 0.0


def half_state(r) -> tuple:
    """The logged controller state (u_P, u_F, d_P_hat, d_F_hat) of a CompiledHalf step's return: zeros unless it
    returned HALF_OUTPUTS in full (as the compiled engine logs them)."""
    if isinstance(r, tuple) and len(r) == len(HALF_OUTPUTS):
        return float(r[2]), float(r[3]), float(r[4]), float(r[5])
    return 0.0, 0.0, 0.0, 0.0


class CompiledHalf:
    """One site's half in the compiled form (the module docstring): ``send(c, x, local) -> PAYLOAD floats`` and
    ``step(c, x, local, remote, got) -> tau`` or ``(tau, saturated)``, its constants and its state's initial
    value. ``local`` is a Local, ``remote`` the other half's latest payload received (zeros while ``got`` is
    False: nothing received yet). On the Python engine its send(local) and step(local, remote) are those of a
    site half (teleop_mj.control.sites), running the Python functions."""

    BLOCK = "half"

    def __init__(self, side: str, send, step, constants, state, payload: tuple[str, ...], *, name: str = "",
                 log=None, log_names: tuple[str, ...] = (), energy: bool = False):
        if side not in ("master", "slave"):
            raise ValueError(f"CompiledHalf side {side!r}: must be 'master' or 'slave'")
        if not (isinstance(payload, tuple) and all(isinstance(p, str) for p in payload)
                and 0 < len(payload) <= REMOTE_MAX):
            raise ValueError(f"CompiledHalf ({side}): PAYLOAD {payload!r}: give a tuple of 1 to {REMOTE_MAX} names of"
                             " what send() returns")
        self.side, self.PAYLOAD = side, payload
        self.law = CompiledLaw(step, constants, state, name=name)  # the constants' and state's checks and reset
        self.send_fn, self.py_send = send, getattr(send, "py_func", send)
        self.name = self.law.name
        self.remote_zeros: tuple = ()
        # its own network columns: log(c, x) -> len(log_names) floats (+ W with energy), read after each step
        if (log is None) != (not log_names and not energy) or len(log_names) + energy > REMOTE_MAX:
            raise ValueError(f"CompiledHalf ({side}): log {log!r} with log_names {log_names!r}, energy {energy}: give"
                             f" a log function with its names (at most {REMOTE_MAX} floats with W), or neither")
        self.log_fn, self.log_names, self.energy = log, tuple(log_names), bool(energy)
        self.u_P = self.u_F = self.d_P_hat = self.d_F_hat = self.saturated = 0.0

    def compiled(self):
        return self

    @property
    def constants(self):
        return self.law.constants

    @property
    def state(self):
        return self.law.state

    def reset(self) -> None:
        self.law.reset()
        self.saturated = 0.0
        self.u_P = self.u_F = self.d_P_hat = self.d_F_hat = 0.0

    def send(self, local) -> tuple:
        return checked_payload(self.name, self.side, local.t, len(self.PAYLOAD), lambda: self.py_send(
            self.law.constants, self.law.state, Local(local.t, local.q, local.dq, local.f, local.contact)))

    def step(self, local, remote) -> float:
        got = remote is not None
        try:
            r = self.law.py_step(self.law.constants, self.law.state,
                                 Local(local.t, local.q, local.dq, local.f, local.contact),
                                 tuple(remote) if got else self.remote_zeros, got)
            tau, sat = half_outputs(r)
            tau, self.saturated = float(tau), 1.0 if sat else 0.0
            self.u_P, self.u_F, self.d_P_hat, self.d_F_hat = half_state(r)
        except Exception as exc:
            raise ControllerError(local.t, f"controller {self.name!r}: {self.side} step() of {self.law.file}"
                                           f" raised {type(exc).__name__}: {exc}") from exc
        return tau


def pair(master: CompiledHalf, slave: CompiledHalf) -> tuple[CompiledHalf, CompiledHalf]:
    """Two halves joined: each learns how long the other's payload is (its remote zeros before the first)."""
    master.remote_zeros, slave.remote_zeros = (0.0,) * len(slave.PAYLOAD), (0.0,) * len(master.PAYLOAD)
    return master, slave


class ControllerError(Exception):
    """A user's controller misbehaved during a run (the loop stops with status "failed")."""

    def __init__(self, t: float, message: str):
        super().__init__(f"failed at t = {t:.4f} s: {message}")
        self.t = t



def checked_payload(name: str, side: str, t: float, n: int, send) -> tuple:
    """A half's ``send()`` as n floats, else ControllerError naming the controller and the side (it stops the run)."""
    try:
        out = tuple(float(x) for x in send())
    except Exception as exc:
        raise ControllerError(t, f"controller {name!r}: {side} send() failed: {type(exc).__name__}: {exc}") from exc
    if len(out) != n:
        raise ControllerError(t, f"controller {name!r}: {side} send() returned {len(out)} values, PAYLOAD names {n}")
    return out
