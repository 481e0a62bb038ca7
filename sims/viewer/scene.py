"""The robot and the static scene of a run, as viser scene nodes.

The robot comes from the same URDF that :func:`wbc.load_robot` gave the controller and the
plant (rebuilt from the description text the log kept; a log without it: from the name),
built with ``pin.buildModelsFromUrdf`` and a free-flyer root, so the logged ``q`` fits as is,
drawn by Pinocchio's :class:`~pinocchio.visualize.ViserVisualizer`. Frames the behaviour
added to its model (``meta["frames"]``) are added again, so contact and push frames resolve.
Static shapes are the plant's, as recorded in ``meta["scene"]`` (:mod:`sims.viewer.record`).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .run import ViewerError

#: a static box thinner than this [m] is a pane (the window's glass), drawn with PANE_OPACITY
PANE_M = 0.02
PANE_OPACITY = 0.3


def wxyz(quat_xyzw) -> np.ndarray:
    """viser's quaternion order (w, x, y, z) from Pinocchio's / PyBullet's (x, y, z, w)."""
    x, y, z, w = (float(a) for a in quat_xyzw)
    return np.array([w, x, y, z])


def run_robot(meta: dict):
    """The run's :class:`wbc.Robot`: from the description text the log kept
    (``meta["robot_description"]``), else (a log without it) from its name, a built-in one."""
    import wbc
    from wbc.robot import robot_from_description
    from wbc.robots import description_from_text

    record = meta.get("robot_description")
    try:
        if record:
            return robot_from_description(description_from_text(record["toml"], record["source"]))
        return wbc.load_robot(meta["robot"])
    except wbc.WbcError as exc:
        kept = f" (rebuilt from the description {record['source']} the log kept)" if record else ""
        raise ViewerError(f"the run's robot {meta.get('robot')!r}{kept}: {exc}") from None


def robot_models(meta: dict):
    """(model, collision model, visual model) of the run's robot (:func:`run_robot`) with the
    run's added frames (``meta["frames"]``)."""
    robot = run_robot(meta)
    robot_name, frames = robot.name, meta.get("frames", ())
    model, collision, visual = pin.buildModelsFromUrdf(robot.urdf_path, package_dirs=list(robot.package_dirs),
                                                       root_joint=pin.JointModelFreeFlyer())
    for f in frames:
        if model.existFrame(f["name"]):
            continue
        if not model.existJointName(f["parent_joint"]):
            raise ViewerError(f"the run's frame {f['name']!r} hangs on joint {f['parent_joint']!r}, which "
                              f"{robot_name}'s URDF does not have")
        jid = model.getJointId(f["parent_joint"])
        placement = pin.XYZQUATToSE3(np.concatenate([f["translation"], f["quaternion"]]))
        model.addFrame(pin.Frame(f["name"], jid, 0, placement, pin.FrameType.OP_FRAME), False)
    return model, collision, visual


class RobotNodes:
    """The robot's visual meshes under ``prefix``, optionally as a translucent ghost.

    Pinocchio's :class:`~pinocchio.visualize.ViserVisualizer` turns each visual geometry
    object into a viser node; only the visuals are sent (its ``loadViewerModel`` would also
    send the collision meshes and one axes node per frame, which the browser must build even
    hidden: twice the data for nothing shown)."""

    def __init__(self, server, model, collision, visual, prefix: str, ghost: bool = False):
        from pinocchio.visualize import ViserVisualizer

        self.model, self.visual = model, visual
        self.viz = ViserVisualizer(model, collision, visual)
        self.viz.viewer, self.viz.frames = server, {}
        self.root = server.scene.add_frame(f"{prefix}/robot", show_axes=False)
        color = [0.55, 0.7, 1.0, 0.35] if ghost else None
        self.nodes = []
        for obj in visual.geometryObjects:
            self.viz.loadViewerGeometryObject(obj, f"{prefix}/robot", color)
            self.nodes.append(self.viz.frames[f"{prefix}/robot/{obj.name}"])
        self.data, self.visual_data = self.viz.data, self.viz.visual_data
        #: visual meshes loaded (one viser node per visual geometry object of the URDF)
        self.mesh_count = len(self.nodes)

    def display(self, q) -> None:
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        pin.updateGeometryPlacements(self.model, self.data, self.visual, self.visual_data)
        for node, M in zip(self.nodes, self.visual_data.oMg):
            node.position = M.translation
            node.wxyz = wxyz(pin.Quaternion(M.rotation).coeffs())

    def set_opacity(self, opacity: float | None) -> None:
        """Opacity of the meshes (None: as loaded); nodes without the property are left alone."""
        for node in self.nodes:
            try:
                node.opacity = opacity
            except AttributeError:  # a GLB scene node (a .dae mesh) has no opacity
                pass

    @property
    def visible(self) -> bool:
        return self.root.visible

    @visible.setter
    def visible(self, value: bool) -> None:
        self.root.visible = bool(value)

    def frame(self, name: str) -> pin.SE3 | None:
        """World placement of a frame after the last :meth:`display` (None: unknown frame)."""
        if not self.model.existFrame(name):
            return None
        return self.data.oMf[self.model.getFrameId(name)]


def add_static_scene(server, prefix: str, shapes, ghost: bool = False) -> int:
    """Draw the recorded static shapes under ``prefix``; returns how many were drawn."""
    n = 0
    for i, s in enumerate(shapes):
        name = f"{prefix}/scene/{i}_{s['kind']}"
        pos, q = np.asarray(s["position"], float), wxyz(s["quaternion"])
        rgba = s.get("rgba", (0.7, 0.7, 0.7, 1.0))
        color = tuple(int(255 * c) for c in rgba[:3])
        opacity = 0.35 if ghost else (float(rgba[3]) if rgba[3] < 1.0 else None)
        kind = s["kind"]
        if kind == "ground":
            server.scene.add_grid(name, width=20.0, height=20.0, cell_size=0.25, section_size=1.0,
                                  position=pos, wxyz=q, plane_color=(215, 225, 215), plane_opacity=0.5,
                                  visible=not ghost)
        elif kind == "box":
            if min(s["size"]) < PANE_M and opacity is None:  # a pane: the robot behind it shows
                opacity = PANE_OPACITY
            server.scene.add_box(name, color=color, dimensions=tuple(s["size"]), position=pos, wxyz=q, opacity=opacity)
        elif kind in ("cylinder", "capsule"):
            server.scene.add_cylinder(name, radius=s["radius"], height=s["length"], color=color, position=pos, wxyz=q,
                                      opacity=opacity)
        elif kind == "sphere":
            server.scene.add_icosphere(name, radius=s["radius"], color=color, position=pos, wxyz=q, opacity=opacity)
        else:
            continue
        n += 1
    return n


class Attachments:
    """Shapes the plant added to robot links (a held sponge), moved with their link."""

    def __init__(self, server, prefix: str, specs):
        self.items = []
        for i, e in enumerate(specs):
            color = tuple(int(255 * c) for c in e["rgba"][:3])
            name = f"{prefix}/attachments/{i}"
            if "sphere" in e:
                h = server.scene.add_icosphere(name, radius=float(e["sphere"]), color=color)
            elif "box" in e:
                h = server.scene.add_box(name, color=color, dimensions=tuple(2.0 * np.asarray(e["box"], float)))
            else:
                continue
            R = pin.rpy.rpyToMatrix(*np.asarray(e.get("rpy", (0.0, 0.0, 0.0)), float))
            self.items.append((e["link"], pin.SE3(R, np.asarray(e.get("xyz", (0.0, 0.0, 0.0)), float)), h))

    def update(self, robot: RobotNodes) -> None:
        for link, offset, h in self.items:
            M = robot.frame(link)
            if M is None:
                continue
            M = M * offset
            h.position = M.translation
            h.wxyz = wxyz(pin.Quaternion(M.rotation).coeffs())
