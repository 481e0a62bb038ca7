"""Contact transitions (§IV): force limits ramped on make and break, on the clock or on events.

A contact's ``activation`` a scales its normal-force bounds (and with them the friction, CoP and
torsion bounds); :class:`ContactSchedule` ramps it out from the load the contact carries and in
to a given load, several contacts at once (docs/controllers.md, "Contact transitions"). With
``mode="activation"`` it ramps the activation alone (1 → 0 out, 0 → 1 in, never below
``min_activation``) against the contact's own f_max, the removal at the ramp's end. A ramp
starts at a given time, or (``start=None``) at the first update after it is asked for (a ramp-in
on a touch-down the plant has just reported), or is given by its end (``end=``: a ramp-out that
must be over at a phase's end or at a take-off).

Use::

    sched = ContactSchedule()
    sched.ramp_out(right_foot, start=1.0, duration=0.3)
    for t, q, v in loop:
        sched.update(controller, t)        # before compute
        res = controller.compute(q, v)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .exceptions import WbcError

#: The ramp profiles p(x), x ∈ [0, 1] the ramp's progress, p(0) = 0, p(1) = 1; the activation is
#: a_start + (a_end − a_start) p(x). ``"smoothstep"`` 3x² − 2x³ and ``"cosine"`` (1 − cos πx)/2:
#: p'(0) = p'(1) = 0, no kink in the bounds at either end; ``"min_jerk"`` 10x³ − 15x⁴ + 6x⁵
#: (the minimum-jerk profile): p' and p'' vanish at both ends, the bounds' rate and its
#: derivative start and end at zero; ``"linear"`` x (kinks at both ends, for comparison).
PROFILES = {
    "smoothstep": lambda x: x * x * (3.0 - 2.0 * x),
    "cosine": lambda x: 0.5 * (1.0 - math.cos(math.pi * x)),
    "min_jerk": lambda x: 10 * x**3 - 15 * x**4 + 6 * x**5,  # the expression of sims.gait.min_jerk
    "linear": lambda x: x,
}


@dataclass
class Transition:
    """One ramp of a contact's activation from ``a_start`` to ``a_end`` over [start, start +
    duration] with f_max held at ``f_max_ramp``; ``kind`` is ``"out"`` (then removal) or
    ``"in"`` (after adding the contact). ``start`` None: at the first update after the ramp
    was asked for (set then). ``end_at``: the end the ramp was given by (then ``start`` is
    end_at − duration, and the profile runs on the time left, see :meth:`activation`)."""

    contact: object
    kind: str
    start: float | None
    duration: float
    force: float | None = None  # from_force / to_force; None: decided at start
    state: str = "pending"  # pending → running → done (or cancelled)
    a_start: float = 0.0
    a_end: float = 0.0
    f_max_ramp: float = 0.0
    saved_f_max: float | None = None
    removed_at: float | None = None
    tasks: tuple = ()  # ramp-out: added when the contact goes; ramp-in: removed when it comes
    closing: bool = False  # ramp-out: the bound is at min_force, the contact goes at the next update
    end_at: float | None = None

    @property
    def end(self) -> float | None:
        """start + duration (``end_at`` if given); None while an event-started ramp waits for
        its first update."""
        if self.end_at is not None:
            return self.end_at
        return None if self.start is None else self.start + self.duration

    def activation(self, t: float, profile) -> float:
        """a(t) = a_start + (a_end − a_start) p(x), x = (t − start) / duration clamped to [0, 1];
        a ramp given by its end: a(t) = a_end + (a_start − a_end) p(r), r = (end − t) / duration
        clamped (the same ramp for the symmetric profiles, p(1 − x) = 1 − p(x), computed from
        the time left: exactly a_end at the end)."""
        if self.end_at is not None:
            r = min(max((self.end_at - t) / self.duration, 0.0), 1.0)
            return self.a_end + (self.a_start - self.a_end) * profile(r)
        x = min(max((t - self.start) / self.duration, 0.0), 1.0)
        return self.a_start + (self.a_end - self.a_start) * profile(x)

    def over(self, t: float, tolerance: float) -> bool:
        """The ramp has reached its end at ``t``: t ≥ end − ``tolerance``, or, for a ramp given
        by its end, t ≥ end (the instant the caller chose, honoured as given)."""
        if self.end_at is not None:
            return t >= self.end_at
        return t >= self.end - tolerance


class ContactSchedule:
    """Time-driven contact transitions for any controller with ``add_contact`` /
    ``remove_contact`` (QP or closed form).

    Parameters
    ----------
    profile : ``"smoothstep"`` (default), ``"cosine"``, ``"min_jerk"`` or ``"linear"``
        (:data:`PROFILES`, the formulas).
    min_force : N; a ramp-in starts with its upper bound here, a ramp-out removes the contact
        once its upper bound is below it (``mode="load"``).
    mode : ``"load"`` (default): f_max is held at the reference force during a ramp and the
        activation runs between the load and zero; ``"activation"``: f_max is left alone and the
        activation runs from 1 to 0 (out; the contact is removed at the ramp's end) or from 0 to
        1 (in), kept at or above ``min_activation`` while the contact is in the controller.
    min_activation : the floor of the activation in ``"activation"`` mode: at exactly 0 the
        force bounds collapse to f = 0, a degenerate QP (the contact is removed instead).
    time_tolerance : s; in ``"activation"`` mode a ramp ends at the first update with
        t ≥ end − time_tolerance (half a control period: the step nearest the end, whatever the
        round-off of the clock and of start + duration). An attribute: set it as the period is known.
    """

    def __init__(self, profile: str = "smoothstep", min_force: float = 1.0, *, mode: str = "load",
                 min_activation: float = 0.0, time_tolerance: float = 0.0):
        if profile not in PROFILES:
            raise WbcError(f"unknown ramp profile {profile!r}; choose from {sorted(PROFILES)}")
        if not (math.isfinite(min_force) and min_force > 0):
            raise WbcError(f"min_force must be finite and > 0, got {min_force}")
        if mode not in ("load", "activation"):
            raise WbcError(f"unknown transition mode {mode!r}: 'load' or 'activation'")
        if not (0.0 <= min_activation < 1.0):
            raise WbcError(f"min_activation must be in [0, 1), got {min_activation}")
        self.mode = mode
        self.min_activation = float(min_activation)
        self.time_tolerance = float(time_tolerance)
        self.profile_name = profile
        self._profile = PROFILES[profile]
        self.min_force = float(min_force)
        self.transitions: list[Transition] = []
        self.events: list[tuple[float, str, str]] = []  # (t, contact name, what happened)

    # ---------------------------------------------------------------- plan
    def _add(self, contact, kind, start, duration, force, tasks=(), end=None) -> Transition:
        if not hasattr(contact, "activation") or not hasattr(contact, "f_max"):
            raise WbcError(f"a transition needs a Contact, got {contact!r}")
        if end is not None:
            if start is not None:
                raise WbcError(f"transition of {contact.name!r}: give its start or its end, not both")
            if not (math.isfinite(end) and math.isfinite(duration) and duration > 0):
                raise WbcError(f"transition of {contact.name!r}: need a finite end and duration > 0, got {end}, {duration}")
            start = float(end) - float(duration)
        if not ((start is None or math.isfinite(start)) and math.isfinite(duration) and duration > 0):
            raise WbcError(f"transition of {contact.name!r}: need a finite start (or None: at the next update) "
                           f"and duration > 0, got {start}, {duration}")
        if force is not None and not (math.isfinite(force) and force > 0):
            raise WbcError(f"transition of {contact.name!r}: the reference force must be finite and > 0, got {force}")
        tr = Transition(contact, kind, None if start is None else float(start), float(duration),
                        None if force is None else float(force), tasks=tuple(tasks),
                        end_at=None if end is None else float(end))
        self.transitions.append(tr)
        # by start time (stable: same-time ramps in the order asked); an event-started one is due now
        self.transitions.sort(key=lambda x: -math.inf if x.start is None else x.start)
        return tr

    def ramp_out(self, contact, start: float | None, duration: float, *, from_force: float | None = None,
                 then_add=(), end: float | None = None) -> Transition:
        """Ramp ``contact``'s force bounds to zero over [start, start + duration], then remove
        it; ``start=None``: from the first update after this call, or, with ``end``, over
        [end − duration, end], removed at the first update at or after ``end``. ``from_force`` (N): the upper
        bound to start from; default the normal force the contact carries at ``start`` (from the
        last result), else its f_max. ``then_add``: tasks added to the controller when the contact
        is removed (the swing-foot task that holds the link the contact held: with it the torque
        does not jump at the removal either)."""
        return self._add(contact, "out", start, duration, from_force, then_add, end)

    def ramp_in(self, contact, start: float | None, duration: float, *, to_force: float | None = None,
                then_remove=(), end: float | None = None) -> Transition:
        """Add ``contact`` at ``start`` (if it is not in the controller) with its upper bound at
        ``min_force`` and ramp its activation to 1 (f_max held at ``to_force`` meanwhile);
        ``start=None``: at the first update after this call (the event that makes the contact,
        a touch-down or a grasp, is known now; the ramp's clock starts at that update's t).
        ``then_remove``: tasks (or names) removed from the controller when the contact is added
        (e.g. the swing-foot task). ``end`` (with ``start=None``): the ramp given by its end,
        as for :meth:`ramp_out`."""
        return self._add(contact, "in", start, duration, to_force, then_remove, end)

    def clear(self) -> None:
        self.transitions.clear()

    def pending(self) -> list[Transition]:
        return [t for t in self.transitions if t.state in ("pending", "running")]

    # ---------------------------------------------------------------- run
    @staticmethod
    def _in_controller(controller, contact) -> bool:
        return any(c is contact for c in controller.contacts)

    @staticmethod
    def _normal_force(controller, contact, result):
        res = result if result is not None else getattr(controller, "last_result", None)
        if res is None:
            return None
        f = getattr(res, "forces", {}).get(contact.name)
        if f is None or len(f) < 3:
            return None
        return max(-float(f[2]), 0.0)

    def _restore(self, tr: Transition) -> None:
        if tr.saved_f_max is not None:
            tr.contact.f_max = tr.saved_f_max
            tr.saved_f_max = None

    def _begin(self, tr: Transition, controller, t: float, result) -> None:
        if self.mode == "activation":
            self._begin_activation(tr, controller, t)
            return
        c = tr.contact
        original = c.f_max
        for other in self.transitions:  # a newer transition on the same contact supersedes
            if other is not tr and other.contact is c and other.state == "running":
                other.state = "cancelled"
                if other.saved_f_max is not None:
                    original = other.saved_f_max
                    other.saved_f_max = None
                self.events.append((t, c.name, f"ramp-{other.kind} cancelled"))
        present = self._in_controller(controller, c)
        a = min(max(c.activation, 0.0), 1.0)
        current = a * c.f_max if present else 0.0  # the upper bound now (may be inf)
        floor = c.f_min + self.min_force  # keeps f_min < f_max while f_max is held
        if tr.kind == "out":
            if not present:
                tr.state = "done"
                self.events.append((t, c.name, "ramp-out skipped: not in the controller"))
                c.f_max = original
                return
            ref = tr.force if tr.force is not None else self._normal_force(controller, c, result)
            if ref is None:
                ref = current
            ref = min(ref, current)
            if not math.isfinite(ref):
                raise WbcError(f"ramp-out of {c.name!r}: f_max is infinite and no force is known; pass from_force")
            tr.f_max_ramp = max(ref, floor)
            tr.a_start, tr.a_end = 1.0, 0.0
        else:
            ref = tr.force if tr.force is not None else original
            if not math.isfinite(ref):
                raise WbcError(f"ramp-in of {c.name!r}: f_max is infinite; pass to_force")
            tr.f_max_ramp = max(ref, floor)
            start_bound = max(current if math.isfinite(current) else tr.f_max_ramp, self.min_force)
            tr.a_start, tr.a_end = min(start_bound / tr.f_max_ramp, 1.0), 1.0
            if not present:
                c.activation = tr.a_start
                controller.add_contact(c)
                self.events.append((t, c.name, "added"))
            for task in tr.tasks:
                name = getattr(task, "name", task)
                if any(x is task or x.name == name for x in controller.tasks):
                    controller.remove_task(task)
                    self.events.append((t, c.name, f"task {name!r} removed"))
        tr.saved_f_max = original
        c.f_max = tr.f_max_ramp
        tr.state = "running"
        self.events.append((t, c.name,
                            f"ramp-{tr.kind}: bound {tr.a_start * tr.f_max_ramp:.1f} N → {tr.a_end * tr.f_max_ramp:.1f} N"))

    def _begin_activation(self, tr: Transition, controller, t: float) -> None:
        """Start a ramp of ``mode="activation"``: f_max untouched, the activation from where it
        is (1 for a ramp-out of a contact in full use; a ramp interrupting another resumes from
        the activation it left) or, for a contact not in the controller, from ``min_activation``
        (the contact added and ``then_remove`` tasks removed)."""
        c = tr.contact
        self._cancel_running(tr, t)
        present = self._in_controller(controller, c)
        a_now = min(max(c.activation, 0.0), 1.0)
        if tr.kind == "out":
            if not present:
                tr.state = "done"
                self.events.append((t, c.name, "ramp-out skipped: not in the controller"))
                return
            tr.a_start, tr.a_end = a_now, 0.0
        else:
            tr.a_start, tr.a_end = (a_now if present else 0.0), 1.0
            if not present:
                c.activation = max(self.min_activation, tr.a_start)
                controller.add_contact(c)
                self.events.append((t, c.name, "added"))
            self._remove_tasks(tr, controller, t)
        tr.state = "running"
        self.events.append((t, c.name, f"ramp-{tr.kind}: activation {tr.a_start:g} → {tr.a_end:g}"))

    def _cancel_running(self, tr: Transition, t: float) -> None:
        for other in self.transitions:  # a newer transition on the same contact supersedes
            if other is not tr and other.contact is tr.contact and other.state == "running":
                other.state = "cancelled"
                self.events.append((t, tr.contact.name, f"ramp-{other.kind} cancelled"))

    def _remove_tasks(self, tr: Transition, controller, t: float) -> None:
        for task in tr.tasks:
            name = getattr(task, "name", task)
            if any(x is task or x.name == name for x in controller.tasks):
                controller.remove_task(task)
                self.events.append((t, tr.contact.name, f"task {name!r} removed"))

    def _add_tasks(self, tr: Transition, controller, t: float) -> None:
        for task in tr.tasks:
            if not any(x is task or x.name == task.name for x in controller.tasks):
                controller.add_task(task)
                self.events.append((t, tr.contact.name, f"task {task.name!r} added"))

    def _step_activation(self, tr: Transition, controller, t: float) -> None:
        """One update of a running ramp of ``mode="activation"``."""
        c = tr.contact
        if not tr.over(t, self.time_tolerance):
            c.activation = max(self.min_activation, tr.activation(t, self._profile))
            return
        tr.state = "done"
        if tr.kind == "out":
            if self._in_controller(controller, c):
                controller.remove_contact(c)
            c.activation = 0.0
            tr.removed_at = t
            self.events.append((t, c.name, "removed"))
            self._add_tasks(tr, controller, t)
        else:
            c.activation = 1.0
            self.events.append((t, c.name, "ramp-in done"))

    def running(self, contact) -> Transition | None:
        """The transition of ``contact`` under way (or due and not started), if any."""
        for tr in self.transitions:
            if tr.contact is contact and tr.state in ("pending", "running"):
                return tr
        return None

    def update(self, controller, t: float, result=None) -> list[tuple[float, str, str]]:
        """Apply the transitions at time ``t`` (call before ``controller.compute``): start the
        due ones, set the activations, remove the contacts whose ramp-out ended. ``result``:
        the last ControlResult (default ``controller.last_result``), for the load a ramp-out
        starts from. Returns the events of this call as (t, contact name, text). A running ramp
        sets a(t) = a_start + (a_end − a_start) p((t − start) / duration) (:data:`PROFILES`)."""
        n0 = len(self.events)
        for tr in list(self.transitions):
            if tr.state == "pending" and (tr.start is None or t >= tr.start):
                if tr.start is None:  # event-started: its clock starts now
                    tr.start = float(t)
                self._begin(tr, controller, t, result)
            if tr.state != "running":
                continue
            if self.mode == "activation":
                self._step_activation(tr, controller, t)
                continue
            c = tr.contact
            a = tr.activation(t, self._profile)
            if tr.kind == "out":
                if not tr.closing and (t >= tr.end or a * tr.f_max_ramp <= self.min_force):
                    # the bound reached min_force: one last step at (at most) that bound, then go
                    tr.closing = True
                    c.activation = max(min(a, self.min_force / tr.f_max_ramp), 1e-3 * self.min_force / tr.f_max_ramp)
                elif tr.closing:
                    if self._in_controller(controller, c):
                        controller.remove_contact(c)
                    c.activation = 0.0
                    self._restore(tr)
                    tr.state = "done"
                    tr.removed_at = t
                    self.events.append((t, c.name, "removed"))
                    for task in tr.tasks:
                        if not any(x is task or x.name == task.name for x in controller.tasks):
                            controller.add_task(task)
                            self.events.append((t, c.name, f"task {task.name!r} added"))
                else:
                    c.activation = a
            else:
                if t >= tr.end:
                    self._restore(tr)
                    c.activation = 1.0
                    tr.state = "done"
                    self.events.append((t, c.name, "ramp-in done"))
                else:
                    c.activation = a

        return self.events[n0:]

    def __repr__(self) -> str:
        return f"ContactSchedule({len(self.pending())} pending of {len(self.transitions)}, profile={self.profile_name!r})"


__all__ = ["ContactSchedule", "Transition", "PROFILES"]
