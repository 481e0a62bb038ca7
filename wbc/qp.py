"""The closed form and its contact-force clipping as one quadratic program (§III as a QP).

Variables: the k actuated torques τ only (q̈ and f_c are affine in τ, :mod:`wbc.formulation`).
Per priority level ℓ (0 first):

    min_τ   η E(τ) + Σ_{soft i ∈ ℓ} w_i ‖Y_i τ − r_i‖² + ½ ρ ‖τ − τ_b‖²
    s.t.    Y_j τ = r_j (hard tasks of ℓ),  L_ℓ τ = L_ℓ τ* (what the levels above achieved),
            C (F_τ τ + f₀) ≤ d (contacts, Fig. 2),  |τ| ≤ τ_max,  the rows of ``limits``

with E the acceleration energy (24) and ρ the closed form's ε. Each level first tries the
exact-KKT answers of :mod:`wbc.kkt`, then its back-end (:mod:`wbc.backends`); an infeasible
level relaxes its hard tasks, then its relaxable limits, then falls back to the safe command
(never NaN, ``status`` says why). The energy, the regularisation, the scaling, the shortcut
and the failures: docs/controllers.md.
"""

from __future__ import annotations

import math
import time

import numpy as np
import scipy.linalg as sla
from scipy.linalg.lapack import dpotrf as _dpotrf
from scipy.linalg.lapack import dpotrs as _dpotrs

from .backends import make_backend
from .closed_form import DEFAULT_REGULARIZATION
from .controller import Controller
from .exceptions import WbcError, check_vector
from .kkt import ACTIVE_SET_STATUS, active_set_of, active_set_solution, inactive_set_solution, upper_cholesky
from .limits import AccelerationBounds, JointLimits, LimitRows, acceleration_rows, check_limits
from .qp_problem import INF, QPProblem
from .result import ControlResult, ControlStatus


class QPController(Controller):
    """Whole-body QP controller (torque space, cascaded priorities), ProxSuite by default.

    Parameters
    ----------
    solver : ``"proxsuite"`` (default), ``"daqp"``, ``"osqp"`` (persistent, warm-started
        back-ends of :mod:`wbc.solvers`) or any other ``qpsolvers`` name.
    energy : ``"total"`` (½ q̈ᵀAq̈ with the bias, default) or ``"torque"`` (the paper's (26)).
    energy_weight : η, the weight of the energy against the soft tasks (default 0.1, the
        value the standing, walking, jumping and window behaviours are tuned at: with 1e-3
        Talos's QP swings the free arms as reaction wheels up to their torque limits and falls
        in single support; with 1 the tasks lag. The ladder keeps the 1e-3 it was designed at).
    regularization : ε (shared with the closed form, docs/controllers.md).
    torque_limits : (k,) |τ| bounds; default the URDF's; ``False`` disables.
    limits : a list of :mod:`wbc.limits` objects, each giving inequality rows on τ at every
        step: :class:`~wbc.limits.JointLimits` (q̈ bounds that stop the joints before their
        position limits), :class:`~wbc.limits.VelocityLimits` (at most their velocity limits),
        a :class:`~wbc.collision.CollisionAvoidance` (rows d̈ ≥ −k_p(d − d_s) − k_d ḋ for the
        pairs within its influence distance; when they make a step infeasible they are
        relaxed to what the safe command achieves on each, ``status.relaxed``, never a failed
        step). ``joint_limits`` (attribute): whether a JointLimits is in the list; setting it
        adds ``JointLimits()`` or removes them.
    relax_weight : weight of hard tasks turned soft when the hard problem is infeasible.
    fallback_blend_steps : steps over which the fallback blends from the last good torque.
    solver_options : keywords for the back-end (e.g. ``{"eps_abs": 1e-7}`` for ProxSuite).
    diagnose : on a failure, re-solve without each constraint set to name the cause (a few
        extra QP solves, only on failing steps).
    inactive_shortcut : before calling the back-end, try the exact optimum with every
        inequality inactive (equalities only: two small Cholesky factors), then with the last
        back-end solution's active set; when one satisfies the KKT conditions it *is* the QP's
        optimum and the back-end is not called (``status.qp_status``
        ``"SOLVED_NO_ACTIVE_INEQUALITY"`` or ``"SOLVED_PREVIOUS_ACTIVE_SET"``, 0 iterations).
        ``False`` always calls the back-end (to compare solvers).
    warm_active_set : with ``inactive_shortcut``, also try the last back-end solution's active
        set (:func:`~wbc.solvers.active_set_solution`) before calling the back-end.
    regularization_scale : ``"energy"`` (default: ε relative to ηW, the closed form's objective)
        or ``"level"`` (ε relative to the level's whole Hessian: better conditioned, but it
        competes with the soft tasks; docs/controllers.md).
    jacobi_scaling : solve every QP in the torques divided by the square roots of the Hessian's
        diagonal (:meth:`~wbc.qp_problem.QPProblem.jacobi_scaled`; the same optimum, a unit
        diagonal). The torque-space Hessian's diagonal can span many decades (G1's narrow soles
        on a ladder: condition number 7e13 unscaled), which DAQP, not equilibrating, fails on.
        Default False: it changes the answers at round-off (≤ 4e-6 N·m on Talos's ladder), and
        Talos's vertical one-rung climb, which depends on round-off, falls with it
        (docs/controllers.md).

    After :meth:`compute`: ``last_result`` (the :class:`ControlResult`), ``last_tau`` (the last
    torque that solved the QP) and, after a failed solve, ``last_failed_qp`` (the arrays of the
    scaled :class:`~wbc.qp_problem.QPProblem` the back-end rejected and its status, for
    post-mortem inspection; with ``jacobi_scaling`` the problem in y = τ / d and ``column_scale`` d).
    """

    solver_name = "proxsuite"

    def __init__(self, robot, contacts=(), tasks=(), *, solver: str = "proxsuite", energy: str = "total",
                 energy_weight: float = 0.1, regularization: float = DEFAULT_REGULARIZATION,
                 torque_limits=None, limits=(), relax_weight: float = 1e4, fallback_blend_steps: int = 20,
                 solver_options: dict | None = None, diagnose: bool = True, regularization_scale: str = "energy",
                 inactive_shortcut: bool = True, warm_active_set: bool = True, jacobi_scaling: bool = False):
        super().__init__(robot, contacts, tasks)
        if energy not in ("total", "torque"):
            raise WbcError(f"energy must be 'total' or 'torque', got {energy!r}")
        for name, val in (("energy_weight", energy_weight), ("regularization", regularization), ("relax_weight", relax_weight)):
            if not (math.isfinite(val) and val > 0):
                raise WbcError(f"{name} must be finite and > 0, got {val}")
        if regularization_scale not in ("energy", "level"):
            raise WbcError(f"regularization_scale must be 'energy' or 'level', got {regularization_scale!r}")
        self.regularization_scale = regularization_scale
        self.inactive_shortcut = bool(inactive_shortcut)
        self.warm_active_set = bool(warm_active_set)
        self.jacobi_scaling = bool(jacobi_scaling)
        self.energy = energy
        self.energy_weight = float(energy_weight)
        self.regularization = float(regularization)
        if torque_limits is False:
            self.torque_limits = None
        elif torque_limits is None:
            self.torque_limits = robot.torque_limits.copy()
        else:
            self.torque_limits = check_vector("torque_limits", torque_limits, robot.k).copy()
            if (self.torque_limits < 0).any():
                raise WbcError("torque_limits must be >= 0")
        if self.torque_limits is not None:
            self.torque_limits = np.where(np.isfinite(self.torque_limits), self.torque_limits, 1e6)
        self.limits = check_limits(robot, limits)
        self._n_relaxable = 0  # this step's relaxable rows: the last ones of (C, u, l)
        self._relaxable: list = []  # (limit, first row, row count) of each
        self.relax_weight = float(relax_weight)
        self.fallback_blend_steps = int(fallback_blend_steps)
        self.diagnose = bool(diagnose)
        self.solver_name = solver
        self._solver_options = dict(solver_options or {})
        make_backend(solver, **self._solver_options)  # fail now on an unknown solver or option
        self._backends: dict = {}
        self._active: dict = {}  # per level: the active set of the last back-end solution
        self._last_direct: dict = {}  # per level: the status of its last direct answer (None: the back-end)
        self.last_tau: np.ndarray | None = None
        self.last_result: ControlResult | None = None
        self.last_failed_qp: dict | None = None
        self._failures = 0
        self._qp_time = 0.0
        self._wcache: dict = {}
        self._W = None
        self._trace_W = 0.0

    def _backend(self, key):
        b = self._backends.get(key)
        if b is None:
            if key[0] in ("probe", "safe") and self.solver_name != "daqp":
                # feasibility probes and the safe command of a failing step: DAQP (active set)
                # proves infeasibility exactly in a few iterations where a proximal/ADMM solver
                # runs to its iteration limit; the configured solver when DAQP is missing
                try:
                    b = make_backend("daqp")
                except Exception:  # pragma: no cover - daqp is a dependency
                    b = make_backend(self.solver_name, **self._solver_options)
            else:
                b = make_backend(self.solver_name, **self._solver_options)
            self._backends[key] = b
        return b

    def reset(self):
        """Forget warm starts and the last command (e.g. after a jump of the state)."""
        self._backends.clear()
        self._active.clear()
        self._last_direct.clear()
        self.last_tau = None
        self.last_result = None
        self._failures = 0

    @property
    def joint_limits(self) -> bool:
        """Whether a :class:`~wbc.limits.JointLimits` is among ``limits`` (settable: True adds
        ``JointLimits()`` when there is none, False removes every one)."""
        return any(isinstance(lim, JointLimits) for lim in self.limits)

    @joint_limits.setter
    def joint_limits(self, on: bool) -> None:
        if on and not self.joint_limits:
            self.limits.insert(0, JointLimits())
        elif not on:
            self.limits = [lim for lim in self.limits if not isinstance(lim, JointLimits)]

    # ------------------------------------------------------------------------
    def _solve_step(self, prob, status: ControlStatus):
        """The levels (:meth:`_solve_levels`); when they fail, the relaxed limits, then the
        fallback (:meth:`_fallback`)."""
        self._qp_time = 0.0
        C, u, l = self._inequalities(prob)
        tau = self._solve_levels(prob, C, u, l, status)
        if tau is None and self._n_relaxable:
            tau = self._relax_limits(prob, C, u, l, status)
        if tau is None:
            tau = self._fallback(prob, C, u, l, status)
        else:
            self.last_tau = tau
            self._failures = 0
        return tau, None

    def _solve_parts(self, timings: dict) -> None:
        """``qp_solver``: the exact-KKT answers and back-end calls; ``qp_setup``: the rest of ``solve``."""
        timings["qp_solver"] = self._qp_time * 1e6
        timings["qp_setup"] = timings["solve"] - timings["qp_solver"]

    def _solve_qp(self, key, problem: QPProblem, shortcut: bool = False):
        """One solve of ``problem`` by the back-end of ``key``; with ``shortcut`` (the control
        levels) and :attr:`inactive_shortcut`, first the exact-KKT answers of :mod:`wbc.kkt`
        (no active inequality, then the last back-end solution's active set)."""
        d = None
        if self.jacobi_scaling:  # solved in y = τ / d (see QPProblem.jacobi_scaled), answered in τ
            problem, d = problem.jacobi_scaled()
        t = time.perf_counter()
        direct = shortcut and self.inactive_shortcut
        sol = None
        if direct:
            previous = self._active.get(key) if self.warm_active_set else None
            # H's factor, shared by both attempts (None, H not positive definite: the back-end)
            U = upper_cholesky(problem.H)
            # the path that answered this level last comes first (an active set tends to
            # persist for many steps, and so does its absence)
            if U is not None and previous is not None and self._last_direct.get(key) == ACTIVE_SET_STATUS:
                sol = active_set_solution(problem, previous, U=U)
                if sol is None:
                    sol = inactive_set_solution(problem, U=U)
            elif U is not None:
                sol = inactive_set_solution(problem, U=U)
                if sol is None and previous is not None:
                    sol = active_set_solution(problem, previous, U=U)
            self._last_direct[key] = sol.status if sol is not None else None
        if sol is None:
            sol = self._backend(key).solve(problem)
            if direct and sol.ok:  # tried first at the next step (see active_set_solution)
                self._active[key] = active_set_of(sol.x, problem)
        self._qp_time += time.perf_counter() - t
        if not sol.ok:
            self.last_failed_qp = {**problem.arrays(), "status": sol.status,
                                   "column_scale": np.ones(problem.H.shape[0]) if d is None else d}
        elif d is not None:
            sol.x = sol.x * d
        return sol

    # ---------------------------------------------------------------- pieces
    def rest_torque(self, prob) -> np.ndarray:
        """τ_b = W_ε⁻¹ S M (b + g): the torque of least total acceleration energy without any
        task (it holds the robot as still as the contacts allow); 0 for ``energy="torque"``."""
        k = self.robot.k
        if self.energy != "total":
            return np.zeros(k)
        W = prob.W
        Wr = np.array(W, order="F")  # LAPACK's order: no copy inside dpotrf
        Wr.ravel(order="K")[:: k + 1] += self.regularization * W.trace() / k  # the diagonal
        rhs = prob.SMnle.copy()
        U, info = _dpotrf(Wr, lower=0, clean=0, overwrite_a=1)
        if info != 0:
            Wr = W + (self.regularization * W.trace() / k) * np.eye(k)
            return np.linalg.lstsq(Wr, rhs, rcond=None)[0]
        return _dpotrs(U, rhs, lower=0)[0]

    def _inequalities(self, prob):
        """(C, u, l) of l ≤ C τ ≤ u: the contact conditions (l = −∞), then the limits' rows
        (every :class:`~wbc.limits.AccelerationBounds` intersected into one set, then the
        others, the relaxable ones last); l is None when every row is one-sided."""
        parts = []
        if prob.C is not None:
            parts.append(LimitRows(prob.C @ prob.F_tau, prob.d - prob.C @ prob.f0))
        self._n_relaxable = 0
        self._relaxable = []
        if self.limits:
            robot = self.robot
            bounds = [lim for lim in self.limits if isinstance(lim, AccelerationBounds)]
            if bounds:
                parts.append(acceleration_rows(robot, prob, bounds))
            others = [lim for lim in self.limits if not isinstance(lim, AccelerationBounds)]
            others.sort(key=lambda lim: bool(lim.relaxable))  # the relaxable rows at the end
            for lim in others:
                rows = lim.rows(robot, prob)
                if rows is None or not len(rows.u):
                    continue
                if lim.relaxable:
                    self._relaxable.append((lim, self._n_relaxable, len(rows.u)))
                    self._n_relaxable += len(rows.u)
                parts.append(rows)
        if not parts:
            return np.zeros((0, self.robot.k)), np.zeros(0), None
        if len(parts) == 1:
            C, u, lower = parts[0].C, parts[0].u, parts[0].l
        else:
            C, u = np.concatenate([p.C for p in parts]), np.concatenate([p.u for p in parts])
            lower = None
            if any(p.l is not None for p in parts):
                lower = np.concatenate([p.l if p.l is not None else np.full(len(p.u), -INF) for p in parts])
        if len(u) and not u.max() < INF:  # an f_max = inf bound (or NaN: left for the solver to reject)
            u = np.minimum(u, INF)
        if lower is not None:
            lower = np.maximum(lower, -INF)
        return C, u, lower

    def _objective(self, W, g0, Y, r, w, tau_b):
        """(H, g) of one level, divided by η (the scaling below removes any common factor):
        the energy (W, g0) + Σ (w/η) ‖Y τ − r‖² (rows Y, r, weights already divided by η; Y
        None for none) + ½(ρ/η)‖τ − τ_b‖², scaled to a unit mean curvature."""
        k = W.shape[0]
        if Y is not None:
            Yw = Y.T * w
            H = Yw @ Y
            H += W
            g = Yw @ r
            np.subtract(g0, g, out=g)
        else:
            H = np.array(W)
            g = g0.copy()
        tr = H.trace()
        if self.regularization_scale == "level":
            rho = self.regularization * tr / k
            g -= rho * tau_b
        else:
            # ρ/η = ε tr(W)/k: W + (ρ/η)I = W_ε and W_ε τ_b = S M (b + g) = −g0 exactly, so the
            # centring on τ_b is already in g0 (no τ_b needed)
            rho = self.regularization * (self._trace_W if W is self._W else W.trace()) / k
        H.reshape(-1)[:: k + 1] += rho  # the diagonal (H is C-contiguous: a view)
        s = k / (tr + k * rho)
        H *= s
        g *= s
        return H, g

    def _stack_rows(self, prob, task_rows, weight=None):
        """(Y, r, w) of a list of TaskRows stacked, or of ``prob.stacked_tasks`` itself (every task:
        the problem's ``Y_all``, the weights in its row order), or (None, None, None)."""
        if not task_rows:
            return None, None, None
        if task_rows is prob.stacked_tasks:  # every task, as tasks: the stacked rows
            Y, r, tasks, counts = prob.Y_all, prob.r_all, task_rows, prob.task_dims
        else:
            if len(task_rows) == 1:
                Y, r = task_rows[0].Y, task_rows[0].r
            else:
                Y, r = np.concatenate([rows.Y for rows in task_rows]), np.concatenate([rows.r for rows in task_rows])
            tasks, counts = [rows.task for rows in task_rows], [len(rows.r) for rows in task_rows]
        eta = self.energy_weight
        if weight is None:
            key = (eta, *[(task.weight, m) for task, m in zip(tasks, counts)])
        else:
            key = (eta, *[(weight, m) for m in counts])
        w = self._wcache.get(key)
        if w is None:  # the weights relative to the energy's: the objective is divided by η
            w = np.concatenate([np.full(m, wt / eta) for wt, m in key[1:]])
            w.setflags(write=False)
            if len(self._wcache) > 64:
                self._wcache.clear()
            self._wcache[key] = w
        return Y, r, w

    def _solve_levels(self, prob, C, u, l, status: ControlStatus):
        """τ from one QP per priority level, each keeping what the levels above achieved; None
        (and the status says why) when a level's QP fails. The levels' list stays inline: one call
        (the energy's terms) added on the 1 kHz path."""
        k = self.robot.k
        H0, g0, tau_b = self._energy_terms(prob)
        lim = self.torque_limits
        lb, ub = (None, None) if lim is None else (-lim, lim)
        stacked_tasks = prob.stacked_tasks
        prios = {task.priority for task in stacked_tasks}
        if len(prios) <= 1 and not any(task.hard for task in stacked_tasks):
            # one level of soft tasks (the usual case): the stacked rows, no TaskRows needed
            levels = [(next(iter(prios)) if prios else 0, stacked_tasks)]
        else:
            tasks = prob.tasks
            levels = [(p, [rows for rows in tasks if rows.task.priority == p]) for p in sorted(prios)]
        lock_A = lock_b = None
        tau = None
        causes = []
        nolevel = np.zeros((0, k))
        nob = np.zeros(0)
        for li, (level, here) in enumerate(levels):
            hard = [rows for rows in here if rows.task.hard] if here is not stacked_tasks else []
            soft = [rows for rows in here if not rows.task.hard] if hard else here
            H, g = self._objective(H0, g0, *self._stack_rows(prob, soft), tau_b)
            if hard or lock_A is not None:
                eq = ([lock_A] if lock_A is not None else []) + [rows.Y for rows in hard]
                eqb = ([lock_b] if lock_b is not None else []) + [rows.r for rows in hard]
                A = np.concatenate(eq) if len(eq) > 1 else eq[0]
                b = np.concatenate(eqb) if len(eqb) > 1 else eqb[0]
            else:
                A, b = nolevel, nob
            sol = self._solve_qp((li, False), QPProblem(H, g, A, b, C, u, lb, ub, l), shortcut=True)
            status.iterations += sol.iterations
            status.qp_status = sol.status
            if not sol.ok and hard:
                sol = self._relax_hard(prob, li, level, sol, soft, hard, lock_A, lock_b, (H0, g0, tau_b),
                                       (C, u, l, lb, ub), status, causes)
            if not sol.ok:
                status.ok = False
                status.message = f"QP infeasible or failed at priority level {level} ({sol.status})"
                return None
            tau = sol.x
            if li + 1 < len(levels):  # what this level achieved binds the next ones
                Ys = [rows.Y for rows in here]
                if lock_A is not None:
                    Ys.insert(0, lock_A)
                lock_A = _row_basis(np.concatenate(Ys))
                lock_b = lock_A @ tau
        status.ok = not status.relaxed
        if status.relaxed:
            status.message = "; ".join(causes)
        return tau

    def _energy_terms(self, prob):
        """(H₀, g₀, τ_b): the energy's curvature W and linear term −W τ_b (−S M (b + g) without
        solving for τ_b when the regularization is centred on it), every level's objective / η."""
        H0 = prob.W
        self._W = H0
        self._trace_W = H0.trace()
        if self.regularization_scale == "level" or self.energy != "total":
            tau_b = self.rest_torque(prob)
            g0 = prob.W @ tau_b
            np.negative(g0, out=g0)
        else:  # −S M (b + g) = −W_ε τ_b: the energy's linear term, without solving for τ_b
            tau_b = None
            g0 = -prob.SMnle
        self._tau_b = tau_b
        return H0, g0, tau_b

    def _relax_hard(self, prob, li, level, first, soft, hard, lock_A, lock_b, energy, bounds, status, causes):
        """Re-solve a level whose hard tasks made its QP fail with them as soft tasks of weight
        ``relax_weight`` (the contacts, limits and higher levels win); record why when that succeeds."""
        H0, g0, tau_b = energy
        C, u, l, lb, ub = bounds
        k = self.robot.k
        Ys, rs, ws = self._stack_rows(prob, soft)
        Yh, rh, wh = self._stack_rows(prob, hard, self.relax_weight)
        if Ys is not None:
            Yh, rh, wh = np.concatenate([Ys, Yh]), np.concatenate([rs, rh]), np.concatenate([ws, wh])
        Hr, gr = self._objective(H0, g0, Yh, rh, wh, tau_b)
        A = lock_A if lock_A is not None else np.zeros((0, k))
        b = lock_b if lock_b is not None else np.zeros(0)
        sol = self._solve_qp((li, True), QPProblem(Hr, gr, A, b, C, u, lb, ub, l))
        status.iterations += sol.iterations
        status.qp_status = sol.status
        if sol.ok:
            status.relaxed = True
            names = [rows.task.name for rows in hard]
            cause = (self._diagnose_hard(prob, hard, lock_A, lock_b, C, u, l, lb, ub) if self.diagnose
                     else f"{first.status}")
            causes.append(f"hard task(s) {names} at priority {level} relaxed: {cause}")
        return sol

    # ------------------------------------------------------------ failures
    def _diagnose_hard(self, prob, hard, lock_A, lock_b, C, u, l, lb, ub) -> str:
        """Which constraint set the hard tasks conflict with (re-solves without each)."""
        k = self.robot.k
        Hp, gp = np.eye(k), np.zeros(k)
        A = np.concatenate(([lock_A] if lock_A is not None else []) + [rows.Y for rows in hard])
        b = np.concatenate(([lock_b] if lock_b is not None else []) + [rows.r for rows in hard])
        empty_C, empty_u = np.zeros((0, k)), np.zeros(0)
        Ah = np.concatenate([rows.Y for rows in hard])
        bh = np.concatenate([rows.r for rows in hard])
        if not self._solve_qp(("probe", "alone"), QPProblem(Hp, gp, Ah, bh, empty_C, empty_u)).ok:
            return "they contradict each other (dependent rows asking for different accelerations)"
        if lock_A is not None:
            if not self._solve_qp(("probe", "levels"), QPProblem(Hp, gp, A, b, empty_C, empty_u)).ok:
                return "they conflict with the higher-priority levels"
            A, b = Ah, bh
        if lb is not None and not self._solve_qp(("probe", "limits"), QPProblem(Hp, gp, A, b, empty_C, empty_u, lb, ub)).ok:
            return "they conflict with the torque limits"
        if C.shape[0] and not self._solve_qp(("probe", "contacts"), QPProblem(Hp, gp, A, b, C, u, l=l)).ok:
            return "they conflict with the contact conditions"
        return "they conflict with the contact conditions and torque limits together"

    def _diagnose(self, prob, C, u, l) -> str:
        """Why the task-free problem fails: contacts alone, or contacts with torque limits."""
        k = self.robot.k
        Hp, gp = np.eye(k), np.zeros(k)
        lim = self.torque_limits
        lb, ub = (None, None) if lim is None else (-lim, lim)
        none_A, none_b = np.zeros((0, k)), np.zeros(0)
        if not C.shape[0]:
            return "solver failure (no contact conditions, nothing infeasible)"
        if not self._solve_qp(("probe", "contacts_only"), QPProblem(Hp, gp, none_A, none_b, C, u, l=l)).ok:
            return ("the contact conditions cannot be met by any torque "
                    "(a contact that cannot be realised, e.g. f_min too large or inconsistent bounds)")
        with_limits = QPProblem(Hp, gp, none_A, none_b, C, u, lb, ub, l)
        if lb is not None and not self._solve_qp(("probe", "contacts_limits"), with_limits).ok:
            return "the contact conditions cannot hold within the torque limits"
        return "solver failure (the contact conditions and torque limits are feasible together)"

    def safe_command(self, prob, C=None, u=None, l=None) -> np.ndarray:
        """The documented safe command: the torque of least total acceleration energy with no
        task (gravity and bias compensation in the current contacts, it holds the robot as
        still as it can) subject to the contact conditions and the torque limits when that
        set is feasible; otherwise the unconstrained rest torque τ_b clipped to the limits."""
        k = self.robot.k
        tau_b = self.rest_torque(prob)
        if C is None:
            C, u, l = self._inequalities(prob)
        lim = self.torque_limits
        lb, ub = (None, None) if lim is None else (-lim, lim)
        if self.regularization_scale == "level" or self.energy != "total":
            g0 = -(prob.W @ tau_b)
        else:
            g0 = -prob.SMnle  # = −W_ε τ_b, see _objective
        H, g = self._objective(prob.W, g0, None, None, None, tau_b)
        sol = self._solve_qp(("safe",), QPProblem(H, g, np.zeros((0, k)), np.zeros(0), C, u, lb, ub, l))
        if sol.ok:
            return sol.x
        return tau_b if lim is None else np.clip(tau_b, -lim, lim)

    def _relax_limits(self, prob, C, u, l, status: ControlStatus):
        """Re-solve with each relaxable row's bound (a collision row) lowered to what the safe
        command computed without those rows achieves on it: that torque satisfies every row,
        so the relaxed problem is feasible whenever the one without them is."""
        keep = C.shape[0] - self._n_relaxable
        C0, u0 = C[:keep], u[:keep]
        l0 = None if l is None else l[:keep]
        tau_s = self.safe_command(prob, C0, u0, l0)
        achieved = C[keep:] @ tau_s
        u2 = u.copy()
        u2[keep:] = np.maximum(u[keep:], achieved + 1e-9 * np.maximum(1.0, np.abs(achieved)))
        first_message = status.message
        status.ok, status.message = True, ""
        tau = self._solve_levels(prob, C, u2, l, status)
        if tau is None:
            status.message = first_message
            return None
        lowered = np.flatnonzero(u2[keep:] > u[keep:])
        names = []
        for lim, first, count in self._relaxable:
            mine = [int(i) - first for i in lowered if first <= i < first + count]
            if mine:
                names += lim.row_names(mine)
        status.ok = False
        status.relaxed = True
        msg = f"collision rows relaxed to the safe command's d̈ for {names} ({first_message})"
        status.message = msg if not status.message else status.message + "; " + msg
        return tau

    def _fallback(self, prob, C, u, l, status: ControlStatus) -> np.ndarray:
        status.fallback = True
        status.ok = False
        if self.diagnose:
            status.message += "; cause: " + self._diagnose(prob, C, u, l)
        safe = self.safe_command(prob, C, u, l)
        self._failures += 1
        if self.last_tau is None or self.fallback_blend_steps <= 0 or self.last_tau.shape != safe.shape:
            return safe
        alpha = max(0.0, 1.0 - self._failures / self.fallback_blend_steps)
        return alpha * self.last_tau + (1 - alpha) * safe


def _row_basis(A: np.ndarray, rtol: float = 1e-10) -> np.ndarray:
    """An orthonormal basis (as rows) of the row space of A: locking L τ = L τ* keeps A τ = A τ*
    with independent rows only (a solver may reject dependent equalities)."""
    if A.shape[0] == 0:
        return A
    Q, R, _ = sla.qr(A.T, mode="economic", pivoting=True, check_finite=False)
    d = np.abs(np.diag(R))
    r = int((d > rtol * d[0]).sum()) if d.size and d[0] > 0 else 0
    return np.ascontiguousarray(Q[:, :r].T)


__all__ = ["QPController"]
