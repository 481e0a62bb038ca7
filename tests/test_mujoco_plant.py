"""The MuJoCo plant against independent references: Pinocchio's kinematics, the weight of the
robot, the momentum balance (contacts, mass edits); short behaviours run in it; its errors. The
tests that hold for both plants (one step against ABA, pushes, bad torques, rendering, grasps,
determinism, a fixed base) are in tests/test_plant.py, run on each."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from test_plant import PD, com_velocity, random_config

import wbc
from sims.mujoco_plant import MuJoCoPlant
from sims.plants import Plant, make_plant
from wbc.exceptions import UnknownFrameError, WbcError

G = 9.81
#: MuJoCo's body frames are the URDF link frames (no inertial re-basing as in PyBullet): its
#: forward kinematics agrees with Pinocchio's to round-off
KIN_TOL = 1e-9


@pytest.fixture(scope="module")
def robots():
    return {name: wbc.load_robot(name) for name in ("talos", "g1")}


# ------------------------------------------------------------------ 1. conventions
@pytest.mark.parametrize("name", ["talos", "g1"])
def test_reset_state_round_trip_and_kinematics(robots, name):
    import mujoco

    robot = robots[name]
    model = robot.model
    rng = np.random.default_rng(1)
    plant = MuJoCoPlant(robot)
    assert isinstance(plant, Plant)
    q = random_config(robot, rng, height=1.3)
    v = rng.normal(size=model.nv)
    plant.reset(q, v)
    q2, v2 = plant.state()
    if np.dot(q2[3:7], q[3:7]) < 0:
        q2[3:7] *= -1
    np.testing.assert_allclose(q2, q, atol=1e-12)
    np.testing.assert_allclose(v2, v, atol=1e-12)
    # every URDF link frame and its velocity as MuJoCo computes them (mj_objectVelocity:
    # [ω; v] of the body origin, world axes) against Pinocchio's forward kinematics at (q, v)
    data = model.createData()
    pin.forwardKinematics(model, data, q, v)
    pin.updateFramePlacements(model, data)
    vel6 = np.zeros(6)
    for lname, idx in plant.link_index.items():
        fid = model.getFrameId(lname, pin.FrameType.BODY)
        got = plant.link_origin(lname)
        np.testing.assert_allclose(got.homogeneous, data.oMf[fid].homogeneous, atol=KIN_TOL, err_msg=lname)
        b = plant._link_body[idx]
        mujoco.mj_objectVelocity(plant.mj, plant.data, mujoco.mjtObj.mjOBJ_XBODY, b, vel6, 0)
        ref = pin.getFrameVelocity(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        np.testing.assert_allclose(vel6[:3], ref.angular, atol=1e-9, err_msg=lname)
        np.testing.assert_allclose(vel6[3:], ref.linear, atol=1e-9, err_msg=lname)
    assert plant.mass == pytest.approx(pin.computeTotalMass(model), rel=1e-9)


# ------------------------------------------------------------------ 3. standing
@pytest.mark.parametrize("name", ["talos", "g1"])
def test_standing_ground_wrench_balances_gravity(robots, name):
    robot = robots[name]
    plant = MuJoCoPlant(robot)
    q_ref = robot.q_reference("half_sitting")
    plant.reset(q_ref)
    ctrl = PD(robot, q_ref)
    for _ in range(1000):
        q, v = plant.state()
        plant.step(ctrl(q, v))
    q, v = plant.state()
    mg = pin.computeTotalMass(robot.model) * G
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    normal_sum = 0.0
    wrench_world = np.zeros(3)
    for frame in robot.feet.values():
        assert plant.links_in_contact(frame)
        points = plant.contact_points(frame)
        assert points and all(fn >= 0 for _, fn, _ in points)
        normal_sum += sum(fn for _, fn, _ in points)
        oMs = data.oMf[robot.frame_id(frame)]
        w = plant.contact_wrench(frame, oMs)
        assert w[2] > 0.2 * mg
        cop = np.array([-w[4], w[3]]) / w[2]
        geom = robot.foot_geometry[frame]
        assert abs(cop[0]) <= geom.lx / 2 and abs(cop[1]) <= geom.ly / 2
        wrench_world += oMs.rotation @ w[:3]
    # at rest: the measured ground wrench carries the weight (1 %), no net horizontal force
    assert wrench_world[2] == pytest.approx(mg, rel=0.01)
    assert normal_sum == pytest.approx(mg, rel=0.01)
    assert np.linalg.norm(wrench_world[:2]) < 0.01 * mg
    np.testing.assert_allclose(wrench_world, plant.total_contact_force(), atol=1e-6)
    assert np.linalg.norm(q[:2] - q_ref[:2]) < 0.02
    links = {n for n, _, _ in plant.contact_list(plant.ground)}
    assert links and all(plant.link_mask(robot.feet["left"])[plant.link_index[n] + 1]
                         or plant.link_mask(robot.feet["right"])[plant.link_index[n] + 1] for n in links)

    # momentum balance with a horizontal push: Δ(m v_com) = Σ f_contact dt + F T − m g T
    force = np.array([0.3, -0.2, 0.0]) * mg
    plant.add_push(robot.feet["left"] if name == "g1" else "base_link", force, duration=0.1)
    p0 = plant.mass * com_velocity(robot, q, v)
    impulse = np.zeros(3)
    n = 150
    for _ in range(n):
        q, v = plant.state()
        plant.step(ctrl(q, v))
        impulse += plant.total_contact_force() * plant.dt
    q, v = plant.state()
    expected = impulse + force * 0.1 - np.array([0, 0, mg]) * n * plant.dt
    np.testing.assert_allclose(plant.mass * com_velocity(robot, q, v) - p0, expected, atol=2e-2)
    assert abs(impulse[0]) > 0.05 * abs(force[0]) * 0.1


def test_scaled_masses_and_shifted_com(robots):
    """scale_masses: the ground carries scale × the weight; shift_com: the whole-body COM moves
    by m_link R_link offset / M (Pinocchio's COM of a model edited the same way)."""
    import mujoco

    robot = robots["g1"]
    plant = MuJoCoPlant(robot)
    q_ref = robot.q_reference("half_sitting")
    ctrl = PD(robot, q_ref)
    plant.reset(q_ref)
    plant.scale_masses(1.2)
    assert plant.mass == pytest.approx(1.2 * pin.computeTotalMass(robot.model))
    for _ in range(600):
        plant.step(1.2 * ctrl(*plant.state()))
    assert plant.total_contact_force()[2] == pytest.approx(plant.mass * G, rel=0.01)

    link, off = "torso_link", np.array([0.03, -0.02, 0.01])
    m_link = plant.mj.body_mass[plant._link_body[plant.link_index[link]]]
    mujoco.mj_forward(plant.mj, plant.data)
    before = plant.data.subtree_com[plant._root_body].copy()
    plant.shift_com(link, off)
    after = plant.data.subtree_com[plant._root_body].copy()
    R = plant.link_origin(link).rotation
    np.testing.assert_allclose(after - before, m_link * R @ off / plant.mass, atol=1e-12)
    with pytest.raises(UnknownFrameError):
        plant.shift_com("torso_lnk", off)
    with pytest.raises(WbcError):
        plant.scale_masses(0.0)


# ------------------------------------------------------------------ 5. errors
def test_gui_is_refused(robots):
    with pytest.raises(WbcError, match="GUI"):
        MuJoCoPlant(robots["g1"], gui=True)


def test_unknown_plant_and_unloadable_urdf(robots, tmp_path, monkeypatch):
    with pytest.raises(WbcError, match="unknown plant 'bullet'.*mujoco.*pybullet"):
        make_plant("bullet", robots["g1"])
    bad = tmp_path / "bad.urdf"
    bad.write_text('<robot name="bad"><link name="a"/><joint name="j" type="revolute"><parent link="a"/>'
                   '<child link="missing"/></joint></robot>')
    robot = robots["g1"]
    monkeypatch.setattr(robot, "urdf_path", str(bad))
    with pytest.raises(WbcError, match="MuJoCo cannot (load|compile)"):
        MuJoCoPlant(robot)
    monkeypatch.undo()
    import sims.mujoco_plant as mp

    monkeypatch.setattr(mp, "mujoco", None)
    with pytest.raises(WbcError, match=r"pip install \.\[mujoco\]"):
        make_plant("mujoco", robots["g1"])


def test_cli_plant_flag_errors(capsys, monkeypatch):
    from sims.cli import main

    with pytest.raises(SystemExit):
        main(["stand", "--plant", "bullet"])
    assert "invalid choice: 'bullet'" in capsys.readouterr().err
    import sims.mujoco_plant as mp

    monkeypatch.setattr(mp, "mujoco", None)
    assert main(["stand", "--plant", "mujoco", "--duration", "0.01", "--quiet", "--no-baseline"]) == 2
    assert "pip install .[mujoco]" in capsys.readouterr().err


# ------------------------------------------------------------------ extras
def test_static_geometry_friction_and_collision_filter(robots):
    robot = robots["talos"]
    plant = MuJoCoPlant(robot, ground_friction=0.0)
    q_ref = robot.q_reference("half_sitting")
    ctrl = PD(robot, q_ref)
    box = plant.add_box([0.3, 0.3, 0.05], [0.0, 0.0, -0.04])  # a 1 cm step under the feet
    cyl = plant.add_cylinder(0.02, 0.5, [1.0, 0.0, 1.0], (0.7071068, 0.0, 0.0, 0.7071068), segments=4)
    assert box != cyl and {box, cyl} <= set(plant.static_bodies)
    q0 = q_ref.copy()
    q0[2] += 0.014
    plant.reset(q0)
    for _ in range(300):
        plant.step(ctrl(*plant.state()))
    sole = robot.feet["left"]
    assert plant.links_in_contact(sole)
    assert all(abs(p[2] - 0.01) < 1e-3 for p, _, _ in plant.contact_points(sole))  # on the box top
    assert {b for _, b, _ in plant.contact_list()} == {box}
    plant.set_friction(box, 0.0)
    plant.add_push("base_link", [30.0, 0.0, 0.0], duration=0.2)
    vx0 = com_velocity(robot, *plant.state())[0]
    for _ in range(250):
        plant.step(ctrl(*plant.state()))
    for _, _, fr in plant.contact_points(sole):  # MuJoCo keeps μ ≥ mjMINMU = 1e-5: ~1e-3 N left
        assert np.linalg.norm(fr) < 1e-5 * plant.mass * G
    assert com_velocity(robot, *plant.state())[0] - vx0 == pytest.approx(6.0 / plant.mass, rel=0.02)
    # filtered: the left foot falls through the box onto the frictionless ground
    plant.set_collision(sole, box, False)
    for _ in range(100):
        plant.step(ctrl(*plant.state()))
    assert {b for n, b, _ in plant.contact_list() if plant.link_mask(sole)[plant.link_index[n] + 1]} <= {plant.ground}
    with pytest.raises(WbcError, match="friction"):
        plant.set_friction("left_sole_link", 0.5)


# ------------------------------------------------------------------ behaviours in MuJoCo
def _run(behaviour, duration, **cfg):
    from sims.runner import RunConfig, Runner

    run = Runner(behaviour, RunConfig(duration=duration, quiet=True, plant="mujoco", **cfg))
    return run, run.run()


def test_logged_wrenches_equal_the_plant_and_a_short_stand(robots):
    """A 1 s stand with a 100 N push in MuJoCo: it stays up, the CoM returns, the contacts
    carry the weight; the log's f_meas equals ``-plant.contact_wrench`` of the same step."""
    from sims.behaviours import BEHAVIOURS

    robot = wbc.load_robot("talos")
    seen = []

    class Probe(BEHAVIOURS["stand"]):
        def update(self, t, q, v, plant):
            super().update(t, q, v, plant)
            self.robot.update(q, v)
            seen.append([-plant.contact_wrench(f, self.robot.frame_placement(f)) for _, f in self.tracked_contacts()])

    from sims.runner import PushSpec

    run, m = _run(Probe(robot), 1.0, pushes=[PushSpec.parse("torso_2_link:100,0,0:0.1:0.3")])
    assert not m["fell"] and m["plant"] == "mujoco"
    assert m["normal_force_prediction_error"]["median"] < 0.01
    names = [n for n, _ in run.behaviour.tracked_contacts()]
    total = 0.0
    for k, name in enumerate(names):
        logged = run.log[f"{name}/f_meas"]
        ref = np.array([s[k] for s in seen])
        np.testing.assert_allclose(logged, ref, rtol=1e-12, atol=1e-9)
        total = total - logged[-1, 2]
    assert total == pytest.approx(pin.computeTotalMass(robot.model) * G, rel=0.05)


def test_short_walk_in_mujoco():
    from sims.behaviours import BEHAVIOURS

    robot = wbc.load_robot("g1")
    beh = BEHAVIOURS["walk"](robot, steps=2)
    _, m = _run(beh, beh.duration)
    assert not m["fell"]
    assert m["steps"] == 2 and m["distance_m"] > 0.1
    assert m["max_foot_slip_m"] < 0.005


def test_ladder_builds_and_steps_in_mujoco():
    """The ladder in MuJoCo, a fraction of a second: the hands' grasps hold and their raw
    states give the plant's weld wrench back, and the post-run contact metrics are there."""
    from sims.behaviours import Ladder
    from sims.plant import grasp_wrench

    beh = Ladder(wbc.load_robot("talos"), rungs=1)
    beh.distance_every = 50
    run, m = _run(beh, 0.1)
    assert not m["fell"] and m["plant"] == "mujoco"
    assert "unplanned_contact_max_n" in m and "contact_force_peak_ratio" in m
    log = run.log
    n = len(log["t"])
    assert log["unplanned/force"].shape == (n,) and np.all(np.isfinite(log["unplanned/force"]))
    d = log["collision/distance"]
    assert np.isfinite(d).sum() >= 1 and np.nanmin(d) <= beh.distance_horizon
    plant = run.plant
    for side in ("left", "right"):
        assert log[f"{side}_hand/held"][-1] == 1.0
        assert np.linalg.norm(log[f"{side}_hand/f_meas"][-1, :3]) > 10.0  # the hands carry some weight
        cid = beh.grasp_ids[side][0]
        R = plant.link_origin(beh.hand_frames[side]).rotation
        np.testing.assert_allclose(grasp_wrench(beh.grasp_kind, plant.constraint_state(cid), R),
                                   plant.constraint_force(cid), atol=1e-9)
    raw = plant.raw_contact_points()
    assert [(plant.link_index[n], b, f) for n, b, f in plant.contact_list()] == [(p[3], p[2], p[9]) for p in raw]


def test_sim2sim_table_and_bad_names(tmp_path, capsys):
    """The table reads each run's metrics.json (one row per demo and engine, missing runs left
    out); an unknown demo or plant is refused before anything runs."""
    import json

    from sims import sim2sim

    base = {"fell": False, "max_foot_slip_m": 0.0021, "max_friction_use": 0.7, "com_error_rms_m": 0.0025,
            "normal_force_prediction_error": {"median": 0.001, "max": 0.55}, "controller_time_us": {"median": 250.0},
            "loop_time_us": {"plant_step": 120.0}, "real_time_factor": 0.8, "behaviour": "walk", "steps": 10,
            "distance_m": 1.8}
    for engine, fell in (("pybullet", False), ("mujoco", True)):
        d = tmp_path / f"walk_{engine}"
        d.mkdir()
        (d / "metrics.json").write_text(json.dumps({**base, "fell": fell}))
    text = sim2sim.table(tmp_path)
    rows = text.splitlines()
    assert len(rows) == 4
    assert rows[2].startswith("| walk | pybullet | no | 2.10 | 0.70 | 2.5 | 0.10 / 55 | 10 steps, 1.80 m | 250 | 120 | 0.80 |")
    assert rows[3].startswith("| walk | mujoco | yes |")
    assert sim2sim.main(["--out", str(tmp_path), "--only", "walk,crawl"]) == 2
    assert "crawl" in capsys.readouterr().err
    assert sim2sim.main(["--out", str(tmp_path), "--plants", "ode"]) == 2
