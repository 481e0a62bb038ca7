"""The plane contact's corner model (contacts.PlaneContact(conditions="corners"), the contact
wrench cone of a rectangle): ``C f ≤ d`` against an independent linear program (four point
forces at the corners, each in its pyramid, that sum to the wrench), the torsion margin against
the same rows, the float path of wbc.result against ``margins``, a wrench the separate torsion
bound admits that no sole can give, and the QP holding the rows."""
import math
import os
import sys

import numpy as np
import pytest
from scipy.optimize import linprog

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from contacts import PlaneContact  # noqa: E402
from wbc.exceptions import ContactConditionError  # noqa: E402
from wbc.result import contact_margins  # noqa: E402

LX, LY, MU = 0.145, 0.0425, 0.7  # G1's sole, shrunk by the CoP safety factor


def _lp_realisable(w, lx, ly, mu, f_min, f_max):
    """Four point forces at the corners (±lx/2, ±ly/2, 0), each in the inscribed square
    pyramid |f_x|, |f_y| ≤ μ cos(π/4) n_i (n_i = −f_iz), giving the wrench
    w = [Fx Fy Fz Mx My Mz] about the origin (M = Σ p × f written out), f_min ≤ n ≤ f_max."""
    mu_in = mu * math.cos(math.pi / 4)
    corners = [(sx * lx / 2, sy * ly / 2) for sx in (1, -1) for sy in (1, -1)]
    A_eq = np.zeros((6, 12))
    A_ub, b_ub = [], []
    for i, (x, y) in enumerate(corners):
        o = 3 * i
        A_eq[0, o] = A_eq[1, o + 1] = A_eq[2, o + 2] = 1.0
        A_eq[3, o + 2] = y  # Mx = Σ y f_z
        A_eq[4, o + 2] = -x  # My = −Σ x f_z
        A_eq[5, o], A_eq[5, o + 1] = -y, x  # Mz = Σ (x f_y − y f_x)
        for k in (0, 1):
            for s in (1.0, -1.0):
                r = np.zeros(12)
                r[o + k], r[o + 2] = s, mu_in  # s f_k − μ_in n_i ≤ 0
                A_ub.append(r)
                b_ub.append(0.0)
    res = linprog(np.zeros(12), A_ub=np.array(A_ub), b_ub=b_ub, A_eq=A_eq, b_eq=w,
                  bounds=[(None, None)] * 12, method="highs")
    return res.status == 0 and f_min <= -w[2] <= f_max


def _random_wrench(rng, scale):
    n = rng.uniform(20.0, 600.0)
    return np.array([
        rng.uniform(-1, 1) * 0.5 * n * scale, rng.uniform(-1, 1) * 0.5 * n * scale, -n,
        rng.uniform(-1, 1) * n * LY / 2 * scale, rng.uniform(-1, 1) * n * LX / 2 * scale,
        rng.uniform(-1, 1) * 0.05 * n * scale,
    ])


def test_rows_agree_with_corner_lp():
    """For random wrenches, C f ≤ d ⇔ the LP finds corner forces in their pyramids (wrenches
    within 1e-7 of a bound skipped: there the LP's tolerance decides); both outcomes occur."""
    c = PlaneContact("sole", lx=LX, ly=LY, mu=MU, f_min=10.0, f_max=500.0, conditions="corners")
    C, d = c.inequalities()
    assert C.shape == (18, 6)  # 2 normal + 4 friction + 4 CoP + 8 torsion
    rng = np.random.default_rng(2015)
    counts = {True: 0, False: 0}
    for _ in range(800):
        w = _random_wrench(rng, rng.choice([0.4, 1.0]))
        slack = d - C @ w
        if np.min(np.abs(slack)) < 1e-7 * np.abs(w).max():
            continue
        rows_hold = bool(np.all(slack >= 0))
        assert rows_hold == _lp_realisable(w, LX, LY, MU, 10.0, 500.0), w
        counts[rows_hold] += 1
    assert min(counts.values()) > 100, counts


def test_torsion_margin_is_the_torsion_rows():
    """``margins()['torsion']`` ≥ 0 exactly when the eight torsion rows hold, and it equals the
    smallest of their slacks; the float path (wbc.result.contact_margins) gives the same dict."""
    c = PlaneContact("sole", lx=LX, ly=LY, mu=MU, conditions="corners")
    C, d = c.inequalities()
    rng = np.random.default_rng(7)
    consts = c.margin_constants()
    for _ in range(200):
        w = _random_wrench(rng, 1.0)
        m = c.margins(w)
        assert m["torsion"] == pytest.approx(np.min(-(C[-8:] @ w)), abs=1e-9)
        assert contact_margins(c, w, consts) == m
        if np.all(d - C @ w >= 0):  # the pyramids are inscribed in the cones: the rows imply the margins
            assert c.satisfied(w, tol=1e-9)


def test_separate_bound_admits_torsion_no_sole_gives():
    """The CoP at the toe edge with a yaw moment inside |Mz| ≤ μ' n: the separate conditions
    admit it, the LP (and the corner rows) refuse it; at the centre the corner model allows
    more torsion than the separate bound."""
    n = 328.0
    toe = np.array([0.0, 0.0, -n, 0.0, 0.99 * n * LX / 2, 5.0])
    sep = PlaneContact("sole", lx=LX, ly=LY, mu=MU)
    cor = PlaneContact("sole", lx=LX, ly=LY, mu=MU, conditions="corners")
    assert sep.satisfied(toe) and not _lp_realisable(toe, LX, LY, MU, 1.0, 5000.0)
    assert not cor.satisfied(toe) and cor.margins(toe)["torsion"] < 0
    centre_mz = MU * math.cos(math.pi / 4) * (LX + LY) / 2 * n * 0.99
    centre = np.array([0.0, 0.0, -n, 0.0, 0.0, centre_mz])
    assert cor.satisfied(centre) and _lp_realisable(centre, LX, LY, MU, 1.0, 5000.0)
    assert not sep.satisfied(centre)


def test_corners_refuses_what_it_cannot_represent():
    with pytest.raises(ContactConditionError, match="mu_torsion"):
        PlaneContact("sole", conditions="corners", mu_torsion=0.01)
    with pytest.raises(ContactConditionError, match="pyramid_sides"):
        PlaneContact("sole", conditions="corners", pyramid_sides=8)
    with pytest.raises(ContactConditionError, match="conditions"):
        PlaneContact("sole", conditions="corner")


def test_bilateral_plane_keeps_grip_bounds():
    c = PlaneContact("hand", conditions="corners", unilateral=False)
    C, d = c.inequalities()
    assert C.shape == (12, 6) and set(c.margins(np.zeros(6))) == {"grip", "grip_moment"}


def test_robot_description_chooses_the_sole_conditions():
    """``[feet] conditions`` reaches foot_contact: G1's narrow soles use the corner model,
    Talos's the separate bounds; a keyword still overrides; an unknown value is refused."""
    from contacts import foot_contact
    from wbc import load_robot
    from wbc.robots import DescriptionError, description_from_text, description_path

    assert foot_contact(load_robot("g1"), "left").conditions == "corners"
    talos = load_robot("talos")
    assert foot_contact(talos, "left").conditions == "separate"
    assert foot_contact(talos, "left", conditions="corners").conditions == "corners"
    path = description_path("g1")
    text = path.read_text().replace('conditions = "corners"', 'conditions = "corner"')
    with pytest.raises(DescriptionError, match="feet.conditions"):
        description_from_text(text, path)
