"""Gymnasium environments of the lift rig (teleop_mj.envs.lift), registered when Gymnasium is installed.

``import teleop_mj`` imports this package, which registers ``teleop_mj/Lift-v0`` with Gymnasium if
Gymnasium can be imported; the environment module itself (MuJoCo, Gymnasium) loads only on
``gymnasium.make``. Without Gymnasium nothing happens: it is an optional dependency
(``pip install -e ".[gym]"``).
"""

from __future__ import annotations

import importlib.util

ENV_ID = "teleop_mj/Lift-v0"


def register() -> bool:
    """Register ENV_ID with Gymnasium (idempotent); False when Gymnasium is not installed."""
    if importlib.util.find_spec("gymnasium") is None:
        return False
    try:
        import gymnasium
    except ImportError:  # installed but broken: teleop_mj must still import
        return False
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point="teleop_mj.envs.lift:LiftEnv")
    return True


register()
