"""Walking in PyBullet (§V-B): physics outcomes measured in the plant."""

from __future__ import annotations

import numpy as np
import pytest

import wbc
from sims.behaviours import Walk
from sims.runner import PushSpec, RunConfig, Runner


def walk(steps=4, pushes=(), replay=False, **kwargs):
    beh = Walk(wbc.load_robot("talos"), steps=steps, **kwargs)
    beh.pushes = list(pushes)
    factory = (lambda: Walk(wbc.load_robot("talos"), steps=steps, **kwargs)) if replay else None
    runner = Runner(beh, RunConfig(duration=beh.duration, pushes=list(pushes), quiet=True, replay_factory=factory,
                                   baseline=replay))
    metrics = runner.run()
    return beh, metrics, runner.log


#: A contact row counts as active when its margin (N, N·m) is within this of its bound: the
#: back-end's answers sit on their active rows to its accuracy (ProxSuite eps_abs 1e-13 on the
#: scaled problem, ≲ 1e-7 N at these forces), an inactive row is tenths of a newton or more away.
ACTIVE_MARGIN = 1e-6


def check_qp_shortcuts(direct, min_margin):
    """The QP's two shortcuts (docs/controllers.md) by what makes them exact, on a run's log
    (``qp_direct``, ``min_margin`` per step) of a walk (no joint-limit rows, the torque box far):
    a step whose answer has no active contact row was answered without the back-end (the
    equality-only minimiser is then the QP's optimum, which the shortcut finds), and the last
    active set answers most steps that have one: the back-end at fewer than half of them, i.e.
    the active set holds over two 1 ms steps on average (it holds for tens of steps within a
    contact phase; without the warm active set, ``--no-warm-active-set``, the back-end answers
    all of them). The fraction of direct answers itself moves between processes (ProxSuite's
    answers, and the active sets read from them, differ at round-off)."""
    direct = np.asarray(direct, dtype=bool)
    active = np.asarray(min_margin) <= ACTIVE_MARGIN
    assert not np.any(~direct & ~active), "a step with every contact row inactive went to the back-end"
    assert 0 < active.sum() < len(direct)  # both shortcuts are exercised (CoP / friction bounds at the ramps)
    assert 0 < np.sum(~direct) < 0.5 * active.sum(), (int(np.sum(~direct)), int(active.sum()))


@pytest.fixture(scope="module")
def four_steps():
    return walk(4, replay=True)


def test_talos_walks_four_steps_forward(four_steps):
    beh, m, log = four_steps
    assert not m["fell"]
    assert m["steps"] == 4, "every touch-down is detected in the plant"
    # 4 steps of 0.2 m, the last one squaring the feet: the feet advance 3 x 0.2 m
    assert m["forward_m"] > 0.58
    assert m["max_foot_slip_m"] < 0.01
    assert m["max_foot_tilt_deg"] < 2.0
    assert m["max_friction_use"] < 1.0
    assert m["qp_failures"] == 0
    # every solve path is exercised: most steps have no active inequality (the QP's exact
    # inactive-set optimum answers), most of the others (CoP bounds around the ramps) are
    # answered by the last active set, and the rest (the active set changed) go to ProxSuite
    check_qp_shortcuts(log["qp_direct"], log["min_margin"])
    assert 0.0 < m["qp_direct_fraction"] < 1.0


def test_controller_time_is_reported_in_the_loop_and_replayed(four_steps, tmp_path):
    """The replay (sims.replay) gives a fresh behaviour the run's states and plant answers:
    it must solve the run's own problems (the same torques, to round-off: a fresh ProxSuite
    object may differ at a rare ill-conditioned step), so its times are the controller's own
    cost during this walk, back to back as in the benchmark."""
    beh, m, log = four_steps
    diff = m["replay_torque_difference_nm"]
    assert diff["median"] < 1e-6  # of torques up to ~100 N·m
    assert diff["max"] < 5.0  # a different task or contact set would differ by more, at every step after it
    assert log["replay_dtau"].shape == log["ctrl_us"].shape
    for key in ("controller_time_us", "controller_time_replayed_us"):
        assert 0 < m[key]["median"] <= m[key]["p95"] < 1e5
    assert log["ctrl_replay_us"].shape == log["ctrl_us"].shape
    assert isinstance(m["controller_time_replayed_within_bound"], bool)
    # the benchmark's case (a) timed just before and after the loop, and the ratios to it
    base = m["benchmark_case_a_us"]
    assert 0 < base["before"]["median_us"] and 0 < base["after"]["median_us"]
    assert np.isclose(base["median"], 0.5 * (base["before"]["median_us"] + base["after"]["median_us"]))
    assert np.isclose(m["controller_time_ratio_to_case_a"], m["controller_time_us"]["median"] / base["median"])
    assert np.isclose(m["controller_time_replayed_ratio_to_case_a"], m["controller_time_replayed_us"]["median"] / base["median"])
    from sims.plots import plot_controller_time

    png = plot_controller_time(beh, log, tmp_path)
    assert png.name == "timing.png" and png.stat().st_size > 10_000


def test_replay_plant_names_a_call_the_run_did_not_make():
    from sims.replay import RecordingPlant, ReplayPlant

    class Plant:
        def contact_wrench(self, frame):
            return np.full(6, len(frame), dtype=float)

    rec = RecordingPlant(Plant())
    first = rec.contact_wrench("ab")
    rec.contact_wrench("abc")
    first[0] = -1.0  # the recording holds copies
    replay = ReplayPlant(rec.answers)
    np.testing.assert_array_equal(replay.contact_wrench("anything"), np.full(6, 2.0))
    np.testing.assert_array_equal(replay.contact_wrench("anything"), np.full(6, 3.0))
    with pytest.raises(wbc.WbcError, match="more often"):
        replay.contact_wrench("x")
    with pytest.raises(wbc.WbcError, match="links_in_contact"):
        replay.links_in_contact("x")


def test_touchdowns_land_on_the_planned_footsteps(four_steps):
    beh, m, log = four_steps
    assert m["touchdown_error_m"] < 0.01
    sides = [td["side"] for td in beh.touchdowns]
    assert sides == [fs.side for fs in beh.footsteps]


def test_swing_foot_force_ramps_to_zero_before_lift_off(four_steps):
    """§IV: the sole's force bounds ramp down before the contact is removed, to the ramp's floor
    ``MIN_ACTIVATION`` × f_max (2 % of the bound, ≈ 27 N against the robot's 900 N weight), so
    the force predicted at the last instant of contact is at most that, and the plant's
    measured force agrees (to 1 %: rigid model, soft PyBullet contact; measured 0.02 %), then
    goes to zero when the foot lifts; after touch-down the force grows over the ramp instead
    of jumping."""
    from sims.behaviours.common import MIN_ACTIVATION

    beh, m, log = four_steps
    mg = beh.robot.mass * 9.81
    f_max = {side: beh.contacts[side].f_max for side in ("left", "right")}
    lift_offs = touch_downs = 0
    for side in ("left", "right"):
        active = log[f"{side}_foot/active"]
        n_pred = -log[f"{side}_foot/f_pred"][:, 2]
        n_meas = -log[f"{side}_foot/f_meas"][:, 2]
        floor = MIN_ACTIVATION * f_max[side]
        for i in np.flatnonzero(active[:-1] & ~active[1:]):  # last step in contact
            lift_offs += 1
            assert log[f"{side}_foot/activation"][i] == pytest.approx(MIN_ACTIVATION)
            assert n_pred[i] <= floor * (1 + 1e-9)
            assert n_meas[i] == pytest.approx(n_pred[i], rel=0.01, abs=0.01 * floor)  # the plant agrees
            # and the foot leaves the ground: PyBullet's soft contact lets go within 3 steps
            assert n_meas[i + 4 : i + 20].max() < 0.1 * floor
        act = log[f"{side}_foot/activation"]
        for i in np.flatnonzero(~active[:-1] & active[1:]) + 1:  # first step in contact
            touch_downs += 1
            assert act[i] < 0.05 and n_pred[i] < 0.1 * mg
            ramp = act[i : i + 200]
            assert np.all(np.diff(ramp[ramp < 1.0]) >= 0), "activation ramps up monotonically"
    assert lift_offs == 4 and touch_downs == 4


def test_talos_walks_through_a_60N_side_push():
    """60 N for 0.2 s on the torso, sideways, in the middle of the second single support."""
    beh = Walk(wbc.load_robot("talos"), steps=4)
    t_mid = beh.pattern.t_start + beh.pattern.t_single + beh.pattern.t_double + 0.3
    _, m, _ = walk(4, [PushSpec("torso_2_link", np.array([0.0, 60.0, 0.0]), 0.2, t_mid)])
    assert not m["fell"]
    assert m["steps"] == 4
    assert m["max_foot_slip_m"] < 0.01


def test_replayed_time_is_split_by_kind_of_step():
    """``controller_time_replayed_by_step_us``: the replayed times of the steps with one and two
    active contacts, during a ramp and solved by the back-end, on a synthetic log."""
    import numpy as np

    from sims.behaviours.base import replayed_time_by_step

    rep = np.array([100.0, 110.0, 200.0, 210.0, 220.0, 400.0])
    log = {"ctrl_replay_us": rep,
           "left_foot/active": np.array([1, 1, 1, 1, 1, 1]), "left_foot/activation": np.array([1, 1, 1, 1, 1, 1.0]),
           "right_foot/active": np.array([0, 0, 1, 1, 1, 1]), "right_foot/activation": np.array([0, 0, 0.5, 1, 1, 1.0]),
           "qp_direct": np.array([1, 1, 1, 1, 1, 0])}
    m = replayed_time_by_step(log)
    assert m["contacts"]["1"] == {"steps": 2, "median": 105.0, "p95": float(np.percentile([100.0, 110.0], 95))}
    assert m["contacts"]["2"]["steps"] == 4 and m["contacts"]["2"]["median"] == 215.0
    assert m["ramp"] == {"steps": 1, "median": 200.0, "p95": 200.0}
    assert m["backend"]["steps"] == 1 and m["backend"]["median"] == 400.0


def test_the_control_period_comes_from_the_rate():
    """At 500 Hz the runner steps the behaviour every 2 ms and tells it so: ``controller_dt``,
    over which its references integrate (the swing foot's descent after a late touch-down)."""
    robot = wbc.load_robot("talos")
    beh = Walk(robot, steps=2, step_length=0.1)
    runner = Runner(beh, RunConfig(duration=0.3, control_period=2, quiet=True))
    runner.run()
    assert beh.controller_dt == pytest.approx(2e-3)
    assert np.all(np.diff(runner.log["t"]) == pytest.approx(2e-3))
