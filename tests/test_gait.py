"""Behavioural tests of the walking pattern generator (sims/gait.py)."""
import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from sims.gait import Footstep, GaitTimeline, WalkingPattern, plan_footsteps  # noqa: E402

ZC = 0.87
G = 9.81
LEFT = (np.array([0.0, 0.085, 0.0]), 0.0)
RIGHT = (np.array([0.0, -0.085, 0.0]), 0.0)
DT = 0.001


def _other(side):
    return "right" if side == "left" else "left"


@pytest.fixture(scope="module")
def steps():
    return plan_footsteps(LEFT, RIGHT, 10, 0.2)


@pytest.fixture(scope="module")
def walk(steps):
    return WalkingPattern(steps, LEFT, RIGHT, z_c=ZC)


@pytest.fixture(scope="module")
def samples(walk):
    ts = np.arange(0.0, walk.duration + 1e-9, DT)
    com = [walk.com(t) for t in ts]
    return dict(
        t=ts,
        c=np.array([s.pos for s in com]), v=np.array([s.vel for s in com]),
        a=np.array([s.acc for s in com]),
        zmp=np.array([walk.zmp(t) for t in ts]),
        ref=np.array([walk.zmp_reference(t) for t in ts]),
        ph=[walk.phase(t) for t in ts],
    )


# ---------------------------------------------------------------- footsteps
def test_straight_plan(steps):
    assert len(steps) == 10
    assert all(isinstance(s, Footstep) for s in steps)
    assert [s.side for s in steps] == ["right", "left"] * 5
    xs = [s.position[0] for s in steps]
    assert np.all(np.diff(xs) >= -1e-12)
    assert np.allclose(np.diff(xs)[:-1], 0.2)  # each step advances step_length
    final_mid = 0.5 * (steps[-1].position + steps[-2].position)
    assert 1.8 - 1e-9 <= final_mid[0] <= 2.0
    # feet side by side at the end, initial separation kept everywhere
    assert steps[-1].position[0] == pytest.approx(steps[-2].position[0])
    for s in steps:
        assert s.position[1] == pytest.approx(0.085 if s.side == "left" else -0.085)
        assert s.position[2] == 0.0 and s.yaw == 0.0


def test_plan_options():
    st = plan_footsteps(LEFT, RIGHT, 4, 0.1, step_width=0.25, first_side="left")
    assert [s.side for s in st] == ["left", "right", "left", "right"]
    assert st[0].position[1] == pytest.approx(0.125)
    assert st[1].position[1] == pytest.approx(-0.125)
    # the (x, y, z, yaw) form is accepted too
    st2 = plan_footsteps((0, 0.085, 0, 0), (0, -0.085, 0, 0), 4, 0.1, 0.25, first_side="left")
    assert all(np.allclose(a.position, b.position) for a, b in zip(st, st2))
    assert plan_footsteps(LEFT, RIGHT, 0, 0.2) == []


def test_turn_in_place():
    turn = np.pi / 2
    st = plan_footsteps(LEFT, RIGHT, 6, 0.0, turn=turn, first_side="left")
    assert st[-1].yaw == pytest.approx(turn) and st[-2].yaw == pytest.approx(turn)
    # per-side yaw increments add up to the requested angle
    for side in ("left", "right"):
        yaws = [0.0] + [s.yaw for s in st if s.side == side]
        assert np.sum(np.diff(yaws)) == pytest.approx(turn)
    mids = [0.5 * (a.position + b.position) for a, b in zip(st[:-1], st[1:]) if a.yaw == b.yaw]
    assert np.allclose(mids[-1], 0.0, atol=1e-12)  # turned about the mid-point
    for s in st:  # every foot at half the width from the (fixed) mid-point
        assert np.linalg.norm(s.position[:2]) == pytest.approx(0.085)


def test_turn_along_arc():
    n, length, turn = 9, 0.15, np.pi / 2
    st = plan_footsteps(LEFT, RIGHT, n, length, turn=turn, first_side="left")
    dth = turn / (n - 1)
    radius = length / (2 * np.sin(dth / 2))  # mid-line frames lie on this circle
    centre = np.array([0.0, radius])
    for s in st:
        r = np.linalg.norm(s.position[:2] - centre)
        assert r == pytest.approx(radius - 0.085 if s.side == "left" else radius + 0.085)
    assert st[-1].yaw == pytest.approx(turn)
    assert np.diff([s.yaw for s in st[:-1]]) == pytest.approx(np.full(n - 2, dth))


# ------------------------------------------------------------------ phases
def test_phase_sequence(walk, steps, samples):
    seq = []
    for p in samples["ph"]:
        key = (p.kind, p.contact, p.step_index)
        if not seq or seq[-1] != key:
            seq.append(key)
    expected = [("start", "both", 0)]
    for i, s in enumerate(steps):
        expected.append(("single", _other(s.side), i))
        if i < len(steps) - 1:
            expected.append(("double", "both", i + 1))
    expected.append(("end", "both", len(steps)))
    assert seq == expected
    assert walk.duration == pytest.approx(1.0 + 10 * 0.8 + 9 * 0.2 + 1.0)
    assert all(0.0 <= p.progress <= 1.0 for p in samples["ph"])
    p = walk.phase(0.5)
    assert p.time_to_liftoff == pytest.approx(0.5)
    assert p.time_to_touchdown == pytest.approx(1.3)
    p = walk.phase(1.2)  # single support of step 0
    assert p.swing_side == "right" and p.progress == pytest.approx(0.25)
    assert p.time_to_touchdown == pytest.approx(0.6)
    assert p.time_to_liftoff == pytest.approx(0.8)
    p = walk.phase(walk.duration - 0.1)
    assert np.isinf(p.time_to_liftoff) and np.isinf(p.time_to_touchdown)


# ------------------------------------------------------------------- feet
def test_swing_trajectory(walk, steps):
    ts = np.arange(0.0, walk.duration, DT)
    for side in ("left", "right"):
        fs = [walk.foot_pose(side, t) for t in ts]
        p = np.array([f.pos for f in fs])
        v = np.array([f.vel for f in fs])
        # continuity: finite differences match the analytic derivatives
        assert np.abs(np.diff(p, axis=0) / DT - 0.5 * (v[1:] + v[:-1])).max() < 1e-3
        assert np.abs(np.diff(v, axis=0)).max() < 5.0 * DT  # no velocity jumps
        phases = [walk.phase(t) for t in ts]
        support = np.array([ph.swing_side != side for ph in phases])
        assert np.abs(v[support]).max() < 1e-9  # stationary when not swinging
        assert p[:, 2].max() == pytest.approx(0.05, abs=1e-6)
        assert p[:, 2].min() >= -1e-12
        assert np.allclose(p[-1], [s for s in steps if s.side == side][-1].position)

    t0 = 1.0 + 0.8 + 0.2  # step 1 (left) swings over [2.0, 2.8]
    for t in (t0, t0 + 0.8):
        f = walk.foot_pose("left", t)
        assert np.allclose(f.vel, 0.0, atol=1e-12) and np.allclose(f.acc, 0.0, atol=1e-9)
    apex = walk.foot_pose("left", t0 + 0.4)
    assert apex.pos[2] == pytest.approx(0.05)
    assert apex.pos[0] == pytest.approx(0.2)  # half-way from x=0 to x=0.4
    eps = 1e-6
    for t in (t0 - eps, t0 + 0.8 + eps):  # velocity continuous across lift-off/touch-down
        assert np.linalg.norm(walk.foot_pose("left", t).vel) < 1e-6
    assert np.allclose(walk.foot_pose("left", t0 + 0.8).pos, steps[1].position)


def test_swing_yaw():
    st = plan_footsteps(LEFT, RIGHT, 6, 0.0, turn=np.pi / 2, first_side="left")
    wp = WalkingPattern(st, LEFT, RIGHT)
    ts = np.arange(1.0, 1.8 + 1e-9, DT)  # first swing, left foot 0 -> pi/10
    fs = [wp.foot_pose("left", t) for t in ts]
    yaw = np.array([f.yaw for f in fs])
    rate = np.array([f.yaw_rate for f in fs])
    assert yaw[0] == pytest.approx(0.0) and yaw[-1] == pytest.approx(np.pi / 10)
    assert np.all(np.diff(yaw) >= -1e-12)
    assert np.allclose(np.diff(yaw) / DT, 0.5 * (rate[1:] + rate[:-1]), atol=1e-4)
    assert rate[0] == pytest.approx(0.0) and rate[-1] == pytest.approx(0.0, abs=1e-9)


# -------------------------------------------------------------- CoM / ZMP
def test_zmp_reference_on_feet(walk, samples):
    for ph, r, t in zip(samples["ph"], samples["ref"], samples["t"]):
        if ph.kind == "single":
            assert np.allclose(r, walk.foot_pose(ph.contact, t).pos)
    assert np.allclose(samples["ref"][0], 0.0)
    assert np.allclose(samples["ref"][-1][:2], walk.final_midpoint[:2])


def test_zmp_tracks_reference(walk, samples):
    z, ref = samples["zmp"], samples["ref"]
    c, a = samples["c"], samples["a"]
    assert np.allclose(z[:, :2], c[:, :2] - ZC / G * a[:, :2])  # cart-table ZMP
    err = np.linalg.norm(z - ref, axis=1)
    single = np.array([p.kind == "single" for p in samples["ph"]])
    assert err[single].max() < 0.05
    assert err[single].max() < 0.01  # in fact well within the foot
    assert np.sqrt(np.mean(err**2)) < 0.01
    # inside a 20 x 10 cm sole of the support foot during single support
    for ph, zi, t in zip(samples["ph"], z, samples["t"]):
        if ph.kind == "single":
            d = zi - walk.foot_pose(ph.contact, t).pos
            assert abs(d[0]) < 0.1 and abs(d[1]) < 0.05


def test_com_continuity(samples):
    c, v, a = samples["c"], samples["v"], samples["a"]
    assert np.allclose(c[:, 2], ZC) and np.allclose(v[:, 2], 0.0) and np.allclose(a[:, 2], 0.0)
    assert np.abs(np.diff(c, axis=0) / DT - 0.5 * (v[1:] + v[:-1])).max() < 1e-4
    assert np.abs(np.diff(v, axis=0) / DT - 0.5 * (a[1:] + a[:-1])).max() < 1e-3
    assert np.abs(np.diff(v, axis=0)).max() < 3.0 * DT  # |a| < 3 m/s^2, no jumps
    assert np.abs(np.diff(a, axis=0)).max() < 0.05  # acceleration continuous too
    assert c[:, 0].max() < 1.8 + 1e-3 and np.abs(c[:, 1]).max() < 0.085  # stays between feet


def test_com_starts_and_ends_at_rest(walk):
    s = walk.com(0.0)
    assert np.allclose(s.pos, [0.0, 0.0, ZC]) and np.allclose(s.vel, 0) and np.allclose(s.acc, 0)
    end = np.append(walk.final_midpoint[:2], ZC)
    assert np.allclose(end, [1.8, 0.0, ZC])
    e = walk.com(walk.duration)
    assert np.linalg.norm(e.pos - end) < 0.005 and np.linalg.norm(e.vel) < 0.02
    e = walk.com(walk.duration + 1.6)  # settles completely afterwards
    assert np.linalg.norm(e.pos - end) < 1e-3 and np.linalg.norm(e.vel) < 1e-3


def test_turning_walk_tracks():
    st = plan_footsteps(LEFT, RIGHT, 9, 0.15, turn=np.pi / 2, first_side="left")
    wp = GaitTimeline(st, LEFT, RIGHT, z_c=ZC, t_single=0.7, t_double=0.1)
    ts = np.arange(0.0, wp.duration, 0.005)
    err = np.array([np.linalg.norm(wp.zmp(t) - wp.zmp_reference(t)) for t in ts])
    single = np.array([wp.phase(t).kind == "single" for t in ts])
    assert err[single].max() < 0.02
    e = wp.com(wp.duration + 1.6)
    assert np.allclose(e.pos[:2], wp.final_midpoint[:2], atol=1e-3)


def test_standing_still():
    wp = WalkingPattern([], LEFT, RIGHT)
    assert wp.duration == pytest.approx(2.0)
    for t in (0.0, 0.7, 1.9):
        assert wp.phase(t).contact == "both"
        assert np.allclose(wp.com(t).pos, [0, 0, 0.87]) and np.allclose(wp.com(t).vel, 0)


def test_paper_mode(steps):
    wp = WalkingPattern(steps, LEFT, RIGHT, z_c=ZC, mode="paper")
    ts = np.arange(0.0, wp.duration + 1e-9, DT)
    com = [wp.com(t) for t in ts]
    c = np.array([s.pos for s in com])
    v = np.array([s.vel for s in com])
    a = np.array([s.acc for s in com])
    assert np.abs(np.diff(c, axis=0) / DT - 0.5 * (v[1:] + v[:-1])).max() < 1e-4
    assert np.abs(np.diff(v, axis=0) / DT - 0.5 * (a[1:] + a[:-1])).max() < 1e-3
    assert np.abs(np.diff(a, axis=0)).max() < 0.05
    assert np.allclose(c[0], [0, 0, ZC]) and np.allclose(v[0], 0) and np.allclose(a[0], 0)
    assert np.allclose(c[-1], [1.8, 0, ZC]) and np.allclose(v[-1], 0, atol=1e-12)
    # over the support foot at every lift-off, then heading for the next support foot
    # through single *and* double support
    t_lift = 1.0 + np.arange(len(steps)) * 1.0
    for i, t in enumerate(t_lift):
        ph = wp.phase(t + 1e-9)
        sup = wp.foot_pose(ph.contact, t).pos
        assert np.allclose(wp.com(t).pos[:2], sup[:2], atol=1e-9)
        if i + 1 < len(steps):
            nxt = steps[i].position[:2]
            d = [np.linalg.norm(wp.com(t + dt).pos[:2] - nxt) for dt in (0.0, 0.4, 0.8, 0.9, 1.0)]
            assert np.all(np.diff(d) < 0)


def test_scalar_zmp_reference_equals_the_vectorised_one(walk):
    """zmp_reference(t) (plain floats, once per control step) and the array path the preview
    controller is built on give the same reference ZMP."""
    ts = np.linspace(-0.1, walk.duration + 0.1, 997)
    xy = walk._zmp_ref_xy(ts)
    ref = np.array([walk.zmp_reference(t) for t in ts])
    np.testing.assert_allclose(ref[:, :2], xy, rtol=0, atol=1e-12)
    assert np.all(ref[:, 2] == walk.z_ground)


def test_foot_yaw_is_foot_pose_yaw_to_the_bit():
    """The walk reads the feet's yaw alone at every control step (``foot_yaw``): the same float
    as ``foot_pose(...).yaw`` before the first swing, in swings, after them, on a turning walk
    whose footsteps were shifted and one of whose swings was re-timed."""
    st = plan_footsteps(LEFT, RIGHT, 6, 0.1, turn=np.pi / 2, first_side="left")
    wp = WalkingPattern(st, LEFT, RIGHT, z_c=ZC, swing_horizontal_fraction=0.8)
    wp.shift_footsteps(1, [0.02, -0.01], 2.0)  # step 1 (right) moved during its swing
    ph = wp.phase(2.4)
    wp.retime_step(ph.step_index, ph.t_end - 0.1, 2.4)  # and landed 0.1 s earlier
    assert wp._swing_shifts and wp._swing_retimed  # both special paths of foot_pose are in the samples
    ts = np.arange(0.0, wp.duration + 0.5, 0.0007)
    for s in ("left", "right"):
        got = np.array([wp.foot_yaw(s, t) for t in ts])
        want = np.array([wp.foot_pose(s, t).yaw for t in ts])
        assert np.array_equal(got, want), s
    assert len({wp.foot_yaw("right", t) for t in ts}) > 100  # the yaw does move
