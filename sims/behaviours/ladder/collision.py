"""The ladder as collision obstacles for :class:`wbc.collision.CollisionAvoidance`: the limbs
that must stay off the rungs and rails (shins, knees, thighs, forearms, torso) as capsules
fitted to their URDF collision geometry, the rungs as capsules (round: the rung's own
shape) or boxes (square), the rails as boxes, all placed from :class:`sims.scene.Ladder`'s
geometry. The planned contacts (hands on their rungs, soles on theirs) are not in the
model: the hands' and feet's links carry no shape, so nothing pushes them off a rung."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from wbc.collision import CollisionAvoidance, Obstacle, fitted_capsules


def ladder_obstacles(ladder) -> list:
    """Rungs 1..n and both rails of ``ladder`` (a :class:`sims.scene.Ladder`) as obstacles,
    named ``rung<k>``, ``rail_left``, ``rail_right``."""
    obs = []
    half = 0.5 * (ladder.width - ladder.rail_thickness)
    for k in range(1, ladder.n_rungs + 1):
        c = ladder.rung_center(k)
        if ladder.shape == "round":
            obs.append(Obstacle.capsule(f"rung{k}", c - [0.0, half, 0.0], c + [0.0, half, 0.0], ladder.rung_radius))
        else:
            size = (2 * ladder.rung_radius, 2 * half, 2 * ladder.rung_radius)
            obs.append(Obstacle.box(f"rung{k}", size, pin.SE3(np.eye(3), c)))
    length = (ladder.n_rungs + 1) * ladder.spacing + ladder.top_margin + 0.05
    beta = math.pi / 2 - ladder.alpha  # the rails' z axis tilted onto the rail direction
    R = pin.exp3(np.array([0.0, beta, 0.0]))
    centre = np.array([ladder.x_base, 0.0, 0.0]) + (0.5 * length - 0.05) * ladder.axis
    for name, side in (("rail_left", 1.0), ("rail_right", -1.0)):
        pos = centre + np.array([0.0, side * ladder.width / 2, 0.0])
        obs.append(Obstacle.box(name, (ladder.rail_depth, ladder.rail_thickness, length), pin.SE3(R, pos)))
    return obs


def ladder_collisions(robot, ladder, links, *, security_distance: float, influence_distance: float,
                      margin: float = 0.0) -> CollisionAvoidance:
    """Every capsule fitted to ``links`` (URDF link names) against every rung and rail."""
    shapes = fitted_capsules(robot, links, margin=margin)
    return CollisionAvoidance(robot, shapes, ladder_obstacles(ladder), security_distance=security_distance,
                              influence_distance=influence_distance)
