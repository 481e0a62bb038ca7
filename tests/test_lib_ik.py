"""wbc.ik.solve_ik against forward kinematics: the frames it reports reached are where Pinocchio's
own forward kinematics puts them, unreachable targets are reported, bad names are refused."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import wbc
from wbc.ik import AxisTarget, ComTarget, FrameTarget, Posture, solve_ik


@pytest.fixture(scope="module")
def robot():
    return wbc.load_robot("talos")


def fk(robot, q, frame) -> pin.SE3:
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    return data.oMf[robot.model.getFrameId(frame)]


def test_feet_six_d_targets_with_fixed_base(robot):
    """Both soles moved (a few cm, a few degrees) with the base held: FK meets the 6-D targets."""
    q0 = robot.q_reference("half_sitting")
    targets = []
    for side, dy, yaw in (("left", 0.03, 0.1), ("right", -0.02, -0.05)):
        M = fk(robot, q0, robot.feet[side])
        T = pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.05, yaw) @ M.rotation, M.translation + np.array([0.02, dy, 0.03]))
        targets.append(FrameTarget(robot.feet[side], T, hard=True))
    q, res = solve_ik(robot, q0, targets, fixed_base=True, iterations=100)
    assert res.converged
    np.testing.assert_array_equal(q[:7], q0[:7])
    for t in targets:
        assert np.linalg.norm(pin.log6(fk(robot, q, t.frame).actInv(t.target)).vector) < 1e-8
        assert max(res.residuals[t.frame]) < 1e-8


def test_position_target_moves_only_the_given_joints(robot):
    q0 = robot.q_reference("half_sitting")
    arm = [f"arm_left_{i}_joint" for i in range(1, 8)]
    frame = robot.hands["left"]
    p = fk(robot, q0, frame).translation + np.array([0.10, 0.05, 0.15])
    q, res = solve_ik(robot, q0, [FrameTarget.position(frame, p, hard=True)], joints=arm)
    assert res.converged
    np.testing.assert_allclose(fk(robot, q, frame).translation, p, atol=1e-7)
    moved = np.flatnonzero(q != q0)
    arm_q = [robot.model.joints[robot.model.getJointId(j)].idx_q for j in arm]
    assert set(moved) <= set(arm_q)
    lo, hi = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
    assert np.all(q >= lo) and np.all(q <= hi)


def test_axis_and_com_targets(robot):
    """A soft axis target turns the hand's z axis onto the direction; the CoM reaches its point."""
    q0 = robot.q_reference("half_sitting")
    frame = robot.hands["right"]
    d = np.array([0.0, 1.0, 0.0])
    feet = [FrameTarget(robot.feet[s], fk(robot, q0, robot.feet[s]), hard=True) for s in ("left", "right")]
    c0 = pin.centerOfMass(robot.model, robot.model.createData(), q0)
    com = ComTarget([c0[0] + 0.03, c0[1] - 0.02, None], weight=10.0)
    q, res = solve_ik(robot, q0, feet + [AxisTarget(frame, d, weight=3.0)], com=com,
                      posture=Posture(q0, 1e-3))
    assert res.converged
    z = fk(robot, q, frame).rotation[:, 2]
    assert np.degrees(np.arccos(np.clip(z @ d, -1, 1))) < 0.5
    assert res.residuals[frame][1] == pytest.approx(np.arccos(np.clip(z @ d, -1, 1)), abs=1e-12)
    c = pin.centerOfMass(robot.model, robot.model.createData(), q)
    np.testing.assert_allclose(c[:2], [c0[0] + 0.03, c0[1] - 0.02], atol=2e-3)
    assert res.com_error == pytest.approx(np.linalg.norm(c[:2] - [c0[0] + 0.03, c0[1] - 0.02]), abs=1e-12)


def test_upper_bound_target_is_one_sided(robot):
    """A knee bound behind its current place is met (x ≤ bound); one ahead of it moves nothing."""
    q0 = robot.q_reference("half_sitting")
    knee = "leg_left_4_link"
    x0 = fk(robot, q0, knee).translation[0]
    feet = [FrameTarget(robot.feet[s], fk(robot, q0, robot.feet[s]), hard=True) for s in ("left", "right")]
    bound = FrameTarget.position(knee, [x0 - 0.04, 0, 0], weight=10.0, upper_bound=True)
    bound.mask = (1, 0, 0, 0, 0, 0)
    q, res = solve_ik(robot, q0, feet + [bound], posture=Posture(q0, 1e-3))
    assert fk(robot, q, knee).translation[0] <= x0 - 0.04 + 1e-3
    ahead = FrameTarget(knee, pin.SE3(np.eye(3), np.array([x0 + 0.1, 0, 0])), mask=(1, 0, 0, 0, 0, 0), upper_bound=True)
    q2, res2 = solve_ik(robot, q0, feet + [ahead], posture=Posture(q0, 1e-3))
    np.testing.assert_allclose(q2, q0, atol=1e-9)
    assert res2.residuals[knee] == (0.0, 0.0) and res2.converged


def test_extra_residual(robot):
    """An extra residual (finite-difference Jacobian) is minimised: one joint driven to a value."""
    q0 = robot.q_reference("half_sitting")
    iq = robot.model.joints[robot.model.getJointId("arm_left_4_joint")].idx_q
    q, res = solve_ik(robot, q0, [], joints=["arm_left_4_joint"], extra=lambda q: np.array([q[iq] + 1.0]))
    assert q[iq] == pytest.approx(-1.0, abs=1e-6)
    assert res.cost < 1e-12 and res.converged
    # a residual that pulls the joint beyond its position limit: it stops at the limit, the
    # constrained optimum, and the solve reports convergence (the clipped motion vanished)
    lo = robot.model.lowerPositionLimit[iq]
    q, res = solve_ik(robot, q0, [], joints=["arm_left_4_joint"], extra=lambda q: np.array([q[iq] - lo + 1.0]))
    assert q[iq] == lo and res.converged


def test_out_of_reach_reports_not_converged(robot):
    q0 = robot.q_reference("half_sitting")
    frame = robot.hands["left"]
    far = fk(robot, q0, frame).translation + np.array([2.0, 0.0, 0.0])
    arm = [f"arm_left_{i}_joint" for i in range(1, 8)]
    q, res = solve_ik(robot, q0, [FrameTarget.position(frame, far, hard=True)], joints=arm, iterations=60)
    assert not res.converged
    miss = np.linalg.norm(fk(robot, q, frame).translation - far)
    assert res.residuals[frame][0] == pytest.approx(miss, abs=1e-12)
    assert miss > 1.0  # an arm of well under 1 m cannot reach 2 m ahead


def test_bad_names_and_sizes(robot):
    q0 = robot.q_reference("half_sitting")
    with pytest.raises(wbc.UnknownFrameError, match="no_such_frame"):
        solve_ik(robot, q0, [FrameTarget.position("no_such_frame", np.zeros(3))])
    with pytest.raises(wbc.WbcError, match="no_such_joint"):
        solve_ik(robot, q0, [], joints=["no_such_joint"])
    with pytest.raises(wbc.DimensionError, match="q0"):
        solve_ik(robot, q0[:-1], [])
    with pytest.raises(wbc.DimensionError, match="posture weight"):
        solve_ik(robot, q0, [], posture=Posture(q0, np.ones(3)))
    with pytest.raises(wbc.WbcError, match="FrameTarget"):
        solve_ik(robot, q0, ["left_sole_link"])


def test_two_targets_on_one_frame_report_both_errors(robot):
    """A position and an axis target on the same frame: residuals[frame] holds the position
    error of the one and the angle of the other, as forward kinematics measures them."""
    q0 = robot.q_reference("half_sitting")
    arm = [f"arm_left_{i}_joint" for i in range(1, 8)]
    frame = robot.hands["left"]
    p = fk(robot, q0, frame).translation + np.array([0.05, 0.0, 0.05])
    d = np.array([0.0, 0.0, -1.0])
    q, res = solve_ik(robot, q0, [FrameTarget.position(frame, p, weight=10.0), AxisTarget(frame, d, weight=1.0)],
                      joints=arm, iterations=30)
    M = fk(robot, q, frame)
    assert res.residuals[frame][0] == pytest.approx(np.linalg.norm(M.translation - p), abs=1e-12)
    assert res.residuals[frame][1] == pytest.approx(np.arccos(np.clip(M.rotation[:, 2] @ d, -1, 1)), abs=1e-9)
    assert res.residuals[frame][0] > 0 or res.residuals[frame][1] > 0
