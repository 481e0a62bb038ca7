"""Everything in the torque space Γ^k: the common ground of the closed form and the QP.

Substituting Γ = Sᵀ Γ^k (19) into (9)–(10) makes the acceleration, the contact forces and
every task affine in the k actuated torques τ = Γ^k:

    q̈   = M Sᵀ τ + q̈₀                         (10), M = A⁻¹(I − P_c)
    f_c = J̄_cᵀ Sᵀ τ − μ_c − p_c  = F_τ τ + f₀   (9), (35)
    task i:  J_i q̈ + J̇_i q̇ = f*_i   ⇔   Y_i τ = r_i,   Y_i = J_i M Sᵀ,  r_i = f*_i − J̇_i q̇ − J_i q̈₀
    force task:  G f_c = t   ⇔   G F_τ τ = t − G f₀
    E_a = ½ τᵀ W τ,   W = S M Sᵀ                 (26)–(27)

Y_i τ = r_i is (23) with F of (21) multiplied by Λ⁻¹: (J̄ᵀSᵀ) τ = Λ Y_i τ and
Λ f* + μ + p = Λ r_i, so Λ itself is never needed for the torque (see
:func:`wbc.dynamics.operational_space` for the paper's quantities).
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass, field

import numpy as np

from .dynamics import ContactDynamics, contact_dynamics


@dataclass
class TaskRows:
    """Rows Y τ = r of one task (motion or force), with what is needed to report it."""

    task: object
    Y: np.ndarray
    r: np.ndarray
    J: np.ndarray | None = None  # motion tasks: for the residual J q̈ + J̇q̇ − f*
    drift: np.ndarray | None = None
    f_star: np.ndarray | None = None
    G: np.ndarray | None = None  # force tasks: rows on f_c
    target: np.ndarray | None = None

    def residual(self, qdd: np.ndarray, f: np.ndarray) -> np.ndarray:
        if self.G is not None:
            return self.G @ f - self.target
        return self.J @ qdd + self.drift - self.f_star


@dataclass
class TorqueProblem:
    """The affine maps of one control step (see the module docstring)."""

    cd: ContactDynamics
    MS: np.ndarray  # M Sᵀ (n×k)
    W: np.ndarray  # S M Sᵀ (k×k)
    F_tau: np.ndarray  # J̄_cᵀ Sᵀ (m_c×k)
    f0: np.ndarray  # −μ_c − p_c
    SMnle: np.ndarray  # S M (b + g): the linear term of the total energy (M is symmetric)
    C: np.ndarray | None = None  # contact conditions on f: C f ≤ d
    d: np.ndarray | None = None
    # the motion tasks' rows stacked in task order (their TaskRows.Y / .r are views of these)
    Y_motion: np.ndarray | None = None
    r_motion: np.ndarray | None = None
    # every task's rows stacked, motion tasks first (Y_motion is its top), then force tasks;
    # stacked_tasks: the tasks in that order, task_offsets / task_dims: each one's first row
    # in Y_all and its dimension (number of rows)
    Y_all: np.ndarray | None = None
    r_all: np.ndarray | None = None
    stacked_tasks: list = field(default_factory=list)
    task_offsets: list = field(default_factory=list)
    task_dims: list = field(default_factory=list)
    # per contact, the constants of its exact margins (see _margin_constants)
    margin_constants: list = field(default_factory=list)
    # what tasks / stacked_rows are built from, when first read (see build_problem)
    _terms: TaskTerms | None = None
    _given: list = field(default_factory=list)
    _tasks: list | None = None
    _stacked_rows: list | None = None

    @property
    def tasks(self) -> list[TaskRows]:
        """Every task's :class:`TaskRows`, in the order the tasks were given (built on first read:
        the QP's one-level step reads ``Y_all``, ``r_all`` and ``stacked_tasks`` only)."""
        if self._tasks is None:
            self._build_rows()
        return self._tasks

    @tasks.setter
    def tasks(self, value: list) -> None:
        self._tasks = list(value)

    @property
    def stacked_rows(self) -> list[TaskRows]:
        """The :class:`TaskRows` in the stacking order of ``Y_all`` (motion tasks, then force)."""
        if self._stacked_rows is None:
            self._build_rows()
        return self._stacked_rows

    def _build_rows(self) -> None:
        tt = self._terms
        if tt is None:
            self._tasks, self._stacked_rows = [], []
            return
        Y_all, r_all, fs_m = self.Y_all, self.r_all, tt.fs_m
        rows_m, rows_f = [], []
        for task, J, drift, i, m in zip(tt.mtasks, tt.Js, tt.drifts, tt.task_offsets, tt.task_dims):
            rows_m.append(TaskRows(task, Y_all[i : i + m], r_all[i : i + m], J, drift, fs_m[i : i + m]))
        nmt = len(tt.mtasks)
        for task, (G, target), i, m in zip(tt.ftasks, tt.forces, tt.task_offsets[nmt:], tt.task_dims[nmt:]):
            rows_f.append(TaskRows(task, Y_all[i : i + m], r_all[i : i + m], G=G, target=target))
        self._stacked_rows = rows_m + rows_f
        if tt.ftasks:
            it_m, it_f = iter(rows_m), iter(rows_f)
            self._tasks = [next(it_f) if t.is_force_task else next(it_m) for t in self._given]
        else:
            self._tasks = rows_m

    def acceleration(self, tau):
        return self.MS @ tau + self.cd.qdd0

    def forces(self, tau):
        return self.F_tau @ tau + self.f0


@dataclass
class TaskTerms:
    """Every task's terms at one state, stacked (motion tasks first, then force tasks):
    ``J_m``, ``d_m`` (J̇q̇), ``fs_m`` (f* of (21)) for the motion rows, ``G_f``, ``t_f`` for the
    force rows (None when there are none); per task, motion tasks then force tasks, its first
    row (``task_offsets``) and its dimension (``task_dims``); ``Js``, ``drifts``, ``forces`` the
    per-task blocks."""

    mtasks: list
    ftasks: list
    Js: list
    drifts: list
    forces: list
    J_m: np.ndarray | None
    d_m: np.ndarray | None
    fs_m: np.ndarray | None
    G_f: np.ndarray | None
    t_f: np.ndarray | None
    task_offsets: list
    task_dims: list

    @property
    def n_motion(self) -> int:
        return 0 if self.fs_m is None else len(self.fs_m)


def task_terms(robot, contacts, tasks) -> TaskTerms:
    """Evaluate and stack every task's terms (after ``robot.update``; ``contacts`` in the
    controller's order, for the force tasks' G).

    The motion tasks' f* of (21), ẍ_ref + K_d(ẋ_ref − J q̇) + K_p e, is evaluated once for all
    their rows (one product J q̇) from the ``pd_terms`` (J, J̇q̇, e) of each task whose ``pd_law``
    is True; any other task gives its ``compute`` f*, entering the same expression with zero
    gains."""
    force, mtasks, ftasks = [], [], []
    Js, drifts = [], []
    kps, kds, errs, vrefs, arefs = [], [], [], [], []  # the PD law's terms, per task (see below)
    for task in tasks:
        if task.is_force_task:
            force.append(task.rows(robot, contacts))
            ftasks.append(task)
            continue
        mtasks.append(task)
        if task.pd_law:
            J, drift, e = task.pd_terms(robot)
            kps.append(task.kp), kds.append(task.kd), errs.append(e), vrefs.append(task.vel_ref), arefs.append(task.acc_ref)
        else:  # a task with its own f*: the law below with K = 0, ẍ_ref = f*
            J, drift, f_star = task.compute(robot)
            zero = np.zeros(len(f_star))
            kps.append(zero), kds.append(zero), errs.append(zero), vrefs.append(zero), arefs.append(f_star)
        Js.append(J)
        drifts.append(drift)
    J_m = d_m = fs_m = G_f = t_f = None
    if mtasks:
        if len(mtasks) == 1:
            J_m, d_m = Js[0], drifts[0]
            kp, kd, e, vref, fs_m = kps[0], kds[0], errs[0], vrefs[0], arefs[0].copy()
        else:
            cat = np.concatenate
            J_m, d_m = cat(Js), cat(drifts)
            # the five per-row vectors in one concatenation (NumPy's per-call cost dominates
            # at this size), then views of it: f* is built in place in the last, a new array
            n = len(d_m)
            terms = cat(kps + kds + errs + vrefs + arefs)
            kp, kd, e, vref = terms[:n], terms[n : 2 * n], terms[2 * n : 3 * n], terms[3 * n : 4 * n]
            fs_m = terms[4 * n :]
        # f* = ẍ_ref + K_d (ẋ_ref − J q̇) + K_p e, eq. (21), for every motion task's rows at once
        # (the same operations in the same order as MotionTask.desired_acceleration)
        xd = J_m @ robot.v
        np.subtract(vref, xd, out=xd)
        xd *= kd
        fs_m += xd
        e = kp * e
        fs_m += e
    if force:
        if len(force) == 1:
            G_f, t_f = force[0]
        else:
            G_f = np.concatenate([f[0] for f in force])
            t_f = np.concatenate([f[1] for f in force])
    counts = [len(a) for a in arefs] + [len(f[1]) for f in force]
    offsets, i = [], 0
    for m in counts:
        offsets.append(i)
        i += m
    return TaskTerms(mtasks, ftasks, Js, drifts, force, J_m, d_m, fs_m, G_f, t_f, offsets, counts)


def build_problem(robot, contacts, tasks) -> TorqueProblem:
    """Assemble the torque-space maps at the robot's current state (after ``update``).

    Every task's rows are views of two stacked arrays, each built by one product: the motion
    tasks' (J stacked, Y = J M Sᵀ, r = f* − (J̇q̇ + J q̈₀); a joint-space task's J is rows of the
    identity, so its Y rows are M Sᵀ's exactly) and, below them, the force tasks' (G stacked,
    Y = G F_τ, r = t − G f₀). ``prob.Y_all``/``r_all`` hold both, motion rows first, with each
    task's first row in ``prob.task_offsets`` (in ``prob.stacked_rows``: motion tasks, then force
    tasks, each in the given order; ``prob.stacked_tasks`` the tasks in that order). The
    :class:`TaskRows` objects (``prob.tasks``, ``prob.stacked_rows``) are built when first read.
    The tasks' terms come from :func:`task_terms`."""
    contacts = tuple(contacts)
    # the tasks' Pinocchio queries first, while computeAllTerms' results are fresh in the caches
    tt = task_terms(robot, contacts, tasks)
    cd = contact_dynamics(robot, contacts)
    act = getattr(robot, "actuated_index", robot.actuated_dofs)  # a slice when contiguous: views
    MS = cd.M[:, act]
    W = MS[act]
    F_tau = cd.Jcbar_T[:, act]
    f0 = -cd.f_bias
    prob = TorqueProblem(cd, MS, W, F_tau, f0, cd.Mnle[act])
    n_m = tt.n_motion
    n = n_m + (0 if tt.t_f is None else len(tt.t_f))
    Y_all = np.empty((n, MS.shape[1]))
    r_all = np.empty(n)
    if tt.J_m is not None:
        np.matmul(tt.J_m, MS, out=Y_all[:n_m])
        d_m = tt.d_m + tt.J_m @ cd.qdd0
        np.subtract(tt.fs_m, d_m, out=r_all[:n_m])
        prob.Y_motion, prob.r_motion = Y_all[:n_m], r_all[:n_m]
    if tt.G_f is not None:
        np.matmul(tt.G_f, F_tau, out=Y_all[n_m:])
        np.subtract(tt.t_f, tt.G_f @ f0, out=r_all[n_m:])
    prob.Y_all, prob.r_all = Y_all, r_all
    prob.stacked_tasks = tt.mtasks + tt.ftasks if tt.ftasks else tt.mtasks
    prob.task_offsets, prob.task_dims = tt.task_offsets, tt.task_dims
    # prob.tasks / stacked_rows: built when first read (from a copy of the given order, which only
    # matters with force tasks: a caller may change its list meanwhile)
    prob._terms, prob._given = tt, (list(tasks) if tt.ftasks else [])
    if contacts:
        prob.C, prob.d = contact_inequalities(cd.contacts, prob.margin_constants)
    return prob


_BLOCKS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()  # contact -> [snapshot, C_i, d_i(1), serial, margin consts]
_STACKS: dict = {}  # tuple of block serials -> (C, d(1), row splits)
_SERIAL = [0]


def _contact_block(c):
    """(C_i, d_i at activation 1, serial) of one contact, rebuilt when any attribute but
    ``activation`` changed since the last call (a dict comparison: far cheaper than the rebuild)."""
    attrs = vars(c)
    entry = _BLOCKS.get(c)
    if entry is not None:
        snap = entry[0]
        if attrs == snap:
            return entry
        a = attrs.get("activation")
        if a != snap.get("activation"):  # a ramp: compare the rest
            probe = dict(attrs)
            probe["activation"] = snap.get("activation")
            if probe == snap:
                snap["activation"] = a
                return entry
    saved = c.activation
    try:
        c.activation = 1.0
        Ci, di = c.inequalities()
    finally:
        c.activation = saved
    Ci = np.array(Ci, dtype=float)
    Ci.setflags(write=False)
    _SERIAL[0] += 1
    entry = [dict(attrs), Ci, np.array(di, dtype=float), _SERIAL[0], _margin_constants(c)]
    _BLOCKS[c] = entry
    return entry


def _margin_constants(c):
    """(half length, half width, torsion coefficient) for :func:`wbc.result.contact_margins`,
    or None when the contact's margins are not the generic unilateral ones (the contact's own
    ``margin_constants``, when it has one)."""
    get = getattr(c, "margin_constants", None)
    return get() if get is not None else None


def stack_inequalities(contacts) -> tuple[np.ndarray, np.ndarray]:
    """Block-diagonal ``C f ≤ d`` for stacked contact forces, in the order of ``contacts``
    (each contact's ``inequalities()`` on its own block of f_c)."""
    blocks = [c.inequalities() for c in contacts]
    nrows = sum(b[0].shape[0] for b in blocks)
    ncols = sum(c.dim for c in contacts)
    C = np.zeros((nrows, ncols))
    d = np.zeros(nrows)
    r = col = 0
    for (Ci, di), c in zip(blocks, contacts):
        C[r : r + Ci.shape[0], col : col + c.dim] = Ci
        d[r : r + Ci.shape[0]] = di
        r += Ci.shape[0]
        col += c.dim
    return C, d


def contact_inequalities(contacts, margin_constants: list | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``stack_inequalities(contacts)``, cached: C depends only on the contacts' parameters, and
    ``d`` is linear in each contact's clamped ``activation`` (it scales f_min, f_max and the grip
    bounds, every other bound is 0), so ``d = a_i d_i(1)`` per block is all a step recomputes.
    A contact's block is rebuilt when any of its attributes but ``activation`` changed.
    ``margin_constants``: a list to which each contact's :func:`_margin_constants` is appended."""
    try:
        blocks = [_contact_block(c) for c in contacts]
    except (TypeError, ValueError):  # not weak-referenceable, or an array attribute: no caching
        if margin_constants is not None:
            margin_constants.extend(_margin_constants(c) for c in contacts)
        return stack_inequalities(contacts)
    if margin_constants is not None:
        margin_constants.extend(b[4] for b in blocks)
    key = tuple(b[3] for b in blocks)
    entry = _STACKS.get(key)
    if entry is None:
        nrows = sum(b[1].shape[0] for b in blocks)
        ncols = sum(c.dim for c in contacts)
        C = np.zeros((nrows, ncols))
        d1 = np.zeros(nrows)
        split = [0]
        r = col = 0
        for b, c in zip(blocks, contacts):
            C[r : r + b[1].shape[0], col : col + c.dim] = b[1]
            d1[r : r + b[1].shape[0]] = b[2]
            r += b[1].shape[0]
            col += c.dim
            split.append(r)
        C.setflags(write=False)
        if len(_STACKS) > 256:
            _STACKS.clear()
        entry = _STACKS[key] = (C, d1, split)
    C, d1, split = entry
    d = d1.copy()
    for k, c in enumerate(contacts):
        a = c.activation
        if a != 1.0:
            a = min(max(float(a), 0.0), 1.0)
            i0, i1 = split[k], split[k + 1]
            # a = 0 closes every bound (also an f_max = inf one, where a · inf would be NaN)
            d[i0:i1] = d1[i0:i1] * a if a > 0.0 else 0.0
    return C, d
