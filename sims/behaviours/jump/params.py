"""The jump controller's gains and weights (QP soft tasks)."""

from __future__ import annotations

#: Gains and weights of the jumping controller (QP soft tasks).
JUMP_GAINS = {
    "com": {"kp": 100.0, "weight": 100.0},
    "feet": {"kp": 2000.0, "weight": 30.0},
    "pelvis": {"kp": 100.0, "weight": 3.0},
    "torso": {"kp": 50.0, "weight": 1.0},
    "posture": {"kp": 10.0, "weight": 1e-3},
    "arms": {"kp": 10.0, "weight": 0.1},
    "foot_moments": {"weight": 1e-4},
    "angular_momentum": {"kd": 20.0, "weight": 1000.0},
}

#: The leg/torso posture's weight is scaled by this in flight.
FLIGHT_POSTURE_SCALE = 1e-2
