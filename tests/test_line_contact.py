"""The line contact as the friction cones of its two end points (contacts.LineContact):
``C f ≤ d`` against an independent linear program (two point forces at the line's ends, each
in its N-sided pyramid, that sum to the wrench), the exact margins with circular cones against
a one-dimensional search over the free split of F_y, the float path of wbc.result against
``margins``, a wrench the separate CoP and torsion bounds admitted that no line can give, and
the QP and the closed form with a line contact."""
import math
import os
import sys

import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import linprog, minimize_scalar

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from contacts import LineContact, PlaneContact, foot_contact  # noqa: E402
from tasks import ComTask, FrameOrientationTask  # noqa: E402
from wbc import ClosedFormController, QPController, load_robot  # noqa: E402
from wbc.exceptions import ContactConditionError  # noqa: E402
from wbc.result import contact_margins  # noqa: E402

L, MU = 0.078, 0.6


def _lp_realisable(w, l, mu, sides, f_min, f_max, phase=0.0):
    """Two point forces f_a at (0, −l/2, 0) and f_b at (0, +l/2, 0), each inside its inscribed
    N-sided pyramid (faces at 2πi/N, μ cos(π/N)), giving the wrench w = [Fx Fy Fz Mx Mz] about
    the origin, with f_min ≤ n ≤ f_max: feasible? (moments from p × f written out here.)"""
    mu_in = mu * math.cos(math.pi / sides)
    # x = [fax fay faz fbx fby fbz]
    A_eq = np.zeros((5, 6))
    A_eq[0, [0, 3]] = 1
    A_eq[1, [1, 4]] = 1
    A_eq[2, [2, 5]] = 1
    ya, yb = -l / 2, l / 2
    A_eq[3, [2, 5]] = [ya, yb]  # Mx = Σ y f_z
    A_eq[4, [0, 3]] = [-ya, -yb]  # Mz = −Σ y f_x
    A_ub, b_ub = [], []
    for off in (0, 3):
        for i in range(sides):
            th = 2 * math.pi * i / sides + phase
            r = np.zeros(6)
            r[off:off + 3] = [math.cos(th), math.sin(th), mu_in]  # f_z = −n_e
            A_ub.append(r)
            b_ub.append(0.0)
    res = linprog(np.zeros(6), A_ub=np.array(A_ub), b_ub=b_ub, A_eq=A_eq, b_eq=w,
                  bounds=[(None, None)] * 6, method="highs")
    n = -w[2]
    return res.status == 0 and f_min <= n <= f_max


def _random_wrench(rng, scale=1.0):
    n = rng.uniform(20.0, 600.0)
    w = np.array([
        rng.uniform(-1, 1) * 0.6 * n * scale,
        rng.uniform(-1, 1) * 0.6 * n * scale,
        -n,
        rng.uniform(-1, 1) * 0.6 * n * L * scale,
        rng.uniform(-1, 1) * 0.3 * n * L * scale,
    ])
    return w


@pytest.mark.parametrize("sides,phase", [(4, 0.0), (3, 0.0), (6, 0.0), (8, 0.0), (4, math.pi / 4), (4, 0.3), (5, 0.2)])
def test_rows_agree_with_end_point_lp(sides, phase):
    """For random wrenches, C f ≤ d ⇔ the LP finds two end-point forces in their pyramids
    (wrenches within 1e-7 of a bound skipped: there the LP's own tolerance decides); both
    outcomes occur often."""
    c = LineContact("left_sole_link", ly=L, mu=MU, pyramid_sides=sides, pyramid_phase=phase, f_min=10.0, f_max=500.0)
    C, d = c.inequalities()
    if (sides, phase) == (4, 0.0):
        assert C.shape == (8, 5)  # 2 normal + 4 (x at the ends) + 2 (Fy), no auxiliary variable
    rng = np.random.default_rng(160 + sides)
    counts = {True: 0, False: 0}
    for _ in range(600):
        w = _random_wrench(rng, rng.choice([0.3, 1.0]))
        slack = d - C @ w
        if np.min(np.abs(slack)) < 1e-7 * np.abs(w).max():
            continue
        lp = _lp_realisable(w, L, MU, sides, c.f_min, c.f_max, phase)
        assert bool(np.all(slack >= 0)) == lp, (w, slack)
        counts[lp] += 1
    assert min(counts.values()) > 100, counts


def _circular_use(w, l, mu):
    """min over the split s = f_ay of max(‖f_a‖/(μ n_a), ‖f_b‖/(μ n_b)) by a bounded scalar
    search (convex in s; its minimiser lies between 0 and Fy, the two ends' own minimisers)."""
    fx, fy, fz, mx, mz = w
    n = -fz
    na, nb = n / 2 + mx / l, n / 2 - mx / l
    xa, xb = fx / 2 + mz / l, fx / 2 - mz / l
    if na < 0 or nb < 0:
        return math.inf

    def use(s):
        ua = math.hypot(xa, s) / (mu * na) if na > 0 else (0.0 if xa == 0 and s == 0 else math.inf)
        ub = math.hypot(xb, fy - s) / (mu * nb) if nb > 0 else (0.0 if xb == 0 and fy == s else math.inf)
        return max(ua, ub)

    lo, hi = min(0.0, fy), max(0.0, fy)
    if hi - lo < 1e-12:
        return use(0.0)
    r = minimize_scalar(use, bounds=(lo, hi), method="bounded", options={"xatol": 1e-12 * max(1.0, hi - lo)})
    return min(r.fun, use(lo), use(hi))


def test_margins_are_the_exact_circular_end_cones():
    """margins() ≥ 0 ⇔ a split of Fy puts both end forces in their circular cones (reference:
    a scalar search over the split); friction_use is that search's smallest μ factor; the
    pyramid's rows imply every margin (inscribed)."""
    c = LineContact("left_sole_link", ly=L, mu=MU, f_min=10.0, f_max=1e4)
    C, d = c.inequalities()
    rng = np.random.default_rng(161)
    seen = set()
    for _ in range(1500):
        w = _random_wrench(rng, rng.choice([0.5, 1.0, 1.5]))
        m = c.margins(w)
        ref = _circular_use(w, L, MU)
        if math.isfinite(ref):
            assert m["friction_use"] == pytest.approx(ref, rel=1e-6, abs=1e-9)
            held = min(v for k, v in m.items() if k not in ("friction_use", "normal")) >= 0
            if abs(ref - 1.0) > 1e-6:
                assert held == (ref < 1.0), (w, m, ref)
                seen.add(held)
        else:
            assert m["cop_y"] < 0 and m["friction_use"] == math.inf
        if np.all(C @ w <= d):
            assert c.satisfied(w, tol=1e-9)
    assert seen == {True, False}


def test_float_path_equals_margins():
    """wbc.result.contact_margins with the contact's margin_constants gives margins() to the
    last bit, also mid-ramp (activation scales f_min)."""
    c = LineContact("left_sole_link", ly=L, mu=MU, f_min=10.0)
    rng = np.random.default_rng(162)
    consts = c.margin_constants()
    assert callable(consts)
    for a in (1.0, 0.4):
        c.activation = a
        for _ in range(50):
            w = _random_wrench(rng)
            assert contact_margins(c, w, consts) == c.margins(w)
            assert contact_margins(c, w, consts, (c.activation, c.f_min, c.mu)) == c.margins(w)
    bil = LineContact("left_sole_link", ly=L, unilateral=False)
    assert bil.margin_constants() is None and set(bil.margins(np.zeros(5))) == {"grip", "grip_moment"}


def test_separate_bounds_admit_a_wrench_no_line_gives():
    """The pressure at one end of the line (|Mx| = n l/2), a shear of 133 N and a torsion of
    −3 N·m (the shape of the wrench a ladder's foot was asked for before it slid): inside the
    pyramid, the CoP bound and the torsion bound μ l/6 · n taken separately, but the unloaded
    end would have to carry f_bx = Fx/2 − Mz/l ≈ 105 N with no normal force; the LP and the
    rows refuse it, and the margins name the end."""
    n = 400.0
    w = np.array([133.0, 0.0, -n, n * L / 2, -3.0])
    mu_in = MU / math.sqrt(2)
    separate = abs(w[0]) <= mu_in * n and abs(w[3]) <= n * L / 2 and abs(w[4]) <= MU * L / 6 * n
    assert separate
    assert not _lp_realisable(w, L, MU, 4, 10.0, 1e4)
    c = LineContact("left_sole_link", ly=L, mu=MU)
    C, d = c.inequalities()
    assert np.any(C @ w > d)
    m = c.margins(w)
    assert m["friction_b"] == pytest.approx(-(133.0 / 2 + 3.0 / L))
    assert m["friction_a"] > 0 and not c.satisfied(w) and m["friction_use"] == math.inf
    # the pressure centred: the same shear with a third of that torsion is realisable
    # (f_bx = 66.5 + 1/L = 79.3 N ≤ μ_in n/2 = 84.9 N)
    w[3], w[4] = 0.0, -1.0
    assert _lp_realisable(w, L, MU, 4, 10.0, 1e4) and np.all(C @ w <= d)


def test_no_separate_torsion_coefficient():
    with pytest.raises(ContactConditionError, match="end points"):
        LineContact("left_sole_link", ly=L, mu_torsion=0.01)


@pytest.fixture(scope="module")
def talos():
    return load_robot("talos")


def test_controllers_with_a_line_contact(talos):
    """Standing with the left sole as a line across the foot (at the sole frame's origin) and
    the right as a plane, CoM and torso held with a lateral and a yaw demand: the QP's f_c
    holds C f ≤ d, every exact margin, and the LP finds the line's two end forces; the closed
    form with reaction-force control (35)–(40) ends inside the conditions too."""
    q, v = talos.q_reference(), np.zeros(talos.nv)
    talos.update(q, v)
    line = LineContact("left_sole_link", ly=0.1, mu=0.5, f_min=5.0, name="left_line").bind(talos)
    contacts = [line, foot_contact(talos, "right", mu=0.5)]
    com = ComTask(talos.com.copy(), kp=0.0, kd=0.0)
    com.set_velocity_reference(np.zeros(3), np.array([0.0, 0.4, 0.0]))
    torso = FrameOrientationTask("torso_2_link", talos.frame_placement("torso_2_link").rotation, kp=0.0, kd=0.0)
    torso.set_velocity_reference(np.zeros(3), np.array([0.0, 0.0, 2.0]))
    tasks = [com, torso]
    for res in (QPController(talos, contacts, tasks).compute(q, v),
                ClosedFormController(talos, contacts, tasks, clip=True).compute(q, v)):
        assert res.status.ok, res.status.message
        f = res.forces["left_line"]
        C, d = line.inequalities()
        assert np.all(C @ f <= d + 1e-6 * np.abs(d).max())
        assert line.satisfied(f, tol=1e-6)
        assert _lp_realisable(f, 0.1, 0.5, 4, 0.0, 1e9)
        assert res.status.contact_margins["left_line"] == pytest.approx(line.margins(f))


def test_friction_use_on_the_cop_bound_is_finite():
    """A wrench with the pressure at one end to round-off (what a QP returns on that bound):
    the unloaded end carries nothing, and the use is the loaded end's alone, ‖f_b‖/(μ n)."""
    c = LineContact("left_sole_link", ly=L, mu=MU)
    n, fx, fy = 470.0, 190.0, -36.0
    w = np.array([fx, fy, -n, -n * L / 2 * (1 + 1e-15), -fx * L / 2])  # all of it at y = +l/2 (end b)
    m = c.margins(w)
    assert m["friction_use"] == pytest.approx(math.hypot(fx, fy) / (MU * n), rel=1e-9)
    w[3] = -n * L / 2 * 1.01  # beyond the end: refused
    assert c.margins(w)["friction_use"] == math.inf and c.margins(w)["cop_y"] < 0


def test_pyramid_phase_puts_the_vertices_on_the_axes():
    """``pyramid_phase`` = π/4 with 4 sides: |Fx| + |Fy| ≤ μ n, the full μ along x and y (on
    the circular cone there), μ/√2 per axis on the diagonal; a non-finite phase is refused."""
    from contacts import PointContact

    c = PointContact("gripper_left_base_link", mu=MU, pyramid_phase=math.pi / 4)
    C, d = c.inequalities()
    n = 300.0
    for f in ([MU * n, 0, -n], [0, -MU * n, -n], [MU * n / 2, MU * n / 2, -n]):
        f = np.array(f)
        assert np.max(C[2:] @ f - d[2:]) == pytest.approx(0.0, abs=1e-9)  # on a face or an edge
    assert c.margins(np.array([MU * n, 0, -n]))["friction"] == pytest.approx(0.0, abs=1e-9)
    assert np.any(C @ np.array([MU * n * 1.001, 0, -n]) > d)
    with pytest.raises(ContactConditionError, match="pyramid_phase"):
        PointContact("gripper_left_base_link", pyramid_phase=math.nan)


def test_separate_conditions_are_fig2s_bounds():
    """``conditions="separate"``: the pyramid, |Mx| ≤ n l/2 and |Mz| ≤ μ l/6 · n as separate
    rows (the regression wrench above passes them), the generic margins with ``torsion``, the
    float path equal to them; an unknown name is refused."""
    c = LineContact("left_sole_link", ly=L, mu=MU, conditions="separate")
    C, d = c.inequalities()
    n = 400.0
    w = np.array([133.0, 0.0, -n, n * L / 2, -3.0])
    assert np.all(C @ w <= d + 1e-9) and c.satisfied(w)
    m = c.margins(w)
    assert m["torsion"] == pytest.approx(MU * L / 6 * n - 3.0)
    assert contact_margins(c, w, c.margin_constants()) == pytest.approx(m)
    assert LineContact("left_sole_link", conditions="separate", mu_torsion=0.01)._torsion() == 0.01
    with pytest.raises(ContactConditionError, match="conditions"):
        LineContact("left_sole_link", conditions="cwc")


@pytest.mark.parametrize("damping", [0.0, 15.0])
def test_contact_damping_brakes_the_contact_velocity(talos, damping):
    """Contact.damping k_d: q̈ meeting the contact's rows J_c q̈ = −J̇_c q̇ − k_d J_c q̇ (here
    the minimum-norm one) changes the frame's world velocity, by finite differences of the
    state, at the rate −k_d (linear velocity of its origin and angular velocity); k_d = 0 (the
    rigid contact) keeps it. For a plane contact (every direction constrained) and a line (the
    roll about its axis free: the constrained rows in the frame's axes)."""
    rng = np.random.default_rng(3)
    q0 = talos.q_reference()
    v0 = rng.normal(scale=0.3, size=talos.nv)
    for contact in (PlaneContact("left_sole_link", damping=damping), LineContact("left_sole_link", damping=damping)):
        contact.bind(talos)
        talos.update(q0, v0)
        J, a0 = contact.jacobian(talos), contact.drift(talos)
        qdd = -np.linalg.pinv(J) @ a0
        fid = talos.frame_id("left_sole_link")

        def world_rows(q, v):
            # the frame's world velocity in the frame's axes at (q0, v0): the constrained rows
            talos.update(q, v)
            V = pin.getFrameVelocity(talos.model, talos.data, fid, pin.LOCAL_WORLD_ALIGNED).vector
            return np.concatenate([R0.T @ V[:3], R0.T @ V[3:]])[list(contact.rows)]

        R0 = talos.frame_placement("left_sole_link").rotation.copy()
        h = 1e-6
        before = world_rows(q0, v0)
        after = world_rows(pin.integrate(talos.model, q0, v0 * h), v0 + qdd * h)
        rate = (after - before) / h
        assert np.allclose(rate, -damping * before, atol=1e-4 * (1 + np.abs(before).max() * max(damping, 1.0)))


def test_contact_damping_is_checked():
    with pytest.raises(ContactConditionError, match="damping"):
        LineContact("left_sole_link", damping=-1.0)
