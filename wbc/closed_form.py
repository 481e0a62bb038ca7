"""The paper's closed-form controller, §III, eq. (21)–(40), in the torque space of
:mod:`wbc.formulation` (Y τ = r is (23) times Λ⁻¹).

1. Task torque (29)–(30): (J^k)ᵀ = W_ε⁻¹ Xᵀ (X W_ε⁻¹ Xᵀ)⁻¹, the least ½ τᵀ W_ε τ with X τ = F,
   W_ε = W + ε (tr W / k) I (W is singular when the contacts over-constrain the virtual
   joints; the same ε as the QP's). Force tasks are stacked with the motion rows.
2. Null-space posture (32)–(34): Γ = (J^k)ᵀF + (N^k)ᵀΓ₀, Γ₀ the torque of least total
   acceleration energy (``energy="torque"``: the paper's Γ₀ = 0) plus the lower-priority tasks'
   damped least squares.
3. Reaction-force control (35)–(40): the contact conditions f_c violates are set to their
   bounds by the torque of least W_ε-energy that leaves the task unchanged (X Γ_contact = 0);
   when both cannot hold the contacts win and the residual is reported.

The derivations and the cost of a step: docs/controllers.md.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg.blas import dsyrk as _dsyrk
from scipy.linalg.lapack import dposv as _dposv
from scipy.linalg.lapack import dpotrf as _dpotrf
from scipy.linalg.lapack import dpotrs as _dpotrs

from .controller import Controller
from .exceptions import ActuatorDeficiencyError, SingularTaskError, WbcError
from .result import ControlStatus

#: Default ε of W_ε (relative to the mean diagonal of W).
DEFAULT_REGULARIZATION = 1e-6

#: A task row with ‖Y_i‖² ≤ UNACTUATED_TOL (J M Jᵀ)_ii tr W is not moved by the actuators.
UNACTUATED_TOL = 1e-14


def regularized_energy(W: np.ndarray, eps: float) -> np.ndarray:
    """W_ε = W + ε (tr W / k) I, the objective's Hessian shared with the QP."""
    k = W.shape[0]
    return W + (eps * np.trace(W) / k) * np.eye(k)


# Cholesky factorisations by LAPACK directly (as in :mod:`wbc.dynamics`): scipy's
# cho_factor / cho_solve wrap each call in checks and copies that cost several times the
# factorisation or solve of matrices this small, and dposv factors and solves in one call. A
# factor is the upper-triangular U of a = UᵀU of the *logical* matrix (its upper triangle is
# read, as by cho_factor's default), kept as cho_factor's (c, lower) pair (``sla.cho_solve``
# accepts it).
def _not_positive_definite(info: int):
    """cho_factor's error for a LAPACK ``info`` > 0."""
    if info < 0:  # pragma: no cover - shapes are checked by the callers
        return ValueError(f"illegal value in {-info}-th argument of internal potrf")
    return np.linalg.LinAlgError(f"{info}-th leading minor of the array is not positive definite")


def _cholesky(a: np.ndarray, overwrite: bool = False):
    """(U, False) with a = UᵀU; ``LinAlgError`` (cho_factor's) when a is not positive definite."""
    c, info = _dpotrf(a, lower=0, clean=0, overwrite_a=int(overwrite))
    if info:
        raise _not_positive_definite(info)
    return c, False


def _cho_solve(chol, b: np.ndarray) -> np.ndarray:
    """a⁻¹ b for ``chol`` = (U, lower) of :func:`_cholesky` (or of ``sla.cho_factor``)."""
    return _dpotrs(chol[0], b, lower=int(chol[1]))[0]


def _posv(a: np.ndarray, b: np.ndarray, overwrite_a: bool = False, overwrite_b: bool = False):
    """((U, False), a⁻¹ b): :func:`_cholesky` and :func:`_cho_solve` in one LAPACK call."""
    c, x, info = _dposv(a, b, lower=0, overwrite_a=int(overwrite_a), overwrite_b=int(overwrite_b))
    if info:
        raise _not_positive_definite(info)
    return (c, False), x


def _check_pivots(chol):
    """``LinAlgError`` when the relative Cholesky pivots of B W_ε⁻¹ Bᵀ show dependent rows:
    min d² < 1e-10 max d² over the factor's diagonal d (d > 0, so min d² = (min d)²). On
    Python floats (m values); a NaN never raises, as with NumPy's NaN-propagating min/max."""
    d = chol[0].diagonal().tolist()
    lo, hi = min(d), max(d)
    if lo * lo < 1e-10 * (hi * hi) and not math.isnan(sum(d)):  # sum(d) is NaN iff a pivot is (d ≥ 0)
        raise np.linalg.LinAlgError("dependent rows")


def min_energy_solution(Wchol, B: np.ndarray, rhs: np.ndarray):
    """argmin ½ τᵀ W_ε τ s.t. B τ = rhs, i.e. W_ε⁻¹ Bᵀ (B W_ε⁻¹ Bᵀ)⁻¹ rhs.

    ``Wchol`` is a Cholesky factor of W_ε as (c, lower) (:func:`_cholesky` or
    ``sla.cho_factor``). Returns (τ, WiBt, chol_of_BWiBt) or raises ``LinAlgError`` when B
    has dependent rows."""
    WiBt = _cho_solve(Wchol, B.T)
    chol, x = _posv(B @ WiBt, rhs, overwrite_a=True)
    _check_pivots(chol)
    return WiBt @ x, WiBt, chol


def _bound_scale(d: np.ndarray) -> float:
    """Scale of the contact bounds for tolerances; an f_max = inf bound must not swamp it."""
    finite = np.abs(d[np.isfinite(d)])
    return max(1.0, finite.max()) if finite.size else 1.0




class ClosedFormController(Controller):
    """Γ^k of eq. (21)–(40): task torque, null-space posture, reaction-force control.

    Parameters
    ----------
    robot, contacts, tasks : as for every controller. Tasks at the smallest ``priority`` form
        the operational-space task x of §III-A (stacked); all other tasks form the posture
        Γ₀ of (34). Force tasks may be at either level. The closed form has these two levels,
        the paper's task and posture: tasks at priorities 1, 2, … are one damped least-squares
        problem, weighed by their rows, not ordered among themselves (a level-2 task can
        disturb a level-1 one). Strict priorities below the top are the QP's cascade
        (:class:`~wbc.qp.QPController`).
    regularization : ε of W_ε (see the module docstring).
    clip : apply reaction-force control (35)–(40).
    posture_damping : δ of the lower-priority tasks' damped least squares, (Y₀ᵀY₀ + λ W_ε) Γ₀ =
        Y₀ᵀ(r₀ − Y₀τ) with λ = δ ‖Y₀‖²_F / (rows of Y₀) (default 1e-4: a larger δ lets the arms
        of the standing robot drift onto their joint limits after a push, docs/controllers.md;
        ``tests/test_stand.py`` checks both).
    limits : not supported (limits are inequality rows, which the closed form cannot enforce:
        use :class:`~wbc.qp.QPController`); anything but an empty list raises :class:`~wbc.WbcError`.
    """

    solver_name = "closed_form"

    def __init__(self, robot, contacts=(), tasks=(), *, regularization: float = DEFAULT_REGULARIZATION,
                 clip: bool = True, max_clip_iterations: int = 12, posture_damping: float = 1e-4,
                 energy: str = "total", limits=()):
        if limits:
            raise WbcError("limits (joint, velocity, collision) are inequality rows, which the closed form cannot "
                           "enforce: use QPController(..., limits=[...])")
        super().__init__(robot, contacts, tasks)
        if energy not in ("total", "torque"):
            raise WbcError(f"energy must be 'total' or 'torque', got {energy!r}")
        self.energy = energy
        self.regularization = float(regularization)
        self.clip = bool(clip)
        self.max_clip_iterations = int(max_clip_iterations)
        self.posture_damping = float(posture_damping)
        self._f = None  # (τ, f_c(τ)) of the last solve when it has them: the report reuses f_c

    def _solve_step(self, prob, status: ControlStatus):
        self._f = None
        tau = self._solve(prob, status)
        f = self._f
        return tau, (f[1] if f is not None and f[0] is tau else None)

    # ------------------------------------------------------------------------
    @staticmethod
    def _levels(prob):
        """(top, low, (B, r), (Y0, r0)): the tasks at the smallest priority and the others,
        with their rows stacked; views of the problem's stacked motion rows when every task
        is a motion task and the top level comes first (the usual case), else copies."""
        tasks = prob.tasks
        if not tasks:
            return [], [], (None, None), (None, None)
        prios = []
        motion = prob.Y_motion is not None
        for rows in tasks:
            prios.append(rows.task.priority)
            if rows.G is not None:
                motion = False
        p0 = min(prios)
        ntop = prios.count(p0)
        if max(prios[:ntop]) == p0:  # the top level comes first
            top, low = tasks[:ntop], tasks[ntop:]
            if motion:  # the rows of every task, in order, are prob.Y_motion's
                m = 0
                for rows in top:
                    m += len(rows.r)
                Ym, rm = prob.Y_motion, prob.r_motion
                return top, low, (Ym[:m], rm[:m]), (Ym[m:], rm[m:])
        else:
            top = [rows for rows, p in zip(tasks, prios) if p == p0]
            low = [rows for rows, p in zip(tasks, prios) if p != p0]

        def stack(group):
            if not group:
                return None, None
            if len(group) == 1:
                return group[0].Y, group[0].r
            return np.vstack([rows.Y for rows in group]), np.concatenate([rows.r for rows in group])

        return top, low, stack(top), stack(low)

    @staticmethod
    def _check_actuated(prob, top, B, trW):
        """Raise ``SingularTaskError`` for a motion row no actuated torque can move (the CoM in
        flight, §V-C; a frame held by a contact): ‖Y_i‖² ≤ UNACTUATED_TOL (J M Jᵀ)_ii tr W, a
        ratio of ~1e-30 for such a row. Without this check the relative pivot test of
        :func:`min_energy_solution` passes when *all* rows are uncontrollable and the torque is
        garbage (~1e17 N·m).

        Cheap screen first: M is positive semi-definite, so (J M Jᵀ)_ii ≤ λ_max(M) ‖J_i‖² ≤
        tr M ‖J‖_F²; when every ‖Y_i‖² clears that bound (by ~4 orders of magnitude on Talos)
        no row can be dead and J M (an m×n×n product per task) is not needed."""
        jmax = -1.0
        for rows in top:
            J = rows.J
            if J is not None:
                jj = float(np.vdot(J, J))
                if jj > jmax or math.isnan(jj):  # a NaN stays (the screen then fails: the exact test)
                    jmax = jj
        if jmax < 0.0:  # no motion row
            return
        # factor 2: slack for the rounding of tr M (tiny negative eigenvalues of M)
        if np.square(B).sum(axis=1).min() > UNACTUATED_TOL * 2.0 * float(prob.cd.M.trace()) * trW * jmax:
            return
        reach = np.einsum("ij,ij->i", B, B)
        i = 0
        for rows in top:  # the exact test (the screen failed, or NaN)
            m = len(rows.r)
            if rows.J is not None:
                mobility = np.einsum("ij,ij->i", rows.J @ prob.cd.M, rows.J)
                dead = reach[i : i + m] <= UNACTUATED_TOL * mobility * trW
                if dead.any():
                    raise SingularTaskError(
                        f"task {rows.task.name!r} rows {np.flatnonzero(dead).tolist()} cannot be accelerated by the actuated "
                        "joints in the current contact state (e.g. the CoM without contacts, or a frame held by a contact)"
                    )
            i += m

    def _solve(self, prob, status: ControlStatus) -> np.ndarray:
        """τ of the top level (29)-(30), the posture in its null space (34), then reaction-force
        control (35)-(40). The factorization and the posture stay inline: two calls on the 1 kHz path."""
        k = self.robot.k
        # W_ε = W + ε (tr W / k) I (as regularized_energy), in LAPACK's order (no copy in dposv)
        Wr = np.array(prob.W, order="F")
        diag = Wr.ravel(order="K")[:: k + 1]  # a view of the diagonal
        trW = float(diag.sum())
        diag += self.regularization * trW / k
        top, low, (B, r), (Y0, r0) = self._levels(prob)
        m = 0 if B is None else B.shape[0]

        # Γ₀ of (34) without posture: the torque of least total acceleration energy
        # ½ q̈ᵀAq̈ (bias included), τ_b = W_ε⁻¹ S M (b + g); zero for the paper's literal (26).
        # One LAPACK call factors W_ε and solves for W_ε⁻¹ [Bᵀ, S M (b + g)].
        total = self.energy == "total"
        if m and total:
            rhs = np.empty((m + 1, k))
            rhs[:m] = B
            s = rhs[m]
            s[:] = prob.SMnle
        else:
            s = prob.SMnle.copy() if total else None  # LAPACK may overwrite it
            rhs = B if m else (None if s is None else s[None, :])
        if rhs is None:
            Wchol = _cholesky(Wr)
        else:  # rhs.T: k × (m + 1), Fortran-ordered (no copy); overwritten unless it is B's memory
            Wchol, X = _posv(Wr, rhs.T, overwrite_b=rhs is not B)
        if m > k:
            raise ActuatorDeficiencyError(f"the task stack has m = {m} rows but only k = {k} actuated joints (m > k, §III-A)")
        if top:
            self._check_actuated(prob, top, B, trW)
        tau_b = np.zeros(k) if s is None else X[:, m]
        if m:  # 1. the task torque (29)-(30)
            tau, WiBt, chol = self._task_torque(top, B, r, X, m, tau_b, s is not None)
        else:
            B = np.zeros((0, k))
            tau = tau_b
            WiBt = chol = None

        # 2. null-space posture (34): the energy-weighted damped least squares
        # (Y₀ᵀY₀ + λ W_ε) Γ₀ = Y₀ᵀ(r₀ − Y₀ τ), positive definite (W_ε is): Cholesky
        if low:
            lam = self.posture_damping * float(np.vdot(Y0, Y0)) / max(Y0.shape[0], 1)  # tr(Y₀Y₀ᵀ) = ‖Y₀‖²_F
            # upper triangle of Y₀ᵀY₀ + λ W_ε by one BLAS call (Y₀ᵀ is Fortran-ordered: no copy)
            H = _dsyrk(1.0, Y0.T, beta=lam, c=Wr, trans=0, lower=0)
            rhs = Y0.T @ (r0 - Y0 @ tau)
            try:
                gamma0 = _posv(H, rhs, overwrite_a=True, overwrite_b=True)[1]
            except np.linalg.LinAlgError:  # not reached for finite data (λ W_ε ≻ 0)
                gamma0 = np.linalg.solve(Y0.T @ Y0 + lam * Wr, rhs)
            if WiBt is not None:
                gamma0 -= WiBt @ _cho_solve(chol, B @ gamma0)
            tau = tau + gamma0

        if prob.C is not None:  # 3. reaction-force control (35)-(40)
            return self._reaction_forces(prob, Wchol, B, tau, status)
        return tau

    @staticmethod
    def _task_torque(top, B, r, X, m: int, tau_b, has_bias: bool):
        """(τ, W_ε⁻¹Bᵀ, chol(B W_ε⁻¹ Bᵀ)): the task torque (29)-(30) whose projector is (32),
        τ = τ_b + W_ε⁻¹Bᵀ (B W_ε⁻¹ Bᵀ)⁻¹ (r − B τ_b)."""
        WiBt = X[:, :m]
        try:
            if not has_bias:
                G, rhs_task = B @ WiBt, r
            else:
                GB = B @ X  # [B W_ε⁻¹ Bᵀ, B τ_b]
                G, rhs_task = GB[:, :m], r - GB[:, m]
            chol, x = _posv(G, rhs_task)
            _check_pivots(chol)
        except np.linalg.LinAlgError:
            names = ", ".join(rows.task.name for rows in top)
            raise SingularTaskError(
                f"task stack [{names}] is singular: J̄ᵀSᵀ has rank {np.linalg.matrix_rank(B)} < {m} rows "
                "(dependent tasks, a singular posture, or a task the contacts prevent)"
            ) from None
        tau = WiBt @ x
        tau += tau_b
        return tau, WiBt, chol

    def _reaction_forces(self, prob, Wchol, B, tau, status: ControlStatus) -> np.ndarray:
        """Reaction-force control (35)-(40): f_task (35), then τ clipped until C f ≤ d (or, with
        clip=False, τ as it is and the status saying whether the conditions hold)."""
        f_task = prob.F_tau @ tau + prob.f0  # (35)
        slack = prob.d - prob.C @ f_task
        if self.clip:
            # nothing violated (tol = 1e-9 · scale ≥ 1e-9): τ as it is, one product done
            if not slack.size or slack.min() >= -1e-9:
                status.clipped = 0
                status.ok = not status.relaxed
                self._f = (tau, f_task)
                return tau
            return self._clip(prob, Wchol, B, tau, slack, status)
        self._f = (tau, f_task)
        if not (slack.size == 0 or slack.min() >= -1e-6 or (slack >= -1e-6 * _bound_scale(prob.d)).all()):
            # clip=False: still report whether the conditions hold
            status.ok = False
            status.message = "contact conditions violated (reaction-force control off: clip=False)"
        return tau

    def _clip(self, prob, Wchol, B, tau_task, slack_task, status: ControlStatus) -> np.ndarray:
        """(36)–(40) from the task torque and its slack d − C f_task (35)."""
        CF = prob.C @ prob.F_tau
        d0 = prob.d - prob.C @ prob.f0  # slack of C f ≤ d at τ: d0 − CF τ (f = F_τ τ + f₀)
        active = np.zeros(len(prob.d), dtype=bool)
        tau = tau_task
        scale = _bound_scale(prob.d)
        tol = 1e-9 * scale
        for it in range(self.max_clip_iterations):
            viol = (d0 - CF @ tau) < -tol
            if not viol.any():
                break
            active |= viol
            rows = CF[active]
            target = slack_task[active]  # (38): C_sel Δf = d_sel − C_sel f_task
            delta = None
            if B.shape[0]:
                try:
                    delta = min_energy_solution(Wchol, np.vstack([B, rows]), np.concatenate([np.zeros(B.shape[0]), target]))[0]
                except np.linalg.LinAlgError:
                    delta = None
            if delta is None:  # the contacts win over the task
                status.relaxed = True
                WiRt = _cho_solve(Wchol, rows.T)
                delta = WiRt @ np.linalg.lstsq(rows @ WiRt, target, rcond=1e-10)[0]
            tau = tau_task + delta
            status.iterations = it + 1
        status.clipped = int(active.sum())
        final = d0 - CF @ tau
        met = bool((final >= -1e-6 * scale).all())
        status.ok = met and not status.relaxed
        if not status.ok:
            status.message = ("contact conditions could not all be met by reaction-force control" if not met
                              else "task disturbed to keep the contacts")
        return tau
