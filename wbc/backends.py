"""QP back-ends behind one call, ``solve(problem) -> QPSolution``, each persistent.

Every back-end keeps one solver object per problem shape and, from one call to the next, only
updates the numbers and warm-starts from the previous solution (a control loop solves a slowly
changing problem 1000 times a second): ``"proxsuite"`` (:class:`ProxSuiteBackend`, dense
proximal ALM, DAQP as its second opinion), ``"daqp"`` (:class:`DAQPBackend`, dual active set),
``"osqp"`` (:class:`OSQPBackend`, ADMM with polishing), any other name through ``qpsolvers``
(:class:`QpsolversBackend`, stateless). A failed solve returns ``ok=False`` with the back-end's
status text and drops the warm start. The settings and why: docs/controllers.md, "Back-ends".
"""

from __future__ import annotations

import math

import numpy as np

from .exceptions import QPError
from .qp_problem import INF, QPProblem, QPSolution


class Backend:
    """Interface of a back-end: ``solve(problem)`` (a :class:`~wbc.qp_problem.QPProblem`) or the
    shorthand ``solve(H, g, A, b, C, u, lb, ub, l=None)``; ``reset()`` drops the warm start."""

    name = "backend"

    def solve(self, problem, *arrays, l=None) -> QPSolution:
        if arrays:
            problem = QPProblem(problem, *arrays, l=l)
        return self._solve(problem)

    def _solve(self, p: QPProblem) -> QPSolution:  # pragma: no cover - abstract
        raise NotImplementedError

    def reset(self):
        pass


class ProxSuiteBackend(Backend):
    """ProxSuite dense solver, one persistent ``proxqp.dense.QP`` per shape.

    The defaults resolve the near-singular internal-force directions of the torque-space
    Hessian: ``rho`` 1e-14 (an inactive-set step is an exact Newton step), ``eps_abs`` 1e-13 on
    the scaled problem, ``eps_rel`` 0, ``eps_infeasible`` 1e-10, the duality-gap check (a warm
    start on a bound that moved away is not "solved"), ``max_iter`` 50 / ``max_iter_in`` 30 (what
    a failing step costs stays bounded), ``second_opinion="daqp"`` (DAQP re-solves a failed
    problem and answers first while the failure lasts; ``None`` disables), the Ruiz
    preconditioner kept from the solver's creation (``refresh_preconditioner=N`` recomputes it
    every N calls). Why each, with the measurements: docs/controllers.md, "Back-end settings".
    """

    name = "proxsuite"

    def __init__(self, eps_abs: float = 1e-13, eps_rel: float = 0.0, max_iter: int = 50, rho: float = 1e-14,
                 eps_infeasible: float = 1e-10, max_iter_in: int = 30, second_opinion: str | None = "daqp",
                 check_duality_gap: bool = True, eps_duality_gap: float = 1e-10,
                 refresh_preconditioner: int = 0, verbose: bool = False):
        import proxsuite

        self._px = proxsuite.proxqp
        self._solved = self._px.QPSolverOutput.PROXQP_SOLVED
        self._primal_infeasible = self._px.QPSolverOutput.PROXQP_PRIMAL_INFEASIBLE
        self.eps_abs, self.eps_rel, self.max_iter, self.rho = float(eps_abs), float(eps_rel), int(max_iter), float(rho)
        self.eps_infeasible = float(eps_infeasible)
        self.max_iter_in = int(max_iter_in)
        self.check_duality_gap = bool(check_duality_gap)
        self.eps_duality_gap = float(eps_duality_gap)
        self.second_opinion = second_opinion
        self._second = None
        self._failing = False
        self.refresh_preconditioner = int(refresh_preconditioner)
        self.verbose = bool(verbose)
        self._qp = None
        self._shape = None
        self._l = None
        self._has_l = False
        self._calls = 0

    def _create(self, p: QPProblem):
        px = self._px
        H, g, A, b, C, u, lb, ub, l = p.H, p.g, p.A, p.b, p.C, p.u, p.lb, p.ub, p.l
        n, neq, nin, box = p.shape
        qp = px.dense.QP(n, neq, nin, box)
        st = qp.settings
        st.eps_abs = self.eps_abs
        st.eps_rel = self.eps_rel
        st.max_iter = self.max_iter
        st.max_iter_in = self.max_iter_in
        st.verbose = self.verbose
        st.default_rho = self.rho
        st.eps_primal_inf = self.eps_infeasible
        st.eps_dual_inf = self.eps_infeasible
        # primal and dual residuals alone accept a warm start whose multiplier sits on a bound
        # that has moved away (a ramping contact bound: the force stays at the old bound with
        # 0 iterations); the duality gap sees the complementarity that no longer holds
        st.check_duality_gap = self.check_duality_gap
        st.eps_duality_gap_abs = self.eps_duality_gap
        st.eps_duality_gap_rel = 0.0
        st.initial_guess = px.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        self._l = np.full(nin, -INF)
        self._has_l = l is not None
        lo = self._l if l is None else l
        if box:
            qp.init(H, g, A, b, C, lo, u, lb, ub, compute_preconditioner=True, rho=self.rho)
        else:
            qp.init(H, g, A, b, C, lo, u, compute_preconditioner=True, rho=self.rho)
        self._qp, self._shape = qp, (n, neq, nin, box)
        self._calls = 0

    def _second_solver(self):
        if self._second is None and self.second_opinion:
            try:
                self._second = make_backend(self.second_opinion)
            except QPError:  # not installed: no second opinion
                self.second_opinion = None
        return self._second

    def _solve(self, p: QPProblem) -> QPSolution:
        if self._failing and self._second_solver() is not None:
            # the last call failed: the exact active-set solver decides first, so a sustained
            # infeasibility does not cost ProxSuite's iteration limit at every step
            sol = self._second.solve(p)
            if not sol.ok:
                return QPSolution(None, False, f"infeasible or failed (ProxSuite earlier, {sol.status} now)", sol.iterations,
                                  infeasible=sol.infeasible)
            self._failing = False
            sol.status = f"PROXQP_SOLVED ({sol.status} while ProxSuite restarts)"
            return sol
        shape = p.shape
        qp = self._qp
        if qp is None or shape != self._shape:
            self._create(p)
            qp = self._qp
        else:
            H, g, A, b, C, u, lb, ub, l = p.H, p.g, p.A, p.b, p.C, p.u, p.lb, p.ub, p.l
            self._calls += 1
            refresh = self.refresh_preconditioner > 0 and self._calls % self.refresh_preconditioner == 0
            # l: None keeps the solver's (−∞ since creation) unless the last call had finite ones
            lo = l if l is not None else (self._l if self._has_l else None)
            self._has_l = l is not None
            if shape[3]:
                qp.update(H, g, A, b, C, lo, u, lb, ub, update_preconditioner=refresh)
            else:
                qp.update(H, g, A, b, C, lo, u, update_preconditioner=refresh)
        qp.solve()
        res = qp.results
        info = res.info
        status = info.status
        if status == self._solved:
            x = np.array(res.x)  # a copy: res.x is a view on the solver's memory
            if math.isfinite(x @ x):
                return QPSolution(x, True, "PROXQP_SOLVED", int(info.iter))
            text = "PROXQP_SOLVED (non-finite solution)"
        else:
            text = str(status).rsplit(".", 1)[-1]
        self._qp = None  # no warm start from a failed solve
        second = self._second_solver()
        if second is not None:
            # ProxSuite proves infeasibility slowly and its detection can misfire right after
            # a contact change (touch-down with a contact ramping in, seen in the walking
            # simulation); the exact active-set solver gives the verdict, and its solution
            sol = second.solve(p)
            if sol.ok:
                sol.status = f"PROXQP_SOLVED ({sol.status} after ProxSuite's {text})"
                sol.iterations += int(info.iter)
                return sol
            self._failing = True
            return QPSolution(None, False, f"{text}; {sol.status}", int(info.iter) + sol.iterations, infeasible=sol.infeasible)
        return QPSolution(None, False, text, int(info.iter), infeasible=status == self._primal_infeasible)

    def reset(self):
        self._qp = None
        self._failing = False


class DAQPBackend(Backend):
    """DAQP (dual active set, exact up to round-off), one persistent ``daqp.Model`` per shape.

    The constraints are passed as DAQP's ``blower ≤ [x; C x; A x] ≤ bupper`` with the box as
    simple bounds and the equalities flagged ``sense = 5``; ``update`` keeps the previous
    working set, DAQP's warm start. H must be positive definite (it is: the energy is
    regularised)."""

    name = "daqp"

    def __init__(self, primal_tol: float = 1e-8, dual_tol: float = 1e-10, iter_limit: int = 2000, **settings):
        import daqp

        self._daqp = daqp
        self.settings = {"primal_tol": primal_tol, "dual_tol": dual_tol, "iter_limit": iter_limit, **settings}
        self._model = None
        self._shape = None

    def _solve(self, p: QPProblem) -> QPSolution:
        H, g, A, b, C, u, lb, ub, l = p.H, p.g, p.A, p.b, p.C, p.u, p.lb, p.ub, p.l
        shape = p.shape
        n, neq, nin, box = shape
        nb = n if box else 0
        Atot = np.concatenate((C, A)) if neq else C
        bu = np.empty(nb + nin + neq)
        bl = np.empty(nb + nin + neq)
        if box:
            bu[:n] = ub
            bl[:n] = lb
        bu[nb : nb + nin] = np.minimum(u, 1e30)
        bl[nb : nb + nin] = -1e30 if l is None else np.maximum(l, -1e30)
        if neq:
            bu[nb + nin :] = b
            bl[nb + nin :] = b
        if self._model is not None and shape == self._shape:
            try:
                self._model.update(H=H, f=g, A=Atot, bupper=bu, blower=bl)
            except (IndexError, ValueError):  # seen with daqp 0.11 on G1-sized problems
                self._model = None
        if self._model is None or shape != self._shape:
            model = self._daqp.Model()
            sense = np.zeros(nb + nin + neq, dtype=np.intc)
            sense[nb + nin :] = 5
            model.settings = self.settings
            flag = model.setup(H, g, Atot, bu, bl, sense)
            flag = flag[0] if isinstance(flag, tuple) else flag
            if flag < 0:
                self._model = None
                return QPSolution(None, False, f"DAQP setup failed ({flag})")
            self._model, self._shape = model, shape
        x, _fval, exitflag, info = self._model.solve()
        iters = int(info.get("iterations", 0)) if isinstance(info, dict) else 0
        if exitflag > 0 and np.isfinite(x).all():
            return QPSolution(np.array(x, dtype=float), True, "DAQP_SOLVED", iters)
        self._model = None
        names = {-1: "infeasible", -2: "cycling", -3: "unbounded", -4: "iteration limit", -5: "non-convex",
                 -6: "overdetermined initial active set"}
        return QPSolution(None, False, f"DAQP_{names.get(exitflag, exitflag)}", iters, infeasible=exitflag == -1)

    def reset(self):
        self._model = None


class OSQPBackend(Backend):
    """OSQP (ADMM), one persistent ``osqp.OSQP`` per shape on a dense CSC pattern, with
    polishing (an exact solve on the detected active set) for accuracy.

    Constraints are stacked as ``l ≤ [A; C; I] x ≤ u`` (equalities as l = u); the numeric
    values of P (upper triangle) and of the stacked matrix are passed by ``update(Px=, Ax=)``
    on a pattern that never changes (explicit zeros are kept)."""

    name = "osqp"

    def __init__(self, eps_abs: float = 1e-7, eps_rel: float = 1e-7, max_iter: int = 20000, polishing: bool = True,
                 quiet: bool = True, **settings):
        import osqp

        self.quiet = bool(quiet)
        self._osqp = osqp
        self.settings = {"eps_abs": eps_abs, "eps_rel": eps_rel, "max_iter": max_iter, "polishing": polishing,
                         "verbose": False, **settings}
        self._solver = None
        self._shape = None

    def _stack(self, A, C, n, box):
        rows = [A, C] + ([np.eye(n)] if box else [])
        return np.concatenate(rows) if len(rows) > 1 else rows[0]

    def _solve(self, p: QPProblem) -> QPSolution:
        H, g, A, b, C, u, lb, ub, l = p.H, p.g, p.A, p.b, p.C, p.u, p.lb, p.ub, p.l
        shape = p.shape
        n, neq, nin, box = shape
        lo = np.full(nin, -np.inf) if l is None else np.where(l > -INF, l, -np.inf)
        l_all = np.concatenate([b, lo] + ([lb] if box else []))
        u_all = np.concatenate([b, u] + ([ub] if box else []))
        D = self._stack(A, C, n, box)
        if self._solver is None or shape != self._shape:
            iu = np.triu_indices(n)
            order = np.lexsort((iu[0], iu[1]))  # CSC order: column by column, rows ascending
            self._p_rows, self._p_cols = iu[0][order], iu[1][order]
            m = D.shape[0]
            P = _full_pattern(n, n, self._p_rows, self._p_cols, H[self._p_rows, self._p_cols])
            Am = _full_pattern(m, n, np.tile(np.arange(m), n), np.repeat(np.arange(n), m), D.T.ravel())
            solver = self._osqp.OSQP()
            solver.setup(P, g, Am, l_all, u_all, **self.settings)
            self._solver, self._shape = solver, shape
        else:
            self._solver.update(q=g, l=l_all, u=u_all, Px=H[self._p_rows, self._p_cols], Ax=D.T.ravel())
        with _quiet_stdout(self.quiet):  # OSQP 1.x prints "Polishing not needed" even when not verbose
            res = self._solver.solve(raise_error=False)
        info = res.info
        ok = info.status_val == 1  # OSQP_SOLVED
        x = None if res.x is None else np.array(res.x, dtype=float)
        if ok and x is not None and np.isfinite(x).all():
            return QPSolution(x, True, "OSQP_SOLVED", int(info.iter))
        self._solver = None
        return QPSolution(None, False, f"OSQP_{info.status}", int(info.iter), infeasible=info.status_val == 3)

    def reset(self):
        self._solver = None


class _quiet_stdout:
    """Silence the C library's writes to file descriptor 1 (not Python's, which is flushed)."""

    def __init__(self, on: bool = True):
        self.on = on

    def __enter__(self):
        if self.on:
            import os
            import sys

            try:
                sys.stdout.flush()
                self._saved = os.dup(1)
                self._null = os.open(os.devnull, os.O_WRONLY)
                os.dup2(self._null, 1)
            except (OSError, ValueError, AttributeError):  # no real fd 1 (captured, closed)
                self.on = False
        return self

    def __exit__(self, *exc):
        if self.on:
            import os

            os.dup2(self._saved, 1)
            os.close(self._saved)
            os.close(self._null)
        return False


def _full_pattern(m, n, rows, cols, values):
    """An m × n CSC matrix with exactly the entries (rows, cols), given in CSC order, zeros kept."""
    import scipy.sparse as sp

    indptr = np.searchsorted(cols, np.arange(n + 1))
    return sp.csc_matrix((np.asarray(values, dtype=float), rows.astype(np.int32), indptr.astype(np.int32)), shape=(m, n))


class QpsolversBackend(Backend):
    """Any back-end of ``qpsolvers`` (``"quadprog"``, ``"clarabel"``, ...), stateless."""

    def __init__(self, solver: str, **options):
        import qpsolvers

        if solver not in qpsolvers.available_solvers:
            raise QPError(f"QP solver {solver!r} is not installed; "
                          f"available: {sorted(['proxsuite', 'daqp', 'osqp'] + list(qpsolvers.available_solvers))}")
        self._qpsolvers = qpsolvers
        self.name = solver
        self.options = options

    def _solve(self, p: QPProblem) -> QPSolution:
        H, g, A, b, C, u, lb, ub, l = p.H, p.g, p.A, p.b, p.C, p.u, p.lb, p.ub, p.l
        qs = self._qpsolvers
        if l is not None and C.shape[0]:  # l ≤ C x as −C x ≤ −l on its finite rows
            fin = l > -INF
            C, u = np.concatenate([C, -C[fin]]), np.concatenate([u, -l[fin]])
        problem = qs.Problem(H, g, C if C.shape[0] else None, np.minimum(u, INF) if C.shape[0] else None,
                             A if A.shape[0] else None, b if A.shape[0] else None, lb, ub)
        try:
            sol = qs.solve_problem(problem, solver=self.name, **self.options)
        except Exception as exc:  # back-ends raise their own types
            return QPSolution(None, False, f"{type(exc).__name__}: {exc}")
        ok = bool(sol.found) and sol.x is not None and np.all(np.isfinite(sol.x))
        return QPSolution(sol.x if ok else None, ok, "solved" if ok else "not solved")

    def reset(self):
        pass


_BACKENDS = {"proxsuite": ProxSuiteBackend, "daqp": DAQPBackend, "osqp": OSQPBackend}


def make_backend(solver: str = "proxsuite", **options):
    """A persistent back-end by name: ``"proxsuite"`` (default), ``"daqp"``, ``"osqp"``, or the
    name of any other ``qpsolvers`` back-end. ``options`` go to the back-end's constructor."""
    if not isinstance(solver, str):
        raise QPError(f"solver must be a name, got {solver!r}")
    cls = _BACKENDS.get(solver.lower())
    if cls is not None:
        try:
            return cls(**options)
        except ImportError as exc:
            raise QPError(f"QP solver {solver!r} is not installed ({exc}): pip install {solver}") from None
        except TypeError as exc:
            raise QPError(f"bad option for the {solver!r} back-end: {exc}") from None
    return QpsolversBackend(solver, **options)


__all__ = ["Backend", "ProxSuiteBackend", "DAQPBackend", "OSQPBackend", "QpsolversBackend", "make_backend"]
