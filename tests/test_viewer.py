"""The replay viewer (``python -m sims view``): what a run saves for it, the folder checks, and
the page in a real browser (Debian's headless Chromium over the DevTools protocol).

References: the robot's mesh count is the URDF's own visual geometry count (Pinocchio's
``buildModelsFromUrdf``, built here); the page's reported times are the log's own time
stamps; the recorded scene is checked against the ladder's and the box's own geometry and the
planned swing paths against the footstep plan; CoP and ZMP against forces built from known
points.
"""

from __future__ import annotations

import json
import re
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import wbc
from sims.cli import main as sims_main
from sims.viewer import overlays
from sims.viewer.record import planned_swing_paths, static_scene
from sims.viewer.run import ViewerError, load_run

ROOT = Path(__file__).resolve().parents[1]
PUSH = ("torso_2_link", np.array([0.0, 40.0, 0.0]), 0.1, 0.1)  # link, force [N], duration, start [s]


@pytest.fixture(scope="module")
def stand_run(tmp_path_factory):
    """A 0.3 s stand with a push: the real runner writes the folder."""
    out = tmp_path_factory.mktemp("viewer") / "stand"
    link, f, dur, start = PUSH
    rc = sims_main(["stand", "--duration", "0.3", "--out", str(out), "--quiet", "--no-baseline",
                    "--push", f"{link}:{f[0]:g},{f[1]:g},{f[2]:g}:{dur}:{start}"])
    assert rc == 0
    return out


@pytest.fixture(scope="module")
def file_robot_run(tmp_path_factory):
    """A 0.05 s stand of a robot given as a description file: talos.toml copied elsewhere under
    another name (which names no built-in robot); the file is gone before the replay."""
    from wbc.robots import BUILTIN_DIR

    base = tmp_path_factory.mktemp("viewer_file_robot")
    text = (BUILTIN_DIR / "talos.toml").read_text()
    assert 'name = "talos"' in text
    path = base / "descriptions" / "my_robot.toml"
    path.parent.mkdir()
    path.write_text(text.replace('name = "talos"', 'name = "my_talos"', 1))
    out = base / "run"
    assert sims_main(["stand", "--robot", str(path), "--duration", "0.05", "--out", str(out), "--quiet",
                      "--no-baseline"]) == 0
    kept = path.read_text()
    path.unlink()
    return out, path, kept


# ---------------------------------------------------------------------------- the log's record
def test_log_carries_what_the_replay_needs(stand_run):
    run = load_run(stand_run)
    meta = run.meta
    assert meta["robot"] == "talos" and meta["behaviour"] == "stand" and meta["fell_at_s"] is None
    assert [s["kind"] for s in meta["scene"]] == ["ground"]
    link, f, dur, start = PUSH
    assert meta["pushes"] == [{"link": link, "force": f.tolist(), "start": start, "duration": dur}]
    robot = wbc.load_robot("talos")
    assert meta["contact_frames"] == {f"{s}_foot": robot.feet[s] for s in ("left", "right")}
    assert meta["foot_geometry"]["left_sole_link"] == [0.21, 0.13]
    assert run.contacts() == ["left_foot", "right_foot"]


def talos_visual_count() -> int:
    """The visual geometry objects of Talos's URDF, as Pinocchio parses them (the viewer's meshes)."""
    robot = wbc.load_robot("talos")
    _, _, visual = pin.buildModelsFromUrdf(robot.urdf_path, package_dirs=list(robot.package_dirs),
                                           root_joint=pin.JointModelFreeFlyer())
    return len(visual.geometryObjects)


def test_a_robot_from_a_description_file_is_replayed_without_the_file(file_robot_run):
    """The log keeps the description's text: the replay rebuilds the robot with the file gone
    and its name unknown to the loader; the viewer's start (its page's robot and frames) works."""
    import argparse

    from sims.viewer.cli import start
    from sims.viewer.scene import robot_models

    out, path, kept = file_robot_run
    run = load_run(out)
    assert run.meta["robot"] == "my_talos"
    assert run.meta["robot_description"] == {"source": str(path.resolve()), "toml": kept}
    with pytest.raises(wbc.WbcError, match="my_talos"):
        wbc.load_robot("my_talos")  # the name alone cannot give it back
    assert not path.exists()
    model, _, visual = robot_models(run.meta)
    talos = wbc.load_robot("talos")
    assert (model.nq, model.nv) == (talos.nq, talos.nv) == (run.q.shape[1], talos.nv)
    assert len(visual.geometryObjects) == talos_visual_count()
    for f in run.meta["frames"]:  # the run's added frames hang on the rebuilt model
        assert model.existFrame(f["name"])
    ns = argparse.Namespace(runs=[out], port=0, host="127.0.0.1", layout="side", offset=None, time=0.0, play=False,
                            see_through=False)
    server, replay = start(ns)
    try:
        assert replay.mesh_count == talos_visual_count()
    finally:
        replay.stop()
        server.stop()


def test_a_log_without_the_description_loads_the_robot_by_name(stand_run, file_robot_run):
    """An older log (no ``robot_description``) of a built-in robot still loads by name; of a
    robot whose file is gone, the error names the robot and the loader's reason."""
    from sims.viewer.scene import robot_models

    meta = dict(load_run(stand_run).meta)
    assert meta.pop("robot_description")["toml"] == (ROOT / "wbc" / "robots" / "talos.toml").read_text()
    _, _, visual = robot_models(meta)
    assert len(visual.geometryObjects) == talos_visual_count()
    meta = dict(load_run(file_robot_run[0]).meta)
    meta.pop("robot_description")
    with pytest.raises(ViewerError, match=r"robot 'my_talos'.*unknown robot 'my_talos'"):
        robot_models(meta)
    meta["robot_description"] = {"source": "/nowhere/robot.toml", "toml": "name = "}  # a damaged record
    with pytest.raises(ViewerError, match=r"/nowhere/robot.toml.*not valid TOML"):
        robot_models(meta)


def test_static_scene_matches_the_geometry_that_built_it():
    from sims.plant import PyBulletPlant
    from sims.scene import Ladder

    robot = wbc.load_robot("talos")
    with PyBulletPlant(robot) as plant:
        ladder = Ladder(n_rungs=3, incline_deg=75.0).build(plant)
        box = plant.add_box([0.3, 0.02, 0.4], [1.0, 0.5, 1.0], color=(0.1, 0.2, 0.3, 1.0))
        scene = static_scene(plant)
    by_body = {}
    for s in scene:
        by_body.setdefault(s.get("body"), []).append(s)
    assert by_body[None][0]["kind"] == "ground"
    for k, body in enumerate(ladder.rung_ids, start=1):
        (rung,) = by_body[body]
        assert rung["kind"] == "cylinder" and rung["radius"] == pytest.approx(ladder.rung_radius)
        assert np.allclose(rung["position"], ladder.rung_center(k), atol=1e-9)
        axis = pin.Quaternion(np.array(rung["quaternion"])).toRotationMatrix()[:, 2]
        assert abs(axis[1]) == pytest.approx(1.0)  # rungs lie along the world y axis
        assert rung["length"] == pytest.approx(ladder.width - ladder.rail_thickness)
    for body in ladder.rail_ids:
        (rail,) = by_body[body]
        axis = pin.Quaternion(np.array(rail["quaternion"])).toRotationMatrix()[:, 2]
        assert np.allclose(axis, ladder.axis, atol=1e-9)  # the rails rise along the ladder's axis
    (b,) = by_body[box]
    assert b["kind"] == "box" and np.allclose(b["size"], [0.6, 0.04, 0.8]) and np.allclose(b["position"], [1.0, 0.5, 1.0])
    assert np.allclose(b["rgba"], [0.1, 0.2, 0.3, 1.0], atol=1e-6)


def test_planned_swing_paths_join_the_footsteps():
    from sims.gait import WalkingPattern, plan_footsteps

    left, right = (np.array([0.0, 0.1, 0.0]), 0.0), (np.array([0.0, -0.1, 0.0]), 0.0)
    for n, length in ((2, 0.1), (4, 0.25)):
        steps = plan_footsteps(left, right, n, length)
        pattern = WalkingPattern(steps, left, right, step_height=0.05)
        paths = planned_swing_paths(pattern, t_offset=1.5)
        assert [p["side"] for p in paths] == [s.side for s in steps]
        prev = {"left": left[0], "right": right[0]}
        for path, step in zip(paths, steps):
            pos = np.array(path["pos"])
            assert np.allclose(pos[0], prev[step.side], atol=1e-3)  # lifts from the previous footstep
            assert np.allclose(pos[-1], step.position, atol=1e-9)  # lands on the planned one
            assert pos[:, 2].max() == pytest.approx(0.05, abs=2e-3)  # the apex height
            assert path["t"][0] >= 1.5  # on the run's clock
            prev[step.side] = step.position


def test_cop_zmp_and_cone_use_from_known_point_forces():
    rng = np.random.default_rng(3)
    for _ in range(5):
        p = np.array([*rng.uniform(-0.1, 0.1, 2), 0.0])
        f = np.array([*rng.uniform(-50, 50, 2), -rng.uniform(100, 500)])  # robot on the ground: pressing
        w = np.concatenate([f, np.cross(p, f)])
        assert np.allclose(overlays.cop_local(w), p)
        assert np.allclose(overlays.cop_local(-w), p)  # either sign convention
        mu = rng.uniform(0.3, 1.0)
        assert overlays.friction_use(f, mu) == pytest.approx(np.hypot(f[0], f[1]) / (mu * -f[2]))
    pts = rng.uniform(-0.3, 0.3, (4, 3))
    pts[:, 2] = 0.01
    fz = rng.uniform(50, 300, 4)
    forces = np.column_stack([rng.uniform(-20, 20, (4, 2)), fz])
    # with the force on the ZMP's plane, the ZMP is the normal-force-weighted mean of the points
    # corrected by the tangential forces' moments, which vanish at zero height: check that case
    z = overlays.zmp(pts, forces, 0.01)
    assert np.allclose(z[:2], (fz[:, None] * pts[:, :2]).sum(0) / fz.sum())
    assert overlays.friction_use(np.array([1.0, 0.0, 5.0]), 0.5) == np.inf  # pulling: outside any cone


def test_forces_drawn_once_per_body_and_bilateral_without_cone():
    """Two tracked names on one rigid body (same measured force, other frames) give one
    arrow, for the active name; a bilateral contact has no cone use; arrows are ON the robot."""
    from sims.viewer.run import Run

    n = 3
    R = np.eye(3)
    w_foot = np.array([10.0, 0.0, -400.0, 0.0, 0.0, 0.0])  # robot on the ground, pressing
    w_hand = np.array([0.0, 0.0, 60.0, 0.0, 0.0, 0.0])  # pulling on a rung
    log = {"t": np.arange(n) * 1e-3}
    for name, pos, w, active in (("foot", [0, 0, 0], w_foot, False), ("rung_foot", [0.09, 0, 0], w_foot, True),
                                 ("hand", [0, 0, 1], w_hand, True)):
        log[f"{name}/pos"] = np.tile(pos, (n, 1)).astype(float)
        log[f"{name}/rot"] = np.tile(R, (n, 1, 1))
        log[f"{name}/f_meas"] = np.tile(w, (n, 1))
        log[f"{name}/f_pred"] = np.tile(w, (n, 1))
        log[f"{name}/active"] = np.full(n, active)
    meta = {"robot": "talos", "scene": [], "contact_friction": {"foot": 1.0, "rung_foot": 0.5, "hand": 1.0},
            "contact_models": {"rung_foot": {"mu": 0.25, "unilateral": True}, "hand": {"mu": 0.7, "unilateral": False}}}
    forces = overlays.ContactForces(Run(Path("x"), log, meta))
    meas = {name: (p, f, u) for name, p, f, u in forces.at(1, "f_meas")}
    assert sorted(meas) == ["hand", "rung_foot"]
    assert np.allclose(meas["rung_foot"][1], -w_foot[:3]) and meas["rung_foot"][1][2] > 0  # the ground pushes up
    assert meas["rung_foot"][2] == pytest.approx(10.0 / (0.5 * 400.0))  # the surface's μ
    assert meas["hand"][2] is None and overlays.use_colour(None) == overlays.BILATERAL_RGB
    pred = {name: u for name, _, _, u in forces.at(1, "f_pred")}
    assert sorted(pred) == ["foot", "hand", "rung_foot"]  # predictions are per contact
    assert pred["rung_foot"] == pytest.approx(10.0 / (0.25 * 400.0))  # the controller's μ


def test_a_failing_replay_record_never_loses_the_run():
    from sims.viewer.record import describe_run

    class Broken:
        name = "broken"
        robot = None  # describe_run reads robot.name: AttributeError

        def tracked_contacts(self):
            return []

    with pytest.warns(UserWarning, match="replay record"):
        assert describe_run(Broken(), None, None, {}) == {}


# ---------------------------------------------------------------------------- bad input
def _view(*argv):
    """Run ``python -m sims view`` in this process: (exit code, stderr)."""
    import contextlib
    import io

    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        rc = sims_main(["view", *map(str, argv)])
    return rc, err.getvalue()


def test_folder_without_a_log(tmp_path, capsys):
    rc, err = _view(tmp_path)
    assert rc == 2 and err.startswith("error: ") and "no log.npz" in err and "python -m sims" in err
    rc, err = _view(tmp_path / "absent")
    assert rc == 2 and "no such folder" in err


def test_log_of_an_older_format(stand_run, tmp_path):
    with np.load(stand_run / "log.npz") as z:
        old = {k: z[k] for k in z.files if k not in ("format_version", "meta")}
    folder = tmp_path / "old"
    folder.mkdir()
    np.savez_compressed(folder / "log.npz", **old)
    (folder / "metrics.json").write_text((stand_run / "metrics.json").read_text())
    rc, err = _view(folder)
    assert rc == 2 and err.startswith("error: ")
    assert "older format" in err and "format_version" in err and "meta" in err
    assert f"python -m sims stand --robot talos --out {folder}" in err
    old.pop("q")
    np.savez_compressed(folder / "log.npz", **old)
    with pytest.raises(ViewerError, match="format_version, meta, q"):
        load_run(folder)


def test_the_hint_gives_the_description_file_of_a_robot_given_as_one(stand_run, file_robot_run, tmp_path):
    """A log the viewer refuses (here: its meta record lacks the scene) says to run again with
    the ``--robot`` the run had: the description file's path, or a built-in robot's name."""
    out, path, _ = file_robot_run
    for run, robot in ((out, str(path.resolve())), (stand_run, "talos")):
        with np.load(run / "log.npz") as z:
            log = {k: z[k] for k in z.files}
        meta = json.loads(str(log["meta"]))
        del meta["scene"]
        log["meta"] = np.array(json.dumps(meta))
        folder = tmp_path / run.name
        folder.mkdir()
        np.savez_compressed(folder / "log.npz", **log)
        (folder / "metrics.json").write_text((run / "metrics.json").read_text())
        with pytest.raises(ViewerError, match="meta record has no 'scene'") as err:
            load_run(folder)
        assert f"python -m sims stand --robot {robot} --out {folder}" in str(err.value)


def test_port_in_use(stand_run):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        rc, err = _view(stand_run, "--port", port)
    assert rc == 2 and err.startswith("error: ") and f"port {port}" in err and "in use" in err


def test_without_viser_names_the_extra(stand_run, monkeypatch):
    monkeypatch.setitem(sys.modules, "viser", None)  # import viser now raises ImportError
    rc, err = _view(stand_run, "--port", "0")
    assert rc == 2 and "pip install .[viewer]" in err


def test_two_runs_side_by_side_and_ghost(stand_run):
    """Two runs on one timeline: beside each other (the second's root shifted along −y by
    the runs' spans plus 1.5 m) or the second as a ghost over the first (no second scene)."""
    import argparse

    from sims.viewer.cli import start

    n_meshes = None
    for layout in ("side", "ghost"):
        ns = argparse.Namespace(runs=[stand_run, stand_run], port=0, host="127.0.0.1", layout=layout, offset=None,
                                time=0.2, play=False, see_through=False)
        server, replay = start(ns)
        try:
            a, b = replay.views
            n_meshes = n_meshes or a.mesh_count
            assert replay.mesh_count == 2 * n_meshes
            q = load_run(stand_run).q
            span = q[:, 1].max() - q[:, 1].min()
            expected = [0.0, -(span + 1.5), 0.0] if layout == "side" else [0.0, 0.0, 0.0]
            assert np.allclose(b.root.position, expected)
            assert (b.scene_count, b.ghost) == ((1, False) if layout == "side" else (0, True))
            assert replay.indices == [a.run.index_at(0.2)] * 2
        finally:
            replay.stop()
            server.stop()


# ---------------------------------------------------------------------------- in a real browser
#: how long the page may take to reach a state [s]: software WebGL on a loaded machine draws a
#: frame in seconds; a page that works gets there in a few, one that does not never does
PAGE_TIMEOUT_S = 120.0
POLL_S = 0.25


def poll(sample, measure, done, what: str, timeout: float = PAGE_TIMEOUT_S):
    """``sample()`` every :data:`POLL_S` until ``done(measure(value))``: the value; after
    ``timeout``, an AssertionError naming ``what`` and the last measure."""
    t0 = time.monotonic()
    while True:
        value = sample()
        m = measure(value)
        if done(m):
            return value
        if time.monotonic() - t0 > timeout:
            raise AssertionError(f"the page did not reach the state '{what}' in {timeout:.0f} s (last: {m})")
        time.sleep(POLL_S)


def changed_share(a: np.ndarray, b: np.ndarray) -> float:
    """The share of pixels whose colour changed by more than 30 grey levels in a channel."""
    return float((np.abs(a - b).max(axis=2) > 30).mean()) if a.shape == b.shape else 1.0


def settled_view(browser) -> np.ndarray:
    """The 3D view once it is drawn (not blank) and has stopped changing (two screenshots in a
    row alike: the meshes fade in as they arrive and the moved timeline is drawn)."""
    from sims.viewer.snapshot import canvas_pixels, hide_notifications

    previous = [None]

    def sample():
        hide_notifications(browser)
        return canvas_pixels(browser, browser.screenshot()).astype(float)

    def measure(img):
        prev, previous[0] = previous[0], img
        moved = changed_share(prev, img) if prev is not None else 1.0
        return {"grey_std": round(float(img.std()), 1), "changed_since_last": moved}

    return poll(sample, measure, lambda m: m["grey_std"] > 10.0 and m["changed_since_last"] < 1e-4,
                "the 3D view drawn (grey std > 10) and still")


def hiding_changes_the_view(browser, share: float, timeout: float = PAGE_TIMEOUT_S) -> None:
    """Hiding the robot (its checkbox) changes more than ``share`` of the settled 3D view; a
    view that settled before the browser had drawn the meshes is taken again (the robot shown
    again first) until ``timeout``."""
    from sims.viewer.snapshot import canvas_pixels, click_checkbox

    t0 = time.monotonic()
    while True:
        shown = settled_view(browser)
        click_checkbox(browser, "robot")
        left = timeout - (time.monotonic() - t0)
        try:
            poll(lambda: canvas_pixels(browser, browser.screenshot()).astype(float), lambda img: changed_share(shown, img),
                 lambda s: s > share, f"hiding the robot changes more than {share:.1%} of the view",
                 timeout=max(min(20.0, left), 0.0))
            return
        except AssertionError:
            if left <= 20.0:
                raise
            click_checkbox(browser, "robot")  # shown again, for a new settled view


def test_page_in_headless_chromium(stand_run):
    """The page served by ``python -m sims view``: the robot's meshes load, the time slider
    moved by keys in the browser (End, then one step back) moves the replay to the log's time
    stamps, the robot is on the screen (hiding it changes the picture). Every step waits for
    the page's state by polling it (a loaded machine's software WebGL draws slowly)."""
    from sims.viewer.browser import Browser
    from sims.viewer.snapshot import press_on_time_slider, wait_state

    t_log = np.load(stand_run / "log.npz")["t"]
    robot = wbc.load_robot("talos")
    _, _, visual = pin.buildModelsFromUrdf(robot.urdf_path, package_dirs=list(robot.package_dirs),
                                           root_joint=pin.JointModelFreeFlyer())
    proc = subprocess.Popen([sys.executable, "-m", "sims", "view", str(stand_run), "--port", "0"], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        url, lines, t0 = None, [], time.monotonic()
        while url is None and time.monotonic() - t0 < 60:
            line = proc.stderr.readline()
            if not line and proc.poll() is not None:
                break
            lines.append(line)
            m = re.search(r"serving the replay of .* at (http://127\.0\.0\.1:\d+/)", line)
            url = m[1] if m else None
        assert url is not None, "".join(lines)
        with Browser(url, width=640, height=480, max_fps=15) as b:
            state = wait_state(b, timeout=60)
            assert state["meshes"] == len(visual.geometryObjects)
            assert state["t"] == 0.0 and state["t_end"] == pytest.approx(t_log[-1], abs=5e-4)
            press_on_time_slider(b, "End")
            state = wait_state(b, lambda s: s["t"] > 0, timeout=60)
            assert state["t"] == pytest.approx(t_log[-1], abs=5e-4)
            press_on_time_slider(b, "ArrowLeft")  # one slider step is one logged step
            state = wait_state(b, lambda s: s["t"] < t_log[-1] - 1e-4, timeout=60)
            assert state["t"] == pytest.approx(t_log[-2], abs=5e-4)
            # the robot covers some of the view: hiding it changes a visible share of the pixels
            hiding_changes_the_view(b, share=0.003)
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def test_static_scene_of_the_mujoco_plant_matches_the_geometry_that_built_it():
    """The same scene in the MuJoCo plant: its ``static_scene()`` (a rung is its row of collision
    cylinders there) places the rungs, rails and a box where the scene put them."""
    from sims.mujoco_plant import MuJoCoPlant
    from sims.scene import Ladder

    robot = wbc.load_robot("talos")
    with MuJoCoPlant(robot) as plant:
        ladder = Ladder(n_rungs=3, incline_deg=75.0).build(plant)
        box = plant.add_box([0.3, 0.02, 0.4], [1.0, 0.5, 1.0], color=(0.1, 0.2, 0.3, 1.0))
        scene = static_scene(plant)
    by_body = {}
    for s in scene:
        by_body.setdefault(s.get("body"), []).append(s)
    assert by_body[None][0]["kind"] == "ground"
    for k, body in enumerate(ladder.rung_ids, start=1):
        segments = by_body[body]
        assert all(s["kind"] == "cylinder" and s["radius"] == pytest.approx(ladder.rung_radius) for s in segments)
        assert sum(s["length"] for s in segments) == pytest.approx(ladder.width - ladder.rail_thickness)
        assert np.allclose(np.mean([s["position"] for s in segments], axis=0), ladder.rung_center(k), atol=1e-9)
        for s in segments:
            axis = pin.Quaternion(np.array(s["quaternion"])).toRotationMatrix()[:, 2]
            assert abs(axis[1]) == pytest.approx(1.0)
    for body in ladder.rail_ids:
        (rail,) = by_body[body]
        axis = pin.Quaternion(np.array(rail["quaternion"])).toRotationMatrix()[:, 2]
        assert np.allclose(axis, ladder.axis, atol=1e-9)
    (b,) = by_body[box]
    assert b["kind"] == "box" and np.allclose(b["size"], [0.6, 0.04, 0.8]) and np.allclose(b["position"], [1.0, 0.5, 1.0])
    assert np.allclose(b["rgba"], [0.1, 0.2, 0.3, 1.0], atol=1e-6)
