"""Every built-in controller by name, and how a run gets one for its scenario and seed.

The paper's methods run centralised (one object sees both sites) when the scenario's channel is a
wire (teleop_mj.params.Channel.is_wire), and as two site halves joined by the channel otherwise;
both give the same arrays at zero delay. The classic architectures are always two site halves.
"""

from __future__ import annotations

import numpy as np

from teleop_mj.control.controller import METHODS, make_controller
from teleop_mj.control.sites import PaperSite, TwoSites
from teleop_mj.network.channel import Link

CONTROLLERS: dict[str, str] = dict(METHODS)


def links(scenario, *, period: float, seed: int) -> tuple[Link, Link]:
    """(forward master -> slave, backward slave -> master) links of the scenario's channel.

    Each link draws from its own stream of the run's seed, so the sensor noise (seeded by ``seed``
    alone) is the same with or without a channel.
    """
    ch = scenario.channel
    every = packet_every(scenario)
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
    """The controller ``name`` for this scenario: dt is the control period [s], seed the run's seed."""
    if name not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r}: choose one of {', '.join(CONTROLLERS)}")
    if name in METHODS:
        if scenario.passivity.tdpa:
            raise ValueError(f"passivity.tdpa = true with controller {name!r}: the paper's method exchanges"
                             " positions and forces, not a power pair at a port (its torques invert a model);"
                             " use TDPA with pp, pf, 4ch or wave, or set passivity.tdpa = false")
        if scenario.channel.is_wire:
            return make_controller(name, scenario, l_m=l_m, l_s=l_s, dt=dt)
        forward, backward = links(scenario, period=dt, seed=seed)
        return TwoSites(PaperSite("master", make_controller(name, scenario, l_m=l_m, l_s=l_s, dt=dt)),
                        PaperSite("slave", make_controller(name, scenario, l_m=l_m, l_s=l_s, dt=dt)),
                        forward=forward, backward=backward, name=name)
    raise AssertionError(name)
