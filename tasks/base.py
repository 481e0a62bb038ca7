"""Operational-space tasks at the acceleration level (§III-A).

A motion task is a coordinate x with ẋ = J q̇ (13) and a desired acceleration f* of (21):

    f* = ẍ_ref + K_d (ẋ_ref − ẋ) + K_p (x_ref − x)          (PD with feed-forward),

so that, with ẍ = J q̈ + J̇q̇, achieving the task means  J q̈ = f* − J̇q̇.  Subclasses implement
``error``/``velocity``/``jacobian``/``drift`` for their coordinate; the base class turns them
into (J, J̇q̇, f*) once (``compute``), or gives the formulation (J, J̇q̇, e) (``pd_terms``) so
that it evaluates the PD law for every task's rows at once. Tasks stack by concatenation
(§III-A); each carries a ``priority`` (0 first) and a ``weight`` used by the QP, and
``hard=True`` makes it an equality there.

A force task (:class:`ForceTask`) asks instead for values of contact-force components:
G f_c = target.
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
    if type(value) is np.ndarray and value.dtype == np.float64 and value.shape == (dim,) and math.isfinite(value @ value):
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


class MotionTask(Task):
    """A task on a coordinate x of the robot; gives (J, J̇q̇, f*) at the current state."""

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
        """(J, J̇q̇, e) such that :meth:`compute` is (J, J̇q̇, ẍ_ref + K_d(ẋ_ref − J q̇) + K_p e),
        or None when this task's f* is not that law (a subclass with its own ``compute``,
        ``desired_acceleration`` or ``velocity``).

        The formulation evaluates the PD law (21) once for the rows of every task that gives
        its terms (one product J q̇ for all of them), instead of once per task; it calls
        :meth:`compute` for the others. Called only after ``robot.update``."""
        if not pd_stackable(type(self)):
            return None
        return self.jacobian(robot), self.drift(robot), self.error(robot)


#: compute() implementations equal to the PD law of pd_terms(), with the methods a subclass
#: must not override for that to stay true (see :func:`pd_stackable`)
_PD_COMPUTES: dict = {}
_PD_STACKABLE: dict = {}


def register_pd_compute(cls, *keep: str) -> None:
    """Declare that ``cls.compute`` returns (J, J̇q̇, PD law) for ``cls.pd_terms``'s terms as long
    as ``desired_acceleration`` and the methods named in ``keep`` are ``cls``'s own."""
    _PD_COMPUTES[cls.__dict__["compute"]] = (cls, ("desired_acceleration", *keep))
    _PD_STACKABLE.clear()


def pd_stackable(cls) -> bool:
    """Whether the tasks of class ``cls`` may have their f* evaluated by the stacked PD law
    (checked once per class): its ``compute`` is a registered one, and neither ``pd_terms`` nor
    any method that law relies on is overridden below the class that registered it."""
    ok = _PD_STACKABLE.get(cls)
    if ok is None:
        entry = _PD_COMPUTES.get(cls.compute)
        ok = False
        if entry is not None:
            base, keep = entry
            owner = next((k for k in cls.__mro__ if "pd_terms" in k.__dict__), None)
            ok = owner is not None and issubclass(base, owner) and all(getattr(cls, m) is getattr(base, m) for m in keep)
        _PD_STACKABLE[cls] = ok
    return ok


register_pd_compute(MotionTask)  # compute and pd_terms read the same jacobian/drift/error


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
