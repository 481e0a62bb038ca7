"""The replay: one or two runs in one viser scene, a shared timeline, overlays, GUI.

Each run's nodes live under their own root (``/run0``, ``/run1``); a second run is shown
beside the first (its root shifted by ``offset`` along y) or over it as a translucent ghost
(``layout="ghost"``). The timeline is run time [s]: each run shows its last logged step at
or before it (a shorter run stays at its end).
"""

from __future__ import annotations

import threading
import time

import numpy as np

from .overlays import SIDE_RGB, ContactForces, arrow_points, footstep_outline, polyline, swing_segments, use_colour, zmp
from .run import Run
from .scene import Attachments, RobotNodes, add_static_scene, robot_models

SPEEDS = ("0.1", "0.25", "0.5", "1", "2", "4")
#: a push's arrow length per newton [m/N] (kept within 0.25–1 m)
PUSH_M_PER_N = 5e-3
#: redraws per second while playing
FPS = 30.0
#: force arrows are cut at this length [m] (a falling robot's predicted forces can be huge)
MAX_ARROW_M = 2.0


def capped(v: np.ndarray) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v if n <= MAX_ARROW_M else v * (MAX_ARROW_M / n)


class RunView:
    """One run's robot, scene and overlays under ``prefix``."""

    def __init__(self, server, run: Run, prefix: str, offset=(0.0, 0.0, 0.0), ghost: bool = False, scene: bool = True):
        self.server, self.run, self.prefix, self.ghost = server, run, prefix, ghost
        meta, log = run.meta, run.log
        self.root = server.scene.add_frame(prefix, position=np.asarray(offset, float), show_axes=False)
        model, collision, visual = robot_models(meta)
        self.robot = RobotNodes(server, model, collision, visual, prefix, ghost=ghost)
        self.scene_count = add_static_scene(server, prefix, meta["scene"], ghost=ghost) if scene else 0
        self.attachments = Attachments(server, prefix, meta.get("attachments", ()))
        self.forces = ContactForces(run)
        s = server.scene
        self.com = s.add_icosphere(f"{prefix}/com/measured", radius=0.03, color=(230, 30, 30))
        self.com_ref = s.add_icosphere(f"{prefix}/com/reference", radius=0.035, color=(30, 200, 60), opacity=0.45)
        self.zmp = s.add_icosphere(f"{prefix}/zmp/measured", radius=0.02, color=(20, 20, 20), visible=False)
        self.zmp_ref = s.add_icosphere(f"{prefix}/zmp/reference", radius=0.022, color=(150, 60, 200), opacity=0.6,
                                       visible="ref/zmp" in log)
        self.groups = {"com": [self.com, self.com_ref], "plan": []}
        self._dynamic = {}  # node name -> handle, re-made each step
        self.enabled = {"measured": True, "predicted": True, "com": True, "zmp": True, "plan": True, "pushes": True}
        self.force_scale = 1e-3  # m per N
        self._static_plan(meta, log)
        self.fell_index = None
        if run.fell_at is not None:
            self.fell_index = run.index_at(float(run.fell_at))
            base = log["q"][self.fell_index, :3]
            s.add_cylinder(f"{prefix}/fall/marker", radius=0.25, height=0.01, color=(230, 0, 0), opacity=0.6,
                           position=(float(base[0]), float(base[1]), 0.006), wxyz=(1.0, 0.0, 0.0, 0.0))
            s.add_label(f"{prefix}/fall/label", f"fell at {float(run.fell_at):.2f} s",
                        position=(float(base[0]), float(base[1]), 0.3))

    # ------------------------------------------------------------------ static overlays
    def _static_plan(self, meta, log) -> None:
        s, p = self.server.scene, self.prefix
        geometry = meta.get("foot_geometry", {})
        sizes = list(geometry.values())
        lx, ly = sizes[0] if sizes else (0.2, 0.1)
        steps = meta.get("footsteps", [])
        for side in ("left", "right"):
            segs = [footstep_outline(f["position"], f["yaw"], lx, ly) for f in steps if f["side"] == side]
            if segs:
                self.groups["plan"].append(s.add_line_segments(f"{p}/plan/footsteps_{side}", np.concatenate(segs),
                                                               colors=SIDE_RGB[side], thickness=3.0, thickness_units="screen"))
        for k, path in enumerate(meta.get("swing_paths", [])):
            seg = polyline(path["pos"])
            if len(seg):
                rgb = tuple(int(0.6 * c + 100) for c in SIDE_RGB.get(path["side"], (120, 120, 120)))
                self.groups["plan"].append(s.add_line_segments(f"{p}/plan/swing_{k}", seg, colors=rgb, thickness=1.5,
                                                               thickness_units="screen"))
        for k, seg in enumerate(swing_segments(log, meta)):
            self.groups["plan"].append(s.add_line_segments(f"{p}/plan/swing_ref_{k}", seg, colors=(250, 150, 20),
                                                           thickness=2.0, thickness_units="screen"))

    # ------------------------------------------------------------------ per step
    def _draw(self, key, pts, cols, make) -> None:
        """The dynamic node ``key`` showing the segments ``pts`` ((n, 2, 3); None: nothing) in
        ``cols``: updated in place while n is unchanged, re-made by ``make(pts, cols)``
        otherwise (a new node costs the browser a new geometry at every step)."""
        h = self._dynamic.get(key)
        if pts is None or not len(pts):
            if h is not None:
                h.remove()
                del self._dynamic[key]
            return
        if h is not None and np.shape(h.points) == pts.shape:
            h.points, h.colors = pts, cols
            return
        if h is not None:
            h.remove()
        self._dynamic[key] = make(pts, cols)

    def show(self, t: float) -> int:
        run, log, s, p = self.run, self.run.log, self.server.scene, self.prefix
        i = run.index_at(t)
        self.robot.display(log["q"][i])
        self.attachments.update(self.robot)
        show_com = self.enabled["com"]
        self.com.position = log["com"][i]
        self.com_ref.position = log["com_ref"][i]
        for h in self.groups["com"]:
            h.visible = show_com
        c = log["com"][i]
        def line(name, width):
            return lambda pts, cols: s.add_line_segments(f"{p}/{name}", pts, cols, thickness=width,
                                                         thickness_units="screen")
        self._draw("com_line", arrow_points(c, [0.0, 0.0, -c[2]]) if show_com else None,
                   np.full((1, 2, 3), (120, 40, 40), dtype=np.uint8), line("com/vertical", 1.0))
        k = self.force_scale
        meas = self.forces.at(i, "f_meas", self.robot) if self.enabled["measured"] else []
        pts = arrow_points([it[1] for it in meas], [capped(k * it[2]) for it in meas]) if meas else None
        self._draw("meas", pts, np.array([use_colour(it[3]) for it in meas], dtype=np.uint8),
                   lambda pts, cols: s.add_arrows(f"{p}/forces/measured", pts, cols, shaft_radius=0.02, head_radius=0.044,
                                                  head_length=0.08))
        pred = self.forces.at(i, "f_pred", self.robot) if self.enabled["predicted"] else []
        pts = arrow_points([it[1] for it in pred], [capped(k * it[2]) for it in pred]) if pred else None
        cols = np.repeat(np.array([use_colour(it[3]) for it in pred], dtype=np.uint8).reshape(-1, 1, 3), 2, axis=1)
        self._draw("pred", pts, cols, line("forces/predicted", 5.0))
        ground = [it for it in self.forces.at(i, "f_meas", self.robot) if it[0].endswith("_foot") and "rung" not in it[0]]
        z = zmp([it[1] for it in ground], [it[2] for it in ground],
                float(np.mean([it[1][2] for it in ground])) if ground else 0.0)
        self.zmp.visible = self.enabled["zmp"] and z is not None
        if z is not None:
            self.zmp.position = z
        if "ref/zmp" in log:
            self.zmp_ref.position = log["ref/zmp"][i]
            self.zmp_ref.visible = self.enabled["zmp"]
        pushes = self._push_segments(run.t[i]) if self.enabled["pushes"] else None
        self._draw("pushes", pushes, np.full((0 if pushes is None else len(pushes), 3), (255, 0, 255), dtype=np.uint8),
                   lambda pts, cols: s.add_arrows(f"{p}/pushes/active", pts, cols, shaft_radius=0.02, head_radius=0.05,
                                                  head_length=0.08))
        return i

    def _push_segments(self, t):
        """(n, 2, 3) arrows of the pushes acting at ``t``, ending at their links (None: none)."""
        items = []
        for push in self.run.meta.get("pushes", []):
            if not push["start"] - 1e-9 <= t < push["start"] + push["duration"] - 1e-9:
                continue
            M = self.robot.frame(push["link"])
            if M is None:
                continue
            f = np.asarray(push["force"], float)
            norm = float(np.linalg.norm(f))
            if norm == 0.0:
                continue
            v = f / norm * min(max(PUSH_M_PER_N * norm, 0.25), 1.0)
            items.append((M.translation - v, v))
        return arrow_points(*zip(*items)) if items else None

    def set_plan_visible(self, visible: bool) -> None:
        for h in self.groups["plan"]:
            h.visible = visible

    @property
    def mesh_count(self) -> int:
        return self.robot.mesh_count


class Replay:
    """The server-side state of the page: runs, timeline, play loop, GUI."""

    def __init__(self, server, runs: list[Run], layout: str = "side", offset: float | None = None,
                 see_through: bool = False):
        self.server = server
        self.runs = runs
        self.lock = threading.RLock()
        self.t_end = max(float(r.t[-1]) for r in runs)
        dts = [float(np.median(np.diff(r.t))) for r in runs if len(r.t) > 1]
        self.dt = min(dts) if dts else 1e-3
        self.t = 0.0
        self.playing = False
        self.speed = 1.0
        if offset is None:
            offset = side_offset(runs)
        self.views = []
        for k, run in enumerate(runs):
            ghost = layout == "ghost" and k > 0
            off = (0.0, 0.0, 0.0) if layout == "ghost" or k == 0 else (0.0, -offset * k, 0.0)
            self.views.append(RunView(server, run, f"/run{k}", off, ghost=ghost, scene=not ghost))
        self.mesh_count = sum(v.mesh_count for v in self.views)
        self.scene_count = sum(v.scene_count for v in self.views)
        server.scene.set_up_direction("+z")
        self._place_camera(offset if layout == "side" else 0.0)
        self._gui(see_through)
        self._stop = threading.Event()
        self.show(0.0)
        self._thread = threading.Thread(target=self._play_loop, name="replay-play", daemon=True)
        self._thread.start()

    def _place_camera(self, offset: float) -> None:
        """A three-quarter view from the front-right of the runs' CoM paths."""
        pts = np.concatenate([v.run.log["com"] - [0.0, offset * k, 0.0] for k, v in enumerate(self.views)])
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        centre = 0.5 * (lo + hi)
        span = max(float(np.max(hi - lo)), 1.0)
        cam = self.server.initial_camera
        cam.look_at = tuple(centre)
        cam.position = tuple(centre + np.array([1.2, -1.9, 0.6]) * (1.0 + 0.3 * span))
        cam.up = (0.0, 0.0, 1.0)

    # ------------------------------------------------------------------ GUI
    def _gui(self, see_through: bool) -> None:
        gui = self.server.gui
        self.status = gui.add_markdown(self._status_text(0))
        self.slider = gui.add_slider("time [s]", min=0.0, max=round(self.t_end, 6), step=self.dt, initial_value=0.0)
        self.play_button = gui.add_button("play")
        self.speed_menu = gui.add_dropdown("speed", SPEEDS, initial_value="1")
        self.start_button = gui.add_button("back to start")

        @self.slider.on_update
        def _(_event):
            if abs(float(self.slider.value) - self.t) > 0.5 * self.dt:
                self.show(float(self.slider.value), from_slider=True)

        @self.play_button.on_click
        def _(_event):
            self.set_playing(not self.playing)

        @self.speed_menu.on_update
        def _(_event):
            self.speed = float(self.speed_menu.value)

        @self.start_button.on_click
        def _(_event):
            self.show(0.0)

        with gui.add_folder("show"):
            self.robot_box = gui.add_checkbox("robot", True)
            self.see_through = gui.add_checkbox("see-through robot", bool(see_through))
            boxes = {key: gui.add_checkbox(label, True) for key, label in (
                ("measured", "measured forces"), ("predicted", "predicted forces"), ("com", "CoM and reference"),
                ("zmp", "ZMP / CoP"), ("plan", "footsteps and swing paths"), ("pushes", "pushes"))}
            self.force_scale = gui.add_slider("force scale [mm/N]", min=0.1, max=5.0, step=0.1, initial_value=1.0)

        @self.robot_box.on_update
        def _(_event):
            with self.lock:
                for v in self.views:
                    v.robot.visible = self.robot_box.value
                self.show(self.t)

        @self.see_through.on_update
        def _(_event):
            self._apply_see_through()

        self._apply_see_through()

        for key, box in boxes.items():
            def toggle(_event, key=key, box=box):
                with self.lock:
                    for v in self.views:
                        v.enabled[key] = bool(box.value)
                        if key == "plan":
                            v.set_plan_visible(bool(box.value))
                    self.show(self.t)

            box.on_update(toggle)

        @self.force_scale.on_update
        def _(_event):
            with self.lock:
                for v in self.views:
                    v.force_scale = 1e-3 * float(self.force_scale.value)
                self.show(self.t)

        gui.add_markdown(LEGEND)
        with gui.add_folder("runs"):
            for k, run in enumerate(self.runs):
                gui.add_markdown(run_summary(k, run))

    def _apply_see_through(self) -> None:
        with self.lock:
            for v in self.views:
                if not v.ghost:
                    v.robot.set_opacity(0.35 if self.see_through.value else None)

    def _status_text(self, indices) -> str:
        steps = " · ".join(f"step {i + 1}/{len(v.run.t)}" for i, v in zip(indices, self.views)) if indices else ""
        fell = [f"{v.run.name}: fell at {float(v.run.fell_at):.2f} s" for v in self.views if v.run.fell_at is not None]
        return (f"**t = {self.t:.3f} s** / {self.t_end:.3f} s · {steps}  \n"
                f"robot meshes loaded: {self.mesh_count} · scene objects: {self.scene_count}"
                + (f"  \n{'; '.join(fell)}" if fell else ""))

    # ------------------------------------------------------------------ timeline
    def show(self, t: float, from_slider: bool = False) -> None:
        """Put every run at time ``t`` (clamped to the timeline) and report it in the page."""
        with self.lock:
            self.t = min(max(float(t), 0.0), self.t_end)
            with self.server.atomic():
                indices = [v.show(self.t) for v in self.views]
                self.status.content = self._status_text(indices)
            if not from_slider:
                self.slider.value = round(self.t, 6)
            self.indices = indices

    def set_playing(self, playing: bool) -> None:
        with self.lock:
            if playing and self.t >= self.t_end:
                self.show(0.0)
            self.playing = bool(playing)
            self.play_button.label = "pause" if self.playing else "play"

    def _play_loop(self) -> None:
        last = time.perf_counter()
        while not self._stop.is_set():
            time.sleep(1.0 / FPS)
            now = time.perf_counter()
            if self.playing:
                t = self.t + (now - last) * self.speed
                self.show(t)
                if t >= self.t_end:
                    self.set_playing(False)
            last = now

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)


LEGEND = """**Legend** · arrows: contact force ON the robot, measured (solid) and predicted (lines),
coloured by friction-cone use |f_t| / (μ f_n): green 0, yellow 0.5, red 1, magenta outside ·
red ball: CoM, green: its reference · black: measured ZMP, violet: reference ZMP ·
blue / red rectangles: planned left / right footsteps, thin lines: planned swing paths,
orange: the swing references logged · magenta arrow: a push while it acts · red disc: the fall."""


def run_summary(k: int, run: Run) -> str:
    m, meta = run.metrics, run.meta
    fell = f"fell at {float(run.fell_at):.2f} s" if run.fell_at is not None else "did not fall"
    where = "" if k == 0 else " (beside the first, shifted along −y)"
    return (f"**{k + 1}. {run.name}**{where}: {meta.get('behaviour', '?')} on {run.robot}, "
            f"{float(run.t[-1]):.2f} s logged, {fell}"
            + (f", friction use ≤ {m['max_friction_use']:.2f}" if isinstance(m.get("max_friction_use"), (int, float)) else ""))


def side_offset(runs: list[Run]) -> float:
    """Distance along y between runs shown side by side: their lateral spans plus 1 m."""
    spans = []
    for r in runs:
        ys = list(r.q[:, 1])
        for s in r.meta["scene"]:
            if s["kind"] != "ground":
                ys.append(float(s["position"][1]))
        spans.append(max(ys) - min(ys))
    return float(max(spans) + 1.5)
