"""Every built-in controller by name, and how a run gets one for its scenario and seed.

The paper's methods run centralised (one object sees both sites) when the scenario's channel is a
wire (teleop_mj.params.Channel.is_wire), and as two site halves joined by the channel otherwise;
both give the same arrays at zero delay. Their causal splits (teleop_mj.control.sites.SPLITS:
``endob-applied``, ``ndob-applied``) and the classic architectures are always two site halves.
"""

from __future__ import annotations

from teleop_mj.control import plugins
from teleop_mj.control.architectures import ARCHITECTURES, make_sites
from teleop_mj.control.controller import METHODS, make_controller
from teleop_mj.control.sites import SPLITS, AppliedSite, PaperSite, TwoSites
from teleop_mj.network.channel import links, packet_every  # noqa: F401 (the network builds the links)

# every built-in controller: name -> one line on what it is, and name -> its builder
# builder(scenario, *, l_m, l_s, dt, seed) -> a controller (teleop_mj.control.controller's kind, or TwoSites)
CONTROLLERS: dict[str, str] = {}
BUILDERS: dict = {}


def register(name: str, doc: str, builder) -> None:
    """Make ``name`` a built-in controller: ``builder(scenario, *, l_m, l_s, dt, seed)`` builds it for a run (its
    compiled form: the object's ``compiled()``, teleop_mj.control.form); ``builder`` may be named as
    "module:function", imported on first use (docs/architecture.md: a new built-in is one file and this line)."""
    CONTROLLERS[name] = doc
    BUILDERS[name] = builder


def _builder(name: str):
    b = BUILDERS[name]
    if isinstance(b, str):
        import importlib

        module, _, attr = b.partition(":")
        BUILDERS[name] = b = getattr(importlib.import_module(module), attr)
    return b


def drift_tau(scenario) -> float:
    """The drift compensation's time constant [s], 0 when passivity.drift_comp is off."""
    ps = scenario.passivity
    return ps.drift_tau if ps.drift_comp else 0.0


def two_sites(master, slave, scenario, *, name: str, dt: float, seed: int) -> TwoSites:
    """Two halves joined by the scenario's channel (the links: teleop_mj.network.channel.links)."""
    forward, backward = links(scenario, period=dt, seed=seed)
    return TwoSites(master, slave, forward=forward, backward=backward, name=name)


def _no_tdpa(name: str, scenario) -> None:
    if scenario.passivity.tdpa:
        raise ValueError(f"passivity.tdpa = true with controller {name!r}: the paper's method exchanges"
                         " positions and forces, not a power pair at a port (its torques invert a model);"
                         " use TDPA with pp, pf, 4ch or wave, or set passivity.tdpa = false")


def paper(method: str):
    """The builder of one of the paper's METHODS: centralised on a wire, else two PaperSite halves."""
    def builder(scenario, *, l_m, l_s, dt, seed):
        _no_tdpa(method, scenario)
        if scenario.channel.is_wire:
            return make_controller(method, scenario, l_m=l_m, l_s=l_s, dt=dt)
        return two_sites(*(PaperSite(side, make_controller(method, scenario, l_m=l_m, l_s=l_s, dt=dt))
                           for side in ("master", "slave")), scenario, name=method, dt=dt, seed=seed)
    return builder


def applied(name: str):
    """The builder of a causal split (SPLITS): always two AppliedSite halves (on a wire, the centralised run bit
    for bit)."""
    method = SPLITS[name][0]

    def builder(scenario, *, l_m, l_s, dt, seed):
        _no_tdpa(name, scenario)
        return two_sites(*(AppliedSite(side, make_controller(method, scenario, l_m=l_m, l_s=l_s, dt=dt, defer=True))
                           for side in ("master", "slave")), scenario, name=name, dt=dt, seed=seed)
    return builder


def architecture(name: str):
    """The builder of a classic architecture: two halves, their ports watched by passivity observers (TDPA acts
    if asked)."""
    def builder(scenario, *, l_m, l_s, dt, seed):
        tp, ps = scenario.teleop, scenario.passivity
        master, slave = make_sites(name, scenario.coupling, b=scenario.wave.b, l_m=l_m, l_s=l_s, alpha=tp.alpha,
                                   beta=tp.beta, period=dt, tau_max=tp.tau_max, nominal=scenario.nominal,
                                   tdpa=ps.tdpa, a_max=ps.a_max, drift_tau=drift_tau(scenario))
        return two_sites(master, slave, scenario, name=name, dt=dt, seed=seed)
    return builder


for _name, _doc in METHODS.items():
    register(_name, _doc, paper(_name))
for _name, (_, _doc) in SPLITS.items():
    register(_name, _doc, applied(_name))
for _name, _doc in ARCHITECTURES.items():
    register(_name, _doc, architecture(_name))
register("endob-delay", "endob split into a slave position servo on the master's tip as received and a master force"
         " servo on the slave's force as received (docs/endob_delay.md)", "teleop_mj.control.endob_delay:build")
register("endob-passive", "endob-applied in a passivity layer at the physical ports (hand, body): each site's"
         " observer sends its input energy, its motor damps its lever by the deficit (docs/passivity_layer.md)",
         "teleop_mj.control.endob_passive:build")


# built-ins whose design promises passivity at their ports without TDPA (their health warns where it did not hold)
PASSIVE = frozenset({"endob-passive"})


def build(name: str, scenario, *, l_m: float, l_s: float, dt: float, seed: int = 0):
    """The controller ``name`` for this scenario: dt is the control period [s], seed the run's seed.

    ``name`` is a built-in (CONTROLLERS) or a user's controller (teleop_mj.control.plugins).
    """
    if scenario.passivity.drift_comp and name not in ("pp", "pf"):
        raise ValueError(f"passivity.drift_comp = true with controller {name!r}: only the pp and pf slaves track the"
                         " master's position, which drift compensation returns them to; set passivity.drift_comp ="
                         " false")
    if name in BUILDERS:
        return _builder(name)(scenario, l_m=l_m, l_s=l_s, dt=dt, seed=seed)
    if not plugins.is_spec(name):
        raise ValueError(f"unknown controller {name!r}: choose one of {', '.join(CONTROLLERS)}, an installed"
                         " plugin, or module:factory / file.py:factory (see `teleop-mj controllers`)")
    made = plugins.make(name, scenario, l_m=l_m, l_s=l_s, dt=dt)
    if isinstance(made, tuple):
        if scenario.passivity.tdpa:
            made = plugins.with_tdpa(name, made, period=dt, a_max=scenario.passivity.a_max)
        return two_sites(*made, scenario, name=name, dt=dt, seed=seed)
    if not scenario.channel.is_wire:
        raise ValueError(f"controller {name!r} is centralised (one step() for both sites) and cannot run over"
                         " the network channel: return two site halves (master, slave) from its factory, or set"
                         " channel.* to 0")
    if scenario.passivity.tdpa:
        raise ValueError(f"passivity.tdpa = true with controller {name!r}: TDPA needs two site halves with power"
                         " ports; set passivity.tdpa = false")
    return made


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
