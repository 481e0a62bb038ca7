"""KeepBehindTask, PlanarPositionTask, AxisTask, AngularMomentumTask and NormalContact against
finite differences of their coordinates along q(t) = q ⊕ t q̇ (q̈ = 0; Pinocchio's own forward
kinematics and centroidal momentum on a separate Data): J q̇ = ẋ and J̇q̇ = ẍ."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import wbc
from contacts import NormalContact
from tasks import AngularMomentumTask, AxisTask, KeepBehindTask, PlanarPositionTask
from tests.reference import random_state

H = 1e-4
FRAME = "gripper_right_base_link"


@pytest.fixture(scope="module")
def robot():
    return wbc.load_robot("talos")


def rel_err(a, b) -> float:
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)) / max(np.linalg.norm(b), 1e-9))


def placement(robot, q, frame=FRAME) -> pin.SE3:
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    return data.oMf[robot.model.getFrameId(frame)].copy()


def fd(robot, q, v, x):
    """(ẋ, ẍ) of the coordinate x(q) along q ⊕ t v by central differences."""
    xp, x0, xm = (np.asarray(x(pin.integrate(robot.model, q, s * H * v)), float) for s in (1, 0, -1))
    return (xp - xm) / (2 * H), (xp - 2 * x0 + xm) / H**2


def states(robot, n=2, seed=3):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        q, v = random_state(robot, rng, speed=1.5)
        robot.update(q, v)
        yield q, v


def test_keep_behind_task_rows(robot):
    d = np.array([1.0, 0.5, 0.0]) / np.linalg.norm([1.0, 0.5, 0.0])
    task = KeepBehindTask(FRAME, name="keep", margin=0.02, direction=d).bind(robot)
    for q, v in states(robot):
        dx, ddx = fd(robot, q, v, lambda qq: [d @ placement(robot, qq).translation])
        assert rel_err(task.jacobian(robot) @ v, dx) < 1e-6
        assert rel_err(task.drift(robot), ddx) < 1e-5
        x = d @ placement(robot, q).translation
        assert task.x(robot) == pytest.approx(x, abs=1e-12)
        task.x_max = x + 0.05  # clear of the bound by more than the margin: no pull
        assert task.error(robot)[0] == 0.0
        task.x_max = x + 0.005  # within the margin: pulled back to x_max − margin
        assert task.error(robot)[0] == pytest.approx(0.005 - 0.02, abs=1e-12)


def test_planar_position_task_rows(robot):
    P = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    task = PlanarPositionTask(FRAME, P).bind(robot)
    for q, v in states(robot):
        dx, ddx = fd(robot, q, v, lambda qq: P @ placement(robot, qq).translation)
        assert rel_err(task.jacobian(robot) @ v, dx) < 1e-6
        assert rel_err(task.drift(robot), ddx) < 1e-5
        p = placement(robot, q).translation
        task.set_target(p + np.array([0.1, 0.3, -0.2]))
        np.testing.assert_allclose(task.error(robot), [0.1, -0.2], atol=1e-12)
    with pytest.raises(wbc.WbcError, match="m x 3"):
        PlanarPositionTask(FRAME, np.eye(2))


def test_axis_task_rows(robot):
    """Rows of the angular velocity on the tangents; the error is sin θ about z × a."""
    a = np.array([0.0, 1.0, 0.0])
    P = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    task = AxisTask(FRAME, a, P).bind(robot)
    model, data = robot.model, robot.model.createData()
    fid = robot.model.getFrameId(FRAME)

    def omega(qq, v):
        return pin.computeFrameJacobian(model, data, qq, fid, pin.LOCAL_WORLD_ALIGNED)[3:] @ v

    for q, v in states(robot):
        qp, qm = (pin.integrate(model, q, s * H * v) for s in (1, -1))
        w_fd = pin.log3(placement(robot, qp).rotation @ placement(robot, qm).rotation.T) / (2 * H)
        assert rel_err(task.jacobian(robot) @ v, P @ w_fd) < 1e-6
        assert rel_err(task.drift(robot), P @ (omega(qp, v) - omega(qm, v)) / (2 * H)) < 1e-5
        # the error, back in 3-D (the tangents span the plane ⟂ a), is the rotation vector of
        # size sin θ that turns z onto a
        z = placement(robot, q).rotation[:, 2]
        w = P.T @ task.error(robot)
        theta = np.arcsin(np.linalg.norm(w))
        if z @ a < 0:
            theta = np.pi - theta
        np.testing.assert_allclose(pin.exp3(theta * w / np.linalg.norm(w)) @ z, a, atol=1e-9)


def test_angular_momentum_task_rows(robot):
    model, data = robot.model, robot.model.createData()
    m = pin.computeTotalMass(model)
    task = AngularMomentumTask(robot)
    for q, v in states(robot):
        k = pin.computeCentroidalMomentum(model, data, q, v).angular / m
        np.testing.assert_allclose(task.jacobian(robot) @ v, k, atol=1e-12)
        np.testing.assert_allclose(task.velocity(robot), k, atol=1e-12)
        qp, qm = (pin.integrate(model, q, s * H * v) for s in (1, -1))
        kdot = (pin.computeCentroidalMomentum(model, data, qp, v).angular
                - pin.computeCentroidalMomentum(model, data, qm, v).angular) / (2 * H * m)
        assert rel_err(task.drift(robot), kdot) < 1e-5
        np.testing.assert_allclose(task.desired_acceleration(robot), -task.kd * k, atol=1e-12)


def test_normal_contact_rows(robot):
    """Without friction: the row and drift of nᵀ p (plus the damping term); with friction μ: the
    row nᵀ J_p − μ ŝᵀ J_t and the drift nᵀ p̈ + μ ŝᵀ(expected − p̈) of the docstring, ŝ from the
    touching point's velocity (a body point at −offset n), all by finite differences."""
    n = np.array([0.0, -1.0, 0.0])
    r, mu, damping = 0.045, 0.3, 5.0
    for q, v in states(robot):
        p = lambda qq: placement(robot, qq).translation  # noqa: E731
        R0 = placement(robot, q).rotation
        tip = lambda qq: p(qq) + placement(robot, qq).rotation @ R0.T @ (-r * n)  # noqa: E731
        dp, ddp = fd(robot, q, v, p)
        c = NormalContact(FRAME, n, damping=damping).bind(robot)
        assert rel_err(c.jacobian(robot)[0] @ v, n @ dp) < 1e-6
        assert c.drift(robot)[0] == pytest.approx(n @ ddp + damping * n @ dp, rel=1e-4)
        f = NormalContact(FRAME, n, friction=mu, offset=r, slip_eps=1e-3).bind(robot)
        f.expected_acceleration = np.array([0.2, 0.0, -0.1])
        vt = fd(robot, q, v, tip)[0]
        vt -= (n @ vt) * n
        s = vt / max(np.linalg.norm(vt), 1e-3)
        np.testing.assert_allclose(f.slip_direction(robot), s, atol=1e-6)
        Jv = f.jacobian(robot)[0] @ v
        assert Jv == pytest.approx(n @ dp - mu * s @ fd(robot, q, v, tip)[0], rel=1e-5)
        assert f.drift(robot)[0] == pytest.approx(n @ ddp + mu * s @ (f.expected_acceleration - ddp), rel=1e-4)
    with pytest.raises(wbc.WbcError, match="normal"):
        NormalContact(FRAME, np.zeros(3))
