"""The ladder's contact transitions go through :class:`wbc.transitions.ContactSchedule` (the
§IV ramps of docs/ladder.md), and its design overrides are checked. The behaviour's per-step
``update`` is driven at a fixed posture without a plant or a QP solve: the ramps depend only on
the clock and on the touch-down the plant reports (a stand-in that always reports one)."""

from __future__ import annotations

import numpy as np
import pytest

import wbc
from sims.behaviours import Ladder

DT = 1e-3


def min_jerk(x):
    """The minimum-jerk profile's closed form (independent of the code under test)."""
    x = min(max(x, 0.0), 1.0)
    return x**3 * (10.0 - 15.0 * x + 6.0 * x * x)


class _TouchingPlant:
    """The plant's answers a foot's touch-down needs: a large normal force on every frame."""

    def contact_wrench(self, frame, M):
        return np.array([0.0, 0.0, 1e3, 0.0, 0.0, 0.0])

    def links_in_contact(self, frame):
        return True


@pytest.fixture(scope="module")
def ladder():
    # hands_above given (the rung Talos's default choice finds): the setup skips the choice
    return Ladder(wbc.load_robot("talos"), rungs=1, hands_above=9)


def test_the_ladders_ramps_run_on_the_schedule(ladder):
    """First move phase: the right sole ramps out over the phase's last ``ramp`` by the
    minimum-jerk profile (a = p((D − t) / ramp) on the phase's clock, D its duration: the
    ramp given by its end), and is removed at the phase's end, when the foot's swing begins.
    The foot's touch-down asks for an event-started ramp-in: the rung contact enters the QP at
    that step at activation 0 and reaches 1 after ``ramp``, which ends the foot's phase."""
    beh = ladder
    q, v = beh.initial_state()
    plant = _TouchingPlant()
    ramp = beh.params["ramp"]
    move, foot = beh.plan.phases[0], beh.plan.phases[1]
    assert move.kind == "move" and move.ramp_out == "foot:right" and foot.kind == "foot"
    sole = beh.ground_contacts["right"]
    k = 0
    beh.update(0.0, q, v, plant)
    out = beh.schedule.running(sole)
    assert out is not None and out.kind == "out" and out.end == move.duration
    while beh.phase_index == 0:
        t = k * DT  # the first phase's clock is the run's
        beh.update(t, q, v, plant)
        if beh.phase_index == 0:
            assert sole in beh.controller.contacts
            assert sole.activation == pytest.approx(min_jerk((move.duration - t) / ramp), abs=1e-9)
        k += 1
    assert out.state == "done" and move.duration <= out.removed_at < move.duration + DT
    assert sole not in beh.controller.contacts and beh.swing_tasks[("foot", "right")] in beh.controller.tasks
    # the swing: the stand-in plant reports the touch-down once 70 % of the swing has passed
    rung = beh.rung_contacts["right"]
    while beh.sub == "main":
        t = k * DT
        beh.update(t, q, v, plant)
        k += 1
    t_touch = (k - 1) * DT
    ramp_in = beh.schedule.running(rung)
    assert ramp_in is not None and ramp_in.kind == "in" and ramp_in.start == t_touch - beh.phase_t0
    assert rung in beh.controller.contacts and rung.activation == 0.0
    assert beh.swing_tasks[("foot", "right")] not in beh.controller.tasks
    while beh.phase_index == 1:
        t = k * DT
        beh.update(t, q, v, plant)
        if beh.phase_index == 1:
            assert rung.activation == pytest.approx(min_jerk((t - t_touch) / ramp), abs=1e-9)
        k += 1
    assert ramp_in.state == "done" and rung.activation == 1.0
    assert (k - 1) * DT == pytest.approx(t_touch + ramp, abs=0.5 * DT)  # the step nearest the ramp's end


def test_an_unknown_design_override_is_refused_by_name():
    with pytest.raises(wbc.WbcError, match=r"unknown design override 'rmap' \(did you mean 'ramp'\?\).*t_shift"):
        Ladder(wbc.load_robot("talos"), rungs=1, rmap=0.3)
