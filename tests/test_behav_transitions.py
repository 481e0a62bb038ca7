"""ContactSchedule's ``mode="activation"`` (wbc/transitions.py): the ramps the behaviours use."""

from __future__ import annotations

import pytest

import wbc
from contacts import foot_contact
from tasks import FramePoseTask
from wbc.transitions import ContactSchedule


@pytest.fixture(scope="module")
def robot():
    return wbc.load_robot("talos")


def smoothstep(s):
    return s * s * (3.0 - 2.0 * s)


def test_activation_mode_ramps_the_activation_against_the_contacts_own_bound(robot):
    """mode="activation": f_max is never touched; a ramp-out runs the activation 1 → 0 by the
    profile, never below min_activation, and removes the contact (adding then_add) at its end;
    a ramp-in adds the contact at min_activation (removing then_remove) and runs it to 1."""
    left, right = foot_contact(robot, "left"), foot_contact(robot, "right", f_max=1500.0)
    swing = FramePoseTask(robot.feet["right"], name="right_swing")
    ctrl = wbc.QPController(robot, [left, right], [])
    sched = ContactSchedule(mode="activation", min_activation=0.02)
    tr = sched.ramp_out(right, start=1.0, duration=0.1, then_add=(swing,))
    assert sched.running(right) is tr
    sched.update(ctrl, 0.99)
    assert right.activation == 1.0
    for t, s in ((1.0, 0.0), (1.03, 0.3), (1.05, 0.5), (1.099, 0.99)):
        sched.update(ctrl, t)
        assert right.activation == pytest.approx(max(0.02, 1.0 - smoothstep(s)), abs=1e-12)
        assert right.f_max == 1500.0 and right in ctrl.contacts
    assert right.activation == pytest.approx(0.02)  # the floor, not the profile's 3e-4
    sched.update(ctrl, 1.1)
    assert right not in ctrl.contacts and right.activation == 0.0 and swing in ctrl.tasks
    assert sched.running(right) is None and tr.removed_at == 1.1
    tr_in = sched.ramp_in(right, start=2.0, duration=0.08, then_remove=(swing,))
    sched.update(ctrl, 2.0)
    assert right in ctrl.contacts and swing not in ctrl.tasks and right.activation == pytest.approx(0.02)
    sched.update(ctrl, 2.04)
    assert right.activation == pytest.approx(0.5) and right.f_max == 1500.0
    sched.update(ctrl, 2.08)
    assert right.activation == 1.0 and tr_in.state == "done"


def test_activation_mode_refuses_bad_settings():
    with pytest.raises(wbc.WbcError, match="mode"):
        ContactSchedule(mode="bounds")
    with pytest.raises(wbc.WbcError, match="min_activation"):
        ContactSchedule(mode="activation", min_activation=1.0)
