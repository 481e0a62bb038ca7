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
