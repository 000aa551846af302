"""The engines of a run: the compiled closed loop (teleop_mj.engine.compiled) or the Python loop
(teleop_mj.engine.python), chosen by ``sim.engine = auto | compiled | python``; what both share per
step is teleop_mj.engine.step.

``simulate`` is the one entry point: it picks the engine and runs it. The engines are imported on
first use (the plant imports teleop_mj.engine.kernels, so this package must not import the plant).
"""

from __future__ import annotations

from typing import Callable


def simulate(scenario, controller, *, seed: int = 0, progress: Callable[[float], None] | None = None,
             plant=None, stream=None):
    """Run ``scenario`` for scenario.sim.duration with ``controller`` (an object or a controller's name) on the
    engine ``sim.engine`` picks; the Result's ``engine`` says which and why. A name is built once (a plugin's
    factory is called once per run: the object ``check`` built for this run is taken when there is one).
    ``stream``: a teleop_mj.result.LogStream the log is written to as the run goes (the Result then reads its
    file)."""
    made = _made(scenario, controller, plant, seed) if isinstance(controller, str) else None
    engine, why = choose(scenario, controller, plant, made=made)
    c = made if made is not None else controller
    if engine == "compiled":
        from teleop_mj.engine.compiled import simulate_compiled

        return simulate_compiled(scenario, c, seed=seed, progress=progress, plant=plant, reason=why, stream=stream)
    from teleop_mj.engine.python import simulate_python

    return simulate_python(scenario, c, seed=seed, progress=progress, plant=plant, reason=why, stream=stream)


def choose(scenario, controller, plant=None, *, made=None) -> tuple[str, str]:
    """(engine, why): ``auto`` picks compiled where it covers the run; ``compiled`` that it cannot cover
    is a ValueError naming the key. ``made``: the controller built from ``controller``'s name, if it was."""
    wanted = scenario.sim.engine
    if wanted == "python":
        return "python", "sim.engine = python"
    from teleop_mj.engine.compiled import uncovered

    why = uncovered(scenario, controller, plant, made)
    if not why:
        return "compiled", f"sim.engine = {wanted}: the compiled engine covers this run"
    if wanted == "compiled":
        raise ValueError(f"sim.engine = compiled cannot run this: {why}; use sim.engine = auto or python")
    return "python", f"sim.engine = auto: {why}"


# the controller check() built for the run about to start, by (name, seed): simulate() takes it (once)
_CHECKED: dict = {}


def _made(scenario, name: str, plant, seed: int):
    """The controller ``name`` for this run: the one ``check`` built for it, else built now."""
    held = _CHECKED.pop((name, seed), None)
    if held is not None and held[0] == scenario and plant is None:
        return held[1]
    from teleop_mj.engine.compiled import build_named

    return build_named(scenario, name, plant, seed)


def check(name: str, scenario, *, seed: int = 0) -> None:
    """Refuse (ValueError) a controller that cannot run this scenario, before anything is simulated:
    an unknown name, a plugin that does not load or returns the wrong kind of thing, TDPA without ports,
    sim.engine = compiled on a run it does not cover, a block whose step numba cannot compile (each block
    is compiled now, or loaded from its cache). The controller built here is the one the run's
    ``simulate`` takes."""
    from teleop_mj.engine.compiled import build_named

    made = build_named(scenario, name, None, seed)
    if choose(scenario, name, made=made)[0] == "compiled":
        from teleop_mj.engine import plugin_kernels
        from teleop_mj.engine.compiled import compiled_form

        for part in compiled_form(made):  # numba compiles each block now: what it cannot compile is refused here
            plugin_kernels.compile(part, ahead=True)
    _CHECKED[(name, seed)] = (scenario, made)


def form(name: str) -> str:
    """How the controller ``name`` runs on the lift scenario (`teleop-mj controllers`): "built-in, compiled",
    "built-in, Python only", "plugin, compiled" (a CompiledLaw or CompiledHalf pair), "plugin, Python", or why it
    cannot load."""
    from teleop_mj.control.registry import CONTROLLERS
    from teleop_mj.engine.compiled import build_named, compiled_form
    from teleop_mj.scenario import preset

    sc = preset("lift")
    kind = "built-in" if name in CONTROLLERS else "plugin"
    try:
        made = build_named(sc, name)
        if kind == "plugin":
            return f"plugin, {'compiled' if compiled_form(made) else 'Python'}"
        from teleop_mj.engine.compiled import uncovered

        return f"built-in, {'Python only' if uncovered(sc, name, None, made) else 'compiled'}"
    except (ValueError, ImportError) as exc:
        return f"{kind}, cannot be loaded: {exc}"


def diagram(name: str, scenario):
    """The diagram (teleop_mj.control.diagram) of a run of controller ``name`` on ``scenario``: its blocks, ports
    and wires (`teleop-mj controllers --diagram NAME`)."""
    from teleop_mj.control import diagram as diagram_mod
    from teleop_mj.engine.compiled import build_named

    return diagram_mod.build(build_named(scenario, name))
