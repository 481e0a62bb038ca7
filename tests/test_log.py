"""The run log keeps raw data per step and derives its keys after the run (sims.log.RunLog):
each derived key must equal what the loop would have read at that step, to the last bit."""

from __future__ import annotations

import numpy as np
import pytest

import wbc
from sims.behaviours.stand import Stand
from sims.behaviours.walk import Walk
from sims.log import RunLog
from sims.runner import RunConfig, Runner


def _spy_record(monkeypatch):
    """Wrap RunLog.record: after each call, what the loop itself reads at that step (the tracked
    frames' placements, each tracked contact's flag, activation and predicted wrench, the
    status's task residuals and smallest margin, evaluated from the step's own problem)."""
    seen = []
    record = RunLog.record

    def spy(self, t, q, v, res, plant, beh):
        record(self, t, q, v, res, plant, beh)
        robot = beh.robot
        active = {c.frame: c for c in beh.controller.contacts}
        step = {}
        for name, frame in beh.tracked_contacts():
            M = robot.data.oMf[robot.frame_id(frame)]
            c = active.get(frame)
            pred = np.zeros(6)
            if c is not None:
                pred[getattr(c, "_row_index", None) or list(c.rows)] = res.forces[c.name]
            step[name] = (M.translation.copy(), M.rotation.copy(), c is not None,
                          c.activation if c is not None else 0.0, pred)
        seen.append((step, res.status))

    monkeypatch.setattr(RunLog, "record", spy)
    return seen


def _check(log, seen):
    assert len(seen) == len(log["t"])
    for k, name in enumerate(("pos", "rot", "active", "activation", "f_pred")):
        for contact in log.contact_names:
            ref = np.array([step[contact][k] for step, _ in seen])
            np.testing.assert_array_equal(log[f"{contact}/{name}"], ref, err_msg=f"{contact}/{name}")
    # the statuses were left pending by the log: evaluated now, from each step's own problem
    np.testing.assert_array_equal(log["min_margin"], [st.min_contact_margin() for _, st in seen])
    for name in log.task_names:
        np.testing.assert_array_equal(log[f"res/{name}"], [st.task_residuals.get(name, np.nan) for _, st in seen])


def test_the_derived_keys_of_a_walk_equal_the_loops_reading(monkeypatch):
    """One step of a walk (both feet in stance, the ramp-out, the swing, the touch-down): the
    contacts' layout changes, their activations ramp, tasks come and go (NaN residuals)."""
    seen = _spy_record(monkeypatch)
    beh = Walk(wbc.load_robot("talos"), steps=1)
    run = Runner(beh, RunConfig(duration=1.9, quiet=True, baseline=False))
    m = run.run()
    assert m["steps"] == 1 and not m["fell"]
    log = run.log
    active = log["right_foot/active"] if not log["right_foot/active"].all() else log["left_foot/active"]
    assert not active.all() and active.any()  # a foot left the ground and came back
    assert any(np.isnan(log[f"res/{n}"]).any() for n in log.task_names)  # the swing task came and went
    _check(log, seen)


def test_frames_are_read_in_the_loop_when_the_robot_is_not_at_the_logged_state(monkeypatch):
    """A behaviour that leaves its robot's model at another array than the loop's q (here a
    copy: the same numbers) gets its frames read at each step, not recomputed after the run."""
    seen = _spy_record(monkeypatch)

    class Elsewhere(Stand):
        def update(self, t, q, v, plant):
            super().update(t, q, v, plant)
            self.robot.update(q.copy(), v.copy(), force=True)

    run = Runner(Elsewhere(wbc.load_robot("talos")), RunConfig(duration=0.05, quiet=True, baseline=False))
    run.run()
    _check(run.log, seen)


def test_a_tracked_list_changed_during_the_run_is_refused():
    class Changing(Stand):
        calls = 0

        def tracked_contacts(self):
            Changing.calls += 1
            out = super().tracked_contacts()
            return out if Changing.calls < 3 else out[:1]

    with pytest.raises(ValueError, match="tracked_contacts\\(\\) changed during the run"):
        Runner(Changing(wbc.load_robot("talos")), RunConfig(duration=0.02, quiet=True, baseline=False)).run()


def test_the_plants_contact_force_is_its_contact_wrenchs_force():
    """``PyBulletPlant.contact_force`` (from PyBullet's tuples, before any parse) against
    ``contact_wrench[:3]`` (the parsed arrays) at each step of a walk's first step: both feet
    loaded, one, and a foot without contact (zero)."""
    beh = Walk(wbc.load_robot("talos"), steps=1)
    robot = beh.robot
    cases = {"both": 0, "one": 0}
    compare = []

    run = Runner(beh, RunConfig(duration=1.4, quiet=True, baseline=False))
    plant = run.plant
    step = plant.step

    def checked_step(tau):
        step(tau)
        loaded = 0
        for side in ("left", "right"):
            frame = robot.feet[side]
            M = robot.frame_placement(frame)
            f = plant.contact_force(frame, M)  # before the parse: from the raw tuples
            w = plant.contact_wrench(frame, M)  # parses this step's points
            compare.append((f, w[:3]))
            assert plant.contact_force(frame, M).tolist() == w[:3].tolist()  # after the parse: the same path
            loaded += bool(w[2])
        cases["both" if loaded == 2 else "one"] += 1

    plant.step = checked_step
    run.run()
    assert cases["both"] > 100 and cases["one"] > 100
    for f, w in compare:
        assert f.tolist() == w.tolist()


def test_the_contact_points_of_many_steps_parse_as_each_step_alone():
    """``parse_contact_points_many`` (the log's after-the-run pass) against
    ``parse_contact_points`` of each step: the same arrays to the last bit, steps without a
    contact included."""
    from sims.plant import PyBulletPlant, parse_contact_points, parse_contact_points_many

    robot = wbc.load_robot("talos")
    plant = PyBulletPlant(robot)
    q = robot.q_reference("half_sitting")
    q[2] += 0.02  # a short fall onto the feet: steps with no contact, then with
    plant.reset(q)
    steps = []
    for _ in range(60):
        plant.step(np.zeros(len(robot.actuated_joint_names)))
        steps.append(plant.raw_contact_points())
    assert not steps[0] and max(len(s) for s in steps) >= 2
    for one, many in zip([parse_contact_points(s, plant.body) for s in steps], parse_contact_points_many(steps, plant.body)):
        for a, b in zip(one, many):
            assert a.dtype == b.dtype and a.shape == b.shape
            np.testing.assert_array_equal(a, b)
