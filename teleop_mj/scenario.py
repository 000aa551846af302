"""Scenarios: the presets of MODEL_NOTES ("lift", "paper"), TOML files and KEY=VALUE overrides.

A scenario is one frozen value per section of teleop_mj.params. A TOML file names the preset it
starts from (``preset = "paper"``; default "lift") and overrides keys by section::

    preset = "lift"
    [teleop]
    beta = 0.05

Every key is checked: unknown keys, wrong types and out-of-range values raise ValueError with a
message that names the key.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from teleop_mj import params as P
from teleop_mj.control.observer import euler_problem, max_pole_step, pole_fits


@dataclass(frozen=True)
class Scenario:
    """Everything a run depends on except the controller method and the seed."""

    name: str = "lift"
    sim: P.Sim = P.Sim()
    teleop: P.Teleop = P.Teleop()
    operator: P.Operator = P.Operator()
    body: P.Body = P.Body()
    contact: P.Contact = P.Contact()
    plant: P.Plant = P.Plant()
    nominal: P.Nominal = P.Nominal()
    tsm: P.TSM = P.TSM()
    observer: P.Observer = P.Observer()
    sensors: P.Sensors = P.Sensors()
    channel: P.Channel = P.Channel()
    passivity: P.Passivity = P.Passivity()
    coupling: P.Coupling = P.Coupling()
    wave: P.Wave = P.Wave()

    def __post_init__(self) -> None:
        """Rules across sections: observers that fit the control period, a floor MuJoCo does not clamp."""
        period = self.sim.dt * self.sim.steps_per_control
        r = self.observer.r
        for key in ("o_P", "o_F"):
            o = getattr(self.observer, key)
            if not pole_fits(o, period, r):
                raise ValueError(
                    f"observer.{key} = {o:g} rad/s with a control period of {period:g} s (sim.dt x"
                    f" sim.control_every, or sim.control_dt): in the Euler-discretised observer of order observer.r ="
                    f" {r} {euler_problem(o * period, r)}; need"
                    f" observer.{key} <= {max_pole_step(r) / period:g} rad/s at this period (o T <= min(1, 2/r)"
                    f" = {max_pole_step(r):.4g}), or a shorter control period")
        if self.body.floor_timeconst < 2.0 * self.sim.dt:
            raise ValueError(
                f"body.floor_timeconst = {self.body.floor_timeconst:g} s with sim.dt = {self.sim.dt:g} s: must be >="
                f" 2 sim.dt = {2.0 * self.sim.dt:g} s (MuJoCo would silently stiffen the floor to 2 dt); raise"
                " body.floor_timeconst or lower sim.dt")
        self._check_channel()
        self._check_contact_depth()

    def _check_channel(self) -> None:
        """channel.rate_hz must divide the control rate: a packet every whole number of control steps."""
        rate = self.channel.rate_hz
        if rate == 0:
            return
        control_hz = 1.0 / (self.sim.dt * self.sim.steps_per_control)
        every = control_hz / rate  # inf for a subnormal rate: no whole number of steps either
        if rate > control_hz * (1 + 1e-9) or not math.isfinite(every) or abs(every - round(every)) > 1e-6 * every:
            raise ValueError(f"channel.rate_hz = {rate:g} Hz does not divide the control rate {control_hz:g} Hz:"
                             f" choose {control_hz:g} / N Hz for a whole N >= 1 (e.g. {control_hz / 10:g})")

    def _check_contact_depth(self) -> None:
        """The geometric plant's contact geoms must hold every penetration the motors can reach."""
        if self.plant.kinematics == "geometric":
            from teleop_mj.physics.geometry import contact_depth_problems

            problems = contact_depth_problems(self.teleop.tau_max, self.contact.K_h, self.contact.K_e)
            if problems:
                raise ValueError("; ".join(problems))

    def to_dict(self) -> dict[str, Any]:
        """Fully resolved parameters, section by section (for summary.json)."""
        out: dict[str, Any] = {"name": self.name}
        for section in P.SECTIONS:
            out[section] = dataclasses.asdict(getattr(self, section))
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "Scenario":
        """Inverse of ``to_dict`` (a summary.json's "parameters"); every value validated again."""
        return cls(name=data["name"], **{s: P.SECTIONS[s](**data[s]) for s in P.SECTIONS if s in data})

    def replace(self, overrides: dict[str, Any], *, from_text: bool = False) -> "Scenario":
        """A copy with ``{"section.key": value}`` overrides, every key and value checked.

        ``from_text``: the values are command-line text (--set) and are parsed to the key's type;
        otherwise (TOML, Python) a string for a number is a wrong type.
        """
        by_section: dict[str, dict[str, Any]] = {}
        for key, value in overrides.items():
            section, name = split_key(key)
            by_section.setdefault(section, {})[name] = _coerce(section, name, value, from_text)
        changes = {s: dataclasses.replace(getattr(self, s), **kv) for s, kv in by_section.items()}
        return dataclasses.replace(self, **changes)


PRESETS: dict[str, tuple[str, dict[str, Any]]] = {
    "lift": ("the paper's Sect. 4 with beta = 0.04: the operator's ~31 N lifts the 80 kg body (default)",
             {"teleop.beta": 0.04}),
    "paper": ("Sect. 4 verbatim (alpha = 0.2, beta = 0.1): the body stays on the floor, f_e peaks near 394 N",
              {"teleop.beta": 0.1}),
    "lift-cycles": ("12 lift cycles of the lift scenario in 120 s, logged at 1 kHz (a long run)",
                    {"teleop.beta": 0.04, "operator.cycles": 12, "sim.duration": 120.0, "sim.log_every": 10}),
    "lift-100ms": ("the lift over a 100 ms round trip (50 ms each way) with endob-passive, the paper's method split"
                   " causally inside a passivity layer (docs/passivity_layer.md)",
                   {"teleop.beta": 0.04, "channel.delay": 0.05, "tsm.eta_2": 2.0, "passivity.a_max": 0.005}),
}
# the controller `teleop-mj run` takes for a preset when --controller is not given (else endob)
CONTROLLERS = {"lift-100ms": "endob-passive"}


def default_controller(scenario) -> str:
    """The controller a run of ``scenario`` takes when none is named: its preset's (CONTROLLERS), else endob."""
    return CONTROLLERS.get(scenario.name, "endob")


def preset(name: str) -> Scenario:
    """The preset ``name`` (one of PRESETS)."""
    if name not in PRESETS:
        raise ValueError(f"unknown scenario preset {name!r}: choose one of {', '.join(PRESETS)}")
    return Scenario(name=name).replace(PRESETS[name][1])


def split_key(key: str) -> tuple[str, str]:
    section, dot, name = key.partition(".")
    if not dot or section not in P.SECTIONS:
        raise ValueError(f"unknown key {key!r}: keys are SECTION.NAME with SECTION one of {', '.join(P.SECTIONS)}"
                         " (see `teleop-mj scenarios`)")
    names = [f.name for f in dataclasses.fields(P.SECTIONS[section])]
    if name not in names:
        raise ValueError(f"unknown key {key!r}: section {section!r} has {', '.join(names)}")
    return section, name


def _coerce(section: str, name: str, value: Any, from_text: bool) -> Any:
    """Check a value's type against the field; strings from --set (from_text) are parsed."""
    f = next(f for f in dataclasses.fields(P.SECTIONS[section]) if f.name == name)
    key = f"{section}.{name}"
    if f.type == "bool":
        if from_text and isinstance(value, str) and value.lower() in ("true", "false", "1", "0", "yes", "no"):
            value = value.lower() in ("true", "1", "yes")
        if not isinstance(value, bool):
            raise ValueError(f"{key} = {value!r}: must be true or false"
                             + (" (or 1/0, yes/no)" if from_text else ""))
        return value
    kind = "float" if f.type == "float | None" else f.type
    if from_text and kind != "str":
        value = _parse_number(key, value, kind)
    if f.type == "str":
        if not isinstance(value, str):
            raise ValueError(f"{key} = {value!r}: must be a string")
    elif isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{key} = {value!r}: must be a number")
    elif f.type == "int":
        if isinstance(value, float):
            if not value.is_integer():
                raise ValueError(f"{key} = {value!r}: must be an integer")
            value = int(value)
    else:
        value = float(value)
    return value


def _parse_number(key: str, text: str, kind: str) -> int | float:
    try:
        value = int(text) if kind == "int" else float(text)
    except ValueError:
        raise ValueError(f"{key} = {text!r}: must be {'an integer' if kind == 'int' else 'a number'}") from None
    if not math.isfinite(value):
        raise ValueError(f"{key} = {text!r}: must be a finite number")
    return value


def parse_set(items: list[str]) -> dict[str, str]:
    """``["teleop.beta=0.05", ...]`` -> ``{"teleop.beta": "0.05"}``."""
    out = {}
    for item in items:
        key, eq, value = item.partition("=")
        if not eq or not key.strip():
            raise ValueError(f"--set {item!r}: expected KEY=VALUE, e.g. --set teleop.beta=0.05")
        out[key.strip()] = value.strip()
    return out


def resolve(spec: str, sets: list[str], *, duration: float | None = None, dt: float | None = None) -> Scenario:
    """The scenario a command line names: ``spec`` (``load``), then ``--set`` items, then --duration / --dt."""
    sc = load(spec).replace(parse_set(sets), from_text=True)
    over = {}
    if duration is not None:
        over["sim.duration"] = duration
    if dt is not None:
        over["sim.dt"] = dt
    return sc.replace(over)


def load(spec: str) -> Scenario:
    """A preset name, or a path to a UTF-8 .toml file that starts from a preset and overrides keys.

    The file's top-level ``preset = "NAME"`` names the preset it starts from; a file without it
    starts from ``lift``. Every other top-level key is a ``[section]`` table of overrides. The
    scenario is named after the file (its stem). On the command line, --set and then --duration /
    --dt override the file's values (precedence, last wins: preset < file < --set < --duration/--dt).
    """
    if spec in PRESETS:
        return preset(spec)
    path = Path(spec)
    if path.suffix != ".toml" and not path.exists():
        raise ValueError(f"unknown scenario {spec!r}: choose one of {', '.join(PRESETS)} or give a .toml file")
    if path.is_dir():
        raise ValueError(f"scenario file {spec!r} is a folder: give a .toml file")
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"cannot read scenario file {spec!r}: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise ValueError(f"scenario file {spec!r} is not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at"
                         f" offset {exc.start}): save it as UTF-8") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"scenario file {spec!r} is not valid TOML: {exc}") from None
    base = data.pop("preset", "lift")
    if not isinstance(base, str):
        raise ValueError(f"scenario file {spec!r}: preset must be a string, one of {', '.join(PRESETS)}")
    if base not in PRESETS:
        raise ValueError(f"scenario file {spec!r}: unknown scenario preset {base!r} (its `preset` key): choose one"
                         f" of {', '.join(PRESETS)}, or leave `preset` out to start from lift")
    overrides: dict[str, Any] = {}
    for section, table in data.items():
        if not isinstance(table, dict):
            raise ValueError(f"scenario file {spec!r}: top-level key {section!r} must be a [section] table"
                             f" (or `preset`); sections are {', '.join(P.SECTIONS)}")
        for name, value in table.items():
            overrides[f"{section}.{name}"] = value
    try:
        scenario = preset(base).replace(overrides)
    except ValueError as exc:
        raise ValueError(f"scenario file {spec!r}: {exc}") from None
    return dataclasses.replace(scenario, name=path.stem)


NOMINAL_NOTE = ("Note: the true lever terms of Sect. 4.1 are nominal.a_*, b_*, g_* times (1 + plant.delta), so"
                " changing those nominal.* keys changes plant and controller together and creates no model mismatch;"
                " use the plant.* multiples (plant.da_m, plant.db_s, plant.tau_ext, ...) for one. The contact's"
                " nominal.D_hn, K_hn, D_en, K_en are the controller's alone (the true ones are contact.*).")


def describe() -> str:
    """The presets and every settable key with its unit and default (`teleop-mj scenarios`)."""
    lines = ["Presets:"]
    for name, (doc, over) in PRESETS.items():
        sets = ", ".join(f"{k} = {v}" for k, v in over.items())
        lines.append(f"  {name:<12} {doc}  [{sets}]")
    lines += ["", "Keys (--set SECTION.KEY=VALUE, or [SECTION] KEY = VALUE in a .toml file):"]
    lines += ["  " + NOMINAL_NOTE, ""]
    base = Scenario()
    for section, cls in P.SECTIONS.items():
        for f in dataclasses.fields(cls):
            default = getattr(getattr(base, section), f.name)
            choices = f.metadata.get("choices")
            extra = f" (one of {', '.join(choices)})" if choices else ""
            shown = f"{default:.6g}" if isinstance(default, float) else repr(default)
            lines.append(f"  {section + '.' + f.name:<24} {f.metadata['unit']:<10} default {shown:<12}"
                         f" {f.metadata['doc']}{extra}")
    return "\n".join(lines)
