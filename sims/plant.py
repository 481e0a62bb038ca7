"""PyBullet physics plant for a :class:`wbc.Robot`.

It simulates the same URDF that :func:`wbc.load_robot` gave to Pinocchio and speaks
Pinocchio's conventions on its interface: ``q = [x y z qx qy qz qw, joints]`` (the URDF base
link origin), ``v`` with the base twist in the BASE frame, ``tau_k`` in
``robot.actuated_joint_names`` order, world-frame forces and placements, wrenches
``[force; moment]``. PyBullet's own conventions (the base's inertial frame, world-frame base
velocities at the COM, link COM frames, multiplied friction coefficients) are converted at the
boundary. Links are named as in the URDF; contacts are summed over the rigid body a link
belongs to. Details: docs/plants.md.
"""

from __future__ import annotations

import contextlib
import difflib
import math
import operator
import os
import sys
import tempfile
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
import pybullet as pb
from pybullet_utils.bullet_client import BulletClient

from wbc.exceptions import DimensionError, NonFiniteError, UnknownFrameError, WbcError, check_vector

__all__ = ["Push", "PyBulletPlant", "grasp_wrench", "patch_urdf"]

GRAVITY = 9.81

#: position and velocity of one of PyBullet's ``getJointStates`` tuples
_FIRST, _SECOND = operator.itemgetter(0), operator.itemgetter(1)


# ------------------------------------------------------------------ URDF patching
def _resolve_mesh(filename: str, urdf_dir: Path, package_dirs) -> str | None:
    """Absolute path of a URDF mesh reference, or None if the file cannot be found."""
    if filename.startswith("package://"):
        rest = filename[len("package://"):]
        candidates = []
        for d in package_dirs:
            candidates.append(Path(d) / rest)
            # ROS style: package_dir is the package folder itself
            parts = rest.split("/", 1)
            if len(parts) == 2:
                candidates.append(Path(d) / parts[1])
    elif filename.startswith("file://"):
        candidates = [Path(filename[len("file://"):])]
    else:
        p = Path(filename)
        candidates = [p if p.is_absolute() else urdf_dir / p]
    for c in candidates:
        if c.is_file():
            return str(c.resolve())
    return None


def patch_urdf(urdf_path: str, package_dirs=(), out_path: str | None = None,
               extra_collisions=(), com_shifts=None, inertia_fixes=None) -> tuple[str, list[str]]:
    """Write a copy of ``urdf_path`` that PyBullet parses exactly like Pinocchio does.

    * ``package://`` (and relative) mesh paths become absolute, using ``package_dirs``;
    * ``visual``/``collision`` elements whose geometry still has unevaluated xacro
      (``${...}``) or whose mesh file cannot be found are removed (PyBullet would fail or
      silently drop the link);
    * links without ``<inertial>`` get an explicit zero-mass one: PyBullet would otherwise give
      them m = 1 kg and I = 1 (G1 has four such links), whereas Pinocchio gives them nothing;
    * comments (Talos keeps a xacro collision mesh in one) are dropped;
    * ``extra_collisions`` (see :class:`PyBulletPlant`) are appended to their links as
      ``<collision>`` elements (a tool held in a hand: collision only, no mass);
    * ``com_shifts`` ({URDF link: (x, y, z)}, metres in the link frame) move those links'
      ``<inertial>`` origins (see :meth:`PyBulletPlant.shift_com`);
    * ``inertia_fixes`` ({URDF link: {"izz": ...}}, the robot description's ``[inertia]``, also
      applied to the controller's model) replace entries of those links' ``<inertia>``; a
      tensor left that no rigid body has (principal moments a + b < c) is refused, naming the
      link: PyBullet would zero it silently.

    Returns ``(path, notes)``: the patched file and a list of what was changed.
    """
    urdf_path = Path(urdf_path)
    tree = ET.parse(urdf_path)
    root = tree.getroot()
    notes: list[str] = []
    children = {j.find("child").get("link") for j in root.findall("joint") if j.find("child") is not None}
    root_name = next((link.get("name") for link in root.findall("link") if link.get("name") not in children), None)
    for link in root.findall("link"):
        _fix_geometries(link, urdf_path, package_dirs, notes)
        if link.find("inertial") is None:
            _add_inertial(link, link.get("name") == root_name, notes)
    links = {link.get("name"): link for link in root.findall("link")}
    for spec in extra_collisions:
        _add_extra_collision(links, spec, urdf_path, notes)
    for lname, offset in (com_shifts or {}).items():
        _shift_com(links, lname, offset, urdf_path, notes)
    for lname, entries in (inertia_fixes or {}).items():
        links[lname].find("inertial/inertia").attrib.update({k: repr(float(v)) for k, v in entries.items()})
        notes.append(f"{lname}: inertia {entries} (the robot description's correction)")
    for lname, link in links.items():
        _check_inertia(link, urdf_path)
    if out_path is None:
        fd, out_path = tempfile.mkstemp(suffix=".urdf", prefix=urdf_path.stem + "_pybullet_")
        os.close(fd)
    tree.write(out_path, xml_declaration=True, encoding="utf-8")
    return out_path, notes


def _check_inertia(link, urdf_path: Path) -> None:
    """Refuse a tensor that violates the triangle inequality (PyBullet sets it to zero)."""
    tensor = link.find("inertial/inertia")
    if tensor is None:
        return
    e = {k: float(tensor.get(k, 0.0)) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
    w = np.linalg.eigvalsh(np.array([[e["ixx"], e["ixy"], e["ixz"]], [e["ixy"], e["iyy"], e["iyz"]],
                                     [e["ixz"], e["iyz"], e["izz"]]]))
    if w[0] < 0 or w[0] + w[1] < w[2] * (1.0 - 1e-9):
        raise WbcError(f"{urdf_path}: link {link.get('name')!r} has an inertia tensor no rigid body has (principal "
                       f"moments {w[0]:.3g}, {w[1]:.3g}, {w[2]:.3g} kg m²: the two smaller sum to less than the "
                       "largest); PyBullet would zero it: correct it in the robot description's [inertia] table")


def _fix_geometries(link, urdf_path: Path, package_dirs, notes: list) -> None:
    """Make the link's mesh paths absolute; remove its visual/collision elements with unevaluated
    xacro or a mesh that cannot be found."""
    lname = link.get("name")
    for tag in ("visual", "collision"):
        for elem in list(link.findall(tag)):
            bad = None
            for sub in elem.iter():
                for key, val in sub.attrib.items():
                    if "${" in val or "$(" in val:
                        bad = f"unevaluated xacro {key}={val!r}"
                if sub.tag == "mesh":
                    resolved = _resolve_mesh(sub.get("filename", ""), urdf_path.parent, package_dirs)
                    if resolved is None:
                        bad = f"mesh not found: {sub.get('filename')}"
                    else:
                        sub.set("filename", resolved)
            if bad:
                link.remove(elem)
                notes.append(f"{lname}: removed {tag} ({bad})")


def _add_inertial(link, is_root: bool, notes: list) -> None:
    """Give a link without ``<inertial>`` an explicit zero-mass one (1 mg for the root link)."""
    lname = link.get("name")
    # PyBullet loads a base (the root link) of mass 0 as fixed to the world: the root
    # gets 1 mg instead (Romeo's base_link has no <inertial>; within the mass check below)
    m, i = ("1e-6", "1e-12") if is_root else ("0", "0")
    inertial = ET.SubElement(link, "inertial")
    ET.SubElement(inertial, "origin", xyz="0 0 0", rpy="0 0 0")
    ET.SubElement(inertial, "mass", value=m)
    ET.SubElement(inertial, "inertia", ixx=i, ixy="0", ixz="0", iyy=i, iyz="0", izz=i)
    notes.append(f"{lname}: added {'a 1 mg' if m != '0' else 'zero-mass'} inertial (PyBullet default is 1 kg)")


def _add_extra_collision(links: dict, spec: dict, urdf_path: Path, notes: list) -> None:
    """Append one extra collision (sphere or box, and a visual when it has ``rgba``) to its link."""
    lname = spec["link"]
    if lname not in links:
        raise WbcError(f"extra collision: no URDF link {lname!r} in {urdf_path}")
    col = ET.SubElement(links[lname], "collision", name=str(spec.get("name", f"{lname}_extra")))
    ET.SubElement(col, "origin", xyz=" ".join(f"{float(x):.9g}" for x in spec.get("xyz", (0.0, 0.0, 0.0))),
                  rpy=" ".join(f"{float(x):.9g}" for x in spec.get("rpy", (0.0, 0.0, 0.0))))
    elems = [col]
    if spec.get("rgba") is not None:  # also shown in renders
        vis = ET.SubElement(links[lname], "visual")
        ET.SubElement(vis, "origin", xyz=col.find("origin").get("xyz"), rpy=col.find("origin").get("rpy"))
        elems.append(vis)
    for elem in elems:
        geom = ET.SubElement(elem, "geometry")
        if "sphere" in spec:
            ET.SubElement(geom, "sphere", radius=f"{float(spec['sphere']):.9g}")
        elif "box" in spec:
            ET.SubElement(geom, "box", size=" ".join(f"{2.0 * float(x):.9g}" for x in spec["box"]))
        else:
            raise WbcError(f"extra collision on {lname!r}: give 'sphere' (radius) or 'box' (half extents), got {spec}")
    if len(elems) > 1:
        mat = ET.SubElement(elems[1], "material", name=f"{lname}_extra_material")
        ET.SubElement(mat, "color", rgba=" ".join(f"{float(x):.4g}" for x in spec["rgba"]))
    notes.append(f"{lname}: added collision {dict(spec)}")


def _shift_com(links: dict, lname: str, offset, urdf_path: Path, notes: list) -> None:
    """Move the link's ``<inertial>`` origin by ``offset`` (m, link frame)."""
    if lname not in links:
        raise WbcError(f"CoM shift: no URDF link {lname!r} in {urdf_path}")
    origin = links[lname].find("inertial/origin")
    if origin is None:
        origin = ET.SubElement(links[lname].find("inertial"), "origin", xyz="0 0 0", rpy="0 0 0")
    xyz = np.array([float(x) for x in origin.get("xyz", "0 0 0").split()]) + np.asarray(offset, float)
    origin.set("xyz", " ".join(f"{x:.17g}" for x in xyz))
    notes.append(f"{lname}: CoM moved by {np.asarray(offset, float).tolist()} m")


# ------------------------------------------------------------------ helpers
@contextlib.contextmanager
def _quiet_stdout():
    """Silence C-level writes to stdout (file descriptor 1) for the duration."""
    try:
        sys.stdout.flush()
        saved = os.dup(1)
    except (OSError, ValueError):  # no real stdout (e.g. captured): nothing to silence
        yield
        return
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


def _se3(pos, quat_xyzw) -> pin.SE3:
    return pin.XYZQUATToSE3(np.concatenate([np.asarray(pos, float), np.asarray(quat_xyzw, float)]))


def _pose(M: pin.SE3) -> tuple[list[float], list[float]]:
    xq = pin.SE3ToXYZQUAT(M)
    return xq[:3].tolist(), xq[3:].tolist()


@dataclass
class Push:
    """An external force (N, world frame) applied at a point of a link during [start, start+duration)."""

    link: str
    link_index: int
    offset: pin.SE3  # point in the URDF link frame
    force: np.ndarray
    start: float
    duration: float

    def active(self, t: float, eps: float) -> bool:
        return self.start - eps <= t < self.start + self.duration - eps


@dataclass
class _LinkRef:
    name: str
    index: int  # PyBullet link index, -1 = base
    offset: pin.SE3  # the named frame in the URDF link frame (identity for URDF links)


class _CachedClient:
    """A ``BulletClient`` whose method lookups are made once: its ``__getattr__`` builds a new
    ``functools.partial`` (bound to the client id) at every call, ~2–3 µs each, several times a
    step. The bound callables never change for a connection, so the first lookup is kept."""

    def __init__(self, client):
        self.__dict__["_bullet"] = client

    def __getattr__(self, name):
        attr = getattr(self._bullet, name)
        if callable(attr):
            self.__dict__[name] = attr
        return attr


def _append_contact_rows(rows: list, points, body: int) -> None:
    """Append to ``rows`` one flat tuple per point of ``points`` between ``body`` and another
    body: (link, sign, point on the environment, normal force, contact normal, the two lateral
    frictions and their directions)."""
    for pt in points:
        if pt[1] == body and pt[2] != body:
            li, sign, p_env = pt[3], 1.0, pt[6]
        elif pt[2] == body and pt[1] != body:  # not expected with bodyA=robot
            li, sign, p_env = pt[4], -1.0, pt[5]
        else:
            continue
        rows.append((li, sign, *p_env, pt[9], *pt[7], pt[10], *pt[11], pt[12], *pt[13]))


def _contact_row_arrays(rows: list):
    """The rows of :func:`_append_contact_rows` (at least one) as :func:`parse_contact_points`'s arrays."""
    a = np.array(rows, dtype=float)
    sign = a[:, 1:2]
    fn = a[:, 5]
    fr = sign * (a[:, 9:10] * a[:, 10:13] + a[:, 13:14] * a[:, 14:17])  # two lateral frictions
    total = sign * (a[:, 6:9] * fn[:, None]) + fr  # contactNormalOnB × normalForce + friction
    return a[:, 0].astype(int), a[:, 2:5], sign[:, 0] * fn, fr, total


def parse_contact_points(points, body: int):
    """PyBullet ``getContactPoints(bodyA=body)`` tuples → (robot link index (n,), point on the
    environment (n, 3), normal force (n,), friction force ON the robot (n, 3), total force ON
    the robot (n, 3)), world frame."""
    rows: list = []
    _append_contact_rows(rows, points, body)
    if not rows:
        z = np.zeros((0, 3))
        return np.zeros(0, dtype=int), z, np.zeros(0), z, z
    return _contact_row_arrays(rows)


def parse_contact_points_many(steps, body: int) -> list:
    """:func:`parse_contact_points` of each of ``steps`` (one ``getContactPoints`` answer a step),
    its arithmetic done once over every step's points: row by row the same operations, so
    the same numbers (a logger's after-the-run pass; one array conversion instead of one a step)."""
    rows: list = []
    counts = []
    for points in steps:
        n0 = len(rows)
        _append_contact_rows(rows, points, body)
        counts.append(len(rows) - n0)
    empty = parse_contact_points((), body)
    if not rows:
        return [empty for _ in counts]
    parsed = _contact_row_arrays(rows)
    out, i = [], 0
    for n in counts:
        out.append(tuple(x[i:i + n] for x in parsed) if n else empty)
        i += n
    return out


def wrench_at(P: np.ndarray, F: np.ndarray, keep: np.ndarray, origin: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Σ of the point forces ``F[keep]`` (world) applied at ``P[keep]`` as a wrench ``[f; m]``
    about ``origin``, in the axes of the rotation ``R`` (world ← frame)."""
    if not keep.any():
        return np.zeros(6)
    P = P[keep] - origin
    F = F[keep]
    f = F.sum(axis=0)
    # Σ r × F, written out: np.cross costs ~40 µs a call on small arrays
    m = np.array([
        np.dot(P[:, 1], F[:, 2]) - np.dot(P[:, 2], F[:, 1]),
        np.dot(P[:, 2], F[:, 0]) - np.dot(P[:, 0], F[:, 2]),
        np.dot(P[:, 0], F[:, 1]) - np.dot(P[:, 1], F[:, 0]),
    ])
    return np.concatenate([R.T @ f, R.T @ m])


def grasp_wrench(kind: str, raw, R_constraint: np.ndarray) -> np.ndarray:
    """What a grasp constraint applied ON the robot link, world frame, from PyBullet's raw
    ``getConstraintState``: ``[f; m]`` for a ``"fixed"`` grasp (its rows are the world force
    followed by the moment in the constraint frame's axes, rotated here by ``R_constraint``,
    world ← constraint frame), ``f`` for a ``"point"`` grasp (its rows are the force with the
    opposite sign)."""
    raw = np.asarray(raw, dtype=float)
    if kind == "point":
        return -raw[:3]
    return np.concatenate([raw[:3], R_constraint @ raw[3:6]])


class PlantBase:
    """What both plants share: the pushes (a plant gives ``_link(name) -> _LinkRef``, ``time``
    and a ``_pushes`` list, and applies the active ones at each step), the contact queries over
    its per-step ``_robot_contacts`` and rigid-body clusters (``_cluster_root``, ``_clusters``,
    ``num_links``), the grasps' records (``_constraints``) and the context manager (``close``)."""

    def add_push(self, link: str, force_world, duration: float, start: float | None = None) -> Push:
        """Apply ``force_world`` (N, world frame) at the origin of ``link`` (URDF link or a
        Pinocchio frame) during the steps whose start time t satisfies start ≤ t < start +
        duration; ``start`` defaults to now. The impulse is force·duration (duration rounded
        to whole steps). Several pushes may overlap."""
        ref = self._link(link)
        f = check_vector("force_world", force_world, 3)
        if not duration > 0:
            raise WbcError(f"push duration must be positive, got {duration}")
        push = Push(ref.name, ref.index, ref.offset, f.copy(), float(self.time if start is None else start), float(duration))
        self._pushes.append(push)
        return push

    def clear_pushes(self) -> None:
        self._pushes.clear()

    def _cluster_mask(self, index: int) -> np.ndarray:
        """Boolean lookup over link indices + 1 (the base is -1): the rigid body of ``index``."""
        root = self._cluster_root[index]
        mask = self._cluster_masks.get(root)
        if mask is None:
            mask = np.zeros(self.num_links + 1, dtype=bool)
            mask[np.asarray(self._clusters[root], dtype=int) + 1] = True
            self._cluster_masks[root] = mask
        return mask

    def contact_points(self, link) -> list[tuple[np.ndarray, float, np.ndarray]]:
        """Contacts of the environment on the rigid body of ``link`` after the last step:
        a list of ``(position_world, normal_force, friction_force_world)``; the normal force
        is ≥ 0 (N, along the contact normal, pushing the robot away from the surface) and the
        friction force is the world 3-vector applied ON the robot."""
        return [(p, float(fn), fr) for _, p, fn, fr, _ in self._robot_contacts(link)]

    def links_in_contact(self, link) -> bool:
        """True if the rigid body of ``link`` touches the environment (after the last step)."""
        return len(self._robot_contacts(link)) > 0

    def link_mask(self, link) -> np.ndarray:
        """Boolean lookup over the plant's link index + 1 (the base is 0): True on the links of the
        rigid body of ``link`` (the links welded to it), the ones :meth:`contact_wrench` sums."""
        return self._cluster_mask(self._link(link).index)

    def _grasp_info(self, constraint_id: int) -> dict:
        if constraint_id not in self._constraints:
            raise WbcError(f"no grasp with id {constraint_id}; active: {sorted(self._constraints)}")
        return self._constraints[constraint_id]

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class PyBulletPlant(PlantBase):
    """The physics plant: PyBullet simulating ``robot.urdf_path``, spoken to in Pinocchio's
    conventions (see the module docstring).

    Parameters
    ----------
    robot : wbc.Robot
    dt : time step of ``stepSimulation`` (s).
    gui : open a live PyBullet window instead of the headless DIRECT mode.
    seed : seeds ``self.rng`` (the physics itself is deterministic).
    ground_friction : Coulomb coefficient of the ground plane (z = 0, normal +z).
    fixed_base : weld the base link to the world (at the pose of the last :meth:`reset`); a
        robot loaded without free-flyer is always welded, with its URDF root at the origin.
    ground : add the ground plane (``self.ground`` is its body id, or None).
    extra_collisions : collision shapes added to robot links at load time, a tool the robot
        holds (collision only: no mass, so the simulated dynamics stay Pinocchio's); each a
        dict ``{"link": URDF link, "sphere": radius}`` or ``{"link", "box": half extents}``,
        with optional ``"xyz"``/``"rpy"`` (in the link frame), ``"name"`` and ``"rgba"`` (then
        also a visual of the same shape). Default: the
        robot's ``extra_collisions`` attribute if it has one (a behaviour sets it, as it adds
        its frames, before the runner builds the plant), else none.
    """

    def __init__(self, robot, *, dt: float = 1e-3, gui: bool = False, seed: int = 0,
                 ground_friction: float = 1.0, fixed_base: bool = False, ground: bool = True,
                 extra_collisions=None):
        if robot.urdf_path is None:
            raise WbcError(f"robot {robot.name!r} has no urdf_path: the plant needs the URDF")
        if not dt > 0:
            raise WbcError(f"dt must be positive, got {dt}")
        self.robot = robot
        self.model = robot.model
        self.dt = float(dt)
        self.time = 0.0
        self.n_steps = 0
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        # a Pinocchio model without free-flyer is welded at the world origin (its universe)
        self.fixed_base = bool(fixed_base) or not robot.floating_base
        self.gui = bool(gui)
        self._pushes: list[Push] = []
        self._contact_cache, self._contact_cache_step = (), -1
        self._raw_points, self._raw_step = (), -1  # getContactPoints of step _raw_step
        self._link_cache: dict = {}  # name -> _LinkRef
        self._cluster_masks: dict = {}
        self._constraints: dict[int, dict] = {}
        self.static_bodies: list[int] = []

        with _quiet_stdout():  # PyBullet prints "argv[0]=" on every connect
            self.client = _CachedClient(BulletClient(connection_mode=pb.GUI if gui else pb.DIRECT))
        c = self.client
        c.resetSimulation()
        c.setGravity(0.0, 0.0, -GRAVITY)
        c.setTimeStep(self.dt)
        c.setPhysicsEngineParameter(deterministicOverlappingPairs=1)
        if gui:
            c.configureDebugVisualizer(pb.COV_ENABLE_GUI, 0)

        # ground: infinite plane for collision, thin box for rendering
        self.ground = None
        if ground:
            col = c.createCollisionShape(pb.GEOM_PLANE)
            vis = c.createVisualShape(pb.GEOM_BOX, halfExtents=[25.0, 25.0, 0.005],
                                      visualFramePosition=[0.0, 0.0, -0.005], rgbaColor=[0.55, 0.6, 0.55, 1.0])
            self.ground = c.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=col, baseVisualShapeIndex=vis)
            c.changeDynamics(self.ground, -1, lateralFriction=float(ground_friction), restitution=0.0)
            self._texture_ground(c)

        # robot
        if extra_collisions is None:
            extra_collisions = getattr(robot, "extra_collisions", ())
        self.extra_collisions = [dict(e) for e in extra_collisions]
        self.com_shifts: dict[str, np.ndarray] = {}  # URDF link -> CoM offset in its frame (shift_com)
        self.mass_scale = 1.0  # scale_masses
        self._load_robot()

    def _load_robot(self) -> None:
        """Load the (patched) URDF, index it, check it against the Pinocchio model and set the
        plant's dynamics options; ``self.com_shifts`` move link CoMs in the loaded copy."""
        c, robot = self.client, self.robot
        patched, self.urdf_notes = patch_urdf(robot.urdf_path, robot.package_dirs, extra_collisions=self.extra_collisions,
                                              inertia_fixes=getattr(robot, "inertia_fixes", None),
                                              com_shifts=self.com_shifts)
        try:
            flags = pb.URDF_USE_INERTIA_FROM_FILE
            self.body = c.loadURDF(patched, basePosition=[0, 0, 0], useFixedBase=self.fixed_base, flags=flags)
        finally:
            os.remove(patched)
        if self.body < 0:
            raise WbcError(f"PyBullet could not load {robot.urdf_path}")
        self._index_links()
        self._check_against_model()

        for i in [-1] + list(range(self.num_links)):
            c.changeDynamics(self.body, i, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0,
                             lateralFriction=1.0, spinningFriction=0.0, rollingFriction=0.0, restitution=0.0)
        c.changeDynamics(self.body, -1, activationState=pb.ACTIVATION_STATE_DISABLE_SLEEPING)
        moving = [j for j in range(self.num_links) if self._joint_type[j] != pb.JOINT_FIXED]
        c.setJointMotorControlArray(self.body, moving, pb.VELOCITY_CONTROL, forces=[0.0] * len(moving))

        info = c.getDynamicsInfo(self.body, -1)
        self._bMi = _se3(info[3], info[4])  # base inertial frame in the URDF base frame
        self._iMb = self._bMi.inverse()
        if not robot.floating_base:  # URDF root frame = Pinocchio's universe = world origin
            c.resetBasePositionAndOrientation(self.body, *_pose(self._bMi))
        self.reset(robot.q_reference("half_sitting") if "half_sitting" in robot.reference_postures else pin.neutral(self.model))

    def _texture_ground(self, c) -> None:
        """A checkerboard on the ground's visual box, so motion shows in renders."""
        cells, px = 100, 4  # cell size on screen is about 1 m with TinyRenderer's box UVs
        ij = np.add.outer(np.arange(cells * px) // px, np.arange(cells * px) // px) % 2
        img = np.where(ij[..., None] == 0, [150, 160, 150], [120, 130, 120]).astype(np.uint8)
        fd, path = tempfile.mkstemp(suffix=".png", prefix="wbc_ground_")
        os.close(fd)
        try:
            import imageio.v2 as imageio

            imageio.imwrite(path, img)
            tex = c.loadTexture(path)
            if tex >= 0:
                c.changeVisualShape(self.ground, -1, textureUniqueId=tex, rgbaColor=[1, 1, 1, 1])
        except Exception as exc:  # rendering nicety only
            warnings.warn(f"ground texture not applied: {exc}")
        finally:
            os.remove(path)

    # ----------------------------------------------------------------- indexing
    def _index_links(self) -> None:
        c, body = self.client, self.body
        self.num_links = c.getNumJoints(body)
        self.base_link_name = c.getBodyInfo(body)[0].decode()
        self.link_index: dict[str, int] = {self.base_link_name: -1}
        self.joint_index: dict[str, int] = {}
        self._joint_type: list[int] = []
        self._parent: list[int] = []
        for j in range(self.num_links):
            info = c.getJointInfo(body, j)
            self.joint_index[info[1].decode()] = j
            self.link_index[info[12].decode()] = j
            self._joint_type.append(info[2])
            self._parent.append(info[16])
        # rigid clusters: links welded together by fixed joints
        root = {-1: -1}
        for j in range(self.num_links):  # PyBullet orders links parent-before-child
            root[j] = root[self._parent[j]] if self._joint_type[j] == pb.JOINT_FIXED else j
        self._cluster_root = root
        self._clusters: dict[int, tuple[int, ...]] = {}
        for j, r in root.items():
            self._clusters.setdefault(r, ())
            self._clusters[r] += (j,)

    def _check_against_model(self) -> None:
        model = self.model
        links_xml = ET.parse(self.robot.urdf_path).getroot().findall("link")
        urdf_links = {l.get("name") for l in links_xml}
        missing = urdf_links - set(self.link_index)
        if missing:
            raise WbcError(f"PyBullet did not load links {sorted(missing)} of {self.robot.urdf_path}")
        # every Pinocchio 1-dof joint ↔ a PyBullet joint, by name
        self._pin_joints: list[tuple[int, int, int, int]] = []  # (idx_q, nq, idx_v, bullet j)
        first = 2 if self.robot.floating_base else 1
        for jid in range(first, model.njoints):
            jm = model.joints[jid]
            name = model.names[jid]
            if jm.nv != 1:
                raise WbcError(f"joint {name!r} has {jm.nv} dofs: the plant maps 1-dof joints only")
            if name not in self.joint_index:
                close = difflib.get_close_matches(name, list(self.joint_index), n=5, cutoff=0.5)
                raise UnknownFrameError(name, "PyBullet " + self.robot.name, close)
            self._pin_joints.append((jm.idx_q, jm.nq, jm.idx_v, self.joint_index[name]))
        self.actuated_indices = [self.joint_index[n] for n in self.robot.actuated_joint_names]
        self._pin_joint_indices = [j for *_, j in self._pin_joints]
        # state(): 1-dof joints (nq = 1) read by fancy index, continuous ones (cos, sin) one by one
        self._one_dof = [k for k, jt in enumerate(self._pin_joints) if jt[1] == 1]
        self._one_dof_q = np.array([self._pin_joints[k][0] for k in self._one_dof], dtype=int)
        self._continuous = [k for k, jt in enumerate(self._pin_joints) if jt[1] != 1]
        self._joint_v = np.array([jt[2] for jt in self._pin_joints], dtype=int)
        # the usual layout: 1-dof joints only, after the base in q and v in the model's order
        # (state() then fills both from PyBullet's tuples without index arrays)
        self._joint_q0, self._joint_v0 = (7, 6) if self.robot.floating_base else (0, 0)
        self._joints_in_order = (not self._continuous
                                 and np.array_equal(self._one_dof_q, np.arange(self._joint_q0, model.nq))
                                 and np.array_equal(self._joint_v, np.arange(self._joint_v0, model.nv)))
        mapped = {b for *_, b in self._pin_joints}
        extra = [self.client.getJointInfo(self.body, j)[1].decode() for j in range(self.num_links)
                 if self._joint_type[j] != pb.JOINT_FIXED and j not in mapped]
        if extra:
            raise WbcError(f"PyBullet joints {extra} are not in the Pinocchio model")
        # masses: catches links PyBullet would weigh differently (no <inertial>: 1 kg)
        m_moving = sum(self.client.getDynamicsInfo(self.body, i)[0] for i in range(self.num_links)
                       if self._cluster_root[i] != -1)
        m_base = sum(self.client.getDynamicsInfo(self.body, i)[0] for i in self._clusters[-1] if i != -1)
        if self.fixed_base:  # PyBullet reports a fixed base as massless: take the URDF's value
            base = next(l for l in links_xml if l.get("name") == self.base_link_name)
            mass = base.find("inertial/mass")
            m_base += float(mass.get("value")) if mass is not None else 0.0
        else:
            m_base += self.client.getDynamicsInfo(self.body, -1)[0]
        # a fixed-base Pinocchio model puts the root's rigid body in the universe (no mass)
        m_bullet = m_moving + m_base if self.robot.floating_base else m_moving
        m_pin = pin.computeTotalMass(model)
        if abs(m_bullet - m_pin) > 1e-6 * max(1.0, m_pin):
            raise WbcError(f"PyBullet mass {m_bullet:.6f} kg differs from Pinocchio's {m_pin:.6f} kg")
        self.mass = m_pin

    # ----------------------------------------------------------------- model perturbations
    def link_inertias(self) -> dict[str, tuple[float, np.ndarray, np.ndarray]]:
        """Each URDF link's simulated ``(mass kg, principal inertia diagonal kg·m², CoM in the
        link frame m)``, read back from PyBullet (a fixed base reports zero mass)."""
        out = {}
        for name, li in self.link_index.items():
            info = self.client.getDynamicsInfo(self.body, li)
            com = (self._bMi.translation.copy() if li == -1
                   else np.asarray(self.client.getLinkState(self.body, li)[2], float))  # local inertial position
            out[name] = (float(info[0]), np.asarray(info[2], float), com)
        return out

    def scale_masses(self, scale: float) -> None:
        """Multiply every link's mass and rotational inertia by ``scale`` in the simulation
        (CoM positions unchanged; the controller's Pinocchio model keeps its nominal values:
        a model error). Cumulative; ``self.mass_scale`` holds the product."""
        scale = float(scale)
        if not (math.isfinite(scale) and scale > 0):
            raise WbcError(f"mass scale must be a positive number, got {scale}")
        c = self.client
        for li in [-1] + list(range(self.num_links)):
            m, _, inertia = c.getDynamicsInfo(self.body, li)[:3]
            if m > 0:  # massless links (and a fixed base, reported as 0) stay so
                c.changeDynamics(self.body, li, mass=m * scale, localInertiaDiagonal=[x * scale for x in inertia])
        self.mass_scale *= scale
        self.mass *= scale

    def shift_com(self, link: str, offset_xyz) -> None:
        """Move the centre of mass of ``link`` (a URDF link or a Pinocchio frame on one) by
        ``offset_xyz`` (m, in that frame's axes) in the simulation, the controller's model
        unchanged. PyBullet cannot move a link's inertial frame once loaded, so the robot is
        reloaded from a URDF copy with the ``<inertial>`` origin moved, its state, mass scale
        and robot-link friction kept; call it before any :meth:`grasp`."""
        ref = self._link(link)
        d = check_vector("offset_xyz", offset_xyz, 3)
        if self._constraints:
            raise WbcError("shift_com reloads the robot: call it before any grasp")
        urdf = self.base_link_name if ref.index == -1 else next(n for n, i in self.link_index.items() if i == ref.index)
        d = ref.offset.rotation @ d  # into the URDF link's axes
        q, v = self.state()
        friction = [self.client.getDynamicsInfo(self.body, li)[1] for li in [-1] + list(range(self.num_links))]
        self.com_shifts[urdf] = self.com_shifts.get(urdf, np.zeros(3)) + d
        self.client.removeBody(self.body)
        scale, self.mass_scale = self.mass_scale, 1.0
        self._load_robot()
        self._link_cache.clear()
        self._contact_cache_step = self._raw_step = -1
        for li, mu in zip([-1] + list(range(self.num_links)), friction):
            self.client.changeDynamics(self.body, li, lateralFriction=mu)
        if scale != 1.0:
            self.scale_masses(scale)
        self.reset(q, v)

    def _distal_links(self, index: int) -> list[int]:
        """The rigid body of link ``index`` and every link below it in the tree."""
        root = self._cluster_root[index]
        out = [root]
        for j in range(self.num_links):  # parents come before children
            if j != root and self._parent[j] in out:
                out.append(j)
        return out

    def _link(self, name: str) -> _LinkRef:
        """A URDF link name, or a Pinocchio frame (resolved to its URDF link + offset); cached
        per name (the logger resolves each tracked frame at every step)."""
        ref = self._link_cache.get(name) if isinstance(name, str) else None
        if ref is None:
            ref = self._resolve_link(name)
            if isinstance(name, str):
                self._link_cache[name] = ref
        return ref

    def _resolve_link(self, name: str) -> _LinkRef:
        if isinstance(name, str) and name in self.link_index:
            return _LinkRef(name, self.link_index[name], pin.SE3.Identity())
        model = self.model
        if isinstance(name, str) and model.existFrame(name):
            frame = model.frames[model.getFrameId(name)]
            jid = frame.parentJoint
            if jid <= 1 and self.robot.floating_base or jid == 0:
                idx = -1
            else:
                idx = self.joint_index[model.names[jid]]
            return _LinkRef(name, idx, frame.placement)
        names = list(self.link_index) + [f.name for f in model.frames]
        raise UnknownFrameError(str(name), self.robot.name,
                                difflib.get_close_matches(str(name), sorted(set(names)), n=5, cutoff=0.4))

    def link_origin(self, link) -> pin.SE3:
        """World placement of a URDF link frame (or of a Pinocchio frame on it)."""
        ref = link if isinstance(link, _LinkRef) else self._link(link)
        return self._urdf_frame(ref.index) * ref.offset

    def _urdf_frame(self, index: int) -> pin.SE3:
        c = self.client
        if index == -1:
            pos, orn = c.getBasePositionAndOrientation(self.body)
            return _se3(pos, orn) * self._iMb
        st = c.getLinkState(self.body, index, computeForwardKinematics=True)
        return _se3(st[4], st[5])

    def _com_frame(self, index: int) -> pin.SE3:
        c = self.client
        if index == -1:
            return _se3(*c.getBasePositionAndOrientation(self.body))
        st = c.getLinkState(self.body, index, computeForwardKinematics=True)
        return _se3(st[0], st[1])

    # ----------------------------------------------------------------- state
    def reset(self, q, v=None) -> None:
        """Set the base and joints from Pinocchio's ``q`` (nq) and ``v`` (nv, default 0).

        The base pose/velocity are converted to PyBullet's inertial frame (see module doc).
        Pending pushes and the plant time are kept; contact forces read before the next
        :meth:`step` still refer to the previous step.
        """
        self._contact_cache_step = self._raw_step = -1
        model = self.model
        q = check_vector("q", q, model.nq).copy()
        v = np.zeros(model.nv) if v is None else check_vector("v", v, model.nv)
        c = self.client
        if self.robot.floating_base:
            nquat = np.linalg.norm(q[3:7])
            if nquat < 1e-9:
                raise WbcError("q[3:7] must be a unit quaternion (x, y, z, w)")
            q[3:7] /= nquat
            oMb = pin.XYZQUATToSE3(q[:7])
            oMi = oMb * self._bMi
            pos, orn = _pose(oMi)
            c.resetBasePositionAndOrientation(self.body, pos, orn)
            R = oMb.rotation
            w_world = R @ v[3:6]
            v_origin = R @ v[0:3]
            v_com = v_origin + np.cross(w_world, oMi.translation - oMb.translation)
            if self.fixed_base:
                v_com = np.zeros(3)
                w_world = np.zeros(3)
            c.resetBaseVelocity(self.body, v_com.tolist(), w_world.tolist())
        for idx_q, nq, idx_v, j in self._pin_joints:
            angle = q[idx_q] if nq == 1 else np.arctan2(q[idx_q + 1], q[idx_q])
            c.resetJointState(self.body, j, float(angle), float(v[idx_v]))

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """``(q, v)`` in Pinocchio's conventions: the exact inverse of :meth:`reset`."""
        model = self.model
        c = self.client
        # every entry is written below: no zero fill
        q = np.empty(model.nq)
        v = np.empty(model.nv)
        if self.robot.floating_base:
            pos, orn = c.getBasePositionAndOrientation(self.body)
            oMi = pin.XYZQUATToSE3(np.array(pos + orn))
            oMb = oMi * self._iMb
            xq = pin.SE3ToXYZQUAT(oMb)
            q[:7] = xq
            lin, ang = c.getBaseVelocity(self.body)
            wx, wy, wz = ang
            # r = COM − origin: oMi's translation is `pos` itself, oMb's the first three of xq
            bx, by, bz = xq[:3].tolist()
            rx, ry, rz = pos[0] - bx, pos[1] - by, pos[2] - bz
            # v_origin = v_com − ω × r, written out (np.cross is slow)
            v_origin = np.array([lin[0] - (wy * rz - wz * ry), lin[1] - (wz * rx - wx * rz), lin[2] - (wx * ry - wy * rx)])
            RT = oMb.rotation.T
            v[0:3] = RT @ v_origin
            v[3:6] = RT @ np.array(ang)
        states = c.getJointStates(self.body, self._pin_joint_indices)
        n = len(states)
        if self._joints_in_order:  # the 1-dof joints fill q and v after the base, in the model's order
            q[self._joint_q0:] = np.fromiter(map(_FIRST, states), float, n)
            v[self._joint_v0:] = np.fromiter(map(_SECOND, states), float, n)
            return q, v
        q[self._one_dof_q] = [states[k][0] for k in self._one_dof]
        for k in self._continuous:  # (cos, sin)
            idx_q = self._pin_joints[k][0]
            q[idx_q], q[idx_q + 1] = np.cos(states[k][0]), np.sin(states[k][0])
        v[self._joint_v] = np.fromiter(map(_SECOND, states), float, n)
        return q, v

    # ----------------------------------------------------------------- stepping
    def step(self, tau_k) -> None:
        """Apply τ^k (k-vector, ``robot.actuated_joint_names`` order) and the active pushes for
        one ``dt``, then advance ``self.time``. Raises DimensionError / NonFiniteError."""
        k = len(self.actuated_indices)
        tau = np.asarray(tau_k, dtype=float)
        if tau.ndim != 1 or tau.shape[0] != k:
            raise DimensionError(f"tau_k must be a vector of size k = {k} "
                                 f"(robot.actuated_joint_names order), got shape {tau.shape}")
        if not math.isfinite(tau.dot(tau)) and not np.all(np.isfinite(tau)):  # the dot: one call when fine
            bad = np.flatnonzero(~np.isfinite(tau))
            names = [self.robot.actuated_joint_names[i] for i in bad[:5]]
            raise NonFiniteError(f"tau_k has NaN or inf at indices {bad.tolist()} ({', '.join(names)}); "
                                 "nothing was sent to PyBullet")
        c = self.client
        c.setJointMotorControlArray(self.body, self.actuated_indices, pb.TORQUE_CONTROL, forces=tau.tolist())
        eps = 1e-6 * self.dt
        for push in self._pushes:
            if push.active(self.time, eps):
                point = (self._urdf_frame(push.link_index) * push.offset).translation
                c.applyExternalForce(self.body, push.link_index, push.force.tolist(), point.tolist(), pb.WORLD_FRAME)
        c.stepSimulation()
        self.n_steps += 1
        self.time = self.n_steps * self.dt  # no drift from summing dt
        if self._pushes:
            self._pushes = [p for p in self._pushes if self.time < p.start + p.duration - eps]


    # ----------------------------------------------------------------- contacts
    def _contact_arrays(self):
        """This step's robot–environment contact points, parsed once per simulation step:
        (link index (n,), point on the environment (n, 3), normal force (n,), friction force
        ON the robot (n, 3), total force ON the robot (n, 3)), all world frame."""
        if self._contact_cache_step != self.n_steps:
            self._contact_cache = parse_contact_points(self._raw_contact_points(), self.body)
            self._contact_cache_step = self.n_steps
        return self._contact_cache

    def _raw_contact_points(self):
        """PyBullet's getContactPoints for the robot, read once per simulation step."""
        if self._raw_step != self.n_steps:
            self._raw_points = self.client.getContactPoints(bodyA=self.body)
            self._raw_step = self.n_steps
        return self._raw_points

    def raw_contact_points(self):
        """This step's robot contact points as PyBullet's own tuples
        (``getContactPoints(bodyA=robot)``: [2] the other body, [3] the robot's link index,
        [9] the normal force, ...), read once per step; a fresh object every step, so a
        logger may keep it by reference and analyse it after the run."""
        return self._raw_contact_points()

    def _robot_contacts(self, link=None):
        """Contact points between the environment and the rigid body of ``link`` (None: the
        whole robot): (robot link index, point on the environment, normal force, friction
        force ON the robot (world), total force ON the robot (world))."""
        li, P, fn, fr, total = self._contact_arrays()
        if link is not None:
            ref = link if isinstance(link, _LinkRef) else self._link(link)
            keep = self._cluster_mask(ref.index)[li + 1]
            li, P, fn, fr, total = li[keep], P[keep], fn[keep], fr[keep], total[keep]
        return [(int(li[i]), P[i], float(fn[i]), fr[i], total[i]) for i in range(len(li))]

    def contact_wrench(self, link, frame_placement: pin.SE3 | None = None) -> np.ndarray:
        """Total wrench ``[f; m]`` the environment applies ON the rigid body of ``link``,
        summed over the contact points (normal + both friction forces) of the last step,
        expressed at the origin and in the axes of ``frame_placement`` (a world ``pin.SE3``,
        e.g. ``robot.data.oMf[sole_id]``; default: the link's own frame as simulated)."""
        ref = self._link(link)
        M = self.link_origin(ref) if frame_placement is None else frame_placement
        li, P, _, _, F = self._contact_arrays()
        return wrench_at(P, F, self._cluster_mask(ref.index)[li + 1], M.translation, M.rotation)

    def contact_force(self, link, frame_placement: pin.SE3) -> np.ndarray:
        """The force part of :meth:`contact_wrench` (3,): the same number, from PyBullet's own
        tuples when this step's points have not been parsed (a behaviour's touch-down test
        reads it every step; the logger parses the points after the run)."""
        if self._contact_cache_step == self.n_steps:
            return self.contact_wrench(link, frame_placement)[:3]
        mask = self._cluster_mask(self._link(link).index)
        body = self.body
        f = None
        for pt in self._raw_contact_points():
            if pt[1] == body and pt[2] != body:
                li, sign = pt[3], 1.0
            elif pt[2] == body and pt[1] != body:
                li, sign = pt[4], -1.0
            else:
                continue
            if not mask[li + 1]:
                continue
            # parse_contact_points' total force ON the robot, per axis in floats (its array
            # operations round the same way): sign (n fn) + sign (f1 d1 + f2 d2)
            fn, f1, f2 = float(pt[9]), float(pt[10]), float(pt[12])
            row = [sign * (float(n) * fn) + sign * (f1 * float(a) + f2 * float(b))
                   for n, a, b in zip(pt[7], pt[11], pt[13])]
            # summed point after point, as NumPy's reduction over the rows
            f = row if f is None else [x + y for x, y in zip(f, row)]
        if f is None:
            return np.zeros(3)
        return frame_placement.rotation.T @ np.array(f)

    def contact_snapshot(self):
        """This step's contact points as kept by a logger: the parsed arrays (link index (n,),
        point on the environment (n, 3), normal force, friction, total force ON the robot
        (n, 3)) when something already read them this step, else PyBullet's own tuples (parsed
        later by :func:`parse_contact_points` with ``plant.body``); fresh objects every step."""
        if self._contact_cache_step == self.n_steps:
            return self._contact_cache
        return self._raw_contact_points()

    def total_contact_force(self) -> np.ndarray:
        """Sum of all environment contact forces on the robot (world, N)."""
        f = np.zeros(3)
        for *_, force in self._robot_contacts(None):
            f += force
        return f

    def contact_list(self, body: int | None = None) -> list[tuple[str, int, float]]:
        """Every robot–environment contact point of the last step: ``(robot link name, body id
        of the environment, normal force N)``; only those with ``body`` when given."""
        if not hasattr(self, "_names_by_index"):
            self._names_by_index = {i: n for n, i in self.link_index.items()}
        names = self._names_by_index
        return [(names[pt[3]], pt[2], pt[9]) for pt in self._raw_contact_points()
                if pt[1] == self.body and pt[2] != self.body and (body is None or pt[2] == body)]

    # ----------------------------------------------------------------- static world
    def add_box(self, half_extents, position, orientation_quat=(0.0, 0.0, 0.0, 1.0), friction: float = 1.0,
                color=(0.7, 0.55, 0.35, 1.0)) -> int:
        """A static box (collision + visual); returns its body id."""
        c = self.client
        he = check_vector("half_extents", half_extents, 3).tolist()
        col = c.createCollisionShape(pb.GEOM_BOX, halfExtents=he)
        vis = c.createVisualShape(pb.GEOM_BOX, halfExtents=he, rgbaColor=list(color))
        return self._add_static(col, vis, position, orientation_quat, friction)

    def add_cylinder(self, radius: float, length: float, position, orientation=(0.0, 0.0, 0.0, 1.0),
                     friction: float = 1.0, color=(0.6, 0.6, 0.65, 1.0), segments: int = 1) -> int:
        """A static cylinder along its local z axis (a ladder rung, a handle); returns its body id.

        ``segments`` > 1: its collision is a row of that many short cylinders (at most 16,
        PyBullet's limit) and one visual cylinder: PyBullet gives one contact point per pair of
        shapes, so a sole across one long cylinder would rest on a single point."""
        c = self.client
        n = int(segments)
        if not 1 <= n <= 16:
            raise WbcError(f"a cylinder has 1 to 16 collision segments, got {segments}")
        if n > 1:
            seg = float(length) / n
            zs = (np.arange(n) + 0.5) * seg - float(length) / 2
            col = c.createCollisionShapeArray([pb.GEOM_CYLINDER] * n, radii=[float(radius)] * n, lengths=[seg] * n,
                                              collisionFramePositions=[[0.0, 0.0, float(z)] for z in zs])
            vis = c.createVisualShape(pb.GEOM_CYLINDER, radius=float(radius), length=float(length), rgbaColor=list(color))
            return self._add_static(col, vis, position, orientation, friction)
        col = c.createCollisionShape(pb.GEOM_CYLINDER, radius=float(radius), height=float(length))
        vis = c.createVisualShape(pb.GEOM_CYLINDER, radius=float(radius), length=float(length), rgbaColor=list(color))
        return self._add_static(col, vis, position, orientation, friction)

    def _add_static(self, col, vis, position, orientation, friction) -> int:
        pos = check_vector("position", position, 3).tolist()
        orn = check_vector("orientation", orientation, 4)
        orn = (orn / np.linalg.norm(orn)).tolist()
        body = self.client.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=col, baseVisualShapeIndex=vis,
                                           basePosition=pos, baseOrientation=orn)
        self.client.changeDynamics(body, -1, lateralFriction=float(friction), restitution=0.0)
        self.static_bodies.append(body)
        return body

    def set_friction(self, body_or_link, mu: float) -> None:
        """Friction of a static body (int id, e.g. ``plant.ground``) or of a robot link (name;
        the whole rigid body it belongs to). Effective μ is the product of both surfaces'."""
        c = self.client
        if isinstance(body_or_link, (int, np.integer)):
            links = [-1] + list(range(self.num_links)) if body_or_link == self.body else [-1]
            for li in links:
                c.changeDynamics(int(body_or_link), li, lateralFriction=float(mu))
        else:
            ref = self._link(body_or_link)
            for li in self._clusters[self._cluster_root[ref.index]]:
                c.changeDynamics(self.body, li, lateralFriction=float(mu))

    def set_collision(self, link, body: int, enabled: bool) -> None:
        """Contacts between the rigid body of ``link`` and the static body ``body`` on or off."""
        ref = self._link(link)
        for li in self._clusters[self._cluster_root[ref.index]]:
            self.client.setCollisionFilterPair(self.body, int(body), li, -1, enableCollision=int(bool(enabled)))

    # ----------------------------------------------------------------- grasps
    def grasp(self, link, body_id: int | None = None, *, point_world=None, kind: str = "fixed",
              max_force: float = 1e5, collide: bool = False) -> int:
        """Weld ``link`` to the static body ``body_id`` (None: the world) at their current
        relative pose; returns a constraint id for :meth:`release` / :meth:`constraint_force`.

        ``point_world`` is where the grasp acts (default: the link's origin); the constraint
        frame has the link's current orientation. ``kind`` is ``"fixed"`` (6-D weld,
        ``JOINT_FIXED``) or ``"point"`` (3-D ball joint, ``JOINT_POINT2POINT``). ``max_force``
        caps the constraint force (PyBullet's default, 500 N, is less than a robot's weight).
        Unless ``collide``, contacts between ``body_id`` and the link's rigid body and every link
        distal to it (the fingers) are disabled while the grasp lasts (a hand closed on a rung
        overlaps it).
        """
        ref = self._link(link)
        if kind not in ("fixed", "point"):
            raise WbcError(f"grasp kind must be 'fixed' or 'point', got {kind!r}")
        c = self.client
        X = self.link_origin(ref)
        if point_world is not None:
            X = pin.SE3(X.rotation, check_vector("point_world", point_world, 3))
        parent = self._com_frame(ref.index).inverse() * X
        if body_id is None:
            child, child_id = X, -1
        else:
            child_id = int(body_id)
            child = _se3(*c.getBasePositionAndOrientation(child_id)).inverse() * X
        ppos, porn = _pose(parent)
        cpos, corn = _pose(child)
        jtype = pb.JOINT_FIXED if kind == "fixed" else pb.JOINT_POINT2POINT
        cid = c.createConstraint(self.body, ref.index, child_id, -1, jtype, [0, 0, 0], ppos, cpos, porn, corn)
        c.changeConstraint(cid, maxForce=float(max_force))
        filtered = []
        if not collide and child_id >= 0:
            for li in self._distal_links(ref.index):
                c.setCollisionFilterPair(self.body, child_id, li, -1, enableCollision=0)
                filtered.append(li)
        # the constraint frame in the (named) link frame, to express moments in world axes later
        offset = self.link_origin(ref).inverse() * X
        self._constraints[cid] = {"link": ref, "body": child_id, "kind": kind, "filtered": filtered, "offset": offset}
        return cid

    def release(self, constraint_id: int) -> None:
        """Remove a grasp made by :meth:`grasp` (and re-enable its contacts)."""
        info = self._grasp_info(constraint_id)
        c = self.client
        c.removeConstraint(constraint_id)
        for li in info["filtered"]:
            c.setCollisionFilterPair(self.body, info["body"], li, -1, enableCollision=1)
        del self._constraints[constraint_id]

    def constraint_force(self, constraint_id: int) -> np.ndarray:
        """What the grasp applied ON the robot link during the last step, world frame:
        ``[f; m]`` (6-vector, moment about the grasp point) for a fixed grasp, ``f`` (3-vector)
        for a point grasp.

        PyBullet's ``getConstraintState`` is converted: its JOINT_FIXED rows are the world force
        on the parent followed by the moment in the constraint frame's axes; its
        JOINT_POINT2POINT rows are the force with the opposite sign (checked against momentum
        balance in the tests)."""
        info = self._grasp_info(constraint_id)
        raw = self.constraint_state(constraint_id)
        R = (self._urdf_frame(info["link"].index) * info["link"].offset * info["offset"]).rotation
        return grasp_wrench(info["kind"], raw, R)

    def constraint_state(self, constraint_id: int) -> tuple:
        """PyBullet's raw ``getConstraintState`` of a grasp (6 numbers for a fixed grasp, 3 for
        a point grasp): what a logger keeps per step, converted after the run by
        :func:`grasp_wrench` with the constraint frame's rotation (a grasp's frame has the
        orientation its link had when it was made: ``link_origin(link).rotation`` then)."""
        return self.client.getConstraintState(constraint_id)

    # ----------------------------------------------------------------- rendering
    def render(self, width: int = 320, height: int = 240, target=None, distance: float = 3.0,
               yaw: float = 45.0, pitch: float = -15.0, fov: float = 50.0) -> np.ndarray:
        """An RGB ``(height, width, 3)`` uint8 image from a camera looking at ``target``
        (default: the base), rendered with the headless TinyRenderer."""
        c = self.client
        if target is None:
            target = self._urdf_frame(-1).translation
        view = c.computeViewMatrixFromYawPitchRoll(cameraTargetPosition=list(map(float, target)), distance=float(distance),
                                                   yaw=float(yaw), pitch=float(pitch), roll=0.0, upAxisIndex=2)
        proj = c.computeProjectionMatrixFOV(fov=float(fov), aspect=width / height, nearVal=0.05, farVal=100.0)
        _, _, rgba, _, _ = c.getCameraImage(int(width), int(height), viewMatrix=view, projectionMatrix=proj,
                                            renderer=pb.ER_TINY_RENDERER)
        img = np.reshape(np.asarray(rgba, dtype=np.uint8), (int(height), int(width), 4))
        return np.ascontiguousarray(img[:, :, :3])

    # ----------------------------------------------------------------- lifetime
    @property
    def closed(self) -> bool:
        return getattr(self, "client", None) is None

    def close(self) -> None:
        if getattr(self, "client", None) is not None:
            try:
                self.client.disconnect()
            except pb.error:
                pass
            self.client = None

    def __repr__(self) -> str:
        return f"PyBulletPlant({self.robot.name!r}, dt={self.dt}, t={self.time:.3f}, links={self.num_links + 1})"
