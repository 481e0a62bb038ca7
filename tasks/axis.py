"""Direction of a frame's z axis, its spin about that direction free (see docs/extending.md)."""

from __future__ import annotations

import numpy as np

from wbc.robot import WORLD_ALIGNED

from .base import FrameBinding, MotionTask


class AxisTask(FrameBinding, MotionTask):
    """A frame's z axis along the world unit vector a = ``axis``; the spin about a stays free.

    Two rows: the rotation's components on the rows of P = ``tangents`` (an orthonormal 2 × 3
    basis of the plane ⟂ a). Error e = P (z × a): the rotation vector that takes z to a,
    exact in direction and sin θ in size (θ the angle between z and a). Its rows are those
    of the angular velocity, J = P J_ω and J̇q̇ = P J̇_ω q̇ (LOCAL_WORLD_ALIGNED): the PD law
    turns z toward a about z × a. A hand square to a window, for instance, whose spin about
    the normal is left to the arm (a ball touches the glass the same whatever the spin).
    """

    def __init__(self, frame: str, axis, tangents, *, name: str | None = None, **kwargs):
        P = np.atleast_2d(np.asarray(tangents, dtype=float))
        super().__init__(name or f"{frame}_axis", P.shape[0], **kwargs)
        self.frame = frame
        self.axis = np.asarray(axis, dtype=float).reshape(3) / np.linalg.norm(axis)
        self.P = P
        self._fid = None


    def error(self, robot):
        z = robot.frame_placement(self._frame(robot)).rotation[:, 2]
        return self.P @ np.cross(z, self.axis)

    def jacobian(self, robot):
        return self.P @ robot.frame_jacobian(self._frame(robot), WORLD_ALIGNED)[3:]

    def drift(self, robot):
        return self.P @ robot.frame_drift(self._frame(robot), WORLD_ALIGNED)[3:]

    def __repr__(self):
        return f"AxisTask({self.frame!r}, axis={self.axis.tolist()}, kp={self.kp[0]:g}, weight={self.weight:g})"
