"""Position of a frame along chosen world directions (see docs/extending.md)."""

from __future__ import annotations

import numpy as np

from wbc.exceptions import WbcError
from wbc.robot import WORLD_ALIGNED

from .base import FrameBinding, MotionTask


class PlanarPositionTask(FrameBinding, MotionTask):
    """Position of a frame's origin along chosen world directions.

    Coordinate x = P p (P = ``axes``, m × 3 with orthonormal rows, p the frame's origin), so
    J = P J_p and J̇q̇ = P J̇_p q̇ (LOCAL_WORLD_ALIGNED), error P (p* − p). With the two
    tangent directions of a surface it is the motion half of hybrid force/motion control:
    the hand moves in the plane while a contact or force task holds the normal.
    """

    def __init__(self, frame: str, axes, *, name: str | None = None, **kwargs):
        P = np.atleast_2d(np.asarray(axes, dtype=float))
        if P.ndim != 2 or P.shape[1] != 3:
            raise WbcError(f"axes must be m x 3, got shape {P.shape}")
        super().__init__(name or f"{frame}_planar", P.shape[0], **kwargs)
        self.frame = frame
        self.P = P
        self.target = None  # a world point (3,)
        self._fid = None


    def set_target(self, point, velocity=None, acceleration=None) -> None:
        """World point (3,), velocity and acceleration (3,): only their in-plane parts count."""
        self.target = np.asarray(point, dtype=float).reshape(3).copy()
        self.set_velocity_reference(None if velocity is None else self.P @ np.asarray(velocity, float),
                                    None if acceleration is None else self.P @ np.asarray(acceleration, float))

    def error(self, robot):
        p = robot.frame_placement(self._frame(robot)).translation
        if self.target is None:
            self.target = p.copy()
        return self.P @ (self.target - p)

    def jacobian(self, robot):
        return self.P @ robot.frame_jacobian(self._frame(robot), WORLD_ALIGNED)[:3]

    def drift(self, robot):
        return self.P @ robot.frame_drift(self._frame(robot), WORLD_ALIGNED)[:3]

    def __repr__(self):
        return f"PlanarPositionTask({self.frame!r}, dim={self.dim}, kp={self.kp[0]:g}, weight={self.weight:g})"
