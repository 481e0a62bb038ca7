"""Joint posture task: x = the actuated joint positions (or a named subset)."""

from __future__ import annotations

import numpy as np

from wbc.exceptions import UnknownFrameError

from .base import MotionTask, _vec


class PostureTask(MotionTask):
    """Joint-space posture, typically at low gain in the null space (§III-B, §V-B).

    ``joints``: joint names (default all actuated joints). ``target``: a full configuration q
    (nq) from which the joints' values are read, e.g. ``robot.q_reference("half_sitting")``.
    """

    # its compute reads ẋ from velocity() (the joint rates, equal to J q̇ for J's rows of the
    # identity): the law (21) of pd_terms, unless a subclass redefines velocity
    pd_law = True
    law_methods = (*MotionTask.law_methods, "velocity")

    def __init__(self, robot, target=None, *, joints=None, name: str = "posture", kp=10.0, **kwargs):
        names = list(joints) if joints is not None else list(robot.actuated_joint_names)
        idx_v, idx_q = [], []
        for jn in names:
            if not robot.model.existJointName(jn):
                raise UnknownFrameError(jn, robot.name)
            j = robot.model.joints[robot.model.getJointId(jn)]
            if j.nq != 1:
                raise UnknownFrameError(f"{jn} (not a 1-dof joint)", robot.name)
            idx_v.append(j.idx_v)
            idx_q.append(j.idx_q)
        super().__init__(name, len(names), kp=kp, **kwargs)
        self.joints = names
        self.idx_v = np.array(idx_v)
        self.idx_q = np.array(idx_q)
        # contiguous joints (the default: every actuated joint) read as views, not copies
        self._sel_v = _as_slice(self.idx_v)
        self._sel_q = _as_slice(self.idx_q)
        self._zero = np.zeros(len(names))
        self._zero.setflags(write=False)
        self._J = np.zeros((len(names), robot.nv))
        self._J[np.arange(len(names)), self.idx_v] = 1.0
        q = robot.q_reference() if target is None and "half_sitting" in robot.reference_postures else target
        self.target = None if q is None else _vec("posture target", q, robot.nq)[self.idx_q].copy()

    def set_target(self, q) -> None:
        """Full configuration q (nq,); only this task's joints are read."""
        self.target = np.asarray(q, dtype=float)[self.idx_q].copy()

    def error(self, robot):
        if self.target is None:
            self.target = robot.q[self.idx_q].copy()
        return self.target - robot.q[self._sel_q]

    def velocity(self, robot):
        return robot.v[self._sel_v]

    def jacobian(self, robot):
        return self._J

    def drift(self, robot):
        return self._zero

    def compute(self, robot):
        """(J, J̇q̇ = 0, f*), with q̇ read from the joints (no product with the constant J)."""
        return self._J, self._zero, self.desired_acceleration(robot)



def _as_slice(idx: np.ndarray):
    """``slice`` equal to the index array ``idx`` when it is a contiguous increasing run."""
    if len(idx) and np.array_equal(idx, np.arange(idx[0], idx[0] + len(idx))):
        return slice(int(idx[0]), int(idx[0]) + len(idx))
    return idx
