"""DCM step adaptation (sims.gait.StepAdapter) against the linear inverted pendulum."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sims.gait import StepAdapter, StepLimits, WalkingPattern, clamp_footstep, dcm_step_offset, plan_footsteps

Z_C, G = 0.87, 9.81
OMEGA = np.sqrt(G / Z_C)
LEFT, RIGHT = (np.array([0.0, 0.085, 0.0]), 0.0), (np.array([0.0, -0.085, 0.0]), 0.0)


def _lip(x0, v0, zmp, t_span):
    """Integrate c_dd = omega^2 (c - p(t)) numerically (the independent reference)."""
    sol = solve_ivp(lambda t, y: [y[1], OMEGA**2 * (y[0] - zmp(t))], t_span, [x0, v0], rtol=1e-11, atol=1e-12)
    x, v = sol.y[:, -1]
    return x + v / OMEGA  # the DCM at the end


@pytest.mark.parametrize("dv, t_push, t_meas", [(0.25, 0.1, 0.1), (-0.15, 0.0, 0.3), (0.3, 0.2, 0.5)])
def test_offset_is_where_the_pushed_pendulum_takes_the_dcm(dv, t_push, t_meas):
    # a pendulum leaving its support foot (p = 0) over a single support of 0.8 s, pushed at t_push
    T, x0, v0 = 0.8, -0.03, 0.12
    xi_nom_T = _lip(x0, v0, lambda t: 0.0, (0.0, T))
    x_p, v_p = solve_ivp(lambda t, y: [y[1], OMEGA**2 * y[0]], (0.0, t_push), [x0, v0], rtol=1e-11, atol=1e-12).y[:, -1]
    # the measured error at t_meas, after the impulse dv at t_push
    sol = solve_ivp(lambda t, y: [y[1], OMEGA**2 * y[0]], (t_push, t_meas), [x_p, v_p + dv], rtol=1e-11,
                    atol=1e-12) if t_meas > t_push else None
    xm, vm = sol.y[:, -1] if sol is not None else (x_p, v_p + dv)
    xn, vn = solve_ivp(lambda t, y: [y[1], OMEGA**2 * y[0]], (0.0, t_meas), [x0, v0], rtol=1e-11, atol=1e-12).y[:, -1] \
        if t_meas > 0 else (x0, v0)
    err = np.array([xm + vm / OMEGA - (xn + vn / OMEGA), 0.0])
    xi_push_T = _lip(xm, vm, lambda t: 0.0, (t_meas, T))
    off = dcm_step_offset(err, T - t_meas, OMEGA)
    assert off[0] == pytest.approx(xi_push_T - xi_nom_T, rel=1e-7)
    assert off[1] == 0.0
    # the velocity-impulse closed form: dv / omega exp(omega (T - t_push))
    assert off[0] == pytest.approx(dv / OMEGA * np.exp(OMEGA * (T - t_push)), rel=1e-7)


@pytest.mark.parametrize("d", [0.01, 0.03])
def test_ankle_margin_leaves_the_next_foot_exactly_its_margin(d):
    # error e > d: the ankle pushes the ZMP d toward it the whole single support; the step takes
    # the rest, and what is left at touch-down is d, what the new foot's ankle can hold
    T, e = 0.6, 0.05
    xi_T = _lip(e, 0.0, lambda t: d, (0.0, T))  # nominal: DCM at 0 on a ZMP at 0 stays at 0
    off = dcm_step_offset([e, -e], T, OMEGA, (d, d))
    assert xi_T - off[0] == pytest.approx(d, rel=1e-7)
    assert off[1] == pytest.approx(-off[0])
    assert np.all(dcm_step_offset([0.9 * d, -0.9 * d], T, OMEGA, (d, d)) == 0.0)  # the ankle holds it


def _pattern(n=4):
    steps = plan_footsteps(LEFT, RIGHT, n, 0.2)
    return WalkingPattern(steps, LEFT, RIGHT, z_c=Z_C, t_single=0.8, t_double=0.3, swing_horizontal_fraction=0.8)


def test_no_disturbance_leaves_the_plan_unchanged():
    pat = _pattern()
    ref = _pattern()
    ad = StepAdapter(pat, zmp_margin=(0.0, 0.0), threshold=1e-6)
    ts = np.arange(0.0, pat.duration, 0.01)
    for t in ts:
        c = pat.com(t)
        assert ad.update(t, c.pos, c.vel) is None
    assert ad.events == []
    for a, b in zip(pat.footsteps, ref.footsteps):
        np.testing.assert_array_equal(a.position, b.position)
    np.testing.assert_array_equal(pat._X, ref._X)


@pytest.mark.parametrize("t, dv", [(1.2, (0.08, 0.0)), (1.35, (0.0, 0.06)), (2.3, (-0.05, -0.04))])
def test_velocity_impulse_moves_the_step_by_the_lip_amount(t, dv):
    pat, ref = _pattern(), _pattern()
    wide = StepLimits(max_forward=2.0, max_backward=2.0, min_width=0.01, max_width=2.0)
    ad = StepAdapter(pat, zmp_margin=(0.0, 0.0), limits=wide)
    ph = pat.phase(t)
    assert ph.kind == "single"
    k, side = ph.step_index, ph.swing_side
    c = pat.com(t)
    before = pat.foot_pose(side, t), pat.com(t)
    ev = ad.update(t, c.pos, c.vel + np.array([*dv, 0.0]))
    expect = np.array(dv) / OMEGA * np.exp(OMEGA * (ph.t_end - t))
    np.testing.assert_allclose(ev["delta"], expect, rtol=1e-9)
    for i, (a, b) in enumerate(zip(pat.footsteps, ref.footsteps)):  # this step and all later ones move
        np.testing.assert_allclose(a.position[:2] - b.position[:2], expect if i >= k else 0.0, atol=1e-12)
    # swing foot and CoM references continuous at t (C2 / C1), the swing ends on the new footstep
    after = pat.foot_pose(side, t), pat.com(t)
    for x, y in zip(before[0][:3], after[0][:3]):
        np.testing.assert_allclose(x, y, atol=1e-12)
    np.testing.assert_allclose(before[1].pos, after[1].pos, atol=1e-12)
    np.testing.assert_allclose(before[1].vel, after[1].vel, atol=1e-12)
    np.testing.assert_allclose(pat.foot_pose(side, ph.t_end).pos[:2], pat.footsteps[k].position[:2], atol=1e-12)
    # the ZMP reference of the next double support ends on the new foot; the walk ends shifted
    ph_ds = pat.phase(ph.t_end + 0.01)
    np.testing.assert_allclose(pat.zmp_reference(ph_ds.t_end - 1e-9)[:2], pat.footsteps[k].position[:2], atol=1e-6)
    np.testing.assert_allclose(pat.com(pat.duration + 1.0).pos[:2] - ref.com(ref.duration + 1.0).pos[:2], expect,
                               atol=2e-3)
    # the swing path stays smooth: finite differences of its position match its velocity
    h = 1e-5
    for tt in (t + 0.05, t + 0.2):
        fd = (pat.foot_pose(side, tt + h).pos - pat.foot_pose(side, tt - h).pos) / (2 * h)
        np.testing.assert_allclose(fd, pat.foot_pose(side, tt).vel, atol=1e-5)


def test_limits_are_respected():
    pat = _pattern()
    lim = StepLimits.for_pattern(pat)
    ad = StepAdapter(pat, zmp_margin=(0.0, 0.0))
    t = 1.15  # step 0: the right foot swings, the left supports
    ph = pat.phase(t)
    sup = pat.initial_feet["left"][0][:2]
    c = pat.com(t)
    ad.update(t, c.pos, c.vel + np.array([3.0, 3.0, 0.0]))  # forward and to the left (toward the stance leg)
    r = pat.footsteps[ph.step_index].position[:2] - sup
    assert r[0] == pytest.approx(lim.max_forward)
    assert -r[1] == pytest.approx(lim.min_width)  # the legs do not cross
    ad.update(t + 0.01, c.pos, c.vel + np.array([-3.0, -3.0, 0.0]))  # backward and outward
    r = pat.footsteps[ph.step_index].position[:2] - sup
    assert r[0] == pytest.approx(-lim.max_backward)
    assert -r[1] == pytest.approx(lim.max_width)
    # rotated support foot: the limits hold in its own frame
    yaw = 0.5
    xy = clamp_footstep([5.0, 0.0], [0.0, 0.0], yaw, "left", lim)
    rel = np.array([[np.cos(yaw), np.sin(yaw)], [-np.sin(yaw), np.cos(yaw)]]) @ xy
    assert lim.min_width - 1e-12 <= rel[1] <= lim.max_width + 1e-12 and rel[0] <= lim.max_forward + 1e-12


def test_no_adaptation_outside_single_support_or_too_late():
    pat = _pattern()
    ad = StepAdapter(pat, min_time=0.15)
    push = np.array([0.5, 0.5, 0.0])
    for t in (0.5, 1.85, 1.0 + 0.64 - 0.1):  # start phase, double support, swing nearly down
        c = pat.com(t)
        assert ad.target(t, c.pos, c.vel + push) is None
        assert ad.update(t, c.pos, c.vel + push) is None


def test_bad_inputs():
    with pytest.raises(ValueError, match="preview"):
        StepAdapter(WalkingPattern(plan_footsteps(LEFT, RIGHT, 2, 0.1), LEFT, RIGHT, mode="paper"))
    pat = _pattern()
    with pytest.raises(ValueError, match="no longer moves"):
        pat.shift_footsteps(0, [0.05, 0.0], 1.7)
    with pytest.raises(ValueError, match="out of range"):
        pat.shift_footsteps(9, [0.05, 0.0], 1.2)
    with pytest.raises(ValueError, match="step limits"):
        StepLimits(0.4, 0.2, 0.3, 0.2)
    with pytest.raises(ValueError, match="side"):
        clamp_footstep([0, 0], [0, 0], 0.0, "middle", StepLimits.for_pattern(pat))
    with pytest.raises(ValueError, match="zmp_margin"):
        dcm_step_offset([0.1, 0.0], 0.3, OMEGA, (-0.01, 0.0))


def test_the_walk_moves_its_footsteps_on_a_measured_push():
    # Walk.update with a pushed state (the base moving sideways at 0.3 m/s in single support):
    # the walk's footstep list and swing target follow the adapter; off with step_adaptation=False
    import wbc
    from sims.behaviours.walk import Walk

    class NoContact:
        def contact_wrench(self, frame, placement):
            return np.zeros(6)

    robot = wbc.load_robot("talos")
    walks = {on: Walk(robot, steps=3, step_adaptation=on) for on in (True, False)}
    assert walks[False].adapter is None
    for on, w in walks.items():
        w.controller_dt = 1e-3
        q, v = w.initial_state()
        planned = [s.position.copy() for s in w.footsteps]
        t = 1.05  # 0.05 s into step 0's single support (the right foot swings)
        w.update(0.999, q, v, NoContact())
        v = v.copy()
        v[1] = -0.3  # the whole robot drifting toward the swing foot's side
        w.update(t, q, v, NoContact())
        moved = w.footsteps[0].position[:2] - planned[0][:2]
        if on:
            assert w.footsteps is w.pattern.footsteps and w.adapter.events
            assert moved[1] < -0.05 and abs(moved[0]) < 0.05  # outward, by the LIP amount or the width limit
            lim = w.adapter.limits
            sup = w.pattern.initial_feet["left"][0][:2]
            assert lim.min_width - 1e-9 <= sup[1] - w.footsteps[0].position[1] <= lim.max_width + 1e-9
            np.testing.assert_allclose(w.pattern.foot_pose("right", w.pattern.phase(t).t_end).pos[:2],
                                       w.footsteps[0].position[:2], atol=1e-12)
        else:
            np.testing.assert_array_equal(moved, 0.0)


def test_push_demo_counts_moves_and_rejects_bad_arguments(tmp_path, capsys):
    from sims.step_adaptation_demo import _largest_move, main

    # step 1 moved twice (+5 cm, then back 2 cm), step 3 once more: footstep 3 carries all three
    shifts = [{"step": 1, "delta": [0.05, 0.0]}, {"step": 1, "delta": [-0.02, 0.0]}, {"step": 3, "delta": [0.0, 0.04]}]
    assert _largest_move(shifts) == pytest.approx(0.05)
    assert _largest_move([]) == 0.0
    assert main(["--out", str(tmp_path), "--steps", "4", "--step-index", "4"]) == 2
    assert "--step-index 4" in capsys.readouterr().err
    assert main(["--out", str(tmp_path), "--impulses", "a"]) == 2
    assert main(["--out", str(tmp_path), "--replot"]) == 2
    assert "no " in capsys.readouterr().err


def test_retime_step_keeps_the_references_continuous_and_shifts_the_rest():
    pat, ref = _pattern(), _pattern()
    t, k = 1.2, 0
    side = pat.phase(t).swing_side
    before = pat.foot_pose(side, t), pat.com(t)
    pat.retime_step(k, 1.6, t)  # 0.2 s earlier than planned
    after = pat.foot_pose(side, t), pat.com(t)
    for x, y in zip(before[0][:3], after[0][:3]):
        np.testing.assert_allclose(x, y, atol=1e-12)
    np.testing.assert_allclose(before[1].pos, after[1].pos, atol=1e-12)
    np.testing.assert_allclose(before[1].vel, after[1].vel, atol=1e-12)
    end = pat.foot_pose(side, 1.6 - 1e-9)
    np.testing.assert_allclose(end.pos, pat.footsteps[k].position, atol=1e-6)
    np.testing.assert_allclose(end.vel, 0.0, atol=1e-5)
    assert pat.duration == pytest.approx(ref.duration - 0.2)
    assert pat.phase(1.61).kind == "double" and pat.phase(1.61).t_begin == pytest.approx(1.6)
    assert pat.phase(1.61).t_end == pytest.approx(ref.phase(1.81).t_end - 0.2)
    h = 1e-5
    for tt in (1.25, 1.4, 1.55):  # the re-timed swing is smooth: finite differences match its velocity
        fd = (pat.foot_pose(side, tt + h).pos - pat.foot_pose(side, tt - h).pos) / (2 * h)
        np.testing.assert_allclose(fd, pat.foot_pose(side, tt).vel, atol=1e-5)
    with pytest.raises(ValueError, match="only earlier"):
        pat.retime_step(1, 10.0, 1.7)
    # a re-timed swing moved again: still continuous, still landing at its new time, on the new footstep
    b = pat.foot_pose(side, 1.3)
    pat.shift_footsteps(0, [0.03, -0.02], 1.3)
    a = pat.foot_pose(side, 1.3)
    for x, y in zip(b[:3], a[:3]):
        np.testing.assert_allclose(x, y, atol=1e-12)
    np.testing.assert_allclose(pat.foot_pose(side, 1.6 - 1e-9).pos, pat.footsteps[0].position, atol=1e-6)
    np.testing.assert_allclose(pat.footsteps[0].position[:2] - ref.footsteps[0].position[:2], [0.03, -0.02], atol=1e-12)


def test_step_timing_lands_the_step_earlier_where_the_dcm_fits_the_limits():
    # an outward push the width limit cannot take at the planned time: the step lands when the
    # LIP offset dv/omega exp(omega tau') has shrunk to what the limit leaves
    pat = _pattern()
    lim = StepLimits(max_forward=0.5, max_backward=0.3, min_width=0.14, max_width=0.3)
    ad = StepAdapter(pat, zmp_margin=(0.0, 0.0), limits=lim, adapt_timing=True, min_step_time=0.1)
    t = 1.1  # step 0: the right foot swings (outward = -y), touch-down planned at 1.8
    c = pat.com(t)
    dv = 0.08
    ev = ad.update(t, c.pos, c.vel - np.array([0.0, dv, 0.0]))
    room = lim.max_width - 0.17  # from the planned width to the limit
    tau_new = np.log(room / (dv / OMEGA)) / OMEGA
    assert 0.1 < tau_new < 0.7
    assert ev["touchdown"] == pytest.approx(t + tau_new, rel=1e-9)
    np.testing.assert_allclose(ev["target"], [pat.footsteps[0].position[0], 0.085 - lim.max_width], atol=1e-9)
    np.testing.assert_allclose(ev["offset"], [0.0, -room], atol=1e-9)  # fits exactly: not clipped
    assert pat.phase(t + tau_new + 1e-6).kind == "double"
    # 10 ms later the error has grown as the LIP says: the new landing time and place still fit, nothing moves
    c1 = _pattern().com(t + 0.01)  # the plan as it stood when the step began (the adapter's reference)
    e1 = -dv / OMEGA * np.exp(OMEGA * 0.01)
    assert ad.update(t + 0.01, c1.pos, c1.vel + np.array([0.0, OMEGA * e1, 0.0])) is None
    # toward the support leg there is no room at all: the earliest landing, at the width limit
    pat2 = _pattern()
    ad2 = StepAdapter(pat2, zmp_margin=(0.0, 0.0), limits=lim, adapt_timing=True, min_step_time=0.3)
    ev2 = ad2.update(t, c.pos, c.vel + np.array([0.0, dv, 0.0]))
    assert ev2["touchdown"] == pytest.approx(t + 0.3)
    assert pat2.footsteps[0].position[1] == pytest.approx(0.085 - lim.min_width)
