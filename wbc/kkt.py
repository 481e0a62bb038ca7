"""The exact-KKT shortcut: a QP's optimum from its equalities and a guessed active set.

With the inequalities of a guessed active set as equalities, the equality-constrained
minimiser and its multipliers satisfy the QP's KKT conditions, and are then *the* optimum of
the convex QP, when every inequality holds and every active multiplier has its sign.
:func:`inactive_set_solution` tries the empty set, :func:`active_set_solution` the last
back-end solution's (:func:`active_set_of`); both return None when the guess is wrong, and the
back-end (:mod:`wbc.backends`) solves. The maths: docs/controllers.md, "Solving".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg.lapack import dpotrf as _dpotrf
from scipy.linalg.lapack import dpotrs as _dpotrs
from scipy.linalg.lapack import dtrtri as _dtrtri

from .qp_problem import QPProblem, QPSolution


def _equality_step(U, g, E, e):
    """(x, λ) of min ½xᵀHx + gᵀx s.t. E x = e, from H's upper Cholesky factor ``U``:

        x₀ = −H⁻¹g,   (E H⁻¹ Eᵀ) λ = e − E x₀,   x = x₀ + H⁻¹Eᵀλ

    (the Lagrange multipliers of E x = e are −λ); None when E H⁻¹ Eᵀ is not numerically
    positive definite (dependent rows: the back-end decides)."""
    # U⁻¹ and products rather than LAPACK's multi-column triangular solves: OpenBLAS
    # threads dtrsm even at this size, which costs milliseconds on a loaded machine
    Ui, info = _dtrtri(U, lower=0)
    if info != 0:
        return None
    x = Ui @ (g @ Ui)
    np.negative(x, out=x)
    B = E @ Ui  # H⁻¹ = Ui Uiᵀ, S = B Bᵀ
    S = B @ B.T
    V, info = _dpotrf(S, lower=0, clean=1, overwrite_a=1)
    if info != 0:
        return None
    piv = V.diagonal().tolist()  # the factor's diagonal: a few floats, compared in Python
    if min(piv) <= 1e-12 * max(piv):
        return None
    lam = _dpotrs(V, e - E @ x, lower=0)[0]
    x += Ui @ (lam @ B)
    return x, lam


def upper_cholesky(H) -> np.ndarray | None:
    """U with H = UᵀU (LAPACK's ``dpotrf``), or None when H is not numerically positive
    definite: the factor both direct answers start from, computed once per level and step."""
    # H is symmetric: its transpose is the Fortran-ordered array LAPACK wants (no copy)
    U, info = _dpotrf(H.T, lower=0, clean=1, overwrite_a=0)
    return U if info == 0 else None


def inactive_set_solution(p: QPProblem, *, U=None) -> QPSolution | None:
    """The QP's exact optimum when no inequality is active, else ``None``.

    The minimiser of ½xᵀHx + gᵀx subject to the equalities alone (H positive definite),
    x₀ = −H⁻¹g, S λ = b − A x₀ with S = A H⁻¹ Aᵀ, x = x₀ + H⁻¹Aᵀ λ, satisfies the KKT
    conditions with zero inequality multipliers whenever it satisfies every inequality
    (checked without tolerance): it is then *the* optimum, which any solver can only
    approximate. ``None`` (the back-end solves) when an inequality is violated, H or S is not
    numerically positive definite (dependent equalities) or the result is not finite.
    ``U``: H's factor from :func:`upper_cholesky`, when the caller has it.
    """
    H, g, A, b, C, u, lb, ub, l = p.H, p.g, p.A, p.b, p.C, p.u, p.lb, p.ub, p.l
    if U is None:
        U = upper_cholesky(H)
        if U is None:
            return None
    if not A.shape[0]:
        x = _dpotrs(U, g, lower=0)[0]  # one right-hand side: never threaded (measured)
        np.negative(x, out=x)
    else:
        step = _equality_step(U, g, A, b)
        if step is None:
            return None
        x = step[0]
    if C.shape[0]:
        Cx = C @ x
        if not (Cx <= u).all() or (l is not None and not (Cx >= l).all()):
            return None
    if lb is not None and not ((x <= ub).all() and (x >= lb).all()):
        return None
    if not math.isfinite(x @ x):
        return None
    return QPSolution(x, True, INACTIVE_SET_STATUS, 0)


#: status of a step answered by :func:`inactive_set_solution` (no back-end call)
INACTIVE_SET_STATUS = "SOLVED_NO_ACTIVE_INEQUALITY"
#: status of a step answered by :func:`active_set_solution` with the last step's active set
ACTIVE_SET_STATUS = "SOLVED_PREVIOUS_ACTIVE_SET"
#: the statuses of steps the controller answers without calling the back-end
DIRECT_STATUSES = (INACTIVE_SET_STATUS, ACTIVE_SET_STATUS)


@dataclass(frozen=True)
class ActiveSet:
    """Which inequalities hold with equality at a solution: rows of ``C x ≤ u`` (``upper``)
    and of ``l ≤ C x`` (``lower``), and box components at ``ub`` / ``lb``; ``n_rows`` and
    ``n`` the problem's sizes (an active set is only tried on a problem of the same shape)."""

    upper: tuple
    lower: tuple
    box_upper: tuple
    box_lower: tuple
    n_rows: int
    n: int

    @property
    def empty(self) -> bool:
        return not (self.upper or self.lower or self.box_upper or self.box_lower)


def active_set_of(x, p: QPProblem, rtol: float = 1e-9) -> ActiveSet:
    """The inequalities of ``p`` that ``x`` meets with equality, to ``rtol`` relative to each
    bound's size (a back-end's solution satisfies its active constraints to its tolerance only)."""
    C, u, lb, ub, l = p.C, p.u, p.lb, p.ub, p.l
    Cx = C @ x
    tol_u = rtol * np.maximum(1.0, np.abs(u))
    upper = np.flatnonzero(u - Cx <= tol_u)
    lower = () if l is None else np.flatnonzero(Cx - l <= rtol * np.maximum(1.0, np.abs(l)))
    if lb is None:
        bu = bl = ()
    else:
        bu = np.flatnonzero(ub - x <= rtol * np.maximum(1.0, np.abs(ub)))
        bl = np.flatnonzero(x - lb <= rtol * np.maximum(1.0, np.abs(lb)))
    return ActiveSet(tuple(upper.tolist()), tuple(lower.tolist() if len(lower) else ()), tuple(bu.tolist() if len(bu) else ()),
                     tuple(bl.tolist() if len(bl) else ()), C.shape[0], len(x))


def _holds(slack, active) -> bool:
    """Every slack ≥ 0 except at the ``active`` indices (held with equality); False for NaN."""
    if active:
        slack[list(active)] = 0.0
    return bool(slack.min() >= 0.0)


def active_set_solution(p: QPProblem, active: ActiveSet, *, U=None) -> QPSolution | None:
    """The QP's exact optimum when ``active`` is its active set, else ``None``.

    With the active inequalities as equalities E x = e (E = [A; C_upper; C_lower; box rows]),
    x = x₀ + H⁻¹Eᵀλ, (E H⁻¹ Eᵀ) λ = e − E x₀, x₀ = −H⁻¹g (ν = −λ the Lagrange multipliers of
    E x = e). ``x`` is the QP's optimum when every inequality holds (checked without tolerance)
    and every active multiplier has its sign: ν ≥ 0 on a C x ≤ u or x ≤ ub row, ν ≤ 0 on an
    l ≤ C x or lb ≤ x row (a wrong sign: that constraint would pull, it should leave the set).
    ``None`` when the shape differs, E has dependent rows, or a check fails. ``U``: H's factor
    from :func:`upper_cholesky`, when the caller has it."""
    H, g, A, b, C, u, lb, ub, l = p.H, p.g, p.A, p.b, p.C, p.u, p.lb, p.ub, p.l
    n = H.shape[0]
    if active.empty or active.n != n or active.n_rows != C.shape[0] or (active.lower and l is None) \
            or ((active.box_upper or active.box_lower) and lb is None):
        return None
    up, lo, bu, bl = active.upper, active.lower, active.box_upper, active.box_lower
    blocks, rhs = [], []
    for M, v, idx in ((A, b, None), (C, u, up), (C, l, lo)):
        if idx is None:
            if M.shape[0]:
                blocks.append(M)
                rhs.append(v)
        elif idx:
            blocks.append(M[list(idx)])
            rhs.append(v[list(idx)])
    if bu or bl:
        eye = np.eye(n)
        for v, idx in ((ub, bu), (lb, bl)):
            if idx:
                blocks.append(eye[list(idx)])
                rhs.append(v[list(idx)])
    E = np.concatenate(blocks) if len(blocks) > 1 else blocks[0]
    e = np.concatenate(rhs) if len(rhs) > 1 else rhs[0]
    if U is None:
        U = upper_cholesky(H)
        if U is None:
            return None
    step = _equality_step(U, g, E, e)
    if step is None:
        return None
    x, lam = step
    # multiplier signs (ν = −λ): ν ≥ 0 on upper rows and x ≤ ub, ν ≤ 0 on lower rows and lb ≤ x
    i = A.shape[0]
    for idx, upper_side in ((up, True), (lo, False), (bu, True), (bl, False)):
        if idx:
            part = lam[i : i + len(idx)]
            if (part.max() > 0.0) if upper_side else (part.min() < 0.0):
                return None
            i += len(idx)
    # every inequality (the active ones hold with equality by construction; NaN fails)
    if C.shape[0]:
        Cx = C @ x
        if not _holds(u - Cx, up) or (l is not None and not _holds(Cx - l, lo)):
            return None
    if lb is not None and not (_holds(ub - x, bu) and _holds(x - lb, bl)):
        return None
    if not math.isfinite(x @ x):
        return None
    return QPSolution(x, True, ACTIVE_SET_STATUS, 0)



__all__ = ["ACTIVE_SET_STATUS", "DIRECT_STATUSES", "INACTIVE_SET_STATUS", "ActiveSet", "active_set_of",
           "active_set_solution", "inactive_set_solution", "upper_cholesky"]
