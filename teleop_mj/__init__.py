"""teleop_mj: MuJoCo simulation of a bilateral teleoperation lift robot (ENDOB + continuous TSM).

The public API (teleop_mj.api): ``preset``, ``presets``, ``load_scenario``, ``controllers``,
``simulate``, ``compare``, ``save``, ``Result``, ``Scenario``. Imported on first use, so ``import teleop_mj``
stays light: it imports neither MuJoCo, Gymnasium, matplotlib nor dask. The Gymnasium environment
``teleop_mj/Lift-v0`` registers when teleop_mj.envs is imported, e.g. by
``gymnasium.make("teleop_mj.envs:teleop_mj/Lift-v0")`` (Gymnasium's own form for a package's environments).
"""

from importlib import import_module

from teleop_mj.version import __version__  # noqa: F401

_API = ("Result", "Scenario", "compare", "controllers", "load_scenario", "preset", "presets", "save", "simulate")
__all__ = list(_API)


def __getattr__(name: str):
    if name in _API:
        return getattr(import_module("teleop_mj.api"), name)
    raise AttributeError(f"module 'teleop_mj' has no attribute {name!r}")
