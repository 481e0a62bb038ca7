"""Robot model: S^k of (19)-(20) with passive joints, fixed base, added frames, postures."""

import numpy as np
import pinocchio as pin
import pytest

import wbc
from contacts import foot_contact
from wbc.robot import example_robot_data_dir


def test_selection_matrix_drops_virtual_and_named_passive_joints():
    robot = wbc.load_robot("talos", passive_joints=("head_1_joint", "head_2_joint"))
    assert robot.k == robot.nv - 6 - 2
    assert "head_1_joint" not in robot.actuated_joint_names
    S = robot.S
    assert S.shape == (robot.k, robot.nv)
    assert np.allclose(S @ S.T, np.eye(robot.k))
    head = robot.joint_velocity_index("head_1_joint")
    assert not S[:, :6].any() and not S[:, head].any()
    # a torque on the actuated joints never reaches a passive one: Γ = Sᵀτ has zeros there
    tau = np.arange(robot.k, dtype=float) + 1.0
    Gamma = robot.tau_full(tau)
    assert Gamma[head] == 0.0 and np.all(Gamma[:6] == 0.0)


def test_passive_joints_are_unactuated_in_the_constrained_dynamics():
    """With the head passive, a random τ on the remaining k joints gives the (q̈, f_c) that
    Pinocchio's own ``constraintDynamics`` gives for the full model (every joint actuated) fed
    the same torques by joint name with the passive joint's torque 0, at random states (random
    q, a velocity consistent with both soles)."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from reference import pinocchio_constraint_dynamics, random_state

    robot = wbc.load_robot("talos", passive_joints=("head_1_joint",))
    full = wbc.load_robot("talos")
    assert robot.k == full.k - 1
    feet = [foot_contact(robot, "left"), foot_contact(robot, "right")]
    full_feet = [foot_contact(full, "left"), foot_contact(full, "right")]
    index = {name: i for i, name in enumerate(full.actuated_joint_names)}
    rng = np.random.default_rng(3)
    for _ in range(3):
        q, v = random_state(full, rng, full_feet)
        tau = 20.0 * rng.standard_normal(robot.k)
        tau_full = np.zeros(full.k)  # head_1_joint stays at 0
        for name, t in zip(robot.actuated_joint_names, tau):
            tau_full[index[name]] = t
        qdd_ref, f_ref = pinocchio_constraint_dynamics(full, q, v, tau_full, full_feet)
        qdd, f = wbc.constrained_dynamics(robot, q, v, tau, feet)
        assert np.linalg.norm(qdd - qdd_ref) < 1e-8 * np.linalg.norm(qdd_ref)
        assert np.linalg.norm(f - f_ref) < 1e-8 * np.linalg.norm(f_ref)
        # the passive joint moves (coupling and gravity), with no torque of its own
        assert abs(qdd[robot.joint_velocity_index("head_1_joint")]) > 1e-3


def test_unknown_passive_joint_is_named():
    with pytest.raises(wbc.UnknownFrameError, match="head_3_joint"):
        wbc.load_robot("talos", passive_joints=("head_3_joint",))


def test_fixed_base_urdf_has_every_joint_actuated():
    path = example_robot_data_dir() / "talos_data" / "robots" / "talos_left_arm.urdf"
    robot = wbc.load_urdf(str(path), floating_base=False)
    assert not robot.floating_base and robot.k == robot.nv
    q = pin.neutral(robot.model)
    qdd, f = wbc.constrained_dynamics(robot, q, np.zeros(robot.nv), np.zeros(robot.k))
    assert f.size == 0 and np.allclose(qdd, pin.aba(robot.model, robot.model.createData(), q, np.zeros(robot.nv),
                                                    np.zeros(robot.nv)))


def test_added_frame_and_reference_postures():
    robot = wbc.load_robot("g1")
    assert robot.model.existFrame("left_sole_link")  # added by the loader under the ankle roll
    q = robot.q_reference("half_sitting")
    robot.update(q, np.zeros(robot.nv))
    for side, y in (("left", 0.09), ("right", -0.09)):
        M = robot.frame_placement(robot.feet[side])
        assert abs(M.translation[1] - y) < 1e-6 and abs(M.translation[2]) < 1e-6
        assert np.allclose(M.rotation, np.eye(3), atol=1e-6)
    talos = wbc.load_robot("talos")
    assert "half_sitting" in talos.reference_postures  # from the SRDF
    with pytest.raises(KeyError, match="no reference posture"):
        talos.q_reference("crouch")
    fid = talos.add_frame("tool", "gripper_left_base_link", translation=(0.0, 0.0, -0.1))
    talos.update(talos.q_reference(), np.zeros(talos.nv))
    parent = talos.frame_placement("gripper_left_base_link")
    assert np.allclose(talos.frame_placement(fid).translation, (parent * pin.SE3(np.eye(3), np.array([0, 0, -0.1]))).translation)


def test_update_skips_a_repeated_state_only(monkeypatch):
    """update(q, v) with the values of the last call does nothing (a behaviour and its
    controller both update at each step); new values — also written into the same arrays —
    and force=True recompute, and so does a robot whose data was re-created (add_frame)."""
    import pinocchio as pin

    import wbc.robot as wr

    robot = wbc.load_robot("talos")
    calls = []
    real = pin.computeAllTerms
    monkeypatch.setattr(wr.pin, "computeAllTerms", lambda *a: (calls.append(1), real(*a))[1])
    q, v = robot.q_reference(), np.zeros(robot.nv)
    robot.update(q, v)
    robot.update(q.copy(), v.copy())
    assert len(calls) == 1
    com = robot.com.copy()
    q[0] += 0.1  # in place: the robot holds no stale copy
    robot.update(q, v)
    assert len(calls) == 2 and robot.com[0] == pytest.approx(com[0] + 0.1)
    robot.update(q, v, force=True)
    assert len(calls) == 3
    robot.add_frame("probe_frame", "torso_2_link", (0.1, 0.0, 0.0))
    robot.update(q, v)
    assert len(calls) == 4 and robot.frame_placement("probe_frame") is not None


def test_frame_id_remembers_names_and_still_names_unknown_ones():
    """``frame_id`` answers from its per-name memory what Pinocchio's lookup answers, for every
    frame (asked twice) and for a frame added afterwards; an unknown name still raises."""
    robot = wbc.load_robot("talos")
    for _ in range(2):
        for f in robot.model.frames:
            assert robot.frame_id(f.name) == robot.model.getFrameId(f.name)
    fid = robot.add_frame("probe_after_lookups", "left_sole_link", translation=(0.0, 0.0, 0.1))
    assert robot.frame_id("probe_after_lookups") == fid == robot.model.getFrameId("probe_after_lookups")
    with pytest.raises(wbc.UnknownFrameError):
        robot.frame_id("left_sol_link")
    with pytest.raises(wbc.UnknownFrameError):
        robot.frame_id(3.5)


def test_frame_pose_lists_are_the_placement_of_the_current_state():
    """``frame_pose_lists`` (the force tasks' shared plain-float placements) equal Pinocchio's
    placement at the current state, and a new state (or a new frame) recomputes them."""
    import numpy as np

    import wbc

    robot = wbc.load_robot("talos")
    q = robot.q_reference()
    robot.update(q, np.zeros(robot.nv))
    fid = robot.frame_id("left_sole_link")
    t, R = robot.frame_pose_lists("left_sole_link")
    M = robot.data.oMf[fid]
    assert t == M.translation.tolist() and R == M.rotation.tolist()
    assert robot.frame_pose_lists(fid) is robot.frame_pose_lists("left_sole_link")  # once per state
    q2 = q.copy()
    q2[0] += 0.1
    robot.update(q2, np.zeros(robot.nv))
    t2, _ = robot.frame_pose_lists(fid)
    assert abs(t2[0] - t[0] - 0.1) < 1e-12  # the base moved 10 cm along x
    with pytest.raises(wbc.WbcError, match="update"):
        wbc.load_robot("talos").frame_pose_lists(fid)


def test_an_inertia_no_rigid_body_has_is_corrected_in_model_and_plant_alike(tmp_path):
    """romeo_small.urdf's RShoulderYawLink and RElbowYawLink tensors break the triangle inequality
    (izz one decimal place below their left mirrors'); romeo.toml's [inertia] corrects them: the
    controller's model and PyBullet then hold the same principal moments, within 1 % of the
    mirrored left link's; without the correction the plant refuses the URDF, naming the link."""
    from sims.plant import PyBulletPlant
    from wbc.robots import BUILTIN_DIR

    robot = wbc.load_robot("romeo")
    model = robot.model
    with PyBulletPlant(robot) as plant:
        sim = plant.link_inertias()
    for joint in ("RShoulderYaw", "RElbowYaw"):
        link = f"{joint}Link"
        moments = np.linalg.eigvalsh(model.inertias[model.getJointId(joint)].inertia)  # one body per joint here
        mirror = np.linalg.eigvalsh(model.inertias[model.getJointId("L" + joint[1:])].inertia)
        assert moments[0] + moments[1] >= moments[2]
        np.testing.assert_allclose(np.sort(sim[link][1]), moments, rtol=1e-6)
        np.testing.assert_allclose(moments, mirror, rtol=1e-2)
    text = (BUILTIN_DIR / "romeo.toml").read_text()
    start = text.index("[inertia]")
    path = tmp_path / "romeo.toml"
    path.write_text(text[:start] + text[text.index("[hands]", start):])
    with pytest.raises(wbc.WbcError, match="RShoulderYawLink.*no rigid body"):
        PyBulletPlant(wbc.load_robot(str(path)))


@pytest.mark.parametrize("table, message", [
    ("RShoulderYawLnk = { izz = 0.0066 }", "inertia names 'RShoulderYawLnk', not a URDF link with an <inertial> "
                                           "(did you mean 'RShoulderYawLink'"),
    ("RShoulderYawLink = { izx = 0.0066 }", "unknown key 'inertia.RShoulderYawLink.izx'"),
    ("RShoulderYawLink = { izz = '0.0066' }", "inertia.RShoulderYawLink.izz must be a number"),
    ("RShoulderYawLink = { izz = 0.1 }", "the corrected inertia of 'RShoulderYawLink' is one no rigid body has"),
])
def test_a_bad_inertia_table_is_refused_naming_the_description_and_the_link(tmp_path, table, message):
    """izz = 0.1 kg m² is over ten times the sum of the link's other two principal moments
    (about 0.0007 and 0.0065 kg m²): the triangle inequality fails the other way round."""
    from wbc.robots import BUILTIN_DIR, DescriptionError

    text = (BUILTIN_DIR / "romeo.toml").read_text()
    start = text.index("[inertia]")
    path = tmp_path / "romeo.toml"
    path.write_text(text[:start] + "[inertia]\n" + table + "\n\n" + text[text.index("[hands]", start):])
    with pytest.raises(DescriptionError) as err:
        wbc.load_robot(str(path))
    assert message in str(err.value) and str(path) in str(err.value)
