"""Contacts of Fig. 2: orderings, the linear conditions C f ≤ d against the exact margins,
the inscribed friction pyramid, CoP bounds, bilateral grips, the §IV activation ramp and the
sign convention (f_c is the force of the robot on the environment: F_z < 0 when pushing)."""
import math
import os
import sys

import numpy as np
import pinocchio as pin
import pytest

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from contacts import LineContact, PlaneContact, PointContact, foot_contact, split_forces, stack_inequalities  # noqa: E402
from tasks import ComTask, ContactForceTask, FrameOrientationTask  # noqa: E402
from tests.reference import com_acceleration, frame_state, pinocchio_constraint_dynamics, random_state  # noqa: E402
from wbc import ClosedFormController, load_robot  # noqa: E402


@pytest.fixture(scope="module")
def talos():
    return load_robot("talos")


def make(kind, **kw):
    if kind == "plane":
        return PlaneContact("left_sole_link", lx=0.2, ly=0.1, **kw)
    if kind == "line":
        return LineContact("left_sole_link", ly=0.1, **kw)
    return PointContact("gripper_left_base_link", **kw)


# ------------------------------------------------------------------ orderings and dims
def test_orderings_and_dimensions(talos):
    """plane [Fx Fy Fz Mx My Mz] (6), line [Fx Fy Fz Mx Mz] (5, My free), point [Fx Fy Fz]
    (3); J_c and J̇_c q̇ are those rows of the frame's LOCAL Jacobian / classical acceleration."""
    expected = {
        "plane": (("Fx", "Fy", "Fz", "Mx", "My", "Mz"), [0, 1, 2, 3, 4, 5]),
        "line": (("Fx", "Fy", "Fz", "Mx", "Mz"), [0, 1, 2, 3, 5]),
        "point": (("Fx", "Fy", "Fz"), [0, 1, 2]),
    }
    rng = np.random.default_rng(31)
    q, v = random_state(talos, rng, speed=1.0)
    talos.update(q, v)
    d = talos.model.createData()
    pin.forwardKinematics(talos.model, d, q, v, np.zeros(talos.nv))
    for kind, (names, rows) in expected.items():
        c = make(kind).bind(talos)
        assert c.component_names == names and c.dim == len(names) and list(c.rows) == rows and c.kind == kind
        fid = talos.frame_id(c.frame)
        J = pin.computeFrameJacobian(talos.model, d, q, fid, pin.ReferenceFrame.LOCAL)
        assert np.allclose(c.jacobian(talos), J[rows], atol=1e-12)
        a = pin.getFrameClassicalAcceleration(talos.model, d, fid, pin.ReferenceFrame.LOCAL).vector
        assert np.allclose(c.drift(talos), a[rows], atol=1e-10)
        C, dd = c.inequalities()
        assert C.shape[1] == c.dim and C.shape[0] == dd.shape[0]


def test_stacking_and_split(talos):
    cs = [make("plane", name="p"), make("line", name="l"), make("point", name="h")]
    C, d = stack_inequalities(cs)
    blocks = [c.inequalities() for c in cs]
    assert C.shape == (sum(b[0].shape[0] for b in blocks), 14)
    r = col = 0
    for (Ci, di), c in zip(blocks, cs):
        assert np.array_equal(C[r : r + len(di), col : col + c.dim], Ci) and np.array_equal(d[r : r + len(di)], di)
        C[r : r + len(di), col : col + c.dim] = 0.0
        r += len(di)
        col += c.dim
    assert not C.any()  # block diagonal
    f = np.arange(14.0)
    parts = split_forces(cs, f)
    assert list(parts) == ["p", "l", "h"] and np.array_equal(np.concatenate(list(parts.values())), f)


def test_foot_contact_uses_robot_geometry(talos):
    """The sole rectangle of the robot description (Talos 0.21 × 0.13 m), shrunk by the CoP
    safety factor; keywords override."""
    c = foot_contact(talos, "right", mu=0.4, cop_safety=1.0)
    assert (c.frame, c.lx, c.ly, c.mu, c.name) == ("right_sole_link", 0.21, 0.13, 0.4, "right_foot")
    c = foot_contact(talos, "left", cop_safety=0.5)
    assert (c.lx, c.ly) == pytest.approx((0.105, 0.065))
    c = foot_contact(talos, "left", lx=0.1)
    assert c.lx == 0.1


# ------------------------------------------------------------ C f ≤ d against margins()
def _row_groups(contact):
    """Classify the rows of C by the components they involve (order independent)."""
    C, d = contact.inequalities()
    idx = {n: i for i, n in enumerate(contact.component_names)}
    groups = {"normal": [], "pyramid": [], "cop_y": [], "cop_x": [], "torsion": []}
    for r, row in enumerate(C):
        nz = {n for n, i in idx.items() if abs(row[i]) > 0}
        if nz == {"Fz"}:
            groups["normal"].append(r)
        elif nz & {"Fx", "Fy"}:
            groups["pyramid"].append(r)
        elif "Mx" in nz:
            groups["cop_y"].append(r)
        elif "My" in nz:
            groups["cop_x"].append(r)
        elif "Mz" in nz:
            groups["torsion"].append(r)
        else:  # pragma: no cover
            raise AssertionError(row)
    return C, d, groups


@pytest.mark.parametrize("kind", ["plane", "point"])
@pytest.mark.parametrize("sides", [3, 4, 8])
def test_inequalities_agree_with_exact_margins(kind, sides):
    """Random forces: the normal, CoP and torsion rows hold exactly when the corresponding
    exact margins are ≥ 0; the inscribed pyramid implies the exact cone (pyramid ⇒ friction
    margin ≥ 0), and the cone shrunk by cos(π/N) implies the pyramid. Each case is met both
    ways (no vacuous implication)."""
    c = make(kind, mu=0.6, pyramid_sides=sides, f_min=5.0, f_max=800.0)
    C, d, groups = _row_groups(c)
    assert len(groups["pyramid"]) == sides and len(groups["normal"]) == 2
    rng = np.random.default_rng(32)
    seen = {k: set() for k in ("normal", "friction", "cop_x", "cop_y", "torsion", "pyr")}
    cos_n = math.cos(math.pi / sides)
    for _ in range(3000):
        f = np.zeros(c.dim)
        fz = rng.uniform(-1000.0, 50.0)
        n = max(-fz, 0.0)
        f[:2] = rng.uniform(-1, 1, 2) * rng.uniform(0, 1.3) * 0.6 * max(n, 10.0)
        f[2] = fz
        if c.dim > 3:
            f[3:] = rng.uniform(-1, 1, c.dim - 3) * 0.08 * max(n, 10.0)
        m = c.margins(f)
        ok = C @ f <= d + 1e-12
        for key in ("normal",) + (("cop_y", "torsion") if c.dim >= 5 else ()) + (("cop_x",) if c.dim == 6 else ()):
            rows_ok = bool(ok[groups[key]].all())
            if key == "normal":  # the exact margin has no upper bound: add f_max
                exact = m["normal"] >= 0 and n <= c.f_max
            else:
                exact = m[key] >= 0
            assert rows_ok == exact, (key, f, m)
            seen[key].add(exact)
        pyr = bool(ok[groups["pyramid"]].all())
        seen["pyr"].add(pyr)
        seen["friction"].add(m["friction"] >= 0)
        if pyr:
            assert m["friction"] >= -1e-9
        if np.hypot(f[0], f[1]) <= 0.6 * cos_n * n * (1 - 1e-12):
            assert pyr
    for key, vals in seen.items():
        if key in ("cop_x",) and c.dim < 6 or key in ("cop_y", "torsion") and c.dim < 5:
            continue
        assert vals == {True, False}, key


@pytest.mark.parametrize("sides", [3, 4, 6, 8])
def test_pyramid_edges_lie_on_the_cone(sides):
    """The pyramid's edges (direction 2π(i + ½)/N, between faces i and i + 1) touch the circular
    cone: exact friction margin 0 and both adjacent faces tight; face centres sit a factor
    cos(π/N) inside it."""
    mu, n = 0.7, 400.0
    c = PointContact("gripper_left_base_link", mu=mu, pyramid_sides=sides)
    C, d, groups = _row_groups(c)
    pyr = groups["pyramid"]
    for i in range(sides):
        phi = 2 * math.pi * (i + 0.5) / sides
        f = np.array([mu * n * math.cos(phi), mu * n * math.sin(phi), -n])
        assert c.margins(f)["friction"] == pytest.approx(0.0, abs=1e-9)
        slack = d[pyr] - C[pyr] @ f
        assert slack.min() > -1e-9 and np.sum(np.abs(slack) < 1e-9) == 2
        assert c.margins(1.001 * f * np.array([1, 1, 1 / 1.001]))["friction"] < 0  # just outside
        th = 2 * math.pi * i / sides
        g = np.array([mu * n * math.cos(math.pi / sides) * math.cos(th), mu * n * math.cos(math.pi / sides) * math.sin(th), -n])
        slack = d[pyr] - C[pyr] @ g
        assert slack.min() > -1e-9 and np.sum(np.abs(slack) < 1e-9) == 1
        assert c.margins(g)["friction"] == pytest.approx(mu * n * (1 - math.cos(math.pi / sides)), rel=1e-9)


# ----------------------------------------------------------------------------- CoP
def _wrench(points, forces):
    """Total force and moment at the frame origin of point forces at points in the sole plane."""
    f = forces.sum(axis=0)
    M = np.sum(np.cross(points, forces), axis=0)
    return np.concatenate([f, M])


def test_cop_bounds_from_pressure_distributions():
    """Any set of pushing point forces inside the lx × ly rectangle (each within its cone)
    gives a wrench meeting the normal, friction and CoP conditions; the CoP of the wrench,
    p_x = M_y/n, p_y = −M_x/n (n = −F_z), is the pressure-weighted mean of the points; a
    point force outside the sole breaks the CoP condition (linear row and exact margin agree)."""
    lx, ly, mu = 0.2, 0.1, 0.5
    c = PlaneContact("left_sole_link", lx=lx, ly=ly, mu=mu, mu_torsion=10.0)  # torsion not tested here
    C, d, groups = _row_groups(c)
    rng = np.random.default_rng(33)
    for _ in range(300):
        k = rng.integers(1, 6)
        pts = np.column_stack([rng.uniform(-lx / 2, lx / 2, k), rng.uniform(-ly / 2, ly / 2, k), np.zeros(k)])
        n_i = rng.uniform(1.0, 200.0, k)
        t = rng.standard_normal((k, 2))
        t *= (mu * n_i * rng.uniform(0, 1, k) / np.linalg.norm(t, axis=1))[:, None]
        forces = np.column_stack([t, -n_i])
        w = _wrench(pts, forces)
        m = c.margins(w)
        assert m["normal"] >= 0 and m["friction"] >= -1e-9 and m["cop_x"] >= -1e-9 and m["cop_y"] >= -1e-9
        cop_rows = groups["cop_x"] + groups["cop_y"]
        assert np.all(C[cop_rows] @ w <= d[cop_rows] + 1e-9)
        # CoP of the wrench = pressure-weighted mean of the points
        n = -w[2]
        # p × f with p = (p_x, p_y, 0): M_x = −p_y n_i, M_y = p_x n_i (tangential parts add only M_z)
        cop = np.array([w[4] / n, -w[3] / n])
        weighted = (pts[:, :2] * n_i[:, None]).sum(axis=0) / n_i.sum()
        # tangential forces at z = 0 add no moment about x, y
        assert np.allclose(cop, weighted, atol=1e-12)
    # outside the sole, in x and in y
    for p, key in (((0.11, 0.0, 0.0), "cop_x"), ((0.0, -0.06, 0.0), "cop_y")):
        w = _wrench(np.array([p]), np.array([[0.0, 0.0, -100.0]]))
        m = c.margins(w)
        assert m[key] < 0 and not c.satisfied(w)
        assert np.any(C[groups[key]] @ w > d[groups[key]])
        # exactly on the edge: on the bound
        p_edge = np.array(p) * np.array([0.1 / 0.11, 0.05 / 0.06, 0])
        w = _wrench(np.array([p_edge]), np.array([[0.0, 0.0, -100.0]]))
        assert c.margins(w)[key] == pytest.approx(0.0, abs=1e-9)


def test_line_contact_cop_along_its_line():
    """Line along the frame's y axis: the CoP margin n l_y/2 − |M_x| (both end points
    pushing); no M_y, no separate torsion condition (tests/test_line_contact.py has the rest)."""
    c = LineContact("left_sole_link", ly=0.1, mu=0.5)
    f = np.array([0.0, 0.0, -100.0, -100.0 * 0.04, 0.0])  # p_y = −M_x/n = 0.04, inside
    assert c.margins(f)["cop_y"] == pytest.approx(1.0)
    assert "cop_x" not in c.margins(f) and "torsion" not in c.margins(f)
    f[3] = -100.0 * 0.051
    assert c.margins(f)["cop_y"] < 0 and not c.satisfied(f)


# ----------------------------------------------------------------------- bilateral
def test_bilateral_contact_bounds():
    """unilateral=False (a gripped rung): every component within ±grip_force / ±grip_moment,
    pulling (F_z > 0) allowed, no friction or CoP rows."""
    c = PlaneContact("left_sole_link", unilateral=False, grip_force=300.0, grip_moment=30.0)
    C, d = c.inequalities()
    assert C.shape == (12, 6)
    assert np.array_equal(np.abs(C), np.vstack([np.eye(6)[[i, i]] for i in range(6)]))
    assert np.allclose(d, [300.0] * 6 + [30.0] * 6)
    pull = np.array([10.0, -20.0, 250.0, 5.0, -5.0, 1.0])
    assert c.satisfied(pull) and np.all(C @ pull <= d)
    m = c.margins(pull)
    assert set(m) == {"grip", "grip_moment"} and m["grip"] == pytest.approx(50.0) and m["grip_moment"] == pytest.approx(25.0)
    rng = np.random.default_rng(34)
    for _ in range(500):
        f = rng.uniform(-1, 1, 6) * np.array([400, 400, 400, 40, 40, 40])
        assert bool(np.all(C @ f <= d)) == c.satisfied(f, tol=0.0)
    p = PointContact("gripper_left_base_link", unilateral=False, grip_force=100.0)
    assert set(p.margins(np.zeros(3))) == {"grip"}
    assert not p.satisfied([0.0, 0.0, 101.0])


# ------------------------------------------------------------------ activation (§IV)
@pytest.mark.parametrize("kind", ["plane", "point"])
def test_activation_ramp_scales_bounds(kind):
    c = make(kind, f_min=20.0, f_max=1000.0)
    C1, d1, g = _row_groups(c)
    for a in (0.0, 0.25, 0.5, 1.0):
        c.activation = a
        C, d = c.inequalities()
        assert np.array_equal(C, C1)
        assert c.normal_bounds() == pytest.approx((20.0 * a, 1000.0 * a))
        assert np.allclose(d[g["normal"]], a * d1[g["normal"]])
        others = [r for r in range(len(d)) if r not in g["normal"]]
        assert np.array_equal(d[others], d1[others])  # homogeneous rows: unchanged (zero)
        f = np.zeros(c.dim)
        f[2] = -15.0
        assert (c.margins(f)["normal"] >= 0) == (15.0 >= 20.0 * a)
    c.activation = 1.7
    assert c.normal_bounds() == (20.0, 1000.0)
    c.activation = -0.3
    assert c.normal_bounds() == (0.0, 0.0)
    # fully released: only f = 0 meets C f ≤ d (no push, hence no friction, no moment)
    c.activation = 0.0
    C, d = c.inequalities()
    assert np.all(C @ np.zeros(c.dim) <= d)
    rng = np.random.default_rng(35)
    for _ in range(200):
        f = 1e-3 * rng.standard_normal(c.dim)
        assert np.any(C @ f > d + 1e-12)


def test_activation_ramp_scales_bilateral_bounds():
    c = PointContact("gripper_left_base_link", unilateral=False, grip_force=200.0)
    c.activation = 0.5
    C, d = c.inequalities()
    assert np.allclose(d, 100.0)


# --------------------------------------------------------------------- sign convention
@pytest.mark.parametrize("energy", ["total", "torque"])
def test_standing_sign_convention(talos, energy):
    """Half-sitting at rest, both soles, closed form holding the CoM (and the torso): in the
    simulated plant (pin.constraintDynamics) both soles have F_z < 0 (the robot pushes on the
    ground), the world vertical components sum to −m g, the horizontal ones to 0, and the CoM
    does not accelerate. The reaction on the robot, −f_c, holds it up."""
    q, v = talos.q_reference(), np.zeros(talos.nv)
    talos.update(q, v)
    contacts = [foot_contact(talos, "left"), foot_contact(talos, "right")]
    tasks = [ComTask(talos.com.copy()), FrameOrientationTask("torso_2_link", talos.frame_placement("torso_2_link").rotation)]
    res = ClosedFormController(talos, contacts, tasks, energy=energy).compute(q, v)
    assert res.status.ok and res.status.clipped == 0
    qdd, f = pinocchio_constraint_dynamics(talos, q, v, res.tau, contacts)
    assert np.allclose(f, res.f_c, rtol=1e-8, atol=1e-6)
    mg = talos.mass * np.linalg.norm(talos.model.gravity.linear)
    total = np.zeros(3)
    for i, c in enumerate(contacts):
        fi = f[6 * i : 6 * i + 6]
        assert fi[2] < -0.3 * mg / 2  # each foot carries a good share, pushing down
        assert c.satisfied(fi)
        M, _ = frame_state(talos, q, v, c.frame)
        assert M.rotation[2, 2] > 0.999  # flat soles
        total += M.rotation @ fi[:3]
    assert total[2] == pytest.approx(-mg, rel=1e-8)
    assert np.abs(total[:2]).max() < 1e-6 * mg
    assert np.linalg.norm(com_acceleration(talos, q, v, qdd)) < 1e-8


def test_single_support_carries_the_weight(talos):
    q, v = talos.q_reference(), np.zeros(talos.nv)
    talos.update(q, v)
    left = foot_contact(talos, "left")
    res = ClosedFormController(talos, [left], [ComTask(talos.com.copy())], clip=False).compute(q, v)
    qdd, f = pinocchio_constraint_dynamics(talos, q, v, res.tau, [left])
    M, _ = frame_state(talos, q, v, left.frame)
    mg = talos.mass * 9.81
    assert (M.rotation @ f[:3])[2] == pytest.approx(-mg, rel=1e-6)
    # the CoM (between the feet) is not above the left sole: holding it still needs a roll
    # moment that puts the CoP beyond the sole's inner edge (what the clipping
    # (35)–(40) of test_closed_form handles); M_x > 0 here, i.e. p_y = −M_x/n < 0, inwards
    assert f[3] > 10.0 and left.margins(f)["cop_y"] < 0


def test_contact_force_task_pushes_with_negative_fz(talos):
    """A hand pushing 20 N into a surface is ContactForceTask(hand, {"Fz": -20}): the plant's
    hand force has F_z = −20 in the contact frame (same convention for tasks and dynamics)."""
    q, v = talos.q_reference(), np.zeros(talos.nv)
    talos.update(q, v)
    hand = PointContact("gripper_left_base_link", name="hand", f_min=0.0)
    contacts = [foot_contact(talos, "left"), foot_contact(talos, "right"), hand.bind(talos)]
    tasks = [ComTask(talos.com.copy()), ContactForceTask(hand, {"Fz": -20.0})]
    res = ClosedFormController(talos, contacts, tasks, clip=False).compute(q, v)
    _, f = pinocchio_constraint_dynamics(talos, q, v, res.tau, contacts)
    assert f[12 + 2] == pytest.approx(-20.0, rel=1e-8)
    assert res.forces["hand"][2] == pytest.approx(-20.0, rel=1e-8)
