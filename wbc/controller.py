"""The controllers' common part: a robot, an ordered set of contacts, a list of tasks, and the
control step as a template (:meth:`Controller.compute`) around each controller's own solve.
docs/controllers.md."""

from __future__ import annotations

import time

from .exceptions import WbcError
from .formulation import build_problem
from .result import ControlStatus, fast_report


def contacts_named_by(task) -> tuple:
    """A force task's ``contact``, ``left`` and ``right`` attributes: the contacts its rows act on
    unless it says otherwise (``ForceTask.contacts_needed``)."""
    return tuple(getattr(task, a) for a in ("contact", "left", "right") if hasattr(task, a))


class Controller:
    """Base of :class:`ClosedFormController` and :class:`QPController`.

    ``contacts`` and ``tasks`` are plain lists that may be changed between steps
    (``add_contact``, ``remove_contact``, ``add_task``, ``remove_task``). A controller
    implements :meth:`_solve_step`; :meth:`compute` does the rest of the step. After it,
    ``last_result`` is the step's :class:`~wbc.result.ControlResult`."""

    solver_name = "controller"

    def __init__(self, robot, contacts=(), tasks=()):
        self.robot = robot
        self.last_result = None
        self.contacts = []
        self.tasks = []
        for c in contacts:
            self.add_contact(c)
        for t in tasks:
            self.add_task(t)

    # -------------------------------------------------------------- composition
    def add_contact(self, contact):
        if any(c.name == contact.name for c in self.contacts):
            raise WbcError(f"a contact named {contact.name!r} is already active")
        self.contacts.append(contact.bind(self.robot))
        return contact

    def remove_contact(self, name_or_contact):
        c = self.contact(name_or_contact)
        self.contacts.remove(c)
        return c

    def contact(self, name_or_contact):
        for c in self.contacts:
            if c is name_or_contact or c.name == name_or_contact or c.frame == name_or_contact:
                return c
        raise WbcError(f"no active contact {getattr(name_or_contact, 'name', name_or_contact)!r}; "
                       f"active: {[c.name for c in self.contacts]}")

    def add_task(self, task):
        if any(t.name == task.name for t in self.tasks):
            raise WbcError(f"a task named {task.name!r} is already in the controller")
        self.tasks.append(task.bind(self.robot))
        return task

    def remove_task(self, name_or_task):
        t = self.task(name_or_task)
        self.tasks.remove(t)
        return t

    def task(self, name_or_task):
        for t in self.tasks:
            if t is name_or_task or t.name == name_or_task:
                return t
        raise WbcError(f"no task {getattr(name_or_task, 'name', name_or_task)!r}; tasks: {[t.name for t in self.tasks]}")

    def _active_tasks(self):
        """Tasks whose contacts are all active (a force task on a removed contact drops)."""
        names = None
        out = []
        for t in self.tasks:
            if t.is_force_task:
                if names is None:
                    names = {c.name for c in self.contacts}
                get = getattr(t, "contacts_needed", None)  # None: a force task not derived from ForceTask
                needed = get() if get is not None else contacts_named_by(t)
                if not all(c.name in names for c in needed):
                    continue
            out.append(t)
        return out

    # ------------------------------------------------------------------- step
    def _prepare(self, q, v):
        """Validate the state, update the model once and assemble the torque-space maps.

        Timings (µs): ``model_update`` and ``matrices``. When the robot was already updated at
        this state before the call (a behaviour that reads the model first), ``model_update``
        includes the time that update took (``model_update_before``, also added to the step's
        ``total``): a control step's cost includes its model update, whoever asked for it first,
        so that steps timed inside a behaviour compare with the benchmark's."""
        t0 = time.perf_counter()
        robot = self.robot
        count = robot.update_count
        robot.update(q, v)  # validates q and v (size, finite, unit quaternion)
        t1 = time.perf_counter()
        before = robot.update_us if robot.update_count == count else 0.0
        prob = build_problem(robot, self.contacts, self._active_tasks())
        t2 = time.perf_counter()
        return prob, {"model_update": (t1 - t0) * 1e6 + before, "model_update_before": before, "matrices": (t2 - t1) * 1e6}

    def compute(self, q, v):
        """One control step at (q, v): the torque τ^k and its predicted q̈, f_c and status.

        The template of every controller: check the state and update the model, assemble the
        torque-space maps (:meth:`_prepare`), the controller's own :meth:`_solve_step`, the
        report (:func:`~wbc.result.fast_report`), the timings (µs, ``status.timings_us``:
        ``model_update``, ``matrices``, ``solve``, ``report``, ``total`` and the controller's
        own parts of ``solve``) and ``last_result``."""
        t0 = time.perf_counter()
        prob, timings = self._prepare(q, v)
        t1 = time.perf_counter()
        status = ControlStatus(solver=self.solver_name)
        tau, f = self._solve_step(prob, status)
        t2 = time.perf_counter()
        res = fast_report(tau, prob, prob.cd.contacts, status, f)
        t3 = time.perf_counter()
        timings["solve"] = (t2 - t1) * 1e6
        self._solve_parts(timings)
        timings["report"] = (t3 - t2) * 1e6
        timings["total"] = (t3 - t0) * 1e6 + timings["model_update_before"]
        status.timings_us = timings
        self.last_result = res
        return res

    def step(self, q, v):
        """Alias of :meth:`compute`."""
        return self.compute(q, v)

    def _solve_step(self, prob, status):  # pragma: no cover - abstract
        """(τ, f_c or None) of one step on the torque-space problem ``prob``, the outcome in
        ``status`` (``f_c`` when the solve already computed f_c(τ), else None)."""
        raise NotImplementedError

    def _solve_parts(self, timings: dict) -> None:
        """Add the controller's own parts of ``timings["solve"]`` (none by default)."""
