"""Inverse kinematics at design time: damped Gauss–Newton over frame, axis and CoM targets.

:func:`solve_ik` finds a configuration q that puts frames at world targets (6-D placements or
any subset of their rows, optionally one-sided), aligns frame axes with directions, puts the
centre of mass at a point, stays near a reference posture and inside the joint limits. Soft
targets are weighted least squares; *hard* targets become linearised equality constraints in
the second half of the iterations. The maths (the step, the damping, the two phases) is in
docs/ik.md. It is not a controller: behaviours call it once, to design key postures.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
import pinocchio as pin

from .exceptions import DimensionError, WbcError, check_vector

WORLD_ALIGNED = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass
class FrameTarget:
    """A frame's world placement ``target``; rows ``[position; rotation]`` in world axes.

    ``weight`` (scalar or 6 values) times ``mask`` (6 values, 0 = row ignored) weighs each
    row of the error e = [p* − p; log₃(R* Rᵀ)]. ``hard``: the selected rows are equalities in
    the polishing phase. ``upper_bound``: the selected position rows are one-sided, p ≤ p*
    (a row counts only while violated)."""

    frame: str
    target: pin.SE3
    weight: float | Sequence[float] = 1.0
    mask: Sequence[float] = (1, 1, 1, 1, 1, 1)
    hard: bool = False
    upper_bound: bool = False

    @classmethod
    def position(cls, frame: str, position, **kwargs) -> FrameTarget:
        """Position rows only (the orientation is free)."""
        return cls(frame, pin.SE3(np.eye(3), np.asarray(position, float)), mask=(1, 1, 1, 0, 0, 0), **kwargs)

    @classmethod
    def orientation(cls, frame: str, rotation, **kwargs) -> FrameTarget:
        """Rotation rows only (the position is free)."""
        return cls(frame, pin.SE3(np.asarray(rotation, float), np.zeros(3)), mask=(0, 0, 0, 1, 1, 1), **kwargs)


@dataclass
class AxisTarget:
    """The frame's local ``axis`` (world direction a = R a_local) along the unit ``direction`` d.

    Error d − a (3 rows, rank 2: the spin about d is free), Jacobian ∂a/∂q = −[a]× J_ω."""

    frame: str
    direction: Sequence[float]
    axis: Sequence[float] = (0.0, 0.0, 1.0)
    weight: float = 1.0
    hard: bool = False


@dataclass
class ComTarget:
    """The centre of mass at ``position``; an entry ``None`` leaves that coordinate free."""

    position: Sequence[float | None]
    weight: float = 1.0


@dataclass
class Posture:
    """Pull toward ``reference`` (a configuration): rows w_j (q_ref ⊖ q)_j on the actuated
    joints, ``weight`` a scalar or one value per actuated joint."""

    reference: np.ndarray
    weight: float | Sequence[float] = 1e-2


@dataclass
class IKResult:
    """What :func:`solve_ik` reached.

    ``converged``: the step (or, with a joint held at a position limit, the motion it gave)
    fell below ``tolerance`` in the last phase and every hard target is within
    ``residual_tolerance``. ``residuals[frame] = (position error, rotation error)`` on the
    selected rows (m, rad; 0 for a satisfied one-sided target; for an axis target the angle
    between the axes; the largest of each over the targets on one frame), ``com_error`` the
    CoM's distance on its constrained rows, ``cost`` the weighted sum of squares of the soft
    rows (plus ``extra``) at the returned q."""

    converged: bool
    iterations: int
    residuals: dict = field(default_factory=dict)
    com_error: float = 0.0
    cost: float = 0.0
    step: float = 0.0


class _Row:
    """One target bound to the model: its frame index, weights and error/Jacobian."""

    def __init__(self, robot, target):
        if not isinstance(target, (FrameTarget, AxisTarget)):
            raise WbcError(f"IK target must be a FrameTarget or an AxisTarget, got {type(target).__name__}")
        self.target = target
        self.fid = robot.frame_id(target.frame)
        self.hard = bool(target.hard)
        if isinstance(target, FrameTarget):
            self.kind = "frame"
            self.m = np.broadcast_to(np.asarray(target.weight, float), (6,)) * np.asarray(target.mask, float)
            self.le = bool(target.upper_bound)
        elif isinstance(target, AxisTarget):
            self.kind = "axis"
            self.d = np.asarray(target.direction, float)
            self.d = self.d / np.linalg.norm(self.d)
            self.a = np.asarray(target.axis, float)
            self.m = np.full(3, float(target.weight))
            self.le = False

    def error(self, data) -> np.ndarray:
        M = data.oMf[self.fid]
        if self.kind == "axis":
            return self.d - M.rotation @ self.a
        T = self.target.target
        e = np.concatenate([T.translation - M.translation, pin.log3(T.rotation @ M.rotation.T)])
        if self.le:
            e = np.minimum(e, 0.0)  # only a violation (x above its bound) counts
        return e * (self.m != 0)

    def jacobian(self, model, data) -> np.ndarray:
        J = pin.getFrameJacobian(model, data, self.fid, WORLD_ALIGNED)
        if self.kind == "axis":
            return -pin.skew(data.oMf[self.fid].rotation @ self.a) @ J[3:]
        return J

    def residual(self, data) -> tuple[float, float]:
        e = self.error(data)
        if self.kind == "axis":
            c = float(np.clip(self.d @ (data.oMf[self.fid].rotation @ self.a), -1.0, 1.0))
            return 0.0, float(np.arccos(c))
        return float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:]))


def _free_columns(robot, joints, fixed_base: bool) -> np.ndarray | None:
    """The velocity indices the IK may move (None: all of them)."""
    model = robot.model
    nfree = 6 if robot.floating_base else 0
    if joints is None:
        return np.arange(nfree, model.nv) if (fixed_base and nfree) else None
    cols = []
    for j in joints:
        if not isinstance(j, str) or not model.existJointName(j):
            raise WbcError(f"unknown joint {j!r} in robot {robot.name!r}")
        jm = model.joints[model.getJointId(j)]
        cols.extend(range(jm.idx_v, jm.idx_v + jm.nv))
    return np.array(cols, dtype=int)


def _posture_rows(robot, posture: Posture, cols):
    """Reference, selection P (rows over v), weights and actuated indices of the posture term
    on the movable actuated joints."""
    model = robot.model
    na = model.nv - 6 if robot.floating_base else model.nv
    ref = check_vector("posture reference", posture.reference, model.nq)
    w = np.asarray(posture.weight, float)
    if w.ndim == 0:
        w = np.full(na, float(w))
    if w.shape != (na,):
        raise DimensionError(f"posture weight must be a scalar or {na} values (one per actuated joint), got {w.shape}")
    keep = np.arange(na)
    if cols is not None:
        keep = np.flatnonzero(np.isin(np.arange(model.nv - na, model.nv), cols))
    P = np.eye(model.nv)[model.nv - na + keep]
    return ref, P, w[keep], keep


def _fd_jacobian(model, q, f, r0, cols, h: float = 1e-7) -> np.ndarray:
    """Forward differences of the residual ``f`` along each movable velocity direction."""
    J = np.zeros((r0.size, model.nv))
    for k in range(model.nv) if cols is None else cols:
        dv = np.zeros(model.nv)
        dv[k] = h
        J[:, k] = (np.asarray(f(pin.integrate(model, q, dv)), float) - r0) / h
    return J


def solve_ik(robot, q0, targets: Sequence = (), *, com: ComTarget | None = None, posture: Posture | None = None,
             joints: Sequence[str] | None = None, fixed_base: bool = False,
             extra: Callable[[np.ndarray], np.ndarray] | None = None, iterations: int = 400, tolerance: float = 1e-7,
             residual_tolerance: float = 1e-6, max_step: float = 0.2, damping: tuple = (1e-6, 1e-4),
             ) -> tuple[np.ndarray, IKResult]:
    """Configuration near ``q0`` that meets ``targets`` (:class:`FrameTarget`, :class:`AxisTarget`).

    Each iteration takes the step Δq = argmin ‖W (J Δq − e)‖² + λ‖Δq‖², λ = λ₀ + λ₁‖W e‖²
    (``damping``), over the soft rows (targets, ``com``, ``posture``, ``extra``), subject in
    the second half of the iterations to J_h Δq = e_h for the hard targets (a KKT system); the
    step is cut to ``max_step`` and q ← clip(q ⊕ Δq) to the joint position limits.
    ``joints`` (names) restricts the moving joints (the rest of q stays at ``q0``);
    ``fixed_base`` keeps a floating base where ``q0`` puts it. ``extra(q)`` returns more
    residuals r to minimise (‖r‖², Jacobian by finite differences). Returns ``(q, IKResult)``.
    Raises :class:`~wbc.UnknownFrameError` for a frame the model does not have.
    """
    model = robot.model
    data = model.createData()
    q = check_vector("q0", q0, model.nq).copy()
    rows = [_Row(robot, t) for t in targets]
    cols = _free_columns(robot, joints, fixed_base)
    terms = _Terms(robot, rows, com, posture, extra, cols)
    lo = model.lowerPositionLimit.copy()
    hi = model.upperPositionLimit.copy()
    if robot.floating_base:
        lo[:7], hi[:7] = -1e9, 1e9
    has_hard = any(r.hard for r in rows)
    n, moved, it, polish = np.inf, np.inf, 0, False
    for it in range(iterations):
        polish = it >= iterations // 2 or not has_hard  # soft weights first (robust far away), equalities last
        dq = _step(model.nv, *terms.linearise(model, data, q, polish), cols, damping)
        n = float(np.linalg.norm(dq))
        if n > max_step:
            dq *= max_step / n
        q_next = np.clip(pin.integrate(model, q, dq), lo, hi)
        moved = float(np.linalg.norm(pin.difference(model, q, q_next)))  # less than n at a joint limit
        q = q_next
        if n < tolerance and polish:
            break
    stationary = polish and min(n, moved) < tolerance
    return q, _result(model, data, q, rows, com, posture, extra, n, it + 1, stationary, residual_tolerance)


class _Terms:
    """Every row of the problem, linearised at q: the targets, the CoM, ``extra``, the posture."""

    def __init__(self, robot, rows, com, posture, extra, cols):
        model = robot.model
        self.rows, self.com, self.posture, self.extra, self.cols = rows, com, posture, extra, cols
        if posture is not None:
            self.ref, self.P, self.wpost, self.keep = _posture_rows(robot, posture, cols)
            self.na = model.nv - 6 if robot.floating_base else model.nv
        if com is not None:
            self.cmask = np.array([0.0 if c is None else com.weight for c in com.position])
            self.ctarget = np.array([0.0 if c is None else c for c in com.position])

    def linearise(self, model, data, q, polish: bool):
        """(J_s, e_s, J_h, e_h): lists of the weighted soft rows and of the hard ones (the hard
        targets while ``polish``, else soft)."""
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        Js, es, Jh, eh = [], [], [], []
        for r in self.rows:
            e = r.error(data)
            if r.le and not np.any(e):
                continue
            J = r.jacobian(model, data)
            if polish and r.hard:  # linearised equalities
                sel = r.m != 0
                Jh.append(J[sel])
                eh.append(e[sel])
            else:
                Js.append(r.m[:, None] * J)
                es.append(r.m * e)
        if self.com is not None:
            c = pin.centerOfMass(model, data, q, False)
            Jc = pin.jacobianCenterOfMass(model, data, q, False)
            Js.append(self.cmask[:, None] * Jc)
            es.append(self.cmask * (self.ctarget - c))
        if self.extra is not None:
            r0 = np.asarray(self.extra(q), float)
            Js.append(_fd_jacobian(model, q, self.extra, r0, self.cols))
            es.append(-r0)
        if self.posture is not None:
            dref = pin.difference(model, q, self.ref)[model.nv - self.na:]
            Js.append(self.wpost[:, None] * self.P)
            es.append(self.wpost * dref[self.keep])
        return Js, es, Jh, eh


def _step(nv, Js, es, Jh, eh, cols, damping) -> np.ndarray:
    """The damped Gauss–Newton step over the movable columns (equality-constrained if ``Jh``)."""
    sub = (lambda A: A) if cols is None else (lambda A: A[:, cols])
    nc = nv if cols is None else len(cols)
    if Js:
        J = sub(np.vstack(Js))
        e = np.concatenate(es)
        H = J.T @ J + (damping[0] + damping[1] * float(e @ e)) * np.eye(nc)
        g = J.T @ e
    else:
        H, g = damping[0] * np.eye(nc), np.zeros(nc)
    if Jh:
        A = sub(np.vstack(Jh))
        b = np.concatenate(eh)
        K = np.block([[H, A.T], [A, -1e-9 * np.eye(A.shape[0])]])
        x = np.linalg.lstsq(K, np.concatenate([g, b]), rcond=None)[0][:nc]
    else:
        x = np.linalg.solve(H, g)
    if cols is None:
        return x
    dq = np.zeros(nv)
    dq[cols] = x
    return dq


def _result(model, data, q, rows, com, posture, extra, step, iterations, stationary, residual_tolerance) -> IKResult:
    pin.framesForwardKinematics(model, data, q)
    res, cost, hard_ok = {}, 0.0, True
    for r in rows:
        pos, rot = r.residual(data)
        old = res.get(r.target.frame, (0.0, 0.0))  # several targets on one frame: the largest of each
        res[r.target.frame] = (max(old[0], pos), max(old[1], rot))
        if r.hard:
            hard_ok = hard_ok and pos <= residual_tolerance and rot <= residual_tolerance
        else:
            cost += float(np.sum((r.m * r.error(data)) ** 2))
    com_error = 0.0
    if com is not None:
        sel = np.array([c is not None for c in com.position])
        d = (np.array([0.0 if c is None else c for c in com.position]) - pin.centerOfMass(model, data, q, False)) * sel
        com_error = float(np.linalg.norm(d))
        cost += float(com.weight ** 2 * d @ d)
    if extra is not None:
        cost += float(np.sum(np.asarray(extra(q), float) ** 2))
    converged = bool(stationary and hard_ok)
    return IKResult(converged, iterations, res, com_error, cost, float(step))
