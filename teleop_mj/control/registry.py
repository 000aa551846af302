"""Every built-in controller by name, and how a run gets one for its scenario and seed.

The paper's methods run centralised (one object sees both sites) when the scenario's channel is a
wire (teleop_mj.params.Channel.is_wire), and as two site halves joined by the channel otherwise;
both give the same arrays at zero delay. Their causal splits (teleop_mj.control.sites.SPLITS:
``endob-applied``, ``ndob-applied``) and the classic architectures are always two site halves.
"""

from __future__ import annotations

import numpy as np

import dataclasses

from teleop_mj.control import plugins
from teleop_mj.control.architectures import ARCHITECTURES, ArchGains, make_sites
from teleop_mj.control.controller import METHODS, make_controller
from teleop_mj.control.sites import SPLITS, AppliedSite, PaperSite, TwoSites
from teleop_mj.network import trace
from teleop_mj.network.channel import Link

CONTROLLERS: dict[str, str] = {**METHODS, **{n: doc for n, (_, doc) in SPLITS.items()}, **ARCHITECTURES}


def gains(scenario) -> ArchGains:
    """The classic architectures' gains from the scenario's [coupling] and [wave] sections."""
    return ArchGains(**dataclasses.asdict(scenario.coupling), b=scenario.wave.b)


def drift_tau(scenario) -> float:
    """The drift compensation's time constant [s], 0 when passivity.drift_comp is off."""
    ps = scenario.passivity
    return ps.drift_tau if ps.drift_comp else 0.0


def links(scenario, *, period: float, seed: int) -> tuple[Link, Link]:
    """(forward master -> slave, backward slave -> master) links of the scenario's channel.

    Each link draws from its own stream of the run's seed, so the sensor noise (seeded by ``seed``
    alone) is the same with or without a channel.
    """
    ch = scenario.channel
    every = packet_every(scenario)
    if ch.trace:  # a live session's delays and losses, packet by packet (teleop_mj.network.trace)
        sim = scenario.sim
        n_control = -(-int(round(sim.duration / sim.dt)) // sim.steps_per_control)  # ceil: the last may be short
        tr = trace.for_run(ch.trace, period=period, every=every, packets=-(-n_control // every))
        return (Link(delay=0.0, jitter=0.0, loss=0.0, every=every, period=period, trace=tr.forward),
                Link(delay=0.0, jitter=0.0, loss=0.0, every=every, period=period, trace=tr.backward))
    return (Link(delay=ch.delay, jitter=ch.jitter, loss=ch.loss, every=every, period=period,
                 rng=np.random.default_rng([seed, 1])),
            Link(delay=ch.back, jitter=ch.jitter, loss=ch.loss, every=every, period=period,
                 rng=np.random.default_rng([seed, 2])))


def packet_every(scenario) -> int:
    """Control steps between packets: control rate / channel.rate_hz (1 when rate_hz is 0)."""
    rate = scenario.channel.rate_hz
    if rate == 0:
        return 1
    return int(round(1.0 / (rate * scenario.sim.dt * scenario.sim.steps_per_control)))


def build(name: str, scenario, *, l_m: float, l_s: float, dt: float, seed: int = 0):
    """The controller ``name`` for this scenario: dt is the control period [s], seed the run's seed.

    ``name`` is a built-in (CONTROLLERS) or a user's controller (teleop_mj.control.plugins).
    """
    if scenario.passivity.drift_comp and name not in ("pp", "pf"):
        raise ValueError(f"passivity.drift_comp = true with controller {name!r}: only the pp and pf slaves track the"
                         " master's position, which drift compensation returns them to; set passivity.drift_comp ="
                         " false")
    if name not in CONTROLLERS:
        if not plugins.is_spec(name):
            raise ValueError(f"unknown controller {name!r}: choose one of {', '.join(CONTROLLERS)}, an installed"
                             " plugin, or module:factory / file.py:factory (see `teleop-mj controllers`)")
        made = plugins.make(name, scenario, l_m=l_m, l_s=l_s, dt=dt)
        if isinstance(made, tuple):
            if scenario.passivity.tdpa:
                made = plugins.with_tdpa(name, made, period=dt, a_max=scenario.passivity.a_max)
            forward, backward = links(scenario, period=dt, seed=seed)
            return TwoSites(*made, forward=forward, backward=backward, name=name)
        if not scenario.channel.is_wire:
            raise ValueError(f"controller {name!r} is centralised (one step() for both sites) and cannot run over"
                             " the network channel: return two site halves (master, slave) from its factory, or set"
                             " channel.* to 0")
        if scenario.passivity.tdpa:
            raise ValueError(f"passivity.tdpa = true with controller {name!r}: TDPA needs two site halves with power"
                             " ports; set passivity.tdpa = false")
        return made
    if name in METHODS or name in SPLITS:
        if scenario.passivity.tdpa:
            raise ValueError(f"passivity.tdpa = true with controller {name!r}: the paper's method exchanges"
                             " positions and forces, not a power pair at a port (its torques invert a model);"
                             " use TDPA with pp, pf, 4ch or wave, or set passivity.tdpa = false")
        forward, backward = links(scenario, period=dt, seed=seed)
        if name in SPLITS:  # always two sites, a wire included (where it is the centralised run bit for bit)
            method = SPLITS[name][0]
            return TwoSites(*(AppliedSite(side, make_controller(method, scenario, l_m=l_m, l_s=l_s, dt=dt, defer=True))
                              for side in ("master", "slave")), forward=forward, backward=backward, name=name)
        if scenario.channel.is_wire:
            return make_controller(name, scenario, l_m=l_m, l_s=l_s, dt=dt)
        return TwoSites(PaperSite("master", make_controller(name, scenario, l_m=l_m, l_s=l_s, dt=dt)),
                        PaperSite("slave", make_controller(name, scenario, l_m=l_m, l_s=l_s, dt=dt)),
                        forward=forward, backward=backward, name=name)
    # a classic architecture: two site halves, their ports watched by passivity observers (TDPA acts if asked)
    master, slave = make_sites(name, gains(scenario), l_m=l_m, l_s=l_s, alpha=scenario.teleop.alpha,
                               beta=scenario.teleop.beta, period=dt, tau_max=scenario.teleop.tau_max,
                               nominal=scenario.nominal, tdpa=scenario.passivity.tdpa,
                               a_max=scenario.passivity.a_max, drift_tau=drift_tau(scenario))
    forward, backward = links(scenario, period=dt, seed=seed)
    return TwoSites(master, slave, forward=forward, backward=backward, name=name)


def describe(form=None, specs: tuple[str, ...] = ()) -> str:
    """Every controller with one line on what it is (`teleop-mj controllers`); ``form(name)``, when given,
    says how each runs (teleop_mj.engine.form); ``specs``: users' controllers to list too."""
    def row(name: str, doc: str) -> str:
        return f"  {name:<10} {f'[{form(name)}] ' if form else ''}{doc}"

    lines = ["Built-in controllers (--controller NAME):"]
    lines += [row(name, doc) for name, doc in CONTROLLERS.items()]
    found = plugins.installed()
    lines += ["", "Installed plugins (entry-point group teleop_mj.controllers):"]
    lines += [row(n, ep.value) for n, ep in found.items()] or ["  (none)"]
    if specs:
        lines += ["", "Named here:"] + [row(s, "") for s in specs]
    lines += ["", "Your own: --controller some.module:factory or --controller path/to/file.py:factory;",
              "the factory's contract (Python, or compiled: CompiledLaw) is in teleop_mj/control/plugins.py and the",
              "README (\"Your own controller\")."]
    return "\n".join(lines)
