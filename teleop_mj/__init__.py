"""teleop_mj: MuJoCo simulation of a bilateral teleoperation lift robot (ENDOB + continuous TSM)."""

from teleop_mj import envs as _envs  # noqa: E402,F401  registers teleop_mj/Lift-v0 when Gymnasium is installed
