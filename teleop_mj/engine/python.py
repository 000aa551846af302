"""The Python engine's loop: plant and controller, one control step at a time, into a Result.

Per control step (teleop_mj.engine.loop.Loop, the loop the compiled engine and the environment share):
the controller reads a Measurement of the plant's state (with the scenario's sensor noise, from the
run's seed) and computes the torques, which the motors apply sim.compute_delay control steps later
(teleop_mj.engine.step.ComputeDelay); the state is checked against the rig's range, every
``log_every``-th control step one row is logged, and the plant integrates ``control_every`` physics
steps with the torques held. Under decimation a logged row also takes the next control step's
velocities and forces, so the true lumped disturbances (forward differences over one control step)
stay exact.

The run stops early, keeping what it computed, when the state leaves the rig's range or turns
non-finite, when MuJoCo warns (status "diverged"), or on KeyboardInterrupt or a stop request
(teleop_mj.errors.request_stop, e.g. SIGTERM; status "interrupted"), checked every 10 ms of
simulated time.
"""

from __future__ import annotations

from typing import Callable

from teleop_mj.control.controller import LOGGED, Controller
from teleop_mj.control.registry import build
from teleop_mj.engine.loop import Loop
from teleop_mj.physics.plant import LiftPlant
from teleop_mj.result import Result


def simulate_python(scenario, controller: Controller | str, *, seed: int = 0,
                    progress: Callable[[float], None] | None = None, plant: LiftPlant | None = None,
                    reason: str = "", stream=None) -> Result:
    """Run ``scenario`` for scenario.sim.duration with ``controller`` (an object or a controller's name) in
    Python; ``reason`` is why this engine runs it (teleop_mj.engine.simulate picks the engine)."""
    plant = plant or LiftPlant(scenario)
    sim = scenario.sim
    if isinstance(controller, str):
        controller = build(controller, scenario, l_m=plant.l_m, l_s=plant.l_s, dt=sim.steps_per_control * sim.dt,
                           seed=seed)
    missing = [a for a in (*LOGGED, "name") if not hasattr(controller, a)]
    if missing:
        raise TypeError(f"controller {controller!r} lacks the attributes {', '.join(missing)} that the loop logs"
                        " (see teleop_mj.control.controller.Controller)")
    controller.reset()
    loop = Loop(scenario, plant, controller, seed, progress=progress, stream=stream)
    wall = loop.run()
    return loop.result(*loop.rows(), wall_s=wall, engine={"name": "python", "reason": reason})
