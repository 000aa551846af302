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
    engine ``sim.engine`` picks; the Result's ``engine`` says which and why. ``stream``: a
    teleop_mj.result.LogStream the log is written to as the run goes (the Result then reads its file)."""
    engine, why = choose(scenario, controller, plant)
    if engine == "compiled":
        from teleop_mj.engine.compiled import simulate_compiled

        return simulate_compiled(scenario, controller, seed=seed, progress=progress, plant=plant, reason=why,
                                 stream=stream)
    from teleop_mj.engine.python import simulate_python

    return simulate_python(scenario, controller, seed=seed, progress=progress, plant=plant, reason=why,
                           stream=stream)


def choose(scenario, controller, plant=None) -> tuple[str, str]:
    """(engine, why): ``auto`` picks compiled where it covers the run; ``compiled`` that it cannot cover
    is a ValueError naming the key."""
    wanted = scenario.sim.engine
    if wanted == "python":
        return "python", "sim.engine = python"
    from teleop_mj.engine.compiled import uncovered

    why = uncovered(scenario, controller, plant)
    if not why:
        return "compiled", f"sim.engine = {wanted}: the compiled engine covers this run"
    if wanted == "compiled":
        raise ValueError(f"sim.engine = compiled cannot run this: {why}; use sim.engine = auto or python")
    return "python", f"sim.engine = auto: {why}"


def check(name: str, scenario, *, seed: int = 0) -> None:
    """Refuse (ValueError) a controller that cannot run this scenario, before anything is simulated:
    an unknown name, a plugin that does not load or returns the wrong kind of thing, TDPA without ports,
    sim.engine = compiled on a run it does not cover, a compiled plugin whose step numba cannot compile."""
    from teleop_mj.control.registry import build
    from teleop_mj.physics.geometry import L_M, L_S

    made = build(name, scenario, l_m=L_M, l_s=L_S, dt=scenario.sim.dt * scenario.sim.steps_per_control, seed=seed)
    if choose(scenario, name)[0] == "compiled":
        from teleop_mj.engine import plugin_kernels
        from teleop_mj.engine.compiled import compiled_parts

        for part in compiled_parts(made):  # numba compiles a user's now: what it cannot compile is refused here
            plugin_kernels.compile(part)


def form(name: str) -> str:
    """How the controller ``name`` runs on the lift scenario (`teleop-mj controllers`): "built-in, compiled",
    "built-in, Python only", "plugin, compiled" (a CompiledLaw or CompiledHalf pair), "plugin, Python", or why it
    cannot load."""
    from teleop_mj.control.plugins import CompiledHalf, CompiledLaw
    from teleop_mj.control.registry import CONTROLLERS, build
    from teleop_mj.physics.geometry import L_M, L_S
    from teleop_mj.scenario import preset

    sc = preset("lift")
    kind = "built-in" if name in CONTROLLERS else "plugin"
    try:
        made = build(name, sc, l_m=L_M, l_s=L_S, dt=sc.sim.dt * sc.sim.steps_per_control)
        if kind == "plugin":
            compiled = isinstance(made, CompiledLaw) or isinstance(getattr(made, "master", None), CompiledHalf)
            return f"plugin, {'compiled' if compiled else 'Python'}"
        from teleop_mj.engine.compiled import uncovered

        return f"built-in, {'Python only' if uncovered(sc, name, None) else 'compiled'}"
    except (ValueError, ImportError) as exc:
        return f"{kind}, cannot be loaded: {exc}"
