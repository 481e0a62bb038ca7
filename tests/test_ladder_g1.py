"""G1 on the ladder: the limbs' reach measured over the hinge's range (both robots, against a
closed form of the hinge's rotation), the sole shape the ladder adds in the plant, and one
climbing cycle in PyBullet judged on the behaviour's own success metrics."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

import wbc
from sims.behaviours import Ladder
from sims.behaviours.ladder.design import LimbDimensions, RobotDimensions
from sims.runner import RunConfig, Runner


def _with_ladder_frames(name):
    """``name``'s robot with the frames the ladder adds (the left grasp and rung-foot points)."""
    robot = wbc.load_robot(name)
    p = robot.description.params("ladder")
    robot.add_frame("left_grasp", p["grasp_frame"]["parent"].replace("{side}", "left"), p["grasp_frame"]["translation"])
    robot.add_frame("left_rung_foot", robot.feet["left"], p["foot_offset"])
    return robot, {k: v.replace("{side}", "left") for k, v in p["limb_joints"].items()}


def _hinge_extremes(model, root_joint, hinge, end_frame):
    """(longest, shortest, hinge angle of the shortest) of the root-joint-to-end-frame distance
    as the hinge turns over its position range, the other joints neutral, in closed form: the
    end turns about the hinge's axis u through the hinge's origin, so with a = hinge − root and
    b = end − hinge (neutral), |a + R(θ) b|² = |a|² + |b|² + 2 (c + α cos θ + β sin θ) by
    Rodrigues' formula; its extremes are at θ* = atan2(β, α) (the maximum), θ* + π (the
    minimum), or at the range's ends."""
    data = model.createData()
    q = pin.neutral(model)
    pin.framesForwardKinematics(model, data, q)
    pin.computeJointJacobians(model, data, q)
    jid = model.getJointId(hinge)
    j = model.joints[jid]
    u = pin.getJointJacobian(model, data, jid, pin.WORLD)[3:, j.idx_v]  # the hinge's axis (world)
    p_h = data.oMi[jid].translation
    a = p_h - data.oMi[model.getJointId(root_joint)].translation
    b = data.oMf[model.getFrameId(end_frame)].translation - p_h
    c = (u @ a) * (u @ b)
    alpha, beta = a @ b - c, a @ np.cross(u, b)
    lo, hi = model.lowerPositionLimit[j.idx_q], model.upperPositionLimit[j.idx_q]

    def length(t):
        return math.sqrt(a @ a + b @ b + 2.0 * (c + alpha * math.cos(t) + beta * math.sin(t)))

    cands = [lo, hi]
    for t0 in (math.atan2(beta, alpha), math.atan2(beta, alpha) + math.pi):
        for k in (-2, -1, 0, 1, 2):
            t = t0 + 2 * math.pi * k
            if lo <= t <= hi:
                cands.append(t)
    shortest = min(cands, key=length)
    return max(length(t) for t in cands), length(shortest), shortest


@pytest.mark.parametrize("name", ["talos", "g1"])
@pytest.mark.parametrize("limb", ["arm", "leg"])
def test_limb_reach_is_measured_over_the_hinge_range(name, limb):
    """The measured longest and shortest limb within 1e-5 m of the closed form (the sampled
    scan's step, 4e-3 rad, leaves a smooth extremum within ~ ½ |b| |a| (4e-3)² / 4 ≈ 1e-6 m),
    and the angle of the shortest within one step. G1's neutral elbow is bent 90°: its arm's
    range is positive and its longest is not the neutral arm."""
    robot, joints = _with_ladder_frames(name)
    root, hinge, end = {"arm": (joints["shoulder"], joints["elbow"], "left_grasp"),
                        "leg": (joints["hip"], joints["knee"], "left_rung_foot")}[limb]
    dims = LimbDimensions.measure(robot.model, root, hinge, end)
    longest, shortest, flex = _hinge_extremes(robot.model, root, hinge, end)
    assert dims.longest == pytest.approx(longest, abs=1e-5)
    assert dims.shortest == pytest.approx(shortest, abs=1e-5)
    j = robot.model.joints[robot.model.getJointId(hinge)]
    step = (robot.model.upperPositionLimit[j.idx_q] - robot.model.lowerPositionLimit[j.idx_q]) / (LimbDimensions.SAMPLES - 1)
    assert dims.flex_max == pytest.approx(abs(flex), abs=step)
    assert dims.range > 0.1  # a limb that can lift a body by a rung


def test_g1_dimensions_let_it_climb_its_own_ladder():
    """G1's arm and leg ranges exceed the rise per rung of its default ladder (vertical: the
    spacing), so the design does not refuse it."""
    robot, _ = _with_ladder_frames("g1")
    p = robot.description.params("ladder")
    dims = RobotDimensions.from_robot(robot, p)
    assert dims.arm.range > p["spacing"] and dims.leg.range > p["spacing"]


def test_the_ladder_adds_g1s_sole_shapes_for_the_plant_only():
    """G1's description gives its rung sole box in [ladder] only: a robot loaded for another
    behaviour has none, the ladder adds one per foot (mirrored names, each on its own ankle)."""
    assert not getattr(wbc.load_robot("g1"), "extra_collisions", [])
    robot = wbc.load_robot("g1")
    Ladder(robot, rungs=1)
    shapes = {e["name"]: e for e in robot.extra_collisions}
    assert set(shapes) == {"left_rung_sole", "right_rung_sole"}
    for side in ("left", "right"):
        assert shapes[f"{side}_rung_sole"]["link"] == f"{side}_ankle_roll_link"


@pytest.fixture(scope="module")
def g1_one_rung():
    beh = Ladder(wbc.load_robot("g1"), rungs=1)  # DAQP, the ladder's default
    metrics = Runner(beh, RunConfig(duration=beh.duration, quiet=True)).run()
    return beh, metrics


@pytest.mark.slow
def test_g1_climbs_one_rung(g1_one_rung):
    """One climbing cycle: every phase done, both feet and hands one rung up in the plant, no
    fall, and no link other than the planned hands and feet pressing on the ladder with more
    than 5 % of the weight (the issue's bound for clean contact)."""
    beh, m = g1_one_rung
    assert not m["fell"], m.get("first_failures")
    assert m["phases_completed"] == m["phases_planned"]
    assert m["rungs_climbed"] == 1
    assert m["feet_rungs_at_end"]["plant"] == {"left": [1], "right": [1]}
    assert m["hand_rungs_at_end"] == {"left": beh.params["hands_above"] + 1, "right": beh.params["hands_above"] + 1}
    weight = beh.robot.mass * 9.81
    assert m["unplanned_contact_max_n"] < 0.05 * weight


def test_g1s_ladder_collision_links_have_shapes_along_the_shins():
    """Every link of G1's ``collision_links`` gets a capsule (``--collisions``), and the shin's
    (the knee link, from the knee to the ankle) covers at least 80 % of the knee-to-ankle
    distance, so a shin against the rung above is seen."""
    from wbc.collision import fitted_capsules

    robot = wbc.load_robot("g1")
    links = list(dict.fromkeys(n.replace("{side}", s) for n in robot.description.params("ladder")["collision_links"]
                               for s in ("left", "right")))
    shapes = {c.frame: c for c in fitted_capsules(robot, links)}
    assert set(shapes) == set(links)
    m = robot.model
    for side in ("left", "right"):
        shin = shapes[f"{side}_knee_link"].geometry
        ankle = m.jointPlacements[m.getJointId(f"{side}_ankle_pitch_joint")].translation
        assert 2 * (shin.halfLength + shin.radius) > 0.8 * np.linalg.norm(ankle)
