"""Frame tasks: position, orientation and full pose of a robot frame, in the world frame.

Velocities and Jacobians are LOCAL_WORLD_ALIGNED: linear velocity of the frame origin and
angular velocity, both in world axes. The orientation error is the rotation vector
e = log₃(R_ref Rᵀ) (world axes), so f* = ω̇_ref + K_d(ω_ref − ω) + K_p e.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from wbc.exceptions import DimensionError
from wbc.robot import WORLD_ALIGNED

from .base import FrameBinding, MotionTask, _vec


def _rotation(value) -> np.ndarray:
    R = np.asarray(value, dtype=float)
    if R.shape == (4,):
        return pin.Quaternion(R[3], R[0], R[1], R[2]).normalized().toRotationMatrix()
    if R.shape != (3, 3):
        raise DimensionError(f"orientation must be a 3x3 rotation or an (x, y, z, w) quaternion, got shape {R.shape}")
    return R


class _FrameTask(FrameBinding, MotionTask):
    _components: slice = slice(0, 6)  # which of the spatial vector's six (linear, angular) components

    def __init__(self, frame: str, dim: int, *, name=None, **kwargs):
        super().__init__(name or frame, dim, **kwargs)
        self.frame = frame
        self._fid = None
        self.target: pin.SE3 | None = None


    def _ensure_target(self, robot) -> pin.SE3:
        if self.target is None:
            self.target = robot.frame_placement(self._frame(robot)).copy()
        return self.target

    def jacobian(self, robot):
        fid = self._fid if self._fid is not None else self._frame(robot)
        return robot.frame_jacobian(fid, WORLD_ALIGNED)[self._components]  # a slice: a view

    def drift(self, robot):
        fid = self._fid if self._fid is not None else self._frame(robot)
        return robot.frame_drift(fid, WORLD_ALIGNED)[self._components]

    def _pos_error(self, robot):
        return self._ensure_target(robot).translation - robot.frame_placement(self._frame(robot)).translation

    def _rot_error(self, robot):
        R = robot.frame_placement(self._fid if self._fid is not None else self._frame(robot)).rotation
        return pin.log3(self._ensure_target(robot).rotation @ R.T)



class FramePositionTask(_FrameTask):
    """Position of a frame's origin in the world (3 rows)."""

    _components = slice(0, 3)

    def __init__(self, frame: str, target=None, **kwargs):
        super().__init__(frame, 3, **kwargs)
        if target is not None:
            self.set_target(target)

    def set_target(self, position, velocity=None, acceleration=None):
        self.target = pin.SE3(np.eye(3), _vec(f"{self.name} target", position, 3))
        self.set_velocity_reference(velocity, acceleration)

    def error(self, robot):
        return self._pos_error(robot)


class FrameOrientationTask(_FrameTask):
    """Orientation of a frame in the world (3 rows: angular velocity in world axes)."""

    _components = slice(3, 6)

    def __init__(self, frame: str, target=None, **kwargs):
        super().__init__(frame, 3, **kwargs)
        if target is not None:
            self.set_target(target)

    def set_target(self, rotation, angular_velocity=None, angular_acceleration=None):
        self.target = pin.SE3(_rotation(rotation), np.zeros(3))
        self.set_velocity_reference(angular_velocity, angular_acceleration)

    def error(self, robot):
        return self._rot_error(robot)


class FramePoseTask(_FrameTask):
    """Full pose of a frame (6 rows: [linear; angular], world axes)."""

    def __init__(self, frame: str, target: pin.SE3 | None = None, **kwargs):
        super().__init__(frame, 6, **kwargs)
        if target is not None:
            self.set_target(target)

    def set_target(self, placement: pin.SE3, velocity=None, acceleration=None):
        """``placement`` a pinocchio.SE3 (or 4×4); velocity/acceleration 6-vectors [lin; ang]."""
        if not isinstance(placement, pin.SE3):
            placement = pin.SE3(np.asarray(placement, dtype=float))
        self.target = placement.copy()
        self.set_velocity_reference(velocity, acceleration)

    def error(self, robot):
        return np.concatenate([self._pos_error(robot), self._rot_error(robot)])
