"""Ladder climbing (§V-D): geometry, the climbing plan, and one climbing cycle in PyBullet,
checked on physics outcomes measured in the plant."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import wbc
from sims.behaviours import BEHAVIOURS, Ladder
from sims.cli import main
from sims.plant import PyBulletPlant
from sims.runner import RunConfig, Runner
from sims.scene import Ladder as LadderGeometry


# ---------------------------------------------------------------- geometry (fast)
@pytest.mark.parametrize("incline", [90.0, 75.0])
def test_ladder_geometry_places_rungs_along_the_rails(incline):
    lad = LadderGeometry(n_rungs=5, spacing=0.25, incline_deg=incline, x_base=0.3)
    for k in range(1, 5):
        step = lad.rung_center(k + 1) - lad.rung_center(k)
        assert np.linalg.norm(step) == pytest.approx(0.25)
        assert step[2] == pytest.approx(0.25 * math.sin(math.radians(incline)))
        assert step[0] == pytest.approx(0.25 * math.cos(math.radians(incline)), abs=1e-12)
    assert lad.rung_top(1)[2] == pytest.approx(lad.rung_center(1)[2] + lad.rung_radius)
    with pytest.raises(ValueError):
        lad.rung_center(6)


def test_ladder_is_built_in_the_plant_with_line_contact_rungs():
    """Round rungs collide as a row of short cylinders: a sole resting across one gets several
    contact points along the rung (a line), not the single point of one long cylinder."""
    robot = wbc.load_robot("talos")
    plant = PyBulletPlant(robot)
    try:
        lad = LadderGeometry(n_rungs=3, spacing=0.25, x_base=0.3, width=0.9).build(plant)
        assert len(lad.rung_ids) == 3 and len(lad.rail_ids) == 2
        assert lad.rung_of_body(lad.rung_ids[1]) == 2
        shapes = plant.client.getCollisionShapeData(lad.rung_ids[0], -1)
        assert len(shapes) > 8
        # drop a box "sole" 1 mm into rung 1: the contact points spread along the rung
        import pybullet as pb

        c = plant.client
        col = c.createCollisionShape(pb.GEOM_BOX, halfExtents=[0.1, 0.065, 0.01])
        top = lad.rung_top(1)
        box = c.createMultiBody(baseMass=1.0, baseCollisionShapeIndex=col, basePosition=[top[0], 0.0, top[2] + 0.009])
        c.performCollisionDetection()
        ys = [p[5][1] for p in c.getContactPoints(box, lad.rung_ids[0])]
        assert len(ys) >= 3 and max(ys) - min(ys) > 0.08
    finally:
        plant.close()


def test_behaviour_is_registered_for_the_cli():
    assert BEHAVIOURS["ladder"] is Ladder


# ---------------------------------------------------------------- the plan (fast)
@pytest.fixture(scope="module")
def talos_ladder():
    return Ladder(wbc.load_robot("talos"), rungs=2)


def test_key_postures_reach_their_rungs(talos_ladder):
    """Every key posture puts the contact frames on their rungs (IK, contacts as equalities)."""
    beh = talos_ladder
    assert len(beh.plan.keys) == 1 + 10 * 2
    worst = max(k.residual for k in beh.plan.keys)
    assert worst < 0.015, [round(k.residual, 3) for k in beh.plan.keys]
    # one limb moves at a time: every swing phase leaves three contacts
    for ph in beh.plan.phases:
        if ph.kind in ("foot", "hand"):
            assert ph.to_rung == ph.from_rung + 1


def test_inclined_plan_reaches_its_rungs_with_the_knee_behind_the_rung_above():
    """At 75° the "inclined" design's key postures reach their rungs, and the knee bound allows
    for the incline by what the rung above recedes (spacing·cos α), not more."""
    beh = Ladder(wbc.load_robot("talos"), rungs=2, incline_deg=75.0)
    assert beh.params["hands_above"] == 7
    worst = max(k.residual for k in beh.plan.keys)
    assert worst < 0.015, [round(k.residual, 3) for k in beh.plan.keys]
    lean = beh.plan.knee_bound("left", 1, 0.03) - beh.plan.knee_bound("left", 1, 0.03, lean=False)
    assert lean == pytest.approx(0.22 * math.cos(math.radians(75.0)))


def test_key_postures_are_statically_feasible_with_a_limb_off(talos_ladder):
    """The static contact-force distribution the controller is given exists for every key
    posture with the moving limb off: it balances gravity, holds the contact conditions and
    needs no joint beyond its torque limit."""
    beh = talos_ladder
    robot = beh.robot
    for ph in beh.plan.phases:
        drop = f"{ph.kind}:{ph.limb}" if ph.kind != "move" else None
        for key in (ph.key_from, ph.key_to):
            forces = beh.static_forces(key, drop)
            assert forces, (ph.label, key)
            cs = beh._key_contacts(key, drop)
            robot.update(beh.plan.keys[key].q, np.zeros(robot.nv))
            f = np.concatenate([forces[c.name] for c in cs])
            J = np.vstack([c.jacobian(robot) for c in cs])
            tau = robot.g[6:] + J.T[6:] @ f
            assert np.allclose(J.T[:6] @ f, -robot.g[:6], atol=1e-3)
            assert np.all(np.abs(tau) <= robot.torque_limits * (1 + 1e-3) + 1e-6), ph.label
            for c in cs:
                assert c.satisfied(forces[c.name], tol=1e-3), (ph.label, c.name)


# ---------------------------------------------------------------- one climbing cycle
@pytest.fixture(scope="module")
def one_rung():
    beh = Ladder(wbc.load_robot("talos"), rungs=1)  # DAQP by default: the same run in every process
    metrics = Runner(beh, RunConfig(duration=beh.duration, quiet=True)).run()
    return beh, metrics


def test_talos_climbs_one_rung_without_falling(one_rung):
    beh, m = one_rung
    assert not m["fell"], m.get("first_failures")
    assert m["phases_completed"] == m["phases_planned"] == 10
    assert m["rungs_climbed"] == 1
    assert m["feet_rungs_at_end"]["plant"] == {"left": [1], "right": [1]}
    assert m["hand_rungs_at_end"] == {"left": beh.params["hands_above"] + 1, "right": beh.params["hands_above"] + 1}
    # the CoM rose by about one rung
    assert m["com_rise_m"] == pytest.approx(beh.ladder.rise, abs=0.04)


@pytest.fixture(scope="module")
def one_rung_other_ladder():
    """A second ladder, other spacing and incline: 0.20 m at 75° (hands' rung chosen by the IK)."""
    beh = Ladder(wbc.load_robot("talos"), rungs=1, spacing=0.20, incline_deg=75.0)
    metrics = Runner(beh, RunConfig(duration=beh.duration, quiet=True)).run()
    return beh, metrics


def test_talos_climbs_one_rung_of_another_ladder(one_rung_other_ladder):
    beh, m = one_rung_other_ladder
    assert m["ladder"]["spacing_m"] == 0.20 and m["incline_deg"] == 75.0
    assert not m["fell"], m.get("first_failures")
    assert m["phases_completed"] == m["phases_planned"] == 10
    assert m["rungs_climbed"] == 1
    assert m["feet_rungs_at_end"]["plant"] == {"left": [1], "right": [1]}
    assert m["com_rise_m"] == pytest.approx(beh.ladder.rise, abs=0.04)
    assert m["max_foot_slip_m"] < 0.04


def test_feet_stay_on_their_rungs(one_rung):
    """Touch-downs land on the rung, the soles do not slide off it and stay loaded (measured in
    the plant; the 1st percentile ignores single-step contact spikes)."""
    beh, m = one_rung
    touchdowns = [e for e in m["events"] if e["event"] == "touchdown"]
    assert len(touchdowns) == 2 and all(e["error_m"] < 0.02 for e in touchdowns)
    for side in ("left", "right"):
        c = m["contacts"][f"{side}_rung_foot"]
        assert c["max_slip_m"] < 0.04, (side, c)
        entry = m["rung_foot_contacts"][f"{side}_rung_foot"]
        meas = entry["p1_margins_meas"]
        assert meas["normal"] > 0.0, (side, meas)  # n > f_min 99 % of the time
        # no sliding: the measured wrench within the plant's own line (the sole's width) and μ
        # (0.8), the end-point cones of contacts.base.line_end_margins, 99 % of the time (the
        # controller's line is shorter: the plant's CoP leaves it on a few per cent of the steps)
        plant = entry["measured_vs_plant"]
        assert plant["end_friction_use_plant_p99"] < 1.0, (side, plant)
        # the sole does not turn on its rung: the controller's line (along the sole) stays within
        # half the rung's radius of the rung's axis at its ends, (l/2) sin(yaw) < r/2 (rigid
        # contact rows without damping let the right sole turn 57° in this cycle)
        c_line = beh.rung_contacts[side]
        assert entry["max_yaw_deg"] < math.degrees(math.asin(beh.ladder.rung_radius / c_line.ly)), (side, entry["max_yaw_deg"])


def test_grip_forces_within_their_bounds(one_rung):
    beh, m = one_rung
    for side in ("left", "right"):
        g = m["grip"][f"{side}_hand"]
        assert g["max_force_pred_n"] <= g["bound_force_n"] * (1 + 1e-6)
        assert g["max_moment_pred_nm"] <= g["bound_moment_nm"] * (1 + 1e-6)
        # measured through the grasp constraint in the plant: within the bound but for impacts
        # (a few single steps at touch-downs and grasps)
        assert g["p99_force_meas_n"] <= g["bound_force_n"]
        # an impact's impulse through the weld spreads over a few 1 ms plant steps (≤ 5): at
        # most 5 steps over the bound per grasp or touch-down of the climb
        impacts = sum(e["event"] in ("grasp", "touchdown") for e in m["events"])
        assert g["steps_over_bound_meas"] < 5 * impacts, (g["steps_over_bound_meas"], impacts)
    grasps = [e for e in m["events"] if e["event"] == "grasp"]
    assert len(grasps) == 2 and all(e["error_m"] < 2 * beh.grasp_tolerance for e in grasps)


def test_predicted_foot_forces_hold_their_exact_conditions(one_rung):
    """Every force the controller commanded on a foot (sole on the ground, line contact on a
    rung) is inside its exact Fig. 2 conditions; measured in the plant, the feet stay loaded
    and do not slide (friction use against the plant's μ below 1)."""
    _, m = one_rung
    cc = m["contact_conditions"]
    assert cc["all_predicted_inside"], cc
    assert set(cc["per_contact"]) == {"left_foot", "right_foot", "left_rung_foot", "right_rung_foot"}
    assert cc["max_friction_use_pred"] <= 1.0 + 1e-6
    assert cc["min_normal_pred_n"] >= 10.0 - 1e-3  # f_min
    for name, e in cc["per_contact"].items():
        assert e["p1_normal_meas_n"] > 10.0, (name, e)
        assert e["p99_friction_use_meas"] < 1.0, (name, e)


def test_line_contact_margins_are_reported(one_rung):
    _, m = one_rung
    assert set(m["line_contacts"]) == {"left_rung_foot", "right_rung_foot"}
    for name in m["line_contacts"]:
        entry = m["rung_foot_contacts"][name]
        assert entry["kind"] == "line"
        pred = entry["min_margins_pred"]
        for key in ("normal", "friction", "cop_y", "friction_a", "friction_b"):  # the line's end-point cones
            assert key in pred and key in entry["min_margins_meas"]
            assert pred[key] > -1e-3, (name, key, pred[key])  # the QP keeps the exact conditions
        # the pyramids' vertices lie on the cones (on the foot's axes): the QP may use the whole μ
        assert pred["max_friction_use"] <= 1.0 + 1e-6
        assert "p1_margins_meas" in entry and "max_abs_My_meas_nm" in entry
    assert m["incline_deg"] == 90.0


# ---------------------------------------------------------------- CLI
def test_cli_writes_the_ladder_outputs(tmp_path):
    out = tmp_path / "ladder"
    code = main(["ladder", "--robot", "talos", "--rungs", "1", "--duration", "0.3", "--out", str(out), "--quiet",
                 "--collisions"])
    assert code == 0
    metrics = json.loads((out / "metrics.json").read_text())
    for key in ("fell", "rungs_climbed", "max_friction_use", "min_normal_force_n", "grip", "line_contacts",
                "rung_foot_contacts", "incline_deg", "controller_time_us", "unplanned_contact_max_n",
                "min_collision_distance_m", "contact_force_peak_ratio", "hands_above"):
        assert key in metrics
    assert metrics["collisions"] is True and not metrics["fell"]
    for name in ("ladder.png", "com.png", "contacts.png"):
        assert (out / name).stat().st_size > 10_000
    log = np.load(out / "log.npz")
    assert log["left_hand/f_meas"].shape == (300, 6)


# ---------------------------------------------------------------- unreachable ladders
def _arm_range_by_sampling():
    """Largest minus smallest shoulder (arm_left_2) to grasp frame distance over 200 elbow
    angles across its position range (Pinocchio's forward kinematics): the reference for the
    behaviour's range, taken from the two ends only."""
    import pinocchio as pin

    robot = wbc.load_robot("talos")
    grasp = robot.description.params("ladder")["grasp_frame"]
    parent, offset = grasp["parent"], grasp["translation"]
    robot.add_frame("left_grasp", parent.replace("{side}", "left"), offset)
    m, d = robot.model, robot.model.createData()
    j = m.joints[m.getJointId("arm_left_4_joint")]
    q = pin.neutral(m)
    lengths = []
    for a in np.linspace(m.lowerPositionLimit[j.idx_q], m.upperPositionLimit[j.idx_q], 200):
        q[j.idx_q] = a
        pin.framesForwardKinematics(m, d, q)
        lengths.append(np.linalg.norm(d.oMf[m.getFrameId("left_grasp")].translation
                                      - d.oMi[m.getJointId("arm_left_2_joint")].translation))
    return max(lengths) - min(lengths)


def test_a_ladder_spaced_beyond_the_arms_range_is_refused_before_the_run():
    """0.5 m of rise per rung: more than the arm's range between the elbow's joint limit and a
    straight arm (the behaviour's number within 5 mm of the range by forward kinematics)."""
    from sims.behaviours.ladder.design import LadderOutOfReach

    with pytest.raises(LadderOutOfReach, match=r"arm's reach range (\d\.\d+) m") as err:
        Ladder(wbc.load_robot("talos"), rungs=1, spacing=0.5)
    import re

    stated = float(re.search(r"arm's reach range (\d\.\d+) m", str(err.value)).group(1))
    assert stated == pytest.approx(_arm_range_by_sampling(), abs=0.005)
    assert stated < 0.5
    assert isinstance(err.value, wbc.WbcError)


def test_a_ladder_leaning_too_far_is_refused_before_the_run():
    with pytest.raises(wbc.WbcError, match="beyond the arm's reach"):
        Ladder(wbc.load_robot("talos"), rungs=1, incline_deg=40.0)


def test_cli_refuses_an_unreachable_ladder(capsys):
    code = main(["ladder", "--robot", "talos", "--rungs", "1", "--spacing", "0.5", "--quiet"])
    assert code == 2
    assert "error: talos cannot climb a ladder of 0.5 m rung spacing" in capsys.readouterr().err


def test_a_key_posture_out_of_reach_refuses_the_ladder_naming_the_limit():
    """check_key_postures on key postures as the IK returns them: one within the tolerance
    passes, one that misses names the frame, its miss and the joint left at a bound."""
    from sims.behaviours.ladder import Key, Stance
    from sims.behaviours.ladder.design import LadderOutOfReach, check_key_postures, joints_at_limits

    robot = wbc.load_robot("talos")
    m = robot.model
    q = robot.q_reference("half_sitting").copy()
    knee = m.joints[m.getJointId("leg_left_4_joint")].idx_q
    q[knee] = m.lowerPositionLimit[knee]
    assert "leg_left_4_joint" in joints_at_limits(m, q)
    st = Stance({"left": 1, "right": 2}, {"left": 10, "right": 10}, 0.36)
    good = Key(st, q, np.zeros(3), np.eye(3), {}, 0.004, {"left_grasp": 0.004})
    bad = Key(st, q, np.zeros(3), np.eye(3), {}, 0.083, {"left_rung_foot": 0.083, "left_grasp": 0.01})
    lad = LadderGeometry(n_rungs=12, spacing=0.25)
    check_key_postures(robot, lad, [good], 0.02)
    with pytest.raises(LadderOutOfReach, match=r"key posture 1 \(feet on rungs 1/2.*leaves left_rung_foot 0.083 m "
                                               r"from its rung.*joint limit: .*leg_left_4_joint") as err:
        check_key_postures(robot, lad, [good, bad], 0.02)
    assert "gripper" not in str(err.value)


def test_collision_model_of_the_ladder_is_conservative_against_the_plant():
    """The QP's model of the ladder (rungs as capsules, rails as boxes) and the fitted capsules
    of the limbs: each limb's model distance to the ladder is at most the plant's (PyBullet's
    closest points between the link's meshes and the ladder's bodies), and not far below it."""
    from sims.behaviours.ladder.collision import ladder_collisions

    robot = wbc.load_robot("talos")
    q = robot.q_reference("half_sitting").copy()
    lad = LadderGeometry(n_rungs=6, spacing=0.22, x_base=0.32, width=0.9)
    links = ["leg_left_4_link", "leg_right_4_link", "leg_left_3_link", "arm_left_4_link", "torso_2_link"]
    ca = ladder_collisions(robot, lad, links, security_distance=0.01, influence_distance=0.06)
    robot.update(q, np.zeros(robot.nv))
    model = {}
    for (shape, _), d in ca.distances(robot).items():
        link = shape.removesuffix("_capsule")
        model[link] = min(model.get(link, np.inf), d)
    plant = PyBulletPlant(robot)
    gaps = {}
    try:
        plant.reset(q, np.zeros(robot.nv))
        lad.build(plant)
        for link in links:
            li = plant.link_index[link]
            d = min(pt[8] for b in lad.body_ids()
                    for pt in plant.client.getClosestPoints(plant.body, b, 2.0, linkIndexA=li))
            assert model[link] <= d + 1e-3, (link, model[link], d)
            gaps[link] = d - model[link]
    finally:
        plant.close()
    # at least one capsule hugs its mesh within 3 cm: the comparison is not vacuous
    assert min(gaps.values()) < 0.03, gaps
