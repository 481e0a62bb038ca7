"""Collision avoidance (wbc/collision.py): distances against analytic geometry, the distance's
Jacobian and drift against finite differences of d(q), and the QP's damper in closed loop on
the model itself (the controller's predicted q̈ integrated, semi-implicit Euler at 1 ms, as the
joint-limit test of tests/test_qp.py does)."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

import wbc
from contacts import foot_contact
from tasks import ComTask, FramePositionTask, PostureTask
from wbc.collision import Capsule, CollisionAvoidance, CollisionSetupError, Obstacle, Sphere, urdf_shapes

LEFT_HAND, RIGHT_HAND = "gripper_left_base_link", "gripper_right_base_link"


@pytest.fixture(scope="module")
def robot():
    return wbc.load_robot("talos")


def noisy_state(robot, seed, noise=0.05, speed=0.5):
    rng = np.random.default_rng(seed)
    q = robot.q_reference()
    q[7:] += noise * rng.standard_normal(robot.nq - 7)
    v = speed * rng.standard_normal(robot.nv)
    return q, v


def distance_at(ca, robot, q, pair):
    robot.update(q, np.zeros(robot.nv))
    return ca.distances()[pair]


# ---------------------------------------------------------------------------------- geometry
def test_distances_and_normals_match_analytic_geometry(robot):
    """Sphere and capsule against the ground plane, a sphere against an axis-aligned box and
    two spheres on the robot (self pair): signed distance, normal (from the robot shape to the
    other) and witness points from closed-form geometry at a perturbed posture."""
    q, _ = noisy_state(robot, 0)
    robot.update(q, np.zeros(robot.nv))
    hand = robot.frame_placement(LEFT_HAND)
    other = robot.frame_placement(RIGHT_HAND)
    knee = robot.frame_placement("leg_left_4_link")
    c_off = np.array([0.01, -0.02, 0.03])
    p0, p1 = np.array([0.0, 0.0, 0.05]), np.array([0.02, 0.0, -0.25])
    shapes = [Sphere(LEFT_HAND, c_off, 0.05, name="lhand"), Sphere(RIGHT_HAND, (0, 0, 0), 0.04, name="rhand"),
              Capsule("leg_left_4_link", p0, p1, 0.06, name="shin")]
    c = hand.act(c_off)
    lo, hi = c + np.array([0.03, -0.2, -0.1]), c + np.array([0.3, 0.2, 0.1])
    obstacles = [Obstacle.ground(height=0.3), Obstacle.box("box", hi - lo, 0.5 * (lo + hi))]
    ca = CollisionAvoidance(robot, shapes, obstacles, pairs=[("lhand", "ground"), ("shin", "ground"), ("lhand", "box")],
                            self_pairs=[("lhand", "rhand")], influence_distance=10.0)
    got = {(p.first, p.second): p for p in ca.compute()}
    assert len(got) == 4
    down = np.array([0.0, 0.0, -1.0])
    # sphere above the plane z = 0.3
    p = got[("lhand", "ground")]
    assert p.distance == pytest.approx(c[2] - 0.05 - 0.3, abs=1e-9)
    assert np.allclose(p.normal, down, atol=1e-9)
    assert np.allclose(p.point1, c + 0.05 * down, atol=1e-9)
    # the capsule's lower end is its closest point to the plane
    a, b = knee.act(p0), knee.act(p1)
    p = got[("shin", "ground")]
    assert p.distance == pytest.approx(min(a[2], b[2]) - 0.06 - 0.3, abs=1e-9)
    assert np.allclose(p.normal, down, atol=1e-9)
    # sphere against the box: the closest box point is the centre clamped to the box
    p = got[("lhand", "box")]
    near = np.clip(c, lo, hi)
    assert p.distance == pytest.approx(np.linalg.norm(near - c) - 0.05, abs=1e-7)
    assert np.allclose(p.normal, (near - c) / np.linalg.norm(near - c), atol=1e-6)
    assert np.allclose(p.point2, near, atol=1e-6)
    # self pair: two spheres
    c2 = other.translation
    p = got[("lhand", "rhand")]
    assert p.distance == pytest.approx(np.linalg.norm(c2 - c) - 0.09, abs=1e-9)
    assert np.allclose(p.normal, (c2 - c) / np.linalg.norm(c2 - c), atol=1e-9)
    assert p.distance == pytest.approx(p.normal @ (p.point2 - p.point1), abs=1e-9)


def test_penetration_gives_a_negative_distance(robot):
    """A sphere sunk 2 cm into the ground: d = −0.02 (signed, GJK/EPA), normal still downward."""
    robot.update(robot.q_reference(), np.zeros(robot.nv))
    c = robot.frame_placement(LEFT_HAND).translation
    ca = CollisionAvoidance(robot, [Sphere(LEFT_HAND, (0, 0, 0), 0.05)], [Obstacle.ground(height=c[2] - 0.03)])
    (p,) = ca.compute()
    assert p.distance == pytest.approx(-0.02, abs=1e-9)
    assert np.allclose(p.normal, [0, 0, -1], atol=1e-9)


def _pairs_for_derivatives(robot):
    shapes = [Sphere(LEFT_HAND, (0.01, 0.0, -0.02), 0.05, name="lhand"),
              Capsule("arm_right_4_link", (0, 0, 0), (0.0, 0.0, -0.25), 0.05, name="rforearm"),
              Capsule("leg_left_4_link", (0, 0, 0.05), (0.02, 0, -0.25), 0.06, name="shin"),
              Capsule("leg_right_4_link", (0, 0, 0.05), (0.02, 0, -0.25), 0.06, name="rshin")]
    shapes += urdf_shapes(robot, links=["arm_left_4_link"])
    obstacles = [Obstacle.ground(height=-0.2), Obstacle.box("box", (0.2, 0.3, 0.4), (0.5, 0.3, 0.9)),
                 Obstacle.cylinder("rung", 0.02, 1.0,
                                   pin.SE3(pin.rpy.rpyToMatrix(math.pi / 2, 0, 0), np.array([0.45, 0.0, 0.4])))]
    pairs = [("lhand", "box"), ("rforearm", "rung"), ("shin", "ground"), ("shin", "rung"), ("arm_left_4_link_0", "box")]
    self_pairs = [("lhand", "rforearm"), ("shin", "rshin")]
    return CollisionAvoidance(robot, shapes, obstacles, pairs=pairs, self_pairs=self_pairs, influence_distance=10.0)


@pytest.mark.parametrize("seed", [1, 2])
def test_distance_jacobian_matches_finite_differences(robot, seed):
    """∂d/∂q = nᵀ(J_{p₂} − J_{p₁}) against central differences of d(q ⊕ εe_i) for sphere–box,
    capsule–cylinder, capsule–half-space, a URDF mesh (convex hull)–box and two self pairs."""
    q, v = noisy_state(robot, seed)
    ca = _pairs_for_derivatives(robot)
    robot.update(q, v)
    pairs = {(p.first, p.second): p for p in ca.compute()}
    assert len(pairs) == len(ca.pairs)
    eps = 1e-5
    for key, p in pairs.items():
        fd = np.empty(robot.nv)
        for i in range(robot.nv):
            dq = np.zeros(robot.nv)
            dq[i] = eps
            fd[i] = (distance_at(ca, robot, pin.integrate(robot.model, q, dq), key)
                     - distance_at(ca, robot, pin.integrate(robot.model, q, -dq), key)) / (2 * eps)
        # the cylinder is GJK's (iterative) shape: its normal is accurate to ~1e-6 (measured
        # 1e-6–4e-6 relative error at GJK tolerance 1e-9, 1e-10 or less for every other pair)
        tol = 1e-4 if key[1] == "rung" else 1e-6
        assert np.linalg.norm(p.jacobian - fd) <= tol * np.linalg.norm(fd), key
        assert np.linalg.norm(fd) > 0.1  # every pair's distance depends on q
        assert p.rate == pytest.approx(p.jacobian @ v, rel=1e-9, abs=1e-12)


def test_distance_drift_matches_the_second_derivative(robot):
    """d̈ = (∂d/∂q) q̈ + drift along q(t) = q ⊕ (q̇t + ½q̈t²), against second differences of d:
    exact for sphere–plane and capsule–plane (the centres of curvature move with the bodies);
    for two spheres the model omits ‖v_⊥‖²/‖c₂ − c₁‖ ≥ 0, so it is below the truth by that."""
    q, v = noisy_state(robot, 3, speed=1.0)
    a = np.random.default_rng(4).standard_normal(robot.nv)
    shapes = [Sphere(LEFT_HAND, (0.01, 0.0, -0.02), 0.05, name="lhand"), Sphere(RIGHT_HAND, (0, 0, 0), 0.04, name="rhand"),
              Capsule("leg_left_4_link", (0, 0, 0.05), (0.02, 0, -0.25), 0.06, name="shin")]
    ca = CollisionAvoidance(robot, shapes, [Obstacle.ground(height=-0.2)], pairs=[("lhand", "ground"), ("shin", "ground")],
                            self_pairs=[("lhand", "rhand")], influence_distance=10.0)
    robot.update(q, v)
    pairs = {(p.first, p.second): p for p in ca.compute()}
    h = 1e-4

    def d(t, key):
        return distance_at(ca, robot, pin.integrate(robot.model, q, v * t + 0.5 * a * t * t), key)

    for key, p in pairs.items():
        ddot_fd = (d(h, key) - 2 * d(0.0, key) + d(-h, key)) / h**2
        model = p.jacobian @ a + p.drift
        if key[1] == "ground":
            assert model == pytest.approx(ddot_fd, abs=1e-4 * (1 + abs(ddot_fd)))
        else:
            robot.update(q, v)
            c1 = robot.frame_placement(LEFT_HAND).act(np.array([0.01, 0.0, -0.02]))
            c2 = robot.frame_placement(RIGHT_HAND).translation
            J1 = robot.frame_jacobian(LEFT_HAND, pin.LOCAL_WORLD_ALIGNED)
            J2 = robot.frame_jacobian(RIGHT_HAND, pin.LOCAL_WORLD_ALIGNED)
            r1 = c1 - robot.frame_placement(LEFT_HAND).translation
            v1 = J1[:3] @ v + np.cross(J1[3:] @ v, r1)
            v_rel = J2[:3] @ v - v1
            v_perp = v_rel - (v_rel @ p.normal) * p.normal
            curvature = v_perp @ v_perp / np.linalg.norm(c2 - c1)
            assert curvature > 1e-3  # the omitted term is really there
            assert model + curvature == pytest.approx(ddot_fd, abs=1e-4 * (1 + abs(ddot_fd)))


# ---------------------------------------------------------------------------------- closed loop
def _drive(robot, ca, targets, steps, *, q=None, ok_every_step=True, collisions=True):
    """Integrate the QP's own q̈ (1 ms) with hand position tasks toward ``targets``; returns the
    distance history of every pair of ``ca`` and the statuses."""
    contacts = [foot_contact(robot, "left"), foot_contact(robot, "right")]
    q = robot.q_reference() if q is None else q
    v = np.zeros(robot.nv)
    robot.update(q, v)
    tasks = [ComTask(robot.com.copy(), kp=50.0), PostureTask(robot, q, kp=10.0, weight=1e-2)]
    tasks += [FramePositionTask(frame, target, name=f"reach_{frame}", kp=100.0, weight=1.0) for frame, target in targets.items()]
    ctrl = wbc.QPController(robot, contacts, tasks, limits=[ca] if collisions else [])
    history, statuses = [], []
    for _ in range(steps):
        res = ctrl.compute(q, v)
        if ok_every_step:
            assert res.status.ok, res.status.message
        statuses.append(res.status)
        v = v + 1e-3 * res.qdd
        q = pin.integrate(robot.model, q, v * 1e-3)
        robot.update(q, v)
        history.append(ca.distances())
    return {key: np.array([h[key] for h in history]) for key in history[0]}, statuses


@pytest.mark.parametrize("kind, ds, horizon", [("box", 0.02, 0.05), ("box", 0.0, 0.03), ("cylinder", 0.05, 0.1),
                                              ("sphere", 0.02, 0.05), ("box_per_pair", 0.03, 0.05)])
def test_hand_driven_into_an_obstacle_never_crosses_the_security_distance(robot, kind, ds, horizon):
    """A hand pulled 0.4 m forward into an obstacle 4 cm beyond d_s never comes closer than d_s
    (the critically damped spring keeps d − d_s ≥ 0 in continuous time; 1e-6 m allows for the
    1 ms integration) and does reach it (the rows are what stop it), over obstacle kinds,
    security distances and horizons. A wall (the box) stops the hand at d_s; round obstacles
    let it slide around them (a 5 cm sphere is passed within 1.5 s)."""
    robot.update(robot.q_reference(), np.zeros(robot.nv))
    p = robot.frame_placement(LEFT_HAND).translation.copy()
    ahead = p + np.array([0.15 + ds, 0.0, 0.0])
    obstacle = {"box": Obstacle.box("obstacle", (0.1, 0.6, 1.0), ahead),
                "box_per_pair": Obstacle.box("obstacle", (0.1, 0.6, 1.0), ahead),
                "cylinder": Obstacle.cylinder("obstacle", 0.05, 1.0, ahead),
                "sphere": Obstacle.sphere("obstacle", ahead, 0.05)}[kind]
    ca = CollisionAvoidance(robot, [Sphere(LEFT_HAND, (0, 0, 0), 0.06, name="hand")], [obstacle, Obstacle.ground()],
                            security_distance=0.01 if kind == "box_per_pair" else ds, influence_distance=ds + 0.08,
                            horizon=horizon)
    if kind == "box_per_pair":  # the pair's own d_s, not the object's
        ca.set_security_distance(ds, "hand", "obstacle")
    d0 = ca.distances()[("hand", "obstacle")]
    assert d0 == pytest.approx(ds + 0.04, abs=1e-9)
    dist, _ = _drive(robot, ca, {LEFT_HAND: p + np.array([0.4, 0.0, 0.0])}, 700)
    d = dist[("hand", "obstacle")]
    assert ds - 1e-6 <= d.min() <= ds + 1e-3
    if kind.startswith("box"):
        assert d[-1] == pytest.approx(ds, abs=1e-4)  # held at the wall


def test_a_disabled_pair_lets_the_hand_go_through(robot):
    """The same drive with the pair disabled (as for a planned contact) crosses d_s and
    penetrates, so the closed-loop test above can fail; enabled again, it gives its row."""
    robot.update(robot.q_reference(), np.zeros(robot.nv))
    p = robot.frame_placement(LEFT_HAND).translation.copy()
    ca = CollisionAvoidance(robot, [Sphere(LEFT_HAND, (0, 0, 0), 0.06, name="hand")],
                            [Obstacle.box("obstacle", (0.1, 0.6, 1.0), p + np.array([0.17, 0.0, 0.0])), Obstacle.ground()])
    ca.disable("hand", "obstacle")
    assert not ca.enabled("hand", "obstacle") and ca.enabled("hand", "ground")
    dist, _ = _drive(robot, ca, {LEFT_HAND: p + np.array([0.4, 0.0, 0.0])}, 300)
    assert dist[("hand", "obstacle")].min() < 0.0
    assert ca.last_pairs == []
    ca.enable("obstacle")
    assert [(pd.first, pd.second) for pd in ca.compute()] == [("hand", "obstacle")]
    with pytest.raises(CollisionSetupError, match="unknown collision shape or obstacle 'obstacl'"):
        ca.disable("obstacl")
    with pytest.raises(CollisionSetupError, match="no collision pair"):
        ca.enabled("ground", "hand")


def test_the_controller_meets_the_damper_at_the_state_it_was_given(robot):
    """Within d_i and approaching: the QP's predicted q̈ gives d̈ = J q̈ + drift at least the
    damper's bound, with J, drift and ḋ recomputed from scratch at that state."""
    q = robot.q_reference()
    robot.update(q, np.zeros(robot.nv))
    p = robot.frame_placement(LEFT_HAND).translation.copy()
    J = robot.frame_jacobian(LEFT_HAND, pin.LOCAL_WORLD_ALIGNED)[:3]
    v = np.linalg.pinv(J) @ np.array([0.3, 0.0, 0.0])  # the hand moving toward the obstacle
    ca = CollisionAvoidance(robot, [Sphere(LEFT_HAND, (0, 0, 0), 0.06, name="hand")],
                            [Obstacle.box("obstacle", (0.1, 0.6, 1.0), p + np.array([0.14, 0.0, 0.0]))])
    contacts = [foot_contact(robot, "left"), foot_contact(robot, "right")]
    tasks = [ComTask(robot.com.copy(), kp=50.0), FramePositionTask(LEFT_HAND, p + np.array([0.3, 0, 0]), kp=100.0)]
    res = wbc.QPController(robot, contacts, tasks, limits=[ca]).compute(q, v)
    assert res.status.ok
    robot.update(q, v, force=True)
    (pd,) = ca.compute()
    rate = pd.jacobian @ v
    assert rate == pytest.approx(-0.3, rel=1e-6) and pd.rate == pytest.approx(rate, rel=1e-9)
    bound = -ca.kp * (pd.distance - ca.security_distance) - ca.kd * rate
    assert pd.jacobian @ res.qdd + pd.drift == pytest.approx(bound, rel=1e-6)  # binding: the task pulls on


@pytest.mark.parametrize("d_start", [0.01, -0.01])
def test_a_pair_that_starts_inside_the_security_distance_is_pushed_out(robot, d_start):
    """A hand sphere starting 1 cm from an obstacle (d_s = 2 cm) or 1 cm inside it, with its task
    still pulling it in: every step solves (no relaxation, no fallback), d rises without ever
    falling, and reaches d_s within 0.6 s (the push is capped at a_push = 5 m/s², so the pair
    leaves at a_push/k_d ≈ 9 cm/s until e = −a_push/k_p, then closes the last 6 mm as the
    critically damped spring does, e(t) ∝ (1 + λt)e^{−λt}, λ = √2/h ≈ 28/s)."""
    robot.update(robot.q_reference(), np.zeros(robot.nv))
    p = robot.frame_placement(LEFT_HAND).translation.copy()
    ca = CollisionAvoidance(robot, [Sphere(LEFT_HAND, (0, 0, 0), 0.06, name="hand")],
                            [Obstacle.box("obstacle", (0.1, 0.6, 1.0), p + np.array([0.11 + d_start, 0.0, 0.0]))],
                            security_distance=0.02)
    assert ca.distances()[("hand", "obstacle")] == pytest.approx(d_start, abs=1e-9)
    # at rest, the push asks exactly d̈ = a_push (the task pulls in, so the row binds)
    contacts = [foot_contact(robot, "left"), foot_contact(robot, "right")]
    pull = [ComTask(robot.com.copy(), kp=50.0), FramePositionTask(LEFT_HAND, p + np.array([0.4, 0, 0]), kp=100.0)]
    res = wbc.QPController(robot, contacts, pull, limits=[ca]).compute(robot.q_reference(), np.zeros(robot.nv))
    (pd,) = ca.last_pairs
    assert pd.jacobian @ res.qdd + pd.drift == pytest.approx(ca.max_push_acceleration, rel=1e-6)
    dist, statuses = _drive(robot, ca, {LEFT_HAND: p + np.array([0.4, 0.0, 0.0])}, 600)
    d = dist[("hand", "obstacle")]
    assert all(s.ok and not s.relaxed and not s.fallback for s in statuses)
    assert np.all(np.diff(d) >= -1e-9)
    assert d[-1] >= 0.02 - 1e-4


def test_self_collision_pair_keeps_the_hands_apart(robot):
    """Each hand pulled to the other's position: the two hand spheres stop at d_s."""
    robot.update(robot.q_reference(), np.zeros(robot.nv))
    pl = robot.frame_placement(LEFT_HAND).translation.copy()
    pr = robot.frame_placement(RIGHT_HAND).translation.copy()
    mid = 0.5 * (pl + pr) + np.array([0.15, 0.0, 0.0])
    shapes = [Sphere(LEFT_HAND, (0, 0, 0), 0.06, name="lhand"), Sphere(RIGHT_HAND, (0, 0, 0), 0.06, name="rhand")]
    ca = CollisionAvoidance(robot, shapes, [], self_pairs=[("lhand", "rhand")], security_distance=0.03, influence_distance=0.15)
    dist, _ = _drive(robot, ca, {LEFT_HAND: mid - np.array([0, 0.02, 0]), RIGHT_HAND: mid + np.array([0, 0.02, 0])}, 900)
    d = dist[("lhand", "rhand")]
    assert d[0] > 0.5 and d.min() >= 0.03 - 1e-6
    assert d[-1] == pytest.approx(0.03, abs=2e-3)


def test_an_unreachable_push_out_is_relaxed_not_infeasible(robot):
    """The left sole's collision box 1 cm under a ground raised above it: the foot is a contact,
    so no torque can give the push-out d̈ > 0 and the hard rows are infeasible. The step is
    re-solved with that row lowered to the safe command's d̈: a finite torque, the contacts
    held, ``status.relaxed`` naming the pair, not the fallback."""
    contacts = [foot_contact(robot, "left"), foot_contact(robot, "right")]
    q = robot.q_reference()
    v = np.zeros(robot.nv)
    robot.update(q, v)
    foot = urdf_shapes(robot, links=["leg_left_6_link"])
    ground_z = robot.frame_placement("left_sole_link").translation[2] - robot.sole_clearance + 0.01
    ca = CollisionAvoidance(robot, foot, [Obstacle.ground(height=ground_z)])
    assert ca.distances()[("leg_left_6_link_0", "ground")] == pytest.approx(-0.01, abs=5e-4)
    tasks = [ComTask(robot.com.copy(), kp=50.0), PostureTask(robot, q, kp=10.0, weight=1e-2)]
    res = wbc.QPController(robot, contacts, tasks, limits=[ca]).compute(q, v)
    assert res.status.relaxed and not res.status.fallback and not res.status.ok
    assert "leg_left_6_link_0-ground" in res.status.message
    assert np.all(np.isfinite(res.tau))
    for c in contacts:
        assert c.satisfied(res.forces[c.name], tol=1e-6 * max(1.0, abs(res.forces[c.name][2])))


def test_far_pairs_give_no_rows_and_the_same_torque(robot):
    """Pairs beyond the influence distance add no row: the torque equals the controller's
    without collisions, bit for bit."""
    q, v = noisy_state(robot, 5, noise=0.02, speed=0.05)
    robot.update(q, v)
    contacts = [foot_contact(robot, "left"), foot_contact(robot, "right")]
    tasks = [ComTask(robot.com.copy(), kp=50.0), PostureTask(robot, robot.q_reference(), kp=10.0, weight=1e-2)]
    ca = CollisionAvoidance(robot, [Sphere(LEFT_HAND, (0, 0, 0), 0.06)], [Obstacle.box("far", (0.1, 0.1, 0.1), (3.0, 0, 1))])
    with_ca = wbc.QPController(robot, contacts, tasks, limits=[ca]).compute(q, v)
    without = wbc.QPController(robot, contacts, tasks).compute(q, v)
    assert ca.last_pairs == [] and ca.min_distance == math.inf
    assert np.array_equal(with_ca.tau, without.tau)


# ---------------------------------------------------------------------------------- bad input
def test_bad_input_gives_clear_errors(robot):
    robot.update(robot.q_reference(), np.zeros(robot.nv))
    hand = Sphere(LEFT_HAND, (0, 0, 0), 0.05, name="hand")
    wall = Obstacle.box("wall", (0.1, 0.1, 0.1), (1, 0, 1))
    with pytest.raises(wbc.UnknownFrameError, match="gripper_left_base_lnk"):
        CollisionAvoidance(robot, [Sphere("gripper_left_base_lnk", (0, 0, 0), 0.05)], [wall])
    with pytest.raises(CollisionSetupError, match="security_distance"):
        CollisionAvoidance(robot, [hand], [wall], security_distance=-0.01)
    with pytest.raises(CollisionSetupError, match="influence_distance"):
        CollisionAvoidance(robot, [hand], [wall], security_distance=0.05, influence_distance=0.05)
    with pytest.raises(CollisionSetupError, match="must be < influence_distance"):
        CollisionAvoidance(robot, [hand], [wall]).set_security_distance(0.2, "hand")
    with pytest.raises(CollisionSetupError, match="horizon"):
        CollisionAvoidance(robot, [hand], [wall], horizon=0.0)
    with pytest.raises(CollisionSetupError, match="max_push_acceleration"):
        CollisionAvoidance(robot, [hand], [wall], max_push_acceleration=math.nan)
    with pytest.raises(CollisionSetupError, match="sphere radius"):
        Sphere(LEFT_HAND, (0, 0, 0), -0.05)
    with pytest.raises(CollisionSetupError, match="capsule p1"):
        Capsule(LEFT_HAND, (0, 0, 0), (0, 0), 0.05)
    with pytest.raises(CollisionSetupError, match="unknown collision obstacle 'wal'.*wall"):
        CollisionAvoidance(robot, [hand], [wall], pairs=[("hand", "wal")])
    with pytest.raises(CollisionSetupError, match="unknown collision shape"):
        CollisionAvoidance(robot, [hand], [wall], self_pairs=[("hand", "nothing")])
    with pytest.raises(CollisionSetupError, match="one rigid body"):
        CollisionAvoidance(robot, [hand, Sphere(LEFT_HAND, (0, 0, 0.1), 0.05, name="hand2")], [], self_pairs=[("hand", "hand2")])
    with pytest.raises(CollisionSetupError, match="named 'hand'"):
        CollisionAvoidance(robot, [hand, hand], [wall])
    with pytest.raises(wbc.UnknownFrameError, match="leg_left_7_link"):
        urdf_shapes(robot, links=["leg_left_7_link"])
    with pytest.raises(wbc.WbcError, match="QPController"):
        wbc.ClosedFormController(robot, [], [], limits=[CollisionAvoidance(robot, [hand], [wall])])
    with pytest.raises(wbc.WbcError, match="CollisionAvoidance"):
        wbc.QPController(robot, [], [], limits=[hand])
    empty = CollisionAvoidance(robot, [hand], [])  # no pair: harmless, no rows
    assert empty.compute() == [] and empty.acceleration_rows()[0].shape == (0, robot.nv)
    other = wbc.load_robot("talos")
    with pytest.raises(wbc.WbcError, match="another Robot"):
        wbc.QPController(other, [], [], limits=[CollisionAvoidance(robot, [hand], [wall])])


def test_fitted_capsules_contain_the_collision_geometry(robot):
    """Every vertex of a link's URDF collision geometry (meshes, the foot's box) lies inside its
    fitted capsule, and the capsule touches the geometry (its radius is no larger than needed)."""
    from wbc.collision_shapes import _hull_points, _urdf_geometry, fitted_capsules

    links = ["leg_left_4_link", "leg_left_6_link", "arm_right_5_link", "torso_2_link"]
    caps = {c.frame: c for c in fitted_capsules(robot, links)}
    gm = _urdf_geometry(robot)
    for link in links:
        frame = robot.model.frames[robot.frame_id(link)]
        cap = caps[link]
        R = cap.geometry.radius
        a = cap.placement.rotation[:, 2]
        c = cap.placement.translation
        hl = cap.geometry.halfLength
        pts = [_hull_points(g.geometry) @ M.rotation.T + M.translation
               for g in gm.geometryObjects if robot.model.frames[g.parentFrame].name == link
               for M in [frame.placement.actInv(g.placement)]]
        x = np.concatenate(pts)
        t = np.clip((x - c) @ a, -hl, hl)
        gap = np.linalg.norm(x - (c + np.outer(t, a)), axis=1)
        assert R - 1e-9 <= gap.max() <= R + 1e-9, link
    with pytest.raises(wbc.UnknownFrameError, match="leg_left_4_lnk"):
        fitted_capsules(robot, ["leg_left_4_lnk"])


@pytest.mark.parametrize("seed", [6, 7, 8])
def test_the_prefilter_never_overestimates_a_distance(robot, seed):
    """The swept-sphere bound used to skip far pairs is ≤ coal's distance for every pair (capsules,
    spheres, a mesh hull, a box, a cylinder, the ground, self pairs) at perturbed postures; a
    pair skipped by it is truly beyond d_i."""
    from sims.bench.collision import collision_object

    ca = _pairs_for_derivatives(robot)
    ladder_near = collision_object(robot, "near_urdf")
    q, _ = noisy_state(robot, seed, noise=0.3)
    robot.update(q, np.zeros(robot.nv))
    for c in (ca, ladder_near):
        pin.updateGeometryPlacements(robot.model, robot.data, c.geometry_model, c.geometry_data)
        bound = c._lower_bounds(robot)
        true = c.distances()
        assert np.all(bound <= np.array([true[p] for p in c.pairs]) + 1e-9)


def test_the_documented_example_runs(tmp_path):
    """docs/collision.md's example, as printed there, runs and solves."""
    import re
    import runpy
    from pathlib import Path

    text = (Path(__file__).parents[1] / "docs" / "collision.md").read_text()
    script = tmp_path / "collision_example.py"
    script.write_text(re.search(r"```python\n(.*?)```", text, re.DOTALL).group(1))
    scope = runpy.run_path(str(script))
    assert scope["res"].status.ok
    assert ("left_hand", "wall") in {(p.first, p.second) for p in scope["collisions"].last_pairs}


def test_in_pybullet_the_gripper_never_touches_the_wall(robot):
    """The physics check: in the PyBullet plant (its own dynamics and contacts), the left
    gripper's URDF collision meshes (hulls) pulled 0.4 m into a wall 6 cm ahead stop near
    d_s = 2 cm and the plant never reports a contact between them and the wall; the plant is not
    the model (its integration, the hulls' faces as the witness points move), so the distance
    is only asked to stay above d_s/2 (it went 1.4 mm below d_s here) and to settle within
    5 mm of d_s. Without the constraint the gripper hits the wall."""
    from sims.plant import PyBulletPlant

    q, v = robot.q_reference(), np.zeros(robot.nv)
    robot.update(q, v)
    p = robot.frame_placement(LEFT_HAND).translation.copy()
    shapes = [s for s in urdf_shapes(robot) if s.frame.startswith(("gripper_left", "wrist_left", "arm_left_7"))]
    size = np.array([0.1, 0.6, 0.6])
    centre = p + np.array([0.4, 0.0, 0.0])
    centre[0] -= min(CollisionAvoidance(robot, shapes, [Obstacle.box("wall", size, centre)]).distances().values()) - 0.06
    for avoid, steps in ((True, 400), (False, 200)):
        ca = CollisionAvoidance(robot, shapes, [Obstacle.box("wall", size, centre)], security_distance=0.02)
        plant = PyBulletPlant(robot)
        plant.add_box(size / 2, centre)
        plant.reset(q, v)
        contacts = [foot_contact(robot, "left"), foot_contact(robot, "right")]
        tasks = [ComTask(robot.com.copy(), kp=50.0), PostureTask(robot, q, kp=10.0, weight=1e-2),
                 FramePositionTask(LEFT_HAND, p + np.array([0.4, 0, 0]), kp=100.0)]
        ctrl = wbc.QPController(robot, contacts, tasks, limits=[ca] if avoid else [])
        d, touched = [], 0
        for _ in range(steps):
            res = ctrl.compute(*plant.state())
            assert res.status.ok, res.status.message
            plant.step(res.tau)
            robot.update(*plant.state())
            d.append(min(ca.distances().values()))
            touched += plant.links_in_contact(LEFT_HAND)
        if avoid:
            assert touched == 0 and min(d) >= 0.01 and d[-1] == pytest.approx(0.02, abs=5e-3)
        else:
            assert touched > 0
