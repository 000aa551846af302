"""teleop_mj: MuJoCo simulation of a bilateral teleoperation lift robot (ENDOB + continuous TSM)."""

__version__ = "0.1.0"  # keep equal to pyproject.toml's [project] version (a test checks)
