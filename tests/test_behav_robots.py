"""Robot descriptions (wbc/robots/*.toml, wbc.load_robot): the model they build against
Pinocchio's own loaders, their errors, and a third humanoid standing from its description alone."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import wbc
from sims.behaviours import Stand, Walk
from sims.behaviours.common import arm_joints, leg_torso_joints
from sims.cli import main
from sims.runner import RunConfig, Runner
from wbc.robot import example_robot_data_dir
from wbc.robots import BUILTIN_DIR, DescriptionError, builtin_names, load_description

ERD = example_robot_data_dir()


def lowest_sole(robot, q):
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    return min(data.oMf[robot.frame_id(f)].translation[2] for f in robot.feet.values())


def test_talos_from_its_description_is_pinocchios_urdf_and_srdf():
    """Same frames, limits and half-sitting as Pinocchio's loaders give, the base raised so the
    sole frames stand at the description's clearance (3 mm) above the ground."""
    robot = wbc.load_robot("talos")
    model = pin.buildModelFromUrdf(str(ERD / "talos_data/robots/talos_reduced_box.urdf"), pin.JointModelFreeFlyer())
    pin.loadReferenceConfigurations(model, str(ERD / "talos_data/srdf/talos.srdf"), False)
    assert [f.name for f in robot.model.frames] == [f.name for f in model.frames]
    assert np.array_equal(robot.model.effortLimit, model.effortLimit)
    assert np.array_equal(robot.model.lowerPositionLimit, model.lowerPositionLimit)
    q_srdf = np.array(model.referenceConfigurations["half_sitting"])
    q = robot.q_reference("half_sitting")
    assert np.array_equal(q[3:], q_srdf[3:]) and np.array_equal(q[:2], q_srdf[:2])
    assert lowest_sole(robot, q) == pytest.approx(0.003, abs=1e-12)
    assert robot.feet == {"left": "left_sole_link", "right": "right_sole_link"}
    assert robot.foot_geometry["left_sole_link"] == wbc.FootGeometry(0.21, 0.13)
    assert robot.hands["right"] == "gripper_right_base_link"
    assert len(arm_joints(robot)) == 16 and "torso_1_joint" in leg_torso_joints(robot)


def test_g1_posture_puts_the_soles_flat_at_the_described_width():
    """G1's description: sole frames added under the ankle-roll links, knees bent, then the
    soles moved by IK to y = ±9 cm, flat and parallel, the lowest on the ground."""
    robot = wbc.load_robot("g1")
    q = robot.q_reference("half_sitting")
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    for side, y in (("left", 0.09), ("right", -0.09)):
        M = data.oMf[robot.frame_id(robot.feet[side])]
        assert M.translation[1] == pytest.approx(y, abs=1e-8)
        assert np.allclose(M.rotation, np.eye(3), atol=1e-8)
        parent = data.oMf[robot.frame_id(f"{side}_ankle_roll_link")]
        assert np.allclose(parent.actInv(M).translation, [0.035, 0.0, -0.035], atol=1e-12)
    assert lowest_sole(robot, q) == pytest.approx(0.0, abs=1e-12)
    assert q[robot.model.joints[robot.model.getJointId("left_knee_joint")].idx_q] == pytest.approx(0.669, abs=0.05)


def test_a_description_file_loads_like_its_name(tmp_path):
    """A copy of talos.toml elsewhere (its relative URDF path then found in example-robot-data)."""
    path = tmp_path / "my_talos.toml"
    path.write_text((BUILTIN_DIR / "talos.toml").read_text())
    a, b = wbc.load_robot("talos"), wbc.load_robot(str(path))
    assert np.array_equal(a.q_reference(), b.q_reference()) and a.urdf_path == b.urdf_path
    assert b.description.source == path.resolve()
    assert {"talos", "g1", "romeo"} <= set(builtin_names())


def write(tmp_path, text: str) -> str:
    path = tmp_path / "robot.toml"
    path.write_text(text)
    return str(path)


GOOD = (BUILTIN_DIR / "talos.toml").read_text()


@pytest.mark.parametrize("edit, message", [
    (lambda s: s.replace("sole = [0.21, 0.13]", ""), "missing key 'feet.sole'"),
    (lambda s: s.replace('name = "talos"', ""), "missing key 'name'"),
    (lambda s: s.replace("[frames]", "[frame]"), "unknown key 'frame' (did you mean 'frames'?)"),
    (lambda s: s.replace("talos_reduced_box.urdf", "no_such.urdf"), "urdf file not found: 'talos_data/robots/no_such.urdf'"),
    (lambda s: s.replace('torso = "torso_2_link"', 'torso = "torso_9_link"'), "unknown frame 'torso_9_link'"),
    (lambda s: s.replace('srdf = "half_sitting"', 'srdf = "crouching"'), "the SRDF has no posture 'crouching'"),
    (lambda s: s.replace('srdf = "half_sitting"', 'srdf = "half_sitting"\njoints = { knee = 0.3 }'),
     "posture.joints names no joint of the model: 'knee'"),
    (lambda s: s.replace("sole = [0.21, 0.13]", "sole = [0.21]"), "feet.sole must be a list of 2 numbers"),
    (lambda s: s.replace("[joints]\n", '[joints]\narms = ["arm_left_9_joint"]\n'), "unknown frame 'arm_left_9_joint'"),
    (lambda s: s + "\n[[[", "not valid TOML"),
])
def test_a_bad_description_is_refused_naming_what_is_wrong(tmp_path, edit, message):
    path = write(tmp_path, edit(GOOD))
    with pytest.raises(DescriptionError) as err:
        wbc.load_robot(path)
    assert message in str(err.value) and str(Path(path).resolve()) in str(err.value)


def test_unknown_names_and_files_and_the_cli(tmp_path, capsys):
    with pytest.raises(DescriptionError, match="unknown robot 'nao'; available:"):
        wbc.load_robot("nao")
    with pytest.raises(DescriptionError, match="robot description not found"):
        load_description(str(tmp_path / "missing.toml"))
    bad = write(tmp_path, GOOD.replace("sole = [0.21, 0.13]", ""))
    assert main(["stand", "--robot", bad, "--duration", "0.01", "--quiet", "--no-baseline"]) == 2
    err = capsys.readouterr().err
    assert "error: " in err and "missing key 'feet.sole'" in err


def test_a_behaviour_needs_the_tables_it_reads():
    """Romeo's description has no [jump] table: the jump says so instead of guessing."""
    from sims.behaviours import Jump

    with pytest.raises(wbc.WbcError, match=r"\[jump\] squat.*romeo"):
        Jump(wbc.load_robot("romeo"))


def test_romeo_from_its_description_alone_stands_one_second_in_pybullet():
    """The third humanoid: nothing but wbc/robots/romeo.toml. Standing 1 s: no fall, the soles
    flat and still, the plant's normal forces those the controller predicts (5 %)."""
    robot = wbc.load_robot("romeo")
    assert robot.mass == pytest.approx(40.5, abs=0.1)
    assert "LShoulderPitch" in arm_joints(robot) and "LKneePitch" in leg_torso_joints(robot)
    beh = Stand(robot)
    m = Runner(beh, RunConfig(duration=1.0, quiet=True, baseline=False)).run()
    assert not m["fell"] and m["qp_failures"] == 0
    assert m["max_foot_slip_m"] < 1e-3 and m["max_foot_tilt_deg"] < 0.5
    assert m["com_drift_m"] < 5e-3
    assert m["normal_force_prediction_error"]["max"] < 0.05


def test_a_root_link_without_inertial_is_not_welded_to_the_world():
    """Romeo's URDF root (base_link) has no <inertial>: the plant gives it 1 mg, not PyBullet's
    fixed-base 0 kg, so the robot released 0.5 m above the ground falls ½ g t² in 0.2 s."""
    from sims.plant import PyBulletPlant

    robot = wbc.load_robot("romeo")
    plant = PyBulletPlant(robot)
    q = robot.q_reference()
    q[2] += 0.5
    plant.reset(q, np.zeros(robot.nv))
    for _ in range(200):
        plant.step(np.zeros(robot.k))
    z = plant.state()[0][2]
    assert q[2] - z == pytest.approx(0.5 * 9.81 * 0.2**2, rel=0.05)


@pytest.mark.slow
def test_romeo_walks_six_steps_from_its_description_alone():
    """Six steps of the default gait ([walk] of romeo.toml): no fall, every step landed where
    planned (2 cm), the feet's midpoint where the last two footsteps put it (2 cm)."""
    beh = Walk(wbc.load_robot("romeo"), steps=6)
    m = Runner(beh, RunConfig(duration=beh.duration, quiet=True, baseline=False)).run()
    assert not m["fell"] and m["qp_failures"] == 0
    assert m["steps"] == 6 and m["touchdown_error_m"] < 0.02
    start = np.mean([p for p, _ in beh.pattern.initial_feet.values()], axis=0)
    planned = np.linalg.norm(0.5 * (beh.footsteps[-1].position + beh.footsteps[-2].position)[:2] - start[:2])
    assert m["distance_m"] == pytest.approx(planned, abs=0.02)
    assert m["max_foot_slip_m"] < 0.05


def test_romeo_walk_plans_from_its_description():
    """The walk's gait defaults come from [walk] of the description."""
    beh = Walk(wbc.load_robot("romeo"), steps=2)
    d = load_description("romeo").params("walk")
    assert beh.params["step_length"] == d["step_length"] and beh.pattern.t_single == d["t_single"]
