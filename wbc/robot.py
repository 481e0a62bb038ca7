"""Robot model: the free-floating system of §II with its six virtual joints.

Park & Khatib describe the humanoid with k actuated joints plus six unactuated *virtual*
joints (three prismatic, three revolute) that place one link in the inertial frame, so the
system has n = k + 6 degrees of freedom, eq. (1)–(3). Pinocchio's ``JointModelFreeFlyer`` is
exactly that: ``q = [x y z qx qy qz qw, joints]`` (nq = n + 1, a unit quaternion) and
``v = [v_base (base frame), ω_base (base frame), joint rates]`` (nv = n).

:class:`Robot` follows Pinocchio's model/data split: the model (``robot.model``) is the
immutable description; ``robot.update(q, v)`` fills one :class:`pinocchio.Data` with every
per-state quantity a control step needs (A, b, g, joint Jacobians, frame placements, the
classical accelerations that give J̇q̇, the CoM and its Jacobian) in one pass, so nothing is
computed twice per step.
"""

from __future__ import annotations

import difflib
import math
import os
import sysconfig
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from .exceptions import UnknownFrameError, WbcError, check_vector

LOCAL = pin.ReferenceFrame.LOCAL
WORLD_ALIGNED = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


_SYM_INDEX: dict = {}


def _symmetrize_from_upper(A: np.ndarray) -> np.ndarray:
    """Copy the upper triangle of the square matrix ``A`` onto its lower one, in place.

    Pinocchio fills only the upper triangle of M (CRBA) and of M⁻¹ (computeMinverse); the
    flat indices are computed once per size and memory order (``np.tril_indices`` per call
    cost more than the CRBA itself)."""
    n = A.shape[0]
    flags = A.flags
    if not (flags.c_contiguous or flags.f_contiguous):  # a strided view: no flat alias
        A[np.tril_indices(n, -1)] = A.T[np.tril_indices(n, -1)]
        return A
    order = "C" if flags.c_contiguous else "F"
    idx = _SYM_INDEX.get((n, order))
    if idx is None:
        i, j = np.tril_indices(n, -1)
        idx = (i * n + j, j * n + i) if order == "C" else (i + j * n, j + i * n)
        _SYM_INDEX[(n, order)] = idx
    flat = A.ravel(order="K")  # a view of A's memory, in its own order
    flat[idx[0]] = flat[idx[1]]
    return A


def _state_vector(name: str, x, size: int) -> np.ndarray:
    """``check_vector`` with a fast path for the per-step state (a float64 vector of the right
    size, all finite: returned as is); anything else goes through ``check_vector``."""
    # x @ x is finite iff every entry is (or overflows for |x| > 1e154: then check_vector decides)
    if type(x) is np.ndarray and x.dtype == np.float64 and x.shape == (size,) and math.isfinite(x @ x):
        return x
    return check_vector(name, x, size)


_ALLTERMS_FILLS_G: dict = {}


def _allterms_fills_g(model, q) -> bool:
    """Whether ``computeAllTerms`` fills ``data.g`` in this Pinocchio (checked once)."""
    d = model.createData()
    d.g[:] = np.nan
    pin.computeAllTerms(model, d, q, np.zeros(model.nv))
    ref = pin.computeGeneralizedGravity(model, model.createData(), q)
    return bool(np.allclose(d.g, ref, rtol=1e-9, atol=1e-9))


@dataclass
class FootGeometry:
    """Rectangle of a sole, centred on its sole frame (x forward, y left, z normal)."""

    lx: float
    ly: float
    conditions: str = "separate"  # the contact conditions of contacts.PlaneContact ("separate", "corners")


class Robot:
    """A floating-base (or fixed-base) robot for contact-consistent control.

    Attributes
    ----------
    model, data : pinocchio.Model, pinocchio.Data
    S : (k, n) selection matrix S^k of eq. (19)–(20): Γ = Sᵀ Γ^k.
    actuated_joint_names : names of the k actuated joints, in the order of τ^k.
    torque_limits : (k,) symmetric actuator limits |τ^k| ≤ torque_limits, from the URDF.
    feet : {"left": frame, "right": frame} sole frames, when known.
    foot_geometry : {frame: FootGeometry}.

    After :meth:`update`: ``A`` (n×n, symmetric), ``b`` (Coriolis/centrifugal), ``g``
    (gravity), ``nle`` = b + g, ``com``, ``Jcom``, ``com_drift`` (J̇_com q̇).
    """

    def __init__(
        self,
        model: pin.Model,
        *,
        name: str = "robot",
        urdf_path: str | None = None,
        package_dirs: tuple[str, ...] = (),
        passive_joints: tuple[str, ...] = (),
        reference_postures: dict[str, np.ndarray] | None = None,
        feet: dict[str, str] | None = None,
        foot_geometry: dict[str, FootGeometry] | None = None,
        hands: dict[str, str] | None = None,
    ):
        self.model = model
        self._frame_ids: dict[str, int] = {}  # name -> index, filled by frame_id (frames are only appended)
        self.name = name
        self.urdf_path = urdf_path
        self.package_dirs = tuple(package_dirs)
        self.floating_base = model.joints[1].shortname() == "JointModelFreeFlyer" if model.njoints > 1 else False
        self.nq, self.nv = model.nq, model.nv
        self._passive = tuple(passive_joints)
        self._build_selection()
        self.reference_postures = dict(reference_postures or {})
        self.feet = dict(feet or {})
        self.hands = dict(hands or {})
        self.foot_geometry = dict(foot_geometry or {})
        self.sole_clearance = 0.0  # height of the sole frames above the collision surface
        for frame in list(self.feet.values()) + list(self.hands.values()):
            self.frame_id(frame)
        self.data = model.createData()
        self.q = None
        self.v = None
        self._Ainv = None
        self._A = None
        self._b = None
        self._pose_lists: dict = {}
        self._state_key = None
        #: µs the last computing :meth:`update` took (Pinocchio's passes), and how many updates
        #: have computed: a controller whose state was updated before its ``compute`` (by a
        #: behaviour that reads the model) counts this time as its own model update
        self.update_us = 0.0
        self.update_count = 0

    # ----------------------------------------------------------------- description
    def _build_selection(self) -> None:
        """S^k of (19)–(20): rows for actuated dofs; virtual and named passive joints drop."""
        model = self.model
        unactuated: list[int] = []
        first = 1
        if self.floating_base:
            unactuated.extend(range(6))
            first = 2
        for jname in self._passive:
            if not model.existJointName(jname):
                raise UnknownFrameError(jname, self.name, self._close_joint_names(jname))
            j = model.joints[model.getJointId(jname)]
            unactuated.extend(range(j.idx_v, j.idx_v + j.nv))
        self.unactuated_dofs = np.array(sorted(set(unactuated)), dtype=int)
        self.actuated_dofs = np.array([i for i in range(model.nv) if i not in set(unactuated)], dtype=int)
        self.k = len(self.actuated_dofs)
        self.S = np.zeros((self.k, model.nv))
        self.S[np.arange(self.k), self.actuated_dofs] = 1.0
        names = []
        for jid in range(first, model.njoints):
            j = model.joints[jid]
            for r in range(j.nv):
                if j.idx_v + r in set(self.actuated_dofs):
                    names.append(model.names[jid])
        self.actuated_joint_names = names
        limits = np.asarray(model.effortLimit, dtype=float)[self.actuated_dofs]
        limits[~np.isfinite(limits) | (limits <= 0)] = np.inf
        self.torque_limits = limits
        act = self.actuated_dofs
        contiguous = len(act) > 0 and np.array_equal(act, np.arange(act[0], act[0] + len(act)))
        #: ``slice`` equal to ``actuated_dofs`` when they are contiguous (a view instead of a copy)
        self.actuated_index = slice(int(act[0]), int(act[0]) + len(act)) if contiguous else act

    def _close_joint_names(self, name: str) -> list[str]:
        return difflib.get_close_matches(name, list(self.model.names), n=5, cutoff=0.5)

    def frame_id(self, name: str) -> int:
        """Frame index of ``name``, or :class:`UnknownFrameError` with near matches.

        Remembered per name: Pinocchio's lookup compares the name with every frame's (a cost
        that grows with the model's frame count, and behaviours ask by name at every step);
        frames are only ever appended to a model, so an index once found stays right."""
        fid = self._frame_ids.get(name) if isinstance(name, str) else None
        if fid is not None:
            return fid
        if not isinstance(name, str) or not self.model.existFrame(name):
            names = [f.name for f in self.model.frames]
            raise UnknownFrameError(str(name), self.name, difflib.get_close_matches(str(name), names, n=5, cutoff=0.5))
        fid = self._frame_ids[name] = self.model.getFrameId(name)
        return fid

    def joint_velocity_index(self, joint_name: str) -> int:
        if not self.model.existJointName(joint_name):
            raise UnknownFrameError(joint_name, self.name, self._close_joint_names(joint_name))
        return self.model.joints[self.model.getJointId(joint_name)].idx_v

    def add_frame(self, name: str, parent: str, translation=(0.0, 0.0, 0.0), rotation=None) -> int:
        """Add an operational frame ``name`` fixed to the frame or joint ``parent``.

        Used for contact frames the URDF lacks (G1 has no sole frame). The placement is
        given in ``parent``'s frame. Re-creates ``data``.
        """
        pid = self.frame_id(parent)
        pframe = self.model.frames[pid]
        placement = pframe.placement * pin.SE3(np.eye(3) if rotation is None else np.asarray(rotation),
                                               np.asarray(translation, float))
        frame = pin.Frame(name, pframe.parentJoint, pid, placement, pin.FrameType.OP_FRAME)
        fid = self.model.addFrame(frame, False)
        self.data = self.model.createData()
        self._pose_lists = {}
        self._state_key = None  # the new data holds no state
        return fid

    def q_reference(self, name: str = "half_sitting") -> np.ndarray:
        """A named reference posture (from the SRDF, or the loader's own)."""
        if name not in self.reference_postures:
            raise KeyError(f"robot {self.name!r} has no reference posture {name!r}; known: {sorted(self.reference_postures)}")
        return self.reference_postures[name].copy()

    def neutral(self) -> np.ndarray:
        return pin.neutral(self.model)

    # ---------------------------------------------------------------- per-state
    def update(self, q, v, *, force: bool = False) -> None:
        """Compute all per-state quantities at (q, v), once.

        A call with the same values as the last one returns at once (a behaviour and then its
        controller both update the robot at each step); ``force=True`` recomputes, e.g. after
        running Pinocchio algorithms on ``robot.data`` yourself.

        One ``computeAllTerms`` gives A (upper triangle, symmetrised when :attr:`A` is read), b + g, the joint
        Jacobians, the CoM and J_com; its internal pass leaves ``data.a`` at q̈ = 0, so the
        classical frame accelerations read afterwards are the drifts J̇q̇ of eq. (6) and (17).
        """
        q = _state_vector("q", q, self.nq)
        v = _state_vector("v", v, self.nv)
        if self.floating_base:
            x, y, z, w = q[3:7].tolist()
            nquat = math.sqrt(x * x + y * y + z * z + w * w)
            if abs(nquat - 1.0) > 1e-3:
                raise WbcError(f"q[3:7] must be a unit quaternion (x, y, z, w), got norm {nquat:.6f}")
        key = q.tobytes() + v.tobytes()
        if not force and key == self._state_key:
            return
        self._state_key = None  # until this update has succeeded
        t0 = time.perf_counter()
        model, data = self.model, self.data
        pin.computeAllTerms(model, data, q, v)
        pin.updateFramePlacements(model, data)
        # the return value is data.com[0] as an array: indexing data.com converts the list
        self.com = pin.centerOfMass(model, data, pin.KinematicLevel.ACCELERATION, False)
        fills_g = _ALLTERMS_FILLS_G.get(id(model))
        if fills_g is None:
            fills_g = _ALLTERMS_FILLS_G[id(model)] = _allterms_fills_g(model, q)
        if not fills_g:  # Pinocchio 4's computeAllTerms fills data.g already
            pin.computeGeneralizedGravity(model, data, q)
        self.nle = data.nle
        self.g = data.g
        self.Jcom = data.Jcom
        self.com_drift = data.acom[0]
        self.q, self.v = q, v
        self._Ainv = None
        self._A = None
        self._b = None
        self._pose_lists = {}
        self._state_key = key
        self.update_count += 1
        self.update_us = (time.perf_counter() - t0) * 1e6

    @property
    def A(self) -> np.ndarray:
        """The joint-space inertia A(q) of eq. (2) (CRBA, symmetrised on first use per state)."""
        self._require_state()
        if self._A is None:
            self._A = _symmetrize_from_upper(self.data.M)
        return self._A

    @property
    def b(self) -> np.ndarray:
        """Coriolis and centrifugal forces b(q, q̇) of eq. (2): nle − g."""
        self._require_state()
        if self._b is None:
            self._b = self.nle - self.g
        return self._b

    @property
    def Ainv(self) -> np.ndarray:
        """A⁻¹ through Pinocchio's ABA-based ``computeMinverse``, cached per state."""
        self._require_state()
        if self._Ainv is None:
            Ai = pin.computeMinverse(self.model, self.data, self.q)
            _symmetrize_from_upper(Ai)
            self._Ainv = Ai
        return self._Ainv

    def _require_state(self) -> None:
        if self.q is None:
            raise WbcError("call robot.update(q, v) before reading per-state quantities")

    # The per-step frame queries check the state and resolve a name inline: tasks and contacts
    # call them several times a step, with their own frame ids
    def frame_placement(self, frame: str | int) -> pin.SE3:
        if self.q is None:
            self._require_state()
        return self.data.oMf[frame if type(frame) is int else self.frame_id(frame)]

    def frame_pose_lists(self, frame: str | int) -> tuple[list, list]:
        """(translation, rotation rows) of a frame's placement as Python floats, read once per
        state: tasks that work on plain floats (the feet's force tasks, which read the same two
        soles) share them."""
        fid = frame if type(frame) is int else self.frame_id(frame)
        got = self._pose_lists.get(fid)
        if got is None:
            self._require_state()
            M = self.data.oMf[fid]
            got = self._pose_lists[fid] = (M.translation.tolist(), M.rotation.tolist())
        return got

    def frame_jacobian(self, frame: str | int, reference=LOCAL) -> np.ndarray:
        """6×n frame Jacobian [linear; angular] in ``reference`` (LOCAL or LOCAL_WORLD_ALIGNED)."""
        if self.q is None:
            self._require_state()
        fid = frame if type(frame) is int else self.frame_id(frame)
        return pin.getFrameJacobian(self.model, self.data, fid, reference)

    def frame_drift(self, frame: str | int, reference=LOCAL) -> np.ndarray:
        """J̇q̇ of a frame: its classical acceleration [linear; angular] at q̈ = 0."""
        if self.q is None:
            self._require_state()
        fid = frame if type(frame) is int else self.frame_id(frame)
        return pin.getFrameClassicalAcceleration(self.model, self.data, fid, reference).vector

    def frame_velocity(self, frame: str | int, reference=WORLD_ALIGNED) -> np.ndarray:
        self._require_state()
        fid = frame if isinstance(frame, int) else self.frame_id(frame)
        return pin.getFrameVelocity(self.model, self.data, fid, reference).vector

    @property
    def mass(self) -> float:
        return float(self.data.mass[0]) if self.q is not None else pin.computeTotalMass(self.model)

    def tau_full(self, tau_k) -> np.ndarray:
        """Γ = Sᵀ Γ^k, eq. (19)."""
        tau_k = check_vector("tau_k", tau_k, self.k)
        return self.S.T @ tau_k

    def __repr__(self) -> str:
        base = "free-flyer" if self.floating_base else "fixed base"
        return f"Robot({self.name!r}, {base}, n={self.nv}, k={self.k}, mass={pin.computeTotalMass(self.model):.1f} kg)"


# --------------------------------------------------------------------- loaders
def example_robot_data_dir() -> Path:
    """The ``robots`` folder installed by the ``example-robot-data`` wheel."""
    candidates = [Path(sysconfig.get_paths()["purelib"]), Path(sysconfig.get_paths()["platlib"])]
    env = os.environ.get("EXAMPLE_ROBOT_DATA_DIR")
    if env:
        return Path(env)
    for root in candidates:
        d = root / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
        if d.is_dir():
            return d
    raise WbcError("example-robot-data is not installed: pip install example-robot-data")


def load_urdf(
    urdf_path: str,
    *,
    floating_base: bool = True,
    name: str | None = None,
    package_dirs: tuple[str, ...] = (),
    srdf_path: str | None = None,
    passive_joints: tuple[str, ...] = (),
    **kwargs,
) -> Robot:
    """Load any URDF: with a free-flyer root (the six virtual joints) or a fixed base.

    URDF ``floating`` root joints are dropped in favour of Pinocchio's FreeFlyer so the
    virtual joints are always the first six velocity coordinates, as in (20).
    """
    if not os.path.isfile(urdf_path):
        raise WbcError(f"URDF not found: {urdf_path}")
    if floating_base:
        model = pin.buildModelFromUrdf(urdf_path, pin.JointModelFreeFlyer())
    else:
        model = pin.buildModelFromUrdf(urdf_path)
    postures = {}
    if srdf_path:
        pin.loadReferenceConfigurations(model, srdf_path, False)
        postures = {e.key(): np.array(e.data()) for e in model.referenceConfigurations}
    return Robot(
        model,
        name=name or Path(urdf_path).stem,
        urdf_path=urdf_path,
        package_dirs=package_dirs,
        passive_joints=passive_joints,
        reference_postures=postures,
        **kwargs,
    )


def roll_over_contact(robot: Robot, q: np.ndarray, frame: str) -> np.ndarray:
    """``q`` with the whole robot rolled about the x axis through ``frame`` so that its CoM
    is vertically above that frame: a statically balanced single-support state for tests
    and benchmarks (the support sole is then tilted by the roll angle)."""
    robot.update(q, np.zeros(robot.nv))
    p0 = robot.frame_placement(frame).translation.copy()
    d = robot.com - p0
    R = pin.rpy.rpyToMatrix(np.arctan2(d[1], d[2]), 0.0, 0.0)
    M = pin.SE3(R, p0) * pin.SE3(np.eye(3), -p0) * pin.XYZQUATToSE3(q[:7])
    q = q.copy()
    q[:7] = pin.SE3ToXYZQUAT(M)
    return q


def _place_on_ground(robot: Robot, q: np.ndarray) -> np.ndarray:
    """Shift the base height so the lowest sole touches z = 0: the sole frame then sits
    ``robot.sole_clearance`` above the ground (Talos's sole frame is 3 mm above the bottom of
    its collision box)."""
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    z = min(data.oMf[robot.frame_id(f)].translation[2] for f in robot.feet.values())
    q = q.copy()
    q[2] += robot.sole_clearance - z
    return q


def _feet_ik(robot: Robot, q: np.ndarray, targets: dict) -> np.ndarray:
    """Joint configuration (base fixed) that puts the given frames at their world placements
    (:func:`wbc.ik.solve_ik`, every 6-D error row hard)."""
    from .ik import FrameTarget, solve_ik

    q, res = solve_ik(robot, q, [FrameTarget(frame, M, hard=True) for frame, M in targets.items()], fixed_base=True)
    if not res.converged:
        raise WbcError(f"robot {robot.name!r}: no posture puts {sorted(targets)} at their targets "
                       f"(residuals {res.residuals})")
    return q


def robot_from_description(desc, **kwargs) -> Robot:
    """The :class:`Robot` of a :class:`~wbc.robots.RobotDescription`: the URDF with a free
    flyer, the SRDF's postures, the added frames, feet, hands and sole geometry, and the
    reference posture ``"half_sitting"`` with the lowest sole on the ground (z = 0)."""
    from .robots import DescriptionError

    erd = example_robot_data_dir()
    kwargs.setdefault("passive_joints", desc.passive_joints)
    robot = load_urdf(str(desc.urdf), name=desc.name, package_dirs=(str(erd.parent.parent), *desc.package_dirs),
                      srdf_path=str(desc.srdf) if desc.srdf else None, hands=dict(desc.hands), **kwargs)
    where = str(desc.source or desc.name)
    try:
        _apply_description(robot, desc)
        if desc.inertia:
            urdf_inertia_fixes(robot, desc.inertia)
    except WbcError as exc:  # an unknown frame or link, a corrected tensor that is not one
        raise DescriptionError(f"{where}: {exc}") from None
    robot.reference_postures["half_sitting"] = _place_on_ground(robot, _reference_posture(robot, desc, where, DescriptionError))
    return robot


def _apply_description(robot: Robot, desc) -> None:
    """The description's added frames, feet, hands and sole geometry onto ``robot``."""
    for f in desc.added_frames:
        R = None if f.rpy is None else pin.rpy.rpyToMatrix(*f.rpy)
        robot.add_frame(f.name, f.parent, translation=f.translation, rotation=R)
    for side, frame in desc.feet.items():
        robot.frame_id(frame)  # an unknown frame is refused here, with near matches
        robot.feet[side] = frame
        robot.foot_geometry[frame] = FootGeometry(*desc.sole_size, conditions=desc.sole_conditions)
    for frame in (desc.pelvis, desc.torso, desc.head, *robot.hands.values()):
        if frame is not None:
            robot.frame_id(frame)
    for joint in desc.arm_joints or ():
        robot.joint_velocity_index(joint)  # an unknown joint is refused, with near matches
    robot.sole_clearance = desc.sole_clearance
    robot.description = desc
    robot.extra_collisions = [dict(c) for c in desc.collisions]


def urdf_link_inertia(link) -> tuple[float, np.ndarray, np.ndarray]:
    """(mass, CoM, 3×3 tensor about the CoM in the link frame) of a URDF ``<link>`` element."""
    inertial = link.find("inertial")
    origin = inertial.find("origin")
    xyz = np.array([float(x) for x in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split()])
    rpy = [float(x) for x in (origin.get("rpy", "0 0 0") if origin is not None else "0 0 0").split()]
    e = {k: float(inertial.find("inertia").get(k, 0.0)) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
    Ic = np.array([[e["ixx"], e["ixy"], e["ixz"]], [e["ixy"], e["iyy"], e["iyz"]], [e["ixz"], e["iyz"], e["izz"]]])
    R = pin.rpy.rpyToMatrix(*rpy)
    return float(inertial.find("mass").get("value")), xyz, R @ Ic @ R.T


def urdf_inertia_fixes(robot: Robot, fixes: dict) -> None:
    """Replace URDF links' rotational inertia in ``robot.model`` by the corrected entries
    ``fixes`` ({link: {"izz": ..., ...}}, the tensor in the link's inertial frame): each
    link's rigid body is taken out of its joint's lumped inertia and put back corrected (the
    dynamic parameters are linear in the bodies). Kept in ``robot.inertia_fixes`` for the plant."""
    import xml.etree.ElementTree as ET

    links = {link.get("name"): link for link in ET.parse(robot.urdf_path).getroot().findall("link")}
    model = robot.model
    for name, entries in fixes.items():
        if name not in links or links[name].find("inertial") is None:
            near = difflib.get_close_matches(name, [k for k, v in links.items() if v.find("inertial") is not None], 3)
            raise WbcError(f"inertia names {name!r}, not a URDF link with an <inertial>"
                           + (f" (did you mean {', '.join(map(repr, near))}?)" if near else ""))
        link = links[name]
        m, c, I_old = urdf_link_inertia(link)
        tensor = link.find("inertial/inertia")
        saved = dict(tensor.attrib)
        tensor.attrib.update({k: repr(v) for k, v in entries.items()})
        _, _, I_new = urdf_link_inertia(link)
        tensor.attrib.clear()
        tensor.attrib.update(saved)
        w = np.linalg.eigvalsh(I_new)
        if w[0] <= 0 or w[0] + w[1] < w[2] * (1.0 - 1e-9):
            raise WbcError(f"the corrected inertia of {name!r} is one no rigid body has (principal moments "
                           f"{w[0]:.3g}, {w[1]:.3g}, {w[2]:.3g} kg m²: each must be positive and the two smaller "
                           "must sum to at least the largest)")
        frame = model.frames[robot.frame_id(name)]
        P, j = frame.placement, frame.parentJoint
        dp = (model.inertias[j].toDynamicParameters() - P.act(pin.Inertia(m, c, I_old)).toDynamicParameters()
              + P.act(pin.Inertia(m, c, I_new)).toDynamicParameters())
        model.inertias[j] = pin.Inertia.FromDynamicParameters(dp)
    robot.data = model.createData()
    robot._state_key = None
    robot.inertia_fixes = {k: dict(v) for k, v in fixes.items()}


def _reference_posture(robot: Robot, desc, where: str, error) -> np.ndarray:
    """The description's posture: the SRDF's named one, or joint values over the neutral
    posture, with the soles then moved to y = ±feet_y (flat, parallel) by inverse kinematics."""
    if desc.posture_srdf is not None:
        if desc.posture_srdf not in robot.reference_postures:
            raise error(f"{where}: the SRDF has no posture {desc.posture_srdf!r}; it has {sorted(robot.reference_postures)}")
        q = robot.reference_postures[desc.posture_srdf].copy()
    else:
        q = robot.neutral()
    model = robot.model
    for jname, value in desc.posture_joints.items():
        if not model.existJointName(jname):
            raise error(f"{where}: posture.joints names no joint of the model: {jname!r}; "
                        f"similar: {robot._close_joint_names(jname)}")
        q[model.joints[model.getJointId(jname)].idx_q] = value
    if desc.posture_feet_y is not None:
        data = model.createData()
        pin.framesForwardKinematics(model, data, q)
        targets = {}
        for side, y in (("left", desc.posture_feet_y), ("right", -desc.posture_feet_y)):
            p = data.oMf[robot.frame_id(robot.feet[side])].translation.copy()
            p[1] = y
            targets[robot.feet[side]] = pin.SE3(np.eye(3), p)
        q = _feet_ik(robot, q, targets)
    return q


def load_robot(name_or_path, **kwargs) -> Robot:
    """A robot from its description: a built-in name (``"talos"``, ``"g1"``, ... the TOML files
    in ``wbc/robots/``) or the path of a description file (docs/extending.md, "Add a robot").
    ``kwargs`` go to :func:`load_urdf` (e.g. ``passive_joints``)."""
    from .robots import load_description

    return robot_from_description(load_description(name_or_path), **kwargs)
