"""The simulated rig: the MuJoCo plant, the operator, and an independent ODE reference of the same physics."""
