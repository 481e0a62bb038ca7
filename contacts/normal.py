"""A contact that constrains only the normal motion of a point, optionally sliding with
kinetic friction (see docs/extending.md)."""

from __future__ import annotations

import math

import numpy as np

from wbc.exceptions import WbcError
from wbc.robot import WORLD_ALIGNED

from .base import Contact


class NormalContact(Contact):
    """A 1-D unilateral contact: only the normal motion of a point is constrained, optionally
    with the kinetic (Coulomb) friction of the sliding point in its force.

    The frame's origin may slide freely in the contact plane; along the fixed world direction
    ``normal`` (the environment's outward normal, pointing into the robot) its acceleration is
    constrained, ``nᵀ(J_p q̈ + J̇_p q̇) = −damping · nᵀ ṗ`` (``damping`` = 0: the rigid contact of
    the paper; > 0 damps a residual normal velocity). One force component ``Fz`` = nᵀ f, the
    force of the robot on the environment along n (pushing: Fz < 0), with the conditions
    ``a f_min ≤ −Fz ≤ a f_max`` (``a`` the §IV activation).

    ``friction`` = 0: no friction, tangential forces are outside the model. ``friction`` = μ > 0:
    a *sliding* contact. The glass then pushes on the robot with −Fz n and rubs it with the
    kinetic friction μ Fz ŝ against the sliding velocity of the touching point (ŝ its in-plane
    velocity over max(|v|, ``slip_eps``): Coulomb's law, regularised at rest), so the force of
    the robot on the environment is f = Fz (n − μ ŝ), applied at the touching point, ``offset``
    along −n from the frame's origin (a ball's centre: its radius). In eq. (2) the force enters
    through J_fᵀ Fz, J_f = nᵀ J_p − μ ŝᵀ J_t (J_t the touching point's Jacobian); the contact's
    one row must both carry the force and state the constraint, so the row is J_f and its drift
    is chosen so that J_f q̈ + drift = 0 is the normal constraint when the touching point's
    tangential acceleration is ``expected_acceleration`` (world; the behaviour sets its path's),
    nᵀ p̈ = μ ŝᵀ(p̈_t − expected) instead of 0: small, and 0 along a path at constant speed.
    The friction is then in the controller's model instead of a disturbance for the feedback
    of the other tasks to reject (through the arm's dynamics, the wrist's above all).
    """

    rows = (2,)
    component_names = ("Fz",)
    kind = "normal"

    def __init__(self, frame: str, normal, *, f_min: float = 1.0, f_max: float = 200.0, damping: float = 0.0,
                 friction: float = 0.0, offset: float = 0.0, slip_eps: float = 0.01, **kwargs):
        n = np.asarray(normal, dtype=float).reshape(3)
        if not np.linalg.norm(n) > 0:
            raise WbcError(f"{frame}: the contact normal must be a non-zero 3-vector, got {normal}")
        if not (friction >= 0 and math.isfinite(friction)) or not slip_eps > 0:
            raise WbcError(f"{frame}: friction must be ≥ 0 and slip_eps > 0, got {friction}, {slip_eps}")
        kwargs.setdefault("mu", 1.0)
        super().__init__(frame, f_min=f_min, f_max=f_max, **kwargs)
        self.normal = tuple(float(x) for x in n / np.linalg.norm(n))  # a tuple: the QP caches blocks by value
        self.damping = float(damping)
        self.friction = float(friction)
        self.offset = float(offset)
        self.slip_eps = float(slip_eps)
        self.expected_acceleration = np.zeros(3)
        self.qdd_estimate = None
        self.slip_velocity = None

    def slip_direction(self, robot) -> np.ndarray:
        """ŝ: the sliding velocity over max(|v|, slip_eps) (|ŝ| ≤ 1); the velocity is
        ``slip_velocity`` if set (a behaviour may set the commanded one), else the touching
        point's, from the state."""
        n = np.asarray(self.normal)
        if self.slip_velocity is not None:
            v = np.array(self.slip_velocity, dtype=float)
        else:
            V = robot.frame_velocity(self.frame_id(robot), WORLD_ALIGNED)
            v = V[:3] + np.cross(V[3:], -self.offset * n)
        v -= (n @ v) * n
        return v / max(float(np.linalg.norm(v)), self.slip_eps)

    def jacobian(self, robot) -> np.ndarray:
        J = robot.frame_jacobian(self.frame_id(robot), WORLD_ALIGNED)
        n = np.asarray(self.normal)
        row = n @ J[:3]
        if self.friction:
            s = self.slip_direction(robot)
            # the touching point o = −offset n from the origin: v_t = v + ω × o, so
            # ŝᵀ J_t = ŝᵀ J_p + (o × ŝ)ᵀ J_ω
            row = row - self.friction * (s @ J[:3] + np.cross(-self.offset * n, s) @ J[3:])
        return row[None, :]

    def drift(self, robot) -> np.ndarray:
        n = np.asarray(self.normal)
        fid = self.frame_id(robot)
        d = robot.frame_drift(fid, WORLD_ALIGNED)[:3]
        a = n @ d
        if self.damping:
            a += self.damping * float(n @ robot.frame_velocity(fid, WORLD_ALIGNED)[:3])
        if self.friction:
            s = self.slip_direction(robot)
            if self.qdd_estimate is not None:  # ŝᵀ J_t q̈ as the controller's last q̈ makes it
                J = robot.frame_jacobian(fid, WORLD_ALIGNED)
                o = -self.offset * n
                a += self.friction * float((s @ J[:3] + np.cross(o, s) @ J[3:]) @ self.qdd_estimate)
            else:
                a += self.friction * float(s @ (self.expected_acceleration - d))
        return np.array([a])

    def friction_force(self, robot, Fz: float) -> np.ndarray:
        """The modelled friction part of f (robot on environment, world): −μ Fz ŝ."""
        if not self.friction:
            return np.zeros(3)
        return -self.friction * float(Fz) * self.slip_direction(robot)

    def inequalities(self):
        fmin, fmax = self.normal_bounds()
        rows, rhs = [[1.0], [-1.0]], [-fmin, fmax]  # Fz ≤ −a f_min, −Fz ≤ a f_max
        if not math.isfinite(fmax):
            rows, rhs = rows[:1], rhs[:1]
        return np.array(rows), np.array(rhs)

    def margins(self, f) -> dict[str, float]:
        """``normal`` (n − a f_min) and ``normal_max`` (a f_max − n), n = −Fz."""
        f = np.asarray(f, dtype=float).reshape(-1)
        n = -float(f[0])
        fmin, fmax = self.normal_bounds()
        return {"normal": n - fmin, "normal_max": fmax - n}

    def __repr__(self):
        fr = f", friction={self.friction:g}" if self.friction else ""
        return f"NormalContact({self.frame!r}, normal={self.normal}{fr})"
