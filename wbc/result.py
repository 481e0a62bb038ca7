"""What a controller step returns: the torque, its predicted effects and a status."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


def _lazy_diagnostic(attr: str, doc: str) -> property:
    """A :class:`ControlStatus` diagnostic held in ``attr``, the step's pending values evaluated
    before it is first read or replaced."""

    def get(self):
        if self._pending is not None:
            self._evaluate()
        return getattr(self, attr)

    def set_(self, value):
        if self._pending is not None:
            self._evaluate()
        setattr(self, attr, value)

    return property(get, set_, doc=doc)


@dataclass(eq=False)
class ControlStatus:
    """Outcome of one step.

    ``ok``: the command realises the hard tasks and every contact condition. ``solver``: the
    back-end (``closed_form``, ``proxsuite``, ``osqp``, ...). ``qp_status``: the solver's own
    status text. ``fallback``: True when the command is the documented safe command.
    ``task_residuals``: {task name: ‖J q̈ + J̇q̇ − f*‖ (or ‖G f − t‖)}. ``contact_margins``:
    {contact name: exact margins of Fig. 2 (see Contact.margins)}. ``clipped``: number of
    contact conditions the closed form's reaction-force control (35)–(40) set to their bound.

    The controllers' step ends at τ, q̈ and f_c: ``task_residuals`` and ``contact_margins``
    are evaluated when first read (:func:`fast_report`), from that step's problem and the
    contacts' bounds as they were at the step, so their values do not depend on when they are
    read, and a loop that never reads them (a robot's, the benchmark's) does not pay for them.
    """

    ok: bool = True
    solver: str = ""
    qp_status: str = ""
    message: str = ""
    fallback: bool = False
    relaxed: bool = False
    iterations: int = 0
    clipped: int = 0
    timings_us: dict = field(default_factory=dict)
    _residuals: dict = field(default_factory=dict, repr=False)
    _margins: dict = field(default_factory=dict, repr=False)
    _pending: tuple | None = field(default=None, repr=False, compare=False)

    task_residuals = _lazy_diagnostic("_residuals", "{task name: ‖J q̈ + J̇q̇ − f*‖ (or ‖G f − t‖)} of the step.")
    contact_margins = _lazy_diagnostic("_margins", "{contact name: exact margins of Fig. 2} of the step.")

    def _evaluate(self) -> None:
        """The diagnostics :func:`fast_report` left pending (see there)."""
        tau, prob, blocks = self._pending
        self._pending = None
        margins = self._margins
        for c, blk, consts, bounds in blocks:
            margins[c.name] = contact_margins(c, blk, consts, bounds) if consts is not None else bounds
        res = self._residuals
        tasks = prob.stacked_tasks
        if len(tasks) > 1:  # every task's rows stacked in prob.Y_all (motion tasks first)
            e = prob.Y_all @ tau
            e -= prob.r_all
            e *= e
            for task, v in zip(tasks, np.add.reduceat(e, prob.task_offsets).tolist()):
                res[task.name] = math.sqrt(v)
        elif tasks:  # one task: its rows are all of Y_all
            e = prob.Y_all @ tau - prob.r_all
            res[tasks[0].name] = math.sqrt(float(e @ e))

    def __eq__(self, other):
        """Field by field, the diagnostics evaluated (a pending status equals the evaluated one)."""
        if not isinstance(other, ControlStatus):
            return NotImplemented
        return self._compared() == other._compared()

    def _compared(self) -> tuple:
        return (self.ok, self.solver, self.qp_status, self.message, self.fallback, self.relaxed, self.iterations,
                self.clipped, self.task_residuals, self.contact_margins, self.timings_us)

    def min_contact_margin(self) -> float:
        vals = [v for m in self.contact_margins.values() for k, v in m.items() if k != "friction_use"]
        return min(vals) if vals else float("inf")


@dataclass
class ControlResult:
    """τ^k (k,), the predicted q̈ (n,), the stacked f_c and per-contact blocks, the status."""

    tau: np.ndarray
    qdd: np.ndarray
    f_c: np.ndarray
    forces: dict
    status: ControlStatus


def report(result_tau, prob, contacts, status: ControlStatus) -> ControlResult:
    """Fill q̈, f_c, task residuals and contact margins for a torque on problem ``prob``."""
    qdd = prob.acceleration(result_tau)
    f = prob.forces(result_tau)
    forces = {}
    i = 0
    for c in contacts:
        forces[c.name] = f[i : i + c.dim]
        status.contact_margins[c.name] = c.margins(forces[c.name])
        i += c.dim
    for rows in prob.tasks:
        status.task_residuals[rows.task.name] = float(np.linalg.norm(rows.residual(qdd, f)))
    return ControlResult(result_tau, qdd, f, forces, status)


_PLANE_COMPONENTS = ("Fx", "Fy", "Fz", "Mx", "My", "Mz")


def contact_margins(c, f: np.ndarray, consts, bounds=None) -> dict:
    """``c.margins(f)`` (Contact.margins, exact conditions of Fig. 2) without its per-call
    conversion and shape check, on Python floats: the same formulas in the same order.
    ``consts``: (half length, half width, torsion coefficient) of the contact
    (``Contact.margin_constants``); ``bounds``: its (activation, f_min, μ) as read earlier
    (default: as they are now). ``consts`` may instead be a contact's own float formula,
    called as ``consts(f as a list, activation, f_min, μ)`` (``LineContact``: its end-point
    cones)."""
    if callable(consts):
        a, f_min, mu = (c.activation, c.f_min, c.mu) if bounds is None else bounds
        return consts(f.tolist(), a, f_min, mu)
    hx, hy, mt = consts
    names = c.component_names
    if names == _PLANE_COMPONENTS:
        fx, fy, fz, mx, my, mz = f.tolist()
        comp = None
    else:
        comp = dict(zip(names, f.tolist()))
        fx, fy, fz = comp["Fx"], comp["Fy"], comp["Fz"]
    n = -fz
    ft = math.hypot(fx, fy)
    a, f_min, mu = (c.activation, c.f_min, c.mu) if bounds is None else bounds
    if a != 1.0:
        f_min = min(max(a, 0.0), 1.0) * f_min  # normal_bounds()[0]
    out = {
        "normal": n - f_min,
        "friction": mu * n - ft,
        "friction_use": ft / (mu * n) if n > 0 else math.inf,
    }
    if comp is None:
        out["cop_y"] = n * hy - abs(mx)
        out["cop_x"] = n * hx - abs(my)
        out["torsion"] = mt * n - abs(mz)
        return out
    if "Mx" in comp:
        out["cop_y"] = n * hy - abs(comp["Mx"])
    if "My" in comp:
        out["cop_x"] = n * hx - abs(comp["My"])
    if "Mz" in comp:
        out["torsion"] = mt * n - abs(comp["Mz"])
    return out


def fast_report(tau, prob, contacts, status: ControlStatus, f=None) -> ControlResult:
    """:func:`wbc.result.report` with one product per quantity: q̈ and f_c (``f`` when the solve
    already has it) now; the task residuals as ‖Y τ − r‖ (= ‖J q̈ + J̇q̇ − f*‖ or ‖G f − t‖, one
    product for all the tasks' stacked rows) and the exact contact margins when the status's
    ``task_residuals`` or ``contact_margins`` is first read. Each contact's (activation, f_min,
    μ) is read now (a contact with its own ``margins`` is evaluated now), so the values are
    those of this step whenever they are read."""
    qdd = prob.MS @ tau + prob.cd.qdd0
    if f is None:
        f = prob.F_tau @ tau + prob.f0
    forces = {}
    blocks = []
    # the pending diagnostics read copies: a caller may change the result's arrays in place
    f_kept = f.copy()
    i = 0
    for c, k in zip(contacts, prob.margin_constants, strict=True):
        dim = c.dim
        forces[c.name] = f[i : i + dim]
        blk = f_kept[i : i + dim]
        blocks.append((c, blk, k, (c.activation, c.f_min, c.mu) if k is not None else c.margins(blk)))
        i += dim
    status._pending = (tau.copy(), prob, blocks)
    return ControlResult(tau, qdd, f, forces, status)
