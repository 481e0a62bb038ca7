"""A one-sided position task: a frame's origin kept behind a plane (see docs/extending.md)."""

from __future__ import annotations

import numpy as np

from wbc.robot import WORLD_ALIGNED

from .base import FrameBinding, MotionTask


class KeepBehindTask(FrameBinding, MotionTask):
    """One row: a frame's origin kept behind ``x_max`` along the world unit ``direction``.

    Coordinate x = dᵀ p (p the frame's origin, d = ``direction``, world x by default), so
    J = dᵀ J_p and J̇q̇ = dᵀ J̇_p q̇ (LOCAL_WORLD_ALIGNED). Error e = min(0, x_max − margin − x):
    zero while the frame is at least ``margin`` behind the bound, else the pull back to
    x_max − margin. A behaviour adds the task while the frame is within ``margin`` of its
    bound and removes it when it is clear (a knee near the rung above the foot, for instance).
    """

    def __init__(self, frame: str, *, name: str, kp: float = 100.0, margin: float = 0.01, direction=(1.0, 0.0, 0.0),
                 **kwargs):
        super().__init__(name, 1, kp=kp, **kwargs)
        d = np.asarray(direction, dtype=float).reshape(3)
        self.direction = d / np.linalg.norm(d)
        self.frame = frame
        self.x_max = np.inf
        self.margin = float(margin)
        self._fid = None


    def x(self, robot) -> float:
        """dᵀ p at the robot's current state."""
        return float(self.direction @ robot.frame_placement(self._frame(robot)).translation)

    def error(self, robot):
        return np.array([min(0.0, self.x_max - self.margin - self.x(robot))])

    def jacobian(self, robot):
        return (self.direction @ robot.frame_jacobian(self._frame(robot), WORLD_ALIGNED)[:3])[None, :]

    def drift(self, robot):
        return np.array([self.direction @ robot.frame_drift(self._frame(robot), WORLD_ALIGNED)[:3]])
