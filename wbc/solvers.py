"""The QP layer's names in one place: the problem (:mod:`wbc.qp_problem`), the exact-KKT
shortcut (:mod:`wbc.kkt`) and the back-ends (:mod:`wbc.backends`). docs/controllers.md."""

from .backends import Backend, DAQPBackend, OSQPBackend, ProxSuiteBackend, QpsolversBackend, make_backend
from .kkt import (
    ACTIVE_SET_STATUS,
    DIRECT_STATUSES,
    INACTIVE_SET_STATUS,
    ActiveSet,
    active_set_of,
    active_set_solution,
    inactive_set_solution,
    upper_cholesky,
)
from .qp_problem import INF, QPProblem, QPSolution

__all__ = ["ACTIVE_SET_STATUS", "DIRECT_STATUSES", "INACTIVE_SET_STATUS", "INF", "ActiveSet", "Backend", "DAQPBackend",
           "OSQPBackend", "ProxSuiteBackend", "QPProblem", "QPSolution", "QpsolversBackend", "active_set_of",
           "active_set_solution", "inactive_set_solution", "make_backend", "upper_cholesky"]
