"""Limits: inequality rows on the actuated torques τ, given to the QP as a list.

``QPController(robot, contacts, tasks, limits=[JointLimits(), VelocityLimits(), collisions])``.
Every limit implements one method, ``rows(robot, prob) -> LimitRows | None``: rows
l ≤ C τ ≤ u at the current state (``prob`` the step's :class:`~wbc.formulation.TorqueProblem`,
through which q̈ = M Sᵀ τ + q̈₀ is affine in τ). Bounds on the joint accelerations
(:class:`JointLimits`, :class:`VelocityLimits`, any :class:`AccelerationBounds`) are
intersected into one set of two-sided rows. A limit whose ``relaxable`` is True
(collision avoidance) may be relaxed when it makes a step infeasible. The maths and the
choice of gains: docs/controllers.md, "Limits".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .exceptions import WbcError
from .qp_problem import INF


@dataclass
class LimitRows:
    """Inequality rows on τ: l ≤ C τ ≤ u, ``l`` None when every row is one-sided (l = −∞)."""

    C: np.ndarray
    u: np.ndarray
    l: np.ndarray | None = None


class Limit:
    """Interface of a limit: :meth:`rows` at the robot's current state.

    ``relaxable``: when True and the QP is infeasible with these rows, the controller lowers
    each of them to what the safe command achieves on it (:meth:`row_names` names them in
    ``status.message``)."""

    relaxable = False
    robot = None  # the robot the limit was built for, when it is bound to one

    def rows(self, robot, prob) -> LimitRows | None:  # pragma: no cover - abstract
        raise NotImplementedError

    def row_names(self, indices) -> list[str]:
        """Names of the rows at ``indices`` of the last :meth:`rows` (for messages)."""
        return [f"{type(self).__name__}[{i}]" for i in indices]


def _horizon(h) -> float:
    h = float(h)
    if not (math.isfinite(h) and h > 0):
        raise WbcError(f"a limit's horizon must be finite and > 0 s, got {h}")
    return h


class AccelerationBounds(Limit):
    """Bounds lo ≤ q̈ ≤ hi on the actuated joints' accelerations: :meth:`bounds` gives them."""

    def bounds(self, robot) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover - abstract
        raise NotImplementedError

    def rows(self, robot, prob) -> LimitRows:
        return acceleration_rows(robot, prob, [self])


class JointLimits(AccelerationBounds):
    """Stop the joints before their position limits: q̈ within
    :func:`position_limit_accelerations` with horizon ``horizon`` (s)."""

    def __init__(self, horizon: float = 0.05):
        self.horizon = _horizon(horizon)

    def bounds(self, robot):
        k = robot.k
        qj = robot.q[-k:]
        vj = robot.v[robot.actuated_dofs]
        return position_limit_accelerations(qj, vj, robot.model.lowerPositionLimit[-k:],
                                            robot.model.upperPositionLimit[-k:], self.horizon)

    def __repr__(self):
        return f"JointLimits(horizon={self.horizon:g})"


class VelocityLimits(AccelerationBounds):
    """Reach at most the joints' velocity limits: (−q̇_max − q̇)/h ≤ q̈ ≤ (q̇_max − q̇)/h."""

    def __init__(self, horizon: float = 0.05):
        self.horizon = _horizon(horizon)

    def bounds(self, robot):
        idx = robot.actuated_dofs
        vj = robot.v[idx]
        vmax = robot.model.velocityLimit[idx]
        h = self.horizon
        return (-vmax - vj) / h, (vmax - vj) / h

    def __repr__(self):
        return f"VelocityLimits(horizon={self.horizon:g})"


def acceleration_rows(robot, prob, bounds) -> LimitRows:
    """The intersection of the :class:`AccelerationBounds` ``bounds`` as two-sided rows
    lo − q̈₀ ≤ (M Sᵀ)_act τ ≤ hi − q̈₀: one row per joint, not one per bound and not a row and
    its negation (with the torque box, ProxSuite stalls on such pairs, and an active set with
    two equal rows is dependent). An empty intersection (lo > hi) is closed to lo = hi."""
    idx = robot.actuated_dofs
    lo = np.full(len(idx), -INF)
    hi = np.full(len(idx), INF)
    for b in bounds:
        blo, bhi = b.bounds(robot)
        lo = np.maximum(lo, blo)
        hi = np.minimum(hi, bhi)
    lo = np.minimum(lo, hi)
    q0 = prob.cd.qdd0[idx]
    C = prob.MS[getattr(robot, "actuated_index", idx)]  # a view when the actuated joints are contiguous
    return LimitRows(C, hi - q0, lo - q0)


def position_limit_accelerations(q, v, q_min, q_max, h: float):
    """(q̈_lo, q̈_hi): the accelerations that keep each joint inside [q_min, q_max],
    q̈ ≤ k_p (q_max − q) − k_d q̇ and q̈ ≥ k_p (q_min − q) − k_d q̇ with k_p = 2/h², k_d = 2√k_p:
    a critically damped spring toward each limit (docs/controllers.md, "Limits")."""
    kp = 2.0 / h**2
    kd = 2.0 * math.sqrt(kp)
    damp = kd * v
    return kp * (q_min - q) - damp, kp * (q_max - q) - damp


def check_limits(robot, limits) -> list:
    """``limits`` as a list, each checked: it has ``rows`` and was built for ``robot``."""
    if limits is None:
        return []
    if isinstance(limits, Limit) or callable(getattr(limits, "rows", None)):
        limits = [limits]
    out = list(limits)
    for i, lim in enumerate(out):
        if not callable(getattr(lim, "rows", None)):
            raise WbcError(f"limits[{i}] must be a wbc.limits.Limit (JointLimits, VelocityLimits, a "
                           f"CollisionAvoidance, ...), got {type(lim).__name__}")
        owner = getattr(lim, "robot", None)
        if owner is not None and owner is not robot:
            raise WbcError(f"limits[{i}] ({type(lim).__name__}) was built for another Robot than the controller's")
    return out


__all__ = ["Limit", "LimitRows", "AccelerationBounds", "JointLimits", "VelocityLimits", "acceleration_rows",
           "position_limit_accelerations", "check_limits"]
