"""The PyBullet plant against independent references: Pinocchio's kinematics and ABA, the
weight of the robot, and the momentum balance (impulses of contacts, pushes and grasps). The
tests that hold for any plant of :mod:`sims.plants` run on both engines (``PLANTS``);
tests/test_mujoco_plant.py has MuJoCo's own."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import wbc
from sims.plant import PyBulletPlant
from sims.plants import make_plant
from sims.video import VideoRecorder
from wbc.exceptions import DimensionError, NonFiniteError, UnknownFrameError, WbcError

G = 9.81
# PyBullet keeps link frames relative to principal-axes COM frames it gets by diagonalising the
# URDF inertias: its link placements agree with Pinocchio to ~1e-7 (m, rad), not to round-off.
KIN_TOL = 1e-6
#: ... MuJoCo's body frames are the URDF link frames: its kinematics agrees to round-off
KIN_TOLS = {"pybullet": KIN_TOL, "mujoco": 1e-9}
#: the engines under the plant interface (sims.plants.make_plant)
PLANTS = ("pybullet", "mujoco")


@pytest.fixture(scope="module")
def robots():
    return {name: wbc.load_robot(name) for name in ("talos", "g1")}


def random_config(robot, rng, height=5.0):
    model = robot.model
    q = pin.neutral(model)
    q[:3] = [0.4, -0.3, height]
    quat = rng.normal(size=4)
    q[3:7] = quat / np.linalg.norm(quat)
    lo, hi = model.lowerPositionLimit[7:], model.upperPositionLimit[7:]
    q[7:] = lo + (hi - lo) * rng.uniform(0.15, 0.85, size=lo.size)  # inside PyBullet's joint limits
    return q


class PD:
    """Test scaffolding: joint PD toward a posture + gravity compensation.

    Gains are ω² and 2ω times each joint's *effective* inertia 1/(A⁻¹)_ii (the smallest one
    the joint sees), so the explicit PD stays stable at dt = 1 ms on light wrists.
    The gravity torques are the actuated part of the least-squares solution of
    Sᵀτ + J_cᵀ f = g with the frames ``contacts`` as 6-D contacts (default: both soles).
    rnea(q, 0, 0) alone is not enough standing (it leaves the legs short of the whole weight
    and the robot tips over); with no contact (free fall) the compensation is zero.
    """

    def __init__(self, robot, q_ref, *, omega=30.0, contacts=None):
        self.r, self.q_ref = robot, q_ref
        model = robot.model
        self.data = model.createData()
        A = pin.crba(model, self.data, q_ref)
        A = np.triu(A) + np.triu(A, 1).T
        inertia = 1.0 / np.diag(np.linalg.inv(A))[robot.actuated_dofs]
        self.kp, self.kd = omega**2 * inertia, 2 * omega * inertia
        frames = robot.feet.values() if contacts is None else contacts
        self.fids = [robot.frame_id(f) for f in frames]

    def gravity(self, q):
        model, data, r = self.r.model, self.data, self.r
        if not self.fids:
            return np.zeros(r.k)
        g = pin.computeGeneralizedGravity(model, data, q)
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        Jc = np.vstack([pin.getFrameJacobian(model, data, f, pin.LOCAL_WORLD_ALIGNED) for f in self.fids])
        return np.linalg.lstsq(np.hstack([r.S.T, Jc.T]), g, rcond=None)[0][: r.k]

    def __call__(self, q, v):
        return self.kp * (self.q_ref[7:] - q[7:]) - self.kd * v[6:] + self.gravity(q)


def com_velocity(robot, q, v):
    data = robot.model.createData()
    pin.centerOfMass(robot.model, data, q, v)
    return data.vcom[0].copy()


# ------------------------------------------------------------------ 1. conventions
@pytest.mark.parametrize("name", ["talos", "g1"])
def test_reset_state_round_trip_and_kinematics(robots, name):
    robot = robots[name]
    model = robot.model
    rng = np.random.default_rng(1)
    plant = PyBulletPlant(robot)
    q = random_config(robot, rng, height=1.3)
    v = rng.normal(size=model.nv)
    plant.reset(q, v)
    q2, v2 = plant.state()
    if np.dot(q2[3:7], q[3:7]) < 0:
        q2[3:7] *= -1
    np.testing.assert_allclose(q2, q, atol=1e-9)
    np.testing.assert_allclose(v2, v, atol=1e-9)

    # independent check: every URDF link frame and its COM velocity as PyBullet sees them
    # agree with Pinocchio's forward kinematics at (q, v)
    data = model.createData()
    pin.forwardKinematics(model, data, q, v)
    pin.updateFramePlacements(model, data)
    c = plant.client
    for lname, idx in plant.link_index.items():
        fid = model.getFrameId(lname, pin.FrameType.BODY)
        oMf = data.oMf[fid]
        got = plant.link_origin(lname)
        np.testing.assert_allclose(got.translation, oMf.translation, atol=KIN_TOL, err_msg=lname)
        np.testing.assert_allclose(got.rotation, oMf.rotation, atol=KIN_TOL, err_msg=lname)
        if idx == -1:
            lin, ang = c.getBaseVelocity(plant.body)
            com_local = plant._bMi.translation
        else:
            st = c.getLinkState(plant.body, idx, computeLinkVelocity=1, computeForwardKinematics=1)
            lin, ang = st[6], st[7]
            com_local = (plant._urdf_frame(idx).inverse() * plant._com_frame(idx)).translation
        vel = pin.getFrameVelocity(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        np.testing.assert_allclose(ang, vel.angular, atol=KIN_TOL, err_msg=lname)
        np.testing.assert_allclose(lin, vel.linear + np.cross(vel.angular, oMf.rotation @ com_local),
                                   atol=KIN_TOL, err_msg=lname)
    assert plant.mass == pytest.approx(pin.computeTotalMass(model), rel=1e-9)


# ------------------------------------------------------------------ 2. dynamics
#: one step's Δv/dt against ABA, relative: (whole v, the base's 6, the joints); None: not held
#: PyBullet: its re-based inertias and contact-free step agree to 1 %; MuJoCo (no damping, no
#: contact) to 1e-6 on the joints, and on the base to O(|ω| dt): it integrates the base's linear
#: velocity in world axes, read back in the base axes of the next step
ABA_TOLS = {"pybullet": (1e-2, 1e-2, None), "mujoco": (1e-4, None, 1e-6)}


@pytest.mark.parametrize("plant_name", PLANTS)
@pytest.mark.parametrize("name", ["talos", "g1"])
def test_one_step_matches_aba(robots, name, plant_name):
    """In the air, no contact: one step's Δv/dt is Pinocchio's forward dynamics."""
    robot = robots[name]
    model = robot.model
    data = model.createData()
    rng = np.random.default_rng(2)
    plant = make_plant(plant_name, robot)
    tol_all, tol_base, tol_joints = ABA_TOLS[plant_name]
    for _ in range(3):
        q = random_config(robot, rng)
        v = 0.2 * rng.normal(size=model.nv)
        tau = rng.uniform(-10, 10, size=robot.k)
        plant.reset(q, v)
        plant.step(tau)
        _, v_next = plant.state()
        a_plant = (v_next - v) / plant.dt
        a_ref = pin.aba(model, data, q, v, robot.S.T @ tau)
        assert np.linalg.norm(a_plant - a_ref) <= tol_all * np.linalg.norm(a_ref)
        if tol_base is not None:  # the base alone (gravity-dominated) as well
            assert np.linalg.norm(a_plant[:6] - a_ref[:6]) <= tol_base * np.linalg.norm(a_ref[:6]) + 1e-6
        if tol_joints is not None:
            assert np.linalg.norm(a_plant[6:] - a_ref[6:]) <= tol_joints * np.linalg.norm(a_ref[6:])


# ------------------------------------------------------------------ 3. standing
@pytest.mark.parametrize("name", ["talos", "g1"])
def test_standing_contact_forces_and_momentum_balance(robots, name):
    robot = robots[name]
    plant = PyBulletPlant(robot)
    q_ref = robot.q_reference("half_sitting")
    plant.reset(q_ref)
    ctrl = PD(robot, q_ref)
    for _ in range(1000):
        q, v = plant.state()
        plant.step(ctrl(q, v))
    q, v = plant.state()
    mg = pin.computeTotalMass(robot.model) * G
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)

    normal_sum = 0.0
    wrench_world = np.zeros(3)
    for frame in robot.feet.values():
        assert plant.links_in_contact(frame)
        points = plant.contact_points(frame)
        assert points and all(fn >= 0 for _, fn, _ in points)
        normal_sum += sum(fn for _, fn, _ in points)
        oMs = data.oMf[robot.frame_id(frame)]
        w = plant.contact_wrench(frame, oMs)
        # the force ON the robot points up along the sole normal; half-sitting puts the CoM
        # between the soles, so each carries a good share of the weight (about half: > 20 %)
        assert w[2] > 0.2 * mg
        cop = np.array([-w[4], w[3]]) / w[2]  # centre of pressure in the sole frame
        geom = robot.foot_geometry[frame]
        assert abs(cop[0]) <= geom.lx / 2 and abs(cop[1]) <= geom.ly / 2
        wrench_world += oMs.rotation @ w[:3]
    assert normal_sum == pytest.approx(mg, rel=0.05)
    assert wrench_world[2] == pytest.approx(mg, rel=0.05)
    np.testing.assert_allclose(wrench_world, plant.total_contact_force(), atol=1e-6)
    assert np.linalg.norm(q[:2] - q_ref[:2]) < 0.02  # it stood still
    for hand in robot.hands.values():
        assert not plant.links_in_contact(hand)

    # momentum balance with a horizontal push: Δ(m v_com) = Σ f_contact dt + F T − m g T
    # (checks the sign of the friction forces and the push impulse)
    force = np.array([0.3, -0.2, 0.0]) * mg
    plant.add_push(robot.feet["left"] if name == "g1" else "base_link", force, duration=0.1)
    p0 = plant.mass * com_velocity(robot, q, v)
    impulse = np.zeros(3)
    n = 150
    for _ in range(n):
        q, v = plant.state()
        plant.step(ctrl(q, v))
        impulse += plant.total_contact_force() * plant.dt
    q, v = plant.state()
    expected = impulse + force * 0.1 - np.array([0, 0, mg]) * n * plant.dt
    np.testing.assert_allclose(plant.mass * com_velocity(robot, q, v) - p0, expected, atol=1e-2)  # O(dt) discretisation
    assert abs(impulse[0]) > 0.05 * abs(force[0]) * 0.1  # friction did resist the push


# ------------------------------------------------------------------ 4. pushes
@pytest.mark.parametrize("plant_name", PLANTS)
def test_push_changes_velocity_by_impulse_over_mass(robots, plant_name):
    robot = robots["talos"]
    plant = make_plant(plant_name, robot)
    q_ref = robot.q_reference("half_sitting")
    q0 = q_ref.copy()
    q0[2] += 3.0  # in the air
    plant.reset(q0)
    ctrl = PD(robot, q_ref, contacts=[])
    m = plant.mass
    F1, F2 = np.array([0.0, 300.0, 0.0]), np.array([150.0, 0.0, 0.0])
    plant.add_push("base_link", F1, duration=0.1, start=0.02)
    plant.add_push("torso_2_link", F2, duration=0.05, start=0.05)  # overlapping, another link
    q, v = plant.state()
    vc0, vb0 = com_velocity(robot, q, v), v[:3].copy()
    for i in range(200):
        q, v = plant.state()
        if i == 19:  # nothing before the push starts: free fall only
            np.testing.assert_allclose(com_velocity(robot, q, v) - vc0, [0, 0, -G * 0.019], atol=1e-9)
        plant.step(ctrl(q, v))
    q, v = plant.state()
    T = 200 * plant.dt
    dvc = com_velocity(robot, q, v) - vc0
    expected = (F1 * 0.1 + F2 * 0.05) / m + np.array([0, 0, -G * T])
    np.testing.assert_allclose(dvc, expected, atol=1e-4)  # O(dt) discretisation
    # the base link (pushed at its origin, joints held) moves along the push by about J/m
    R = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
    dvb = R @ v[:3] - vb0
    assert dvb[1] == pytest.approx(30.0 / m, rel=0.3)
    with pytest.raises(UnknownFrameError, match="base_link"):
        plant.add_push("base_lnk", F1, duration=0.1)


# ------------------------------------------------------------------ 5. errors
@pytest.mark.parametrize("plant_name", PLANTS)
def test_bad_torques_raise_clear_errors(robots, plant_name):
    robot = robots["g1"]
    plant = make_plant(plant_name, robot)
    q0, v0 = plant.state()
    with pytest.raises(DimensionError, match=f"size k = {robot.k}"):
        plant.step(np.zeros(robot.k + 1))
    with pytest.raises(DimensionError, match=rf"shape \({robot.k}, 1\)"):
        plant.step(np.zeros((robot.k, 1)))
    tau = np.zeros(robot.k)
    tau[3] = np.nan
    with pytest.raises(NonFiniteError, match=robot.actuated_joint_names[3]):
        plant.step(tau)
    tau[3] = np.inf
    with pytest.raises(NonFiniteError, match=robot.actuated_joint_names[3]):
        plant.step(tau)
    assert plant.time == 0.0
    q1, v1 = plant.state()
    np.testing.assert_array_equal(q1, q0)
    np.testing.assert_array_equal(v1, v0)
    with pytest.raises(DimensionError):
        plant.reset(q0[:-1])


# ------------------------------------------------------------------ 6. rendering
@pytest.mark.parametrize("plant_name", PLANTS)
def test_render_and_video(robots, tmp_path, plant_name):
    plant = make_plant(plant_name, robots["g1"])
    img = plant.render(width=160, height=120)
    assert img.shape == (120, 160, 3) and img.dtype == np.uint8
    assert img.std() > 5  # not a blank frame
    for suffix in (".gif", ".mp4"):
        rec = VideoRecorder(tmp_path / f"clip{suffix}", fps=10)
        for _ in range(3):
            plant.step(np.zeros(robots["g1"].k))
            rec.add(plant.render(width=64, height=48))
        path = rec.close()
        assert path.stat().st_size > 0


# ------------------------------------------------------------------ extras
@pytest.mark.parametrize("plant_name", PLANTS)
def test_grasp_holds_and_reports_the_weld_force(robots, plant_name):
    robot = robots["talos"]
    plant = make_plant(plant_name, robot)
    q_ref = robot.q_reference("half_sitting")
    q0 = q_ref.copy()
    q0[2] += 1.0
    plant.reset(q0)
    hand = robot.hands["left"]
    ctrl = PD(robot, q_ref, contacts=[hand])
    X0 = plant.link_origin(hand)
    bar = plant.add_box([0.02, 0.3, 0.02], X0.translation + [0.0, 0.0, 0.3])
    cid = plant.grasp(hand, bar)
    q, v = plant.state()
    p0 = plant.mass * com_velocity(robot, q, v)
    impulse = np.zeros(3)
    n = 300
    for _ in range(n):
        q, v = plant.state()
        plant.step(ctrl(q, v))
        f = plant.constraint_force(cid)
        assert f.shape == (6,)
        impulse += f[:3] * plant.dt
    q, v = plant.state()
    assert np.linalg.norm(plant.link_origin(hand).translation - X0.translation) < 2e-3
    dp = plant.mass * com_velocity(robot, q, v) - p0
    np.testing.assert_allclose(dp, impulse - np.array([0, 0, plant.mass * G]) * n * plant.dt, atol=0.01)
    assert impulse[2] > 0.5 * plant.mass * G * n * plant.dt  # the bar carries the robot
    plant.release(cid)
    for _ in range(50):
        q, v = plant.state()
        plant.step(ctrl(q, v))
    assert com_velocity(robot, *plant.state())[2] < -0.3  # released: it falls
    with pytest.raises(WbcError):
        plant.constraint_force(cid)


@pytest.mark.parametrize("plant_name", PLANTS)
@pytest.mark.parametrize("name, root", [("talos", "base_link"), ("g1", "pelvis")])
def test_deterministic(robots, plant_name, name, root):
    robot = robots[name]

    def run():
        plant = make_plant(plant_name, robot, seed=3)
        ctrl = PD(robot, robot.q_reference("half_sitting"))
        plant.add_push(root, [20.0, 0.0, 0.0], duration=0.02)
        for _ in range(60):
            plant.step(ctrl(*plant.state()))
        return np.concatenate(plant.state())

    np.testing.assert_array_equal(run(), run())


def test_static_geometry_and_friction(robots):
    robot = robots["talos"]
    plant = PyBulletPlant(robot, ground_friction=0.0)
    q_ref = robot.q_reference("half_sitting")
    ctrl = PD(robot, q_ref)
    box = plant.add_box([0.3, 0.3, 0.05], [0.0, 0.0, -0.04])  # a 1 cm step under the feet
    cyl = plant.add_cylinder(0.02, 0.5, [1.0, 0.0, 1.0], (0.7071068, 0.0, 0.0, 0.7071068))
    assert box != cyl and {box, cyl} <= set(plant.static_bodies)
    q0 = q_ref.copy()
    q0[2] += 0.014
    plant.reset(q0)
    for _ in range(300):
        plant.step(ctrl(*plant.state()))
    sole = robot.feet["left"]
    assert plant.links_in_contact(sole)
    assert all(abs(p[2] - 0.01) < 1e-3 for p, _, _ in plant.contact_points(sole))  # on the box top
    plant.set_friction(box, 0.0)  # now frictionless: a small push makes it slide
    plant.add_push("base_link", [30.0, 0.0, 0.0], duration=0.2)
    vx0 = com_velocity(robot, *plant.state())[0]
    for _ in range(250):
        plant.step(ctrl(*plant.state()))
    for _, _, fr in plant.contact_points(sole):
        assert np.linalg.norm(fr) < 1e-9
    # no friction: the horizontal momentum changes by the push impulse alone
    assert com_velocity(robot, *plant.state())[0] - vx0 == pytest.approx(6.0 / plant.mass, rel=0.02)


@pytest.mark.parametrize("plant_name", PLANTS)
def test_fixed_base_model(robots, plant_name):
    """A model loaded without free-flyer: welded at the origin, same dynamics as Pinocchio (PyBullet
    to 1 %, as in the air; MuJoCo to 1e-6: with no base, no frame change in its integration)."""
    talos = robots["talos"]
    robot = wbc.load_urdf(talos.urdf_path, floating_base=False, package_dirs=talos.package_dirs)
    model = robot.model
    plant = make_plant(plant_name, robot, ground=False)
    assert plant.fixed_base and plant.ground is None
    rng = np.random.default_rng(4)
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    q = lo + (hi - lo) * rng.uniform(0.15, 0.85, size=model.nq)
    v = 0.2 * rng.normal(size=model.nv)
    tau = rng.uniform(-10, 10, size=robot.k)
    plant.reset(q, v)
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    sole = plant.link_origin("left_sole_link")
    ref = data.oMf[model.getFrameId("left_sole_link")]
    np.testing.assert_allclose(sole.homogeneous, ref.homogeneous, atol=KIN_TOLS[plant_name])
    plant.step(tau)
    _, v_next = plant.state()
    a_ref = pin.aba(model, data, q, v, robot.S.T @ tau)
    tol = {"pybullet": 1e-2, "mujoco": 1e-6}[plant_name]
    assert np.linalg.norm((v_next - v) / plant.dt - a_ref) <= tol * np.linalg.norm(a_ref)


def test_logged_wrenches_equal_the_plant_at_each_step(robots):
    """The run log computes ``<contact>/f_meas`` after the run from each step's raw contact
    points: it must equal ``-plant.contact_wrench(frame, placement)`` read during that step."""
    from sims.behaviours import BEHAVIOURS
    from sims.runner import RunConfig, Runner

    robot = wbc.load_robot("talos")
    seen = []

    class Probe(BEHAVIOURS["stand"]):
        def update(self, t, q, v, plant):
            super().update(t, q, v, plant)
            self.robot.update(q, v)
            seen.append([-plant.contact_wrench(f, self.robot.frame_placement(f)) for _, f in self.tracked_contacts()])

    run = Runner(Probe(robot), RunConfig(duration=0.15, quiet=True))
    run.run()
    names = [n for n, _ in run.behaviour.tracked_contacts()]
    for k, name in enumerate(names):
        logged = run.log[f"{name}/f_meas"]
        ref = np.array([s[k] for s in seen])
        assert logged.shape == ref.shape and np.abs(ref[:, 2]).max() > 100.0  # the feet carry the robot
        np.testing.assert_allclose(logged, ref, rtol=1e-12, atol=1e-9)
