"""Centre-of-mass task: x = c(q) ∈ R³ in the world frame, J = J_com."""

from __future__ import annotations

from .base import MotionTask, _vec


class ComTask(MotionTask):
    """CoM position task (the paper's main balance task, §V-A). Units: m, m/s, m/s².

    ``axes`` selects components (e.g. ``"xy"`` to leave the height free)."""

    def __init__(self, target=None, *, axes: str = "xyz", name: str = "com", **kwargs):
        self.axes = [("xyz").index(a) for a in axes]
        self._all_axes = self.axes == [0, 1, 2]  # no row selection (a copy) per step
        super().__init__(name, len(self.axes), **kwargs)
        self.target = None if target is None else _vec("com target", target, 3)

    def set_target(self, position, velocity=None, acceleration=None) -> None:
        """Reference position (3,) and optional velocity / acceleration (3,)."""
        self.target = _vec("com target", position, 3)
        if self._all_axes:  # no row selection: the references as given (checked there)
            self.set_velocity_reference(velocity, acceleration)
            return
        self.set_velocity_reference(
            None if velocity is None else _vec("com velocity", velocity, 3)[self.axes],
            None if acceleration is None else _vec("com acceleration", acceleration, 3)[self.axes],
        )

    def error(self, robot):
        if self.target is None:
            self.target = robot.com.copy()
        e = self.target - robot.com
        return e if self._all_axes else e[self.axes]

    def jacobian(self, robot):
        return robot.Jcom if self._all_axes else robot.Jcom[self.axes]

    def drift(self, robot):
        return robot.com_drift if self._all_axes else robot.com_drift[self.axes]
