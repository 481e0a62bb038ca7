"""Operational-space tasks at the acceleration level (§III-A): the interfaces.

A motion task is a coordinate x with ẋ = J q̇ (13) and a desired acceleration f* of (21),
f* = ẍ_ref + K_d (ẋ_ref − ẋ) + K_p (x_ref ⊖ x), so that achieving it means J q̈ = f* − J̇q̇.
Subclasses give ``error``, ``jacobian`` and ``drift`` (J̇q̇); the class attribute ``pd_law``
says how the formulation reads the task: True, (J, J̇q̇, e) from :meth:`MotionTask.pd_terms`
and the law (21) evaluated once for every such task's rows; False, (J, J̇q̇, f*) from
:meth:`MotionTask.compute` (a task with its own law). A force task (:class:`ForceTask`) asks
for values of contact-force components, G f_c = target. Each task has a ``priority`` (0
first), a ``weight`` (the QP's soft tasks) and ``hard`` (an equality). docs/extending.md.
"""

from __future__ import annotations

import math

import numpy as np

from wbc.controller import contacts_named_by
from wbc.exceptions import DimensionError, NonFiniteError, WbcError


def _gain(name: str, value, dim: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(dim, float(arr))
    if arr.shape != (dim,):
        raise DimensionError(f"{name} must be a scalar or a vector of size {dim}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise WbcError(f"{name} must be finite and non-negative, got {arr}")
    return arr


def _vec(name: str, value, dim: int) -> np.ndarray:
    if type(value) is np.ndarray and value.dtype == np.float64 and value.shape == (dim,) and math.isfinite(value.dot(value)):
        return value  # the per-step case (as np.asarray: no copy); anything else is checked below
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (dim,):
        raise DimensionError(f"{name} must have size {dim}, got shape {np.shape(value)}")
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError(f"{name} has NaN or inf: {arr}")
    return arr


class Task:
    """Base of every task: a name, a priority level and a weight."""

    is_force_task = False
    #: how the formulation obtains a motion task's (J, J̇q̇, f*) (see :class:`MotionTask`)
    pd_law = False

    def __init__(self, name: str, dim: int, *, weight: float = 1.0, priority: int = 0, hard: bool = False):
        if dim <= 0:
            raise DimensionError(f"task {name!r} must have at least one dimension")
        if not (np.isfinite(weight) and weight > 0):
            raise WbcError(f"task {name!r}: weight must be > 0, got {weight}")
        self.name = name
        self.dim = int(dim)
        self.weight = float(weight)
        self.priority = int(priority)
        self.hard = bool(hard)

    def bind(self, robot) -> "Task":
        """Resolve names on ``robot``; raises UnknownFrameError early."""
        return self

    def __repr__(self) -> str:
        kind = "hard" if self.hard else f"weight={self.weight:g}"
        return f"{type(self).__name__}({self.name!r}, dim={self.dim}, priority={self.priority}, {kind})"


class FrameBinding:
    """Mixin of a task on one robot frame (``self.frame``): its id resolved once, at
    :meth:`bind` or at first use."""

    _fid = None

    def bind(self, robot):
        self._fid = robot.frame_id(self.frame)
        return self

    def _frame(self, robot) -> int:
        if self._fid is None:
            self.bind(robot)
        return self._fid


class MotionTask(Task):
    """A task on a coordinate x of the robot; gives (J, J̇q̇, f*) at the current state.

    ``pd_law`` (class attribute, default True): the formulation reads :meth:`pd_terms`
    (J, J̇q̇, e) and evaluates f* = ẍ_ref + K_d(ẋ_ref − J q̇) + K_p e (21) itself, for the rows
    of every such task at once, with this task's ``kp``, ``kd``, ``vel_ref``, ``acc_ref``.
    False: it calls :meth:`compute` for (J, J̇q̇, f*), f* being the task's own. A subclass that
    defines one of ``law_methods`` (the methods its f* is made of) in its own body has its own
    law: it gets ``pd_law = False`` unless its body declares ``pd_law`` itself.
    """

    pd_law = True
    law_methods: tuple = ("compute", "desired_acceleration")

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        own = vars(cls)
        if "pd_law" not in own and any(m in own for m in cls.law_methods):
            cls.pd_law = False

    def __init__(self, name: str, dim: int, *, kp=100.0, kd=None, **kwargs):
        super().__init__(name, dim, **kwargs)
        self.kp = _gain(f"{name}.kp", kp, dim)
        self.kd = _gain(f"{name}.kd", 2.0 * np.sqrt(self.kp) if kd is None else kd, dim)
        self.vel_ref = np.zeros(dim)
        self.acc_ref = np.zeros(dim)

    # to be provided by subclasses ------------------------------------------
    def error(self, robot) -> np.ndarray:
        """x_ref ⊖ x (reference minus current), in the task's coordinates."""
        raise NotImplementedError

    def velocity(self, robot) -> np.ndarray:
        """ẋ = J q̇."""
        return self.jacobian(robot) @ robot.v

    def jacobian(self, robot) -> np.ndarray:
        raise NotImplementedError

    def drift(self, robot) -> np.ndarray:
        raise NotImplementedError

    # ------------------------------------------------------------------------
    def set_velocity_reference(self, vel=None, acc=None) -> None:
        if vel is not None:
            self.vel_ref = _vec(f"{self.name} velocity reference", vel, self.dim)
        if acc is not None:
            self.acc_ref = _vec(f"{self.name} acceleration reference", acc, self.dim)

    def desired_acceleration(self, robot, J=None) -> np.ndarray:
        """f* = ẍ_ref + K_d (ẋ_ref − ẋ) + K_p (x_ref ⊖ x)."""
        xd = (J @ robot.v) if J is not None else self.velocity(robot)
        return self.acc_ref + self.kd * (self.vel_ref - xd) + self.kp * self.error(robot)

    def compute(self, robot) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(J, J̇q̇, f*) at the robot's current state."""
        J = self.jacobian(robot)
        return J, self.drift(robot), self.desired_acceleration(robot, J)

    def pd_terms(self, robot):
        """(J, J̇q̇, e) of the law (21), read by the formulation when ``pd_law`` is True (after
        ``robot.update``): :meth:`compute` is then (J, J̇q̇, ẍ_ref + K_d(ẋ_ref − J q̇) + K_p e)."""
        return self.jacobian(robot), self.drift(robot), self.error(robot)


class ForceTask(Task):
    """Desired values of linear combinations of contact forces: G f_c = target.

    ``rows(contacts)`` returns (G, target) with G acting on the stacked f_c of ``contacts``
    (the controller's contact order). Forces follow the contacts' convention (robot on
    environment)."""

    is_force_task = True

    def rows(self, robot, contacts) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def contacts_needed(self) -> tuple:
        """The contacts whose forces the rows act on: the controller drops the task while one of
        them is not active. Default: the task's ``contact``, ``left`` and ``right`` attributes."""
        return contacts_named_by(self)


def contact_offset(contacts, contact) -> int:
    """Index of ``contact``'s first component in the stacked f_c (by object or name)."""
    i = 0
    for c in contacts:
        if c is contact or c.name == contact or c.frame == contact:
            return i
        i += c.dim
    names = [c.name for c in contacts]
    raise WbcError(f"contact {getattr(contact, 'name', contact)!r} is not among the active contacts {names}")


def find_contact(contacts, contact):
    for c in contacts:
        if c is contact or c.name == contact or c.frame == contact:
            return c
    raise WbcError(f"contact {getattr(contact, 'name', contact)!r} is not among the active contacts {[c.name for c in contacts]}")
