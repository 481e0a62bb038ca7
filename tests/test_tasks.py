"""Motion tasks: the stacked PD law of the formulation against each task's own compute()."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import wbc
from contacts import foot_contact
from tasks import ComTask, FrameOrientationTask, FramePoseTask, FramePositionTask, PostureTask
from wbc.formulation import build_problem


class DampedOnly(FramePositionTask):
    """Its own f* (no stiffness): the formulation must call its compute."""

    def desired_acceleration(self, robot, J=None):
        return -3.0 * (J @ robot.v)


class OffsetJacobianPose(FramePoseTask):
    """Its own Jacobian (scaled): the stacked law must use it, through MotionTask.pd_terms."""

    def jacobian(self, robot):
        return 0.5 * super().jacobian(robot)


class ScaledVelocityPosture(PostureTask):
    """Its own ẋ: PostureTask.compute reads velocity(), so the stacked law (J q̇) does not apply."""

    def velocity(self, robot):
        return 2.0 * super().velocity(robot)


@pytest.fixture(scope="module")
def robot():
    return wbc.load_robot("talos")


def test_stacked_pd_law_equals_each_tasks_compute(robot):
    rng = np.random.default_rng(3)
    q = robot.q_reference()
    q[7:] += 0.05 * rng.standard_normal(robot.nq - 7)
    v = 0.3 * rng.standard_normal(robot.nv)
    robot.update(q, v)
    joints = [robot.actuated_joint_names[i] for i in (0, 3, 7, 20)]  # not contiguous: index arrays
    pose_target = pin.SE3(robot.frame_placement("gripper_left_base_link"))
    pose_target.translation += 0.02
    tasks = [
        ComTask(robot.com + 0.01, axes="xy", kp=30.0),
        FrameOrientationTask("torso_2_link", np.eye(3), kp=[10.0, 20.0, 30.0]),
        FramePoseTask("gripper_left_base_link", pose_target, kp=40.0, name="pose"),
        FramePositionTask("head_2_link", robot.frame_placement("head_2_link").translation + 0.01, kp=5.0, kd=1.0),
        PostureTask(robot, robot.q_reference(), joints=joints, kp=8.0, name="some_joints"),
        DampedOnly("gripper_right_base_link", robot.frame_placement("gripper_right_base_link").translation, name="damped"),
        OffsetJacobianPose("right_sole_link", pin.SE3(robot.frame_placement("right_sole_link")), name="scaled_pose"),
        ScaledVelocityPosture(robot, robot.q_reference(), name="scaled_posture"),
    ]
    tasks[0].set_target(robot.com + 0.01, np.array([0.1, -0.2, 0.0]), np.array([0.3, 0.1, 0.0]))
    tasks[2].set_target(pose_target, np.arange(6) * 0.1, np.arange(6) * -0.2)
    stackable = {t.name: t.pd_law for t in tasks}
    assert stackable == {"com": True, "torso_2_link": True, "pose": True, "head_2_link": True, "some_joints": True,
                         "damped": False, "scaled_pose": True, "scaled_posture": False}
    contacts = [foot_contact(robot, "left")]
    prob = build_problem(robot, contacts, tasks)
    for task, rows in zip(tasks, prob.tasks):
        J, drift, f_star = task.compute(robot)
        assert rows.task is task
        np.testing.assert_array_equal(rows.J, J)
        np.testing.assert_array_equal(rows.drift, drift)
        np.testing.assert_allclose(rows.f_star, f_star, rtol=1e-12, atol=1e-12, err_msg=task.name)
        # and the rows: Y = J M Sᵀ, r = f* − J̇q̇ − J q̈₀
        np.testing.assert_allclose(rows.Y, J @ prob.MS, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(rows.r, f_star - drift - J @ prob.cd.qdd0, rtol=1e-10, atol=1e-10)


def test_a_task_with_its_own_law_declares_no_pd_law(robot):
    """Redefining a method of the law (``law_methods``) turns ``pd_law`` off unless the class
    declares it; a declaration wins."""
    assert not DampedOnly.pd_law and not ScaledVelocityPosture.pd_law
    assert OffsetJacobianPose.pd_law and PostureTask.pd_law

    class DeclaredPD(FramePositionTask):
        pd_law = True

        def desired_acceleration(self, robot, J=None):
            return super().desired_acceleration(robot, J)

    assert DeclaredPD.pd_law
