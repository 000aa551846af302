"""teleop_mj: MuJoCo simulation of a bilateral teleoperation lift robot (ENDOB + continuous TSM)."""
