"""Contact transitions (§IV, wbc/transitions.py): ramped make and break, continuous torque."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import wbc  # noqa: E402
from contacts import foot_contact  # noqa: E402
from tasks import ComTask, FrameOrientationTask, FramePoseTask, PostureTask  # noqa: E402
from wbc.transitions import ContactSchedule  # noqa: E402

DT = 1e-3


@pytest.fixture(scope="module")
def robot():
    return wbc.load_robot("talos")


def shifted_double_support(robot, frac):
    """Double support with the CoM moved ``frac`` of the way toward the left sole (positive)
    or the right one (negative), both soles kept in place (Gauss–Newton on CoM xy + soles)."""
    q = robot.q_reference()
    robot.update(q, np.zeros(robot.nv))
    L = robot.frame_placement("left_sole_link").copy()
    R = robot.frame_placement("right_sole_link").copy()
    goal = (L if frac > 0 else R).translation[:2]
    target = robot.com[:2] + abs(frac) * (goal - robot.com[:2])
    for _ in range(30):
        robot.update(q, np.zeros(robot.nv))
        e = np.concatenate([target - robot.com[:2],
                            pin.log6(robot.frame_placement("left_sole_link").actInv(L)).vector,
                            pin.log6(robot.frame_placement("right_sole_link").actInv(R)).vector])
        if np.linalg.norm(e) < 1e-10:
            break
        J = np.vstack([robot.Jcom[:2], robot.frame_jacobian("left_sole_link"), robot.frame_jacobian("right_sole_link")])
        q = pin.integrate(robot.model, q, np.linalg.lstsq(J, e, rcond=None)[0])
    return q


def standing_tasks(robot, q):
    robot.update(q, np.zeros(robot.nv))
    return [ComTask(robot.com.copy(), kp=50.0),
            FrameOrientationTask("torso_2_link", robot.frame_placement("torso_2_link").rotation, name="torso", kp=20.0),
            PostureTask(robot, q, kp=10.0, weight=1e-2)]


def max_step(taus):
    return float(np.abs(np.diff(np.asarray(taus), axis=0)).max())


def test_ramped_removal_is_continuous_and_abrupt_is_not(robot):
    """Right foot out over 0.3 s at 1 kHz, double support with the CoM 80 % of the way over
    the left sole (fixed state): the torque changes by less than 5 N·m per ms anywhere, across
    the removal included (the swing-foot task added at removal holds the foot the contact
    held); the right foot's force falls monotonically to below 1 N before the contact goes. The
    same removal done at once jumps by much more."""
    q = shifted_double_support(robot, 0.8)
    v = np.zeros(robot.nv)
    left, right = foot_contact(robot, "left"), foot_contact(robot, "right")
    ctrl = wbc.QPController(robot, [left, right], standing_tasks(robot, q))
    sched = ContactSchedule()
    swing = FramePoseTask("right_sole_link", name="swing", kp=100.0, weight=100.0)
    sched.ramp_out(right, start=0.05, duration=0.3, then_add=[swing])
    taus, normal = [], []
    for i in range(450):
        sched.update(ctrl, i * DT)
        res = ctrl.compute(q, v)
        assert res.status.ok, res.status.message
        taus.append(res.tau)
        normal.append(-res.forces[right.name][2] if right.name in res.forces else None)
    kinds = [e[2] for e in sched.events]
    assert "removed" in kinds and "task 'swing' added" in kinds
    removed = next(i for i, n in enumerate(normal) if n is None)
    loaded = [n for n in normal[:removed]]
    assert loaded[0] > 200.0  # the foot carried a real load when the ramp began
    assert loaded[-1] < 1.0 + 1e-6  # ... and (almost) none when it went
    assert all(b <= a + 1e-6 for a, b in zip(loaded[50:], loaded[51:]))  # monotone during the ramp
    assert 0.30 < removed * DT <= 0.35 + 1e-9  # removed near the end of the ramp
    ramped = max_step(taus)
    assert ramped < 5.0, ramped
    # abrupt: the same contact removed in one step (and the same swing task added)
    l2, r2 = foot_contact(robot, "left"), foot_contact(robot, "right")
    ctrl2 = wbc.QPController(robot, [l2, r2], standing_tasks(robot, q))
    before = ctrl2.compute(q, v).tau
    ctrl2.remove_contact(r2)
    ctrl2.add_task(FramePoseTask("right_sole_link", name="swing", kp=100.0, weight=100.0))
    after = ctrl2.compute(q, v).tau
    abrupt = float(np.abs(after - before).max())
    assert abrupt > 5.0 and abrupt > 10.0 * ramped, (abrupt, ramped)
    # the contact is left off and its parameters as they were
    assert right.activation == 0.0 and right.f_max == foot_contact(robot, "right").f_max
    assert right not in ctrl.contacts and any(t is swing for t in ctrl.tasks)


def test_ramp_on_a_slowly_integrated_state(robot):
    """The same ramp while the state evolves with the controller's own predicted q̈
    (semi-implicit Euler at 1 kHz): the torque stays continuous and the left sole stays put."""
    q = shifted_double_support(robot, 0.8)
    v = np.zeros(robot.nv)
    left, right = foot_contact(robot, "left"), foot_contact(robot, "right")
    ctrl = wbc.QPController(robot, [left, right], standing_tasks(robot, q))
    robot.update(q, v)
    sole0 = robot.frame_placement("left_sole_link").translation.copy()
    sched = ContactSchedule()
    sched.ramp_out(right, start=0.02, duration=0.3,
                   then_add=[FramePoseTask("right_sole_link", name="swing", kp=100.0, weight=100.0)])
    taus = []
    for i in range(400):
        sched.update(ctrl, i * DT)
        res = ctrl.compute(q, v)
        assert res.status.ok, res.status.message
        taus.append(res.tau)
        v = v + DT * res.qdd
        q = pin.integrate(robot.model, q, DT * v)
    assert right not in ctrl.contacts
    assert max_step(taus) < 5.0, max_step(taus)
    robot.update(q, v)
    assert np.linalg.norm(robot.frame_placement("left_sole_link").translation - sole0) < 1e-3


def test_overlapping_transitions_transfer_the_weight(robot):
    """Left → right support with overlapping ramps: the right sole ramps in over [0, 0.3] s
    (f_max held at the robot's weight meanwhile) while the left one ramps out over
    [0.15, 0.45] s, CoM 80 % of the way over the right sole. Both happen, in order, the torque
    stays continuous, the left force is below 1 N when it goes and the right sole ends up
    carrying the robot."""
    q = shifted_double_support(robot, -0.8)
    v = np.zeros(robot.nv)
    left, right = foot_contact(robot, "left"), foot_contact(robot, "right")
    ctrl = wbc.QPController(robot, [left], standing_tasks(robot, q))
    weight = robot.mass * 9.81
    sched = ContactSchedule()
    sched.ramp_in(right, start=0.0, duration=0.3, to_force=weight)
    sched.ramp_out(left, start=0.15, duration=0.3)
    taus, left_n, right_n = [], [], []
    for i in range(520):
        sched.update(ctrl, i * DT)
        res = ctrl.compute(q, v)
        assert np.all(np.isfinite(res.tau))
        taus.append(res.tau)
        left_n.append(-res.forces[left.name][2] if left.name in res.forces else None)
        right_n.append(-res.forces[right.name][2] if right.name in res.forces else None)
    names = [(e[1], e[2]) for e in sched.events]
    assert names.index(("right_foot", "added")) < names.index(("left_foot", "removed"))
    assert ("right_foot", "ramp-in done") in names
    assert [c.name for c in ctrl.contacts] == ["right_foot"]
    last_left = [n for n in left_n if n is not None][-1]
    assert last_left < 1.0 + 1e-6
    assert right_n[-1] == pytest.approx(weight, rel=0.05)
    assert right.activation == 1.0 and right.f_max == foot_contact(robot, "right").f_max
    # the first steps (single support on the left with the CoM over the right foot) are a
    # poor state for any controller; continuity is asserted from the moment both feet carry
    assert max_step(taus[5:]) < 5.0, max_step(taus[5:])


def test_a_ramp_in_supersedes_a_running_ramp_out(robot):
    """Ramp-out of the right foot interrupted by a ramp-in: the ramp-out is cancelled, the
    contact is never removed, the bound resumes from where it was and ends at activation 1."""
    q = shifted_double_support(robot, 0.3)
    v = np.zeros(robot.nv)
    left, right = foot_contact(robot, "left"), foot_contact(robot, "right")
    f_max = right.f_max
    ctrl = wbc.QPController(robot, [left, right], standing_tasks(robot, q))
    sched = ContactSchedule()
    sched.ramp_out(right, start=0.0, duration=0.3)
    sched.ramp_in(right, start=0.1, duration=0.2)
    taus, bounds = [], []
    for i in range(350):
        sched.update(ctrl, i * DT)
        bounds.append(right.activation * right.f_max)
        taus.append(ctrl.compute(q, v).tau)
        assert right in ctrl.contacts
    kinds = [e[2] for e in sched.events]
    assert "ramp-out cancelled" in kinds and "removed" not in kinds and "ramp-in done" in kinds
    assert right.activation == 1.0 and right.f_max == f_max
    assert abs(bounds[100] - bounds[99]) < 0.05 * bounds[99]  # no jump of the bound at the handover
    assert max_step(taus) < 5.0


def test_profiles_and_activation_values(robot):
    """Smoothstep ramp-out from a given force: activation 1 at the start, ½ half-way, the contact
    removed when its bound reaches min_force; f_max held at from_force meanwhile."""
    left, right = foot_contact(robot, "left"), foot_contact(robot, "right")
    ctrl = wbc.ClosedFormController(robot, [left, right], [])
    sched = ContactSchedule(profile="smoothstep", min_force=1.0)
    sched.ramp_out(right, start=1.0, duration=1.0, from_force=400.0)
    sched.update(ctrl, 0.5)
    assert right.activation == 1.0 and right.f_max == 5000.0  # not started
    sched.update(ctrl, 1.0)
    assert right.activation == pytest.approx(1.0) and right.f_max == pytest.approx(400.0)
    sched.update(ctrl, 1.5)
    assert right.activation == pytest.approx(0.5)
    sched.update(ctrl, 1.75)
    assert right.activation == pytest.approx(1 - (0.75**2 * (3 - 1.5)))
    x = 0.99  # bound 400 · (1 − s(0.99)) ≈ 0.12 N < 1 N: one last step at that bound ...
    sched.update(ctrl, 1.0 + x)
    assert right in ctrl.contacts and right.activation * right.f_max <= 1.0
    sched.update(ctrl, 1.0 + x + DT)  # ... then removed
    assert right not in ctrl.contacts and right.activation == 0.0 and right.f_max == 5000.0
    cos = ContactSchedule(profile="cosine")
    tr = cos.ramp_in(foot_contact(robot, "right"), 0.0, 2.0)
    cos.update(ctrl, 0.0)
    cos.update(ctrl, 1.0)
    assert tr.contact.activation == pytest.approx(tr.a_start + (1 - tr.a_start) * 0.5)


def test_infinite_f_max_and_bad_arguments(robot):
    left = foot_contact(robot, "left")
    right = foot_contact(robot, "right", f_max=math.inf)
    ctrl = wbc.QPController(robot, [left, right], [])
    sched = ContactSchedule()
    with pytest.raises(wbc.WbcError):
        sched.ramp_out(right, 0.0, 0.0)
    with pytest.raises(wbc.WbcError):
        sched.ramp_out(right, 0.0, 0.3, from_force=-1.0)
    with pytest.raises(wbc.WbcError):
        ContactSchedule(profile="step")
    with pytest.raises(wbc.WbcError):
        sched.ramp_out("right_foot", 0.0, 0.3)
    # f_max = inf: the ramp starts from the measured load (here from the last result)
    robot.update(robot.q_reference(), np.zeros(robot.nv))
    ctrl.compute(robot.q_reference(), np.zeros(robot.nv))
    sched.ramp_out(right, 0.0, 0.1)
    sched.update(ctrl, 0.0)
    assert math.isfinite(right.f_max) and right.f_max > 100.0
    sched.update(ctrl, 0.2)
    sched.update(ctrl, 0.2 + DT)
    assert right not in ctrl.contacts and right.f_max == math.inf
    # ramp-out of a contact that is not in the controller: skipped, no error
    other = ContactSchedule()
    other.ramp_out(right, 0.0, 0.1)
    other.update(ctrl, 0.0)
    assert "skipped" in other.events[-1][2]


def min_jerk(x):
    """The minimum-jerk profile's closed form, written independently of PROFILES."""
    x = min(max(x, 0.0), 1.0)
    return x**3 * (10.0 - 15.0 * x + 6.0 * x * x)


def test_min_jerk_profile_is_the_closed_form_with_flat_ends():
    """PROFILES["min_jerk"] is 10x³ − 15x⁴ + 6x⁵: 0 and 1 at the ends, ½ at the middle (odd
    symmetry about it), and its first and second derivatives vanish at both ends (central
    differences of step h: O(h²) there, against p'(½) = 15/8)."""
    p = wbc.transitions.PROFILES["min_jerk"]
    for x in np.linspace(0.0, 1.0, 11):  # 1e-14: a few ulps of terms up to 15 in size
        assert p(x) == pytest.approx(min_jerk(x), abs=1e-14)
        assert p(x) + p(1.0 - x) == pytest.approx(1.0, abs=1e-14)
    assert p(0.0) == 0.0 and p(1.0) == 1.0 and p(0.5) == 0.5
    h = 1e-4
    for x0 in (0.0, 1.0):
        d1 = (p(x0 + h) - p(x0 - h)) / (2 * h)
        d2 = (p(x0 + h) - 2 * p(x0) + p(x0 - h)) / h**2
        assert abs(d1) < 1e-6 and abs(d2) < 1e-3
    assert (p(0.5 + h) - p(0.5 - h)) / (2 * h) == pytest.approx(15.0 / 8.0, rel=1e-6)


@pytest.mark.parametrize("mode", ["load", "activation"])
def test_an_event_started_ramp_in_starts_at_the_next_update(robot, mode):
    """ramp_in(start=None): nothing until the next update; that update adds the contact and
    its time becomes the ramp's start, from which the activation follows the minimum-jerk
    profile to 1 (load mode: the bound from min_force, a_start = min_force / to_force)."""
    left, right = foot_contact(robot, "left"), foot_contact(robot, "right")
    ctrl = wbc.QPController(robot, [left], [])
    sched = ContactSchedule("min_jerk", mode=mode, time_tolerance=0.5 * DT)
    sched.update(ctrl, 0.5)
    tr = sched.ramp_in(right, None, 0.1, to_force=500.0)
    assert tr.start is None and tr.end is None and right not in ctrl.contacts and sched.running(right) is tr
    t0 = 0.501  # the next control step
    events = sched.update(ctrl, t0)
    assert tr.start == t0 and right in ctrl.contacts and any(e[2] == "added" for e in events)
    a0 = 1.0 / 500.0 if mode == "load" else 0.0  # load mode: the bound starts at min_force = 1 N
    assert right.activation == pytest.approx(a0, abs=1e-12)
    for k in (13, 50, 77, 99):
        t = t0 + k * DT
        sched.update(ctrl, t)
        assert right.activation == pytest.approx(a0 + (1.0 - a0) * min_jerk(k / 100), abs=1e-9)
    assert tr.state == "running"
    sched.update(ctrl, t0 + 100 * DT)
    assert tr.state == "done" and right.activation == 1.0 and sched.running(right) is None
    if mode == "load":
        assert right.f_max == foot_contact(robot, "right").f_max  # restored after the ramp


@pytest.mark.parametrize("mode", ["load", "activation"])
def test_an_event_started_ramp_in_cancels_a_running_ramp_out_without_a_jump(robot, mode):
    """A ramp-in asked for (start=None) while the contact ramps out: at the next update the
    ramp-out is cancelled and the ramp-in resumes from the bound where it was (no jump of the
    upper bound a·f_max), reaching the full bound at its end; the contact is never removed."""
    left, right = foot_contact(robot, "left"), foot_contact(robot, "right", f_max=1200.0)
    ctrl = wbc.QPController(robot, [left, right], [])
    sched = ContactSchedule("min_jerk", mode=mode, time_tolerance=0.5 * DT)
    out = sched.ramp_out(right, 1.0, 0.2, from_force=400.0)
    bounds = []
    for k in range(101):  # half the ramp-out
        sched.update(ctrl, 1.0 + k * DT)
        bounds.append(right.activation * right.f_max)
    ref = 400.0 if mode == "load" else 1200.0
    assert bounds[-1] == pytest.approx(ref * (1.0 - min_jerk(0.5)), rel=1e-9)
    tr = sched.ramp_in(right, None, 0.1)
    events = sched.update(ctrl, 1.101)
    assert out.state == "cancelled" and any("cancelled" in e[2] for e in events)
    assert tr.start == 1.101 and right in ctrl.contacts
    # one step of the ramp-in from the ramp-out's last bound: a small change, not a jump to 0 or to the full bound
    step = abs(right.activation * right.f_max - bounds[-1])
    assert step < 0.01 * ref
    for k in range(1, 101):
        sched.update(ctrl, 1.101 + k * DT)
    assert tr.state == "done" and right.activation == 1.0 and right.f_max == 1200.0 and right in ctrl.contacts


def test_an_event_started_ramp_out_removes_the_contact_at_its_end(robot):
    """ramp_out(start=None), activation mode: from the next update the activation runs
    1 − p(x) and the contact goes at the update nearest start + duration (time_tolerance:
    half a period), with ``then_add`` added."""
    left, right = foot_contact(robot, "left"), foot_contact(robot, "right")
    swing = FramePoseTask(robot.feet["right"], name="right_swing")
    ctrl = wbc.QPController(robot, [left, right], [])
    sched = ContactSchedule("min_jerk", mode="activation", time_tolerance=0.5 * DT)
    tr = sched.ramp_out(right, None, 0.05, then_add=(swing,))
    t0 = 2.0
    for k in range(50):
        sched.update(ctrl, t0 + k * DT)
        assert right.activation == pytest.approx(1.0 - min_jerk(k / 50), abs=1e-9)
        assert right in ctrl.contacts
    assert tr.start == t0
    sched.update(ctrl, t0 + 50 * DT)
    assert right not in ctrl.contacts and swing in ctrl.tasks and tr.removed_at == pytest.approx(t0 + 0.05)


def test_event_start_refuses_bad_durations(robot):
    sched = ContactSchedule("min_jerk")
    with pytest.raises(wbc.WbcError, match="right_sole.*duration"):
        sched.ramp_in(foot_contact(robot, "right", name="right_sole"), None, 0.0)


def test_a_ramp_given_by_its_end_runs_on_the_time_left_and_ends_there(robot):
    """ramp_out(end=t_e): a = p((t_e − t) / T) (activation mode, from 1), 1 before t_e − T, and
    the contact removed at the first update at or after t_e, not earlier: the end is honoured
    as given, whatever time_tolerance (here half a period, which would end a ramp given by its
    start one step early at t = t_e − DT / 2)."""
    left, right = foot_contact(robot, "left"), foot_contact(robot, "right")
    ctrl = wbc.QPController(robot, [left, right], [])
    sched = ContactSchedule("min_jerk", mode="activation", time_tolerance=0.5 * DT)
    t_e, T = 1.2, 0.4
    tr = sched.ramp_out(right, None, T, end=t_e)
    assert tr.end == t_e and tr.start == pytest.approx(t_e - T)
    for t in (0.5, 0.81, 1.0, 1.1995):
        sched.update(ctrl, t)
        assert right in ctrl.contacts
        assert right.activation == pytest.approx(1.0 if t < t_e - T else min_jerk((t_e - t) / T), abs=1e-12)
    sched.update(ctrl, t_e)
    assert right not in ctrl.contacts and tr.removed_at == t_e and right.activation == 0.0
    with pytest.raises(wbc.WbcError, match="start or its end"):
        sched.ramp_in(right, 1.0, T, end=2.0)
