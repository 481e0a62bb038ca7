"""One quadratic program and its solution, as the back-ends and the exact-KKT step take them.

ProxSuite's form:  min ½ xᵀHx + gᵀx  s.t.  A x = b,  l ≤ C x ≤ u,  lb ≤ x ≤ ub,
with ``lb``/``ub`` None for no box and ``l`` None for l = −∞ (one-sided rows). Two-sided rows
rather than a row and its negation: such pairs stall ProxSuite next to a box. docs/controllers.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: what stands for +∞ in bounds passed to the back-ends
INF = 1e20


@dataclass(slots=True)
class QPProblem:
    """min ½ xᵀHx + gᵀx s.t. A x = b, l ≤ C x ≤ u, lb ≤ x ≤ ub (see the module docstring)."""

    H: np.ndarray
    g: np.ndarray
    A: np.ndarray
    b: np.ndarray
    C: np.ndarray
    u: np.ndarray
    lb: np.ndarray | None = None
    ub: np.ndarray | None = None
    l: np.ndarray | None = None

    @property
    def shape(self) -> tuple:
        """(variables, equalities, inequality rows, has a box): what a persistent solver is built for."""
        return (self.H.shape[0], self.A.shape[0], self.C.shape[0], self.lb is not None)

    def jacobi_scaled(self) -> tuple[QPProblem, np.ndarray]:
        """The same QP in the variables y = x / d, d = diag(H)^(-1/2) (Jacobi scaling), and d:
        min ½ yᵀ(DHD)y + (Dg)ᵀy s.t. (AD) y = b, l ≤ (CD) y ≤ u, lb/d ≤ y ≤ ub/d, D = diag(d).

        The optimum is x = D y* exactly (a change of variables); only round-off differs. DHD has
        a unit diagonal, so its condition number is within a factor n of the best any diagonal
        scaling gives (van der Sluis, 1969): the torque-space Hessian's diagonal spans many
        decades (a narrow sole's ankle-roll torque against a CoM task's), which an active-set
        solver without its own equilibration (DAQP) pays for in its factorisations."""
        dg = self.H.diagonal()
        if not (dg > 0).all():  # not positive definite: left as it is for the back-end to judge
            return self, np.ones(len(dg))
        d = 1.0 / np.sqrt(dg)
        H = self.H * d
        H *= d[:, None]
        lb = None if self.lb is None else np.maximum(self.lb / d, -INF)
        ub = None if self.ub is None else np.minimum(self.ub / d, INF)
        return QPProblem(H, self.g * d, self.A * d, self.b, self.C * d, self.u, lb, ub, self.l), d

    def arrays(self) -> dict:
        """The nine arrays by name (for a post-mortem record)."""
        return {k: getattr(self, k) for k in ("H", "g", "A", "b", "C", "u", "lb", "ub", "l")}


@dataclass
class QPSolution:
    x: np.ndarray | None
    ok: bool
    status: str
    iterations: int = 0
    #: True when the back-end proved the constraints infeasible (not just gave up)
    infeasible: bool = False


__all__ = ["INF", "QPProblem", "QPSolution"]
