"""Cleaning a window (§V-E): hybrid motion/force control of a hand, standing and walking.

The model-level tests check the pieces (the 1-D normal contact, the in-plane task, the
double-support shear task, one QP step of the hybrid controller); the simulation tests check
the outcomes measured in the plant: the normal force on the glass within ±25 % of its
reference after the approach (every step, unfiltered), only the sponge touching the glass, the
in-plane path error, no lost contact, no fall.
"""

from __future__ import annotations

import numpy as np
import pytest

import wbc
from contacts import stack_inequalities
from sims.behaviours import BEHAVIOURS
from sims.behaviours.window import NormalContact, PlanarPositionTask, Window
from sims.runner import RunConfig, Runner
from tasks import FootShearTask
from wbc.formulation import contact_inequalities
from wbc.robot import WORLD_ALIGNED

FORCE = 20.0


@pytest.fixture(scope="module")
def talos():
    return wbc.load_robot("talos")


@pytest.fixture(scope="module")
def window_beh():
    return Window(wbc.load_robot("talos"), steps=0)


def run_window(**kwargs):
    beh = Window(wbc.load_robot("talos"), force=FORCE, **kwargs)
    beh.pushes = []
    runner = Runner(beh, RunConfig(duration=beh.duration, quiet=True))
    metrics = runner.run()
    return beh, metrics, runner.log


# ------------------------------------------------------------------ model level
def test_window_is_registered():
    assert BEHAVIOURS["window"] is Window


def test_normal_contact_constrains_only_the_normal_direction(talos):
    robot = talos
    q = robot.q_reference("half_sitting")
    robot.update(q, np.zeros(robot.nv))
    n = np.array([0.0, 1.0, 0.0])
    c = NormalContact("gripper_right_base_link", n, f_min=1.0, f_max=80.0).bind(robot)
    assert c.dim == 1 and c.component_names == ("Fz",)
    J = robot.frame_jacobian("gripper_right_base_link", WORLD_ALIGNED)[:3]
    np.testing.assert_allclose(c.jacobian(robot), (n @ J)[None, :])
    assert c.drift(robot).shape == (1,)
    # unilateral with bounds, scaled by the §IV activation (the QP's cached blocks agree)
    C, d = c.inequalities()
    np.testing.assert_allclose(C @ [-20.0] <= d, True)
    assert not np.all(C @ [-90.0] <= d) and not np.all(C @ [5.0] <= d)
    c.activation = 0.5
    C2, d2 = contact_inequalities([c])
    np.testing.assert_allclose(d2, 0.5 * d)
    np.testing.assert_allclose(stack_inequalities([c])[1], 0.5 * d)
    assert c.margins(np.array([-20.0]))["normal"] == pytest.approx(20.0 - 0.5)
    assert c.satisfied(np.array([-20.0])) and not c.satisfied(np.array([-50.0]))


def test_planar_task_ignores_the_normal_direction(talos):
    robot = talos
    q = robot.q_reference("half_sitting")
    robot.update(q, np.zeros(robot.nv))
    P = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    task = PlanarPositionTask("gripper_right_base_link", P, kp=100.0).bind(robot)
    p = robot.frame_placement("gripper_right_base_link").translation
    task.set_target(p + np.array([0.0, 0.3, 0.0]))  # only along the normal: no error
    np.testing.assert_allclose(task.error(robot), 0.0, atol=1e-12)
    task.set_target(p + np.array([0.01, 0.3, -0.02]), velocity=[0.1, 5.0, 0.2])
    np.testing.assert_allclose(task.error(robot), [0.01, -0.02], atol=1e-12)
    np.testing.assert_allclose(task.vel_ref, [0.1, 0.2])
    J = robot.frame_jacobian("gripper_right_base_link", WORLD_ALIGNED)[:3]
    np.testing.assert_allclose(task.jacobian(robot), P @ J)


def test_foot_shear_task_splits_the_shear_by_load(window_beh):
    beh = window_beh
    robot = beh.robot
    robot.update(robot.q_reference("half_sitting"), np.zeros(robot.nv))
    left, right = beh.contacts["left"], beh.contacts["right"]
    task = FootShearTask(left, right)
    task.loads = (100.0, 300.0)
    G, target = task.rows(robot, [left, right])
    assert G.shape == (2, 12) and np.all(target == 0)
    # the same friction use on both soles (shear ∝ load) satisfies it; a squeeze does not
    f = np.zeros(12)
    f[[0, 1, 2]] = [10.0, -5.0, -100.0]
    f[[6, 7, 8]] = [30.0, -15.0, -300.0]
    np.testing.assert_allclose(G @ f, 0.0, atol=1e-9)
    squeeze = np.zeros(12)
    squeeze[1], squeeze[7] = -20.0, 20.0
    assert np.linalg.norm(G @ squeeze) > 1.0


def test_design_time_ik_puts_the_fingertips_square_to_the_glass(window_beh):
    ik = window_beh.ik_report
    for key in ("pre_contact", "centre"):
        assert ik[key]["position_error_m"] < 2e-3
        assert ik[key]["axis_error_deg"] < 1.0
        assert ik[key]["static_torque_ratio"] < 0.8  # 20 N push + gravity within the arm's limits
    np.testing.assert_allclose(window_beh.hand_R[:, 2], window_beh.normal, atol=1e-9)


def test_one_qp_step_gives_the_commanded_normal_force(window_beh):
    """Hybrid control in the QP: with the hand's 1-D contact active, the predicted normal force
    is the force task's target (exactly when the task is hard; near it as the behaviour's soft
    task, from a state where the other tasks pull hard) while the in-plane task accelerates the
    fingertips along the glass and the contact keeps them from moving along the normal."""
    beh = window_beh
    robot, ctrl = beh.robot, beh.controller
    q = beh.q_centre.copy()
    robot.update(q, np.zeros(robot.nv))
    beh.hand_contact.activation = 1.0
    ctrl.add_contact(beh.hand_contact)
    ctrl.add_task(beh.force_task)
    ctrl.add_task(beh.wipe)
    ctrl.add_task(beh.hand_orientation)
    try:
        beh.force_task.set_target({"Fz": -FORCE})
        p = robot.frame_placement(beh.hand_frame).translation
        beh.wipe.set_target(p + np.array([0.005, 0.0, 0.0]))
        for hard, tol in ((True, 1e-4), (False, 0.15 * FORCE)):
            beh.force_task.hard = hard
            ctrl.reset()
            res = ctrl.compute(q, np.zeros(robot.nv))
            assert res.status.ok
            assert res.forces[beh.hand_contact.name][0] == pytest.approx(-FORCE, abs=tol)
            # the in-plane task accelerates the fingertips along x (kp · 5 mm = 2 m/s²), not along n
            J = robot.frame_jacobian(beh.hand_frame, WORLD_ALIGNED)[:3]
            acc = J @ res.qdd + robot.frame_drift(beh.hand_frame, WORLD_ALIGNED)[:3]
            assert acc[0] > 1.0
            assert abs(beh.normal @ acc) < 1e-6
    finally:
        beh.force_task.hard = False
        for t in (beh.force_task, beh.wipe, beh.hand_orientation):
            ctrl.remove_task(t)
        ctrl.remove_contact(beh.hand_contact)


def test_sliding_contact_carries_the_kinetic_friction(talos):
    """With friction μ the contact's row is the force direction n − μ ŝ of the touching point
    (offset r along −n), ŝ the sliding direction; the drift keeps nᵀ p̈ = 0 for the expected
    tangential acceleration."""
    robot = talos
    q = robot.q_reference("half_sitting")
    v = np.zeros(robot.nv)
    v[6:] = 0.3
    robot.update(q, v)
    n = np.array([0.0, 1.0, 0.0])
    frame, mu, r = "gripper_right_base_link", 0.2, 0.045
    c = NormalContact(frame, n, friction=mu, offset=r, slip_eps=1e-3).bind(robot)
    c.slip_velocity = np.array([0.1, 0.0, 0.0])
    J = robot.frame_jacobian(frame, WORLD_ALIGNED)
    o = -r * n
    s = np.array([1.0, 0.0, 0.0])
    Jt = J[:3] - np.array([[0, -o[2], o[1]], [o[2], 0, -o[0]], [-o[1], o[0], 0]]) @ J[3:]
    np.testing.assert_allclose(c.jacobian(robot)[0], n @ J[:3] - mu * s @ Jt, atol=1e-12)
    np.testing.assert_allclose(c.friction_force(robot, -20.0), [mu * 20.0, 0.0, 0.0])
    qdd = np.linspace(-1.0, 1.0, robot.nv)
    c.qdd_estimate = qdd
    d = robot.frame_drift(frame, WORLD_ALIGNED)[:3]
    # J_c q̈ + drift = nᵀ(J q̈ + J̇q̇) at the estimated q̈: the normal constraint
    assert (c.jacobian(robot) @ qdd + c.drift(robot))[0] == pytest.approx(n @ (J[:3] @ qdd + d), abs=1e-9)
    # slow sliding: Coulomb's law regularised below slip_eps
    c.slip_velocity = np.array([0.0, 0.0, 1e-4])
    np.testing.assert_allclose(c.friction_force(robot, -20.0), [0.0, 0.0, mu * 20.0 * 0.1], atol=1e-12)


def test_the_sponge_is_a_collision_shape_of_the_hand_in_the_plant(window_beh):
    import pybullet as pb

    from sims.plant import PyBulletPlant

    beh = window_beh
    assert [e["name"] for e in beh.robot.extra_collisions] == ["right_sponge"]
    with PyBulletPlant(beh.robot) as plant:
        link = plant.link_index[beh.robot.hands["right"]]
        shapes = plant.client.getCollisionShapeData(plant.body, link)
        spheres = [sh for sh in shapes if sh[2] == pb.GEOM_SPHERE]
        assert len(spheres) == 1 and spheres[0][3][0] == pytest.approx(beh.standoff)
        assert any("sponge" in n for n in plant.urdf_notes)
    # the contact frame is the ball's centre
    assert beh.hand_contact.offset == beh.standoff and beh.hand_contact.friction == beh.window_friction


# ------------------------------------------------------------------ in the plant
@pytest.fixture(scope="module")
def wiping():
    """Reach, compliant approach, force ramp, 0.5 s of wiping circles standing, then two steps
    along the window while wiping (one run for all the plant-level tests: the file stays fast)."""
    return run_window(steps=2, stand_wipe=0.5, end_wipe=0.0)


def test_wipe_holds_the_normal_force(wiping):
    beh, m, log = wiping
    assert not m["fell"]
    assert m["t_touch_s"] is not None, "the plant never reported the touch"
    assert m["qp_failures"] == 0
    # measured in the plant after the approach, every control step, unfiltered: within ±25 %
    # of 20 N, standing and walking
    assert m["normal_force_within_25pct"] == 1.0
    assert m["normal_force_within_25pct_walking"] == 1.0
    assert m["normal_force_max_deviation_pct"] < 25.0
    assert abs(m["normal_force_mean_n"] - FORCE) < 0.05 * FORCE
    assert not m["lost_contact"]
    # only the sponge (a collision shape of the gripper link) touched the glass, never a fingertip
    assert set(m["hand_touching_links"]) == {beh.robot.hands["right"]}
    # the glass's friction on the sliding sponge: at its Coulomb limit, as modelled
    assert 0.9 < m["hand_friction_use"] < 1.05


def test_wipe_follows_the_path(wiping):
    beh, m, log = wiping
    # the README's figures are the full command's (RMS 1.2 mm, max 2.7 mm: tests/test_readme_runs.py);
    # this shortened run averages over less wiping after the first circle's transient (measured
    # 1.4 / 2.6 mm): held to 2 mm RMS, 3 mm max
    assert m["path_error_rms_m"] < 2e-3
    assert m["path_error_max_m"] < 3e-3
    # the hand really slid: it covered most of a circle of radius 7 cm on the glass
    t = log["t"]
    wiping_ = t >= beh.t_touch + beh.t_press
    pos = log[f"{beh.side}_hand/pos"][wiping_]
    assert np.ptp(pos[:, 2]) > 0.1
    # ... on the glass plane (no drift through or away from it)
    assert np.ptp(pos @ beh.normal) < 0.01
    assert m["max_foot_slip_m"] < 5e-3


def test_hand_contact_is_made_compliantly_and_ramped_in(wiping):
    """§IV: low-gain approach; the contact's force bounds and the force target ramp in."""
    beh, m, log = wiping
    t = log["t"]
    name = f"{beh.side}_hand"
    active = log[f"{name}/active"]
    first = int(np.flatnonzero(active)[0])
    assert t[first] == pytest.approx(beh.t_touch)
    assert -log[f"{name}/f_pred"][first, 2] < 1.0
    act = log[f"{name}/activation"][first : first + 400]
    assert act[0] < 0.05 and act[-1] == 1.0 and np.all(np.diff(act) >= 0)
    ref = log["ref/hand_force"][first : first + int(beh.t_press / 1e-3)]
    assert np.all(np.diff(ref) >= -1e-9) and ref[-1] == pytest.approx(FORCE, rel=1e-3)


def test_window_plot_is_written(wiping, tmp_path):
    beh, m, log = wiping
    beh.plots(log, tmp_path)
    assert (tmp_path / "window.png").stat().st_size > 20_000


def test_walks_two_steps_while_wiping(wiping):
    beh, m, log = wiping
    assert not m["fell"]
    assert m["steps"] == 2
    assert m["forward_m"] > 0.12  # 2 steps of 0.15 m, the last one squaring the feet
    assert m["max_foot_slip_m"] < 5e-3
    assert m["path_error_rms_walking_m"] < 2e-3  # as standing (measured 1.5 mm)
    # the circles' centre travelled with the body
    t = log["t"]
    x = log[f"{beh.side}_hand/pos"][:, 0]
    assert x[-1] - x[np.searchsorted(t, beh.t_walk)] > 0.08


def test_metrics_are_pure(wiping):
    """The metrics computed again from the same run are the same: the walk's touch-downs are
    put on the run's clock in copies (the walk's own records stay on its clock), where the
    log's foot contact comes back on (the schedule adds the contact at the touch-down)."""
    beh, m, log = wiping
    own = [dict(td) for td in beh.gait.touchdowns]
    again = [beh.metrics(log, fell=False, fell_at=None, wall_time=0.0) for _ in range(2)]
    assert again[0]["touchdowns"] == again[1]["touchdowns"] == m["touchdowns"]
    assert beh.gait.touchdowns == own  # unchanged by computing the metrics
    assert len(m["touchdowns"]) == 2
    t = log["t"]
    for td, mine in zip(m["touchdowns"], own):
        assert td["t"] == pytest.approx(mine["t"] + beh.t_walk)
        active = log[f"{td['side']}_foot/active"].astype(bool)
        back_on = np.flatnonzero(active[1:] & ~active[:-1]) + 1  # the log's steps where the contact is added
        assert np.min(np.abs(t[back_on] - td["t"])) <= 1.5e-3, (td, t[back_on])
