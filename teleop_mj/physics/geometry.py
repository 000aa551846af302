"""How deep the contact geometry of assets/lift_robot.xml holds, without MuJoCo (the scenario checks it).

On the geometric plant each contact is a tip sphere (radius 0.03 m) against a box: the hand's grip
block (the master tip presses down into its top face) and the body's underside block (the slave
tip presses up into its bottom face). MuJoCo's signed distance, and so eqs. (2)-(3), stays right
while the sphere's centre has that face as the box's nearest one: for a penetration up to the
radius plus the smaller of the box's depth and of its half widths around the tip. Deeper, the
nearest face and the normal flip and the contact is lost (teleop_mj.physics.plant raises
ContactLost). teleop_mj.physics.plant checks these numbers against the loaded model.

The deepest penetration a scenario can reach is taken as 2 tau_max / (l K): a motor at its limit
pressing through a lever of arm l on a spring K, with a step's full overshoot.
"""

from __future__ import annotations

L_M = L_S = 0.5  # m, lever lengths (pivot to tip site)
TIP_RADIUS = 0.03  # m, master_tip and slave_tip spheres
# box half sizes (x, y, z) of the contact blocks, in the rest pose centred under/over the tip
HAND_PAD = (0.13, 0.1, 0.1)
BODY_UNDERSIDE = (0.295, 0.14, 0.15)


def depth_holds(box: tuple[float, float, float], radius: float = TIP_RADIUS) -> float:
    """Penetration [m] up to which a sphere entering the box's face (z) keeps it as the nearest face."""
    return radius + min(box)


HAND_DEPTH = depth_holds(HAND_PAD)        # 0.13 m
BODY_DEPTH = depth_holds(BODY_UNDERSIDE)  # 0.17 m


def reachable_depth(tau_max: float, l: float, K: float) -> float:
    """The deepest penetration a motor of limit tau_max can press through lever arm l on stiffness K."""
    return 2.0 * tau_max / (l * K)


def contact_depth_problems(tau_max: float, K_h: float, K_e: float) -> list[str]:
    """One message per contact pair whose reachable penetration exceeds what its geometry holds."""
    out = []
    for pair, key, K, l, depth, what in (
            ("hand", "contact.K_h", K_h, L_M, HAND_DEPTH, "the master tip into the hand's grip block"),
            ("body", "contact.K_e", K_e, L_S, BODY_DEPTH, "the slave tip into the body's underside block")):
        need = reachable_depth(tau_max, l, K)
        if need > depth:
            out.append(f"teleop.tau_max = {tau_max:g} N m with {key} = {K:g} N/m can press {what} up to"
                       f" 2 tau_max / (l K) = {need:.3g} m deep, past the {depth:g} m its geometry holds on"
                       f" plant.kinematics = geometric: use teleop.tau_max <= {depth * l * K / 2:.4g} N m,"
                       f" {key} >= {2 * tau_max / (l * depth):.4g} N/m, or plant.kinematics = ideal")
    return out
