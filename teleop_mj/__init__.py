"""teleop_mj: MuJoCo simulation of a bilateral teleoperation lift robot (ENDOB + continuous TSM).

The public API (teleop_mj.api): ``preset``, ``presets``, ``load_scenario``, ``controllers``,
``simulate``, ``compare``, ``Result``, ``Scenario``. Imported on first use, so ``import teleop_mj``
stays light. Importing teleop_mj registers the Gymnasium environment ``teleop_mj/Lift-v0`` when
Gymnasium is installed (teleop_mj.envs).
"""

from importlib import import_module

__version__ = "0.1.0"  # keep equal to pyproject.toml's [project] version (a test checks)

from teleop_mj import envs as _envs  # noqa: F401

_API = ("Result", "Scenario", "compare", "controllers", "load_scenario", "preset", "presets", "simulate")
__all__ = list(_API)


def __getattr__(name: str):
    if name in _API:
        return getattr(import_module("teleop_mj.api"), name)
    raise AttributeError(f"module 'teleop_mj' has no attribute {name!r}")
