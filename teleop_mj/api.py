"""The public Python API, re-exported as ``import teleop_mj as tm``.

    import teleop_mj as tm
    sc = tm.preset("lift").replace({"channel.delay": 0.01, "sim.duration": 5.0})
    r = tm.simulate(sc, "endob", seed=0)
    r.metrics()["e_P_rms_lifted"]       # m
    r.health                            # the warnings the CLI prints (teleop_mj.health); [] for a sound run
    tm.save(r, "runs/my-run")           # timeseries.npz + summary.json (overwrite=True: replace an earlier result)
    tm.Result.load("runs/my-run")

Units are SI throughout: times in s, positions in m, angles in rad, forces in N, torques in N m.
The command line (teleop_mj.cli) runs the same code: these wrap teleop_mj.engine and teleop_mj.runner.
"""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor

from teleop_mj.result import Result
from teleop_mj.scenario import PRESETS, Scenario
from teleop_mj.scenario import load as _load
from teleop_mj.scenario import preset as _preset


def preset(name: str) -> Scenario:
    """The scenario preset ``name`` (``presets()`` lists them): a frozen Scenario."""
    return _preset(name)


def presets() -> dict[str, str]:
    """Preset names with one line each."""
    return {name: doc for name, (doc, _) in PRESETS.items()}


def load_scenario(path) -> Scenario:
    """A scenario from a TOML file (``preset = "..."`` plus [section] tables) or a preset name."""
    return _load(str(path))


def controllers() -> dict[str, str]:
    """The built-in controllers by name, with one line each (plugins: teleop_mj.control.plugins)."""
    from teleop_mj.control.registry import CONTROLLERS

    return dict(CONTROLLERS)


def simulate(scenario: Scenario, controller="endob", *, seed: int = 0, progress=None) -> Result:
    """Run ``scenario`` for scenario.sim.duration seconds with ``controller``.

    controller: a built-in name ("endob", ...), a plugin spec ("module:factory", "file.py:factory"), or a
    controller object (reset(), step(Measurement) -> (tau_m, tau_s) in N m). seed: the run's random seed
    (sensor noise, channel jitter and loss): same seed, same arrays bit for bit. progress: an optional
    callable of the completed fraction in [0, 1]. Returns a Result, whose ``status`` says whether the run
    finished ("ok"), "diverged", "failed" (a user's controller misbehaved) or was "interrupted"; a finished
    run can still be unsound (motors saturated, no lift): ``Result.health`` says so, one sentence each.
    """
    from teleop_mj.engine import simulate as _simulate

    if not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed = {seed!r}: must be a non-negative integer")
    return _simulate(scenario, controller, seed=seed, progress=progress)


def save(result: Result, folder, *, overwrite: bool = False) -> dict:
    """Write ``result``'s timeseries.npz and summary.json into ``folder`` (the files ``teleop-mj run`` writes,
    without figures); returns the summary. A folder holding files is refused (ValueError) unless
    ``overwrite=True``, and then replaced only if it holds an earlier teleop_mj result, never other files.
    Read it back with ``Result.load(folder)``."""
    from teleop_mj.outputs.summary import save as _save

    return _save(result, folder, overwrite=overwrite, command="teleop_mj.api")


def _one(args) -> tuple[str, Result]:
    scenario, controller, seed = args
    return controller, simulate(scenario, controller, seed=seed)


def compare(scenario: Scenario, controllers=("endob", "ndob", "baseline"), *, seed: int = 0,
            workers: int | None = None) -> dict[str, Result]:
    """One run per controller (names or plugin specs) on the same scenario and seed, on ``workers`` processes
    (default: all cores); returns {controller: Result} in the order given."""
    names = list(controllers)
    if len(set(names)) != len(names):
        raise ValueError(f"controllers {names}: each controller once")
    workers = max(1, min(len(names), workers or os.cpu_count() or 1))
    if workers == 1:
        return dict(_one((scenario, c, seed)) for c in names)
    from teleop_mj.runner import die_with

    with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                             initializer=die_with, initargs=(os.getpid(),)) as pool:
        done = dict(pool.map(_one, [(scenario, c, seed) for c in names]))
    return {c: done[c] for c in names}


__all__ = ["Result", "Scenario", "compare", "controllers", "load_scenario", "preset", "presets", "save", "simulate"]
