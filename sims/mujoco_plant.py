"""MuJoCo physics plant for a :class:`wbc.Robot`: the same interface and conventions as
:class:`sims.plant.PyBulletPlant`, a second physics engine under the same behaviours.

MuJoCo's own conventions (a free joint's ``[x y z qw qx qy qz]`` and its world-linear /
body-angular velocity, contact forces of geom1 on geom2 in the contact frame, friction by geom
priority) are converted at the boundary. The model is built with :class:`mujoco.MjSpec` from
the URDF patched by :func:`sims.plant.patch_urdf`, every URDF link its own body; the scene a
behaviour adds edits the spec and the model is recompiled before the next step. The contact
model's parameters are in :data:`CONTACT`. Details: docs/plants.md and docs/mujoco.md.
"""

from __future__ import annotations

import difflib
import math
import os
import re
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin

from wbc.exceptions import DimensionError, NonFiniteError, UnknownFrameError, WbcError, check_vector

from .plant import GRAVITY, PlantBase, Push, _LinkRef, patch_urdf, wrench_at

try:
    os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering; read when mujoco is imported
    import mujoco
except ImportError:  # the plant is optional: make_plant says how to install it
    mujoco = None

__all__ = ["CONTACT", "MuJoCoPlant", "mujoco_available"]

#: Engine parameters of every MuJoCo plant (not tuned per behaviour; docs/mujoco.md says why).
CONTACT = {
    "solref": (0.02, 1.0),  # time constant [s], damping ratio of the normal contact response
    "solimp": (0.9, 0.95, 0.001, 0.5, 2.0),  # impedance from 0.9 to 0.95 over 1 mm of penetration
    "cone": "elliptic",
    "condim": 3,  # normal + 2 sliding friction directions
    "impratio": 10.0,
    "solver": "newton",
    "iterations": 100,
    "tolerance": 1e-10,
    "noslip_iterations": 4,
    "integrator": "implicitfast",
    "weld_timeconst": 0.004,  # a grasp's weld: stiffer than a contact (4 steps at 1 ms; MuJoCo's floor is 2 steps)
    "weld_solimp": (0.95, 0.99, 0.001, 0.5, 2.0),
    "multiccd": True,  # several contact points between convex shapes (a sole on a rung)
}

#: static geometry (ground, boxes, cylinders) collides with the robot only
_STATIC_CONTYPE, _STATIC_CONAFFINITY = 0, 1
_ROBOT_CONTYPE, _ROBOT_CONAFFINITY = 1, 0


def mujoco_available() -> bool:
    return mujoco is not None


def _quat_wxyz(q_xyzw) -> list[float]:
    q = np.asarray(q_xyzw, float)
    q = q / np.linalg.norm(q)
    return [float(q[3]), float(q[0]), float(q[1]), float(q[2])]


class MuJoCoPlant(PlantBase):
    """The physics plant: MuJoCo simulating ``robot.urdf_path``, in Pinocchio's conventions
    (module docstring). Same constructor and methods as :class:`sims.plant.PyBulletPlant`.

    Parameters
    ----------
    robot : wbc.Robot
    dt : MuJoCo's timestep (s).
    gui : not supported (MuJoCo's viewer needs a display): a WbcError; use ``--video``.
    seed : seeds ``self.rng`` (the physics is deterministic).
    ground_friction : Coulomb coefficient of the ground plane (z = 0, normal +z).
    fixed_base : weld the base link to the world at the pose of each :meth:`reset`.
    ground : add the ground plane (``self.ground`` is its id, or None).
    extra_collisions : collision shapes added to robot links (see PyBulletPlant); default the
        robot's ``extra_collisions`` attribute.
    joint_dynamics : ``"none"`` (default): no joint damping nor dry friction, the dynamics
        Pinocchio's model (the controller's) and the PyBullet plant have; ``"urdf"``: the
        URDF's ``<dynamics damping friction>`` (viscous damping and MuJoCo ``frictionloss``).
    """

    def __init__(self, robot, *, dt: float = 1e-3, gui: bool = False, seed: int = 0,
                 ground_friction: float = 1.0, fixed_base: bool = False, ground: bool = True,
                 extra_collisions=None, joint_dynamics: str = "none"):
        if mujoco is None:
            raise WbcError("the MuJoCo plant needs the mujoco package: pip install .[mujoco]")
        if robot.urdf_path is None:
            raise WbcError(f"robot {robot.name!r} has no urdf_path: the plant needs the URDF")
        if not dt > 0:
            raise WbcError(f"dt must be positive, got {dt}")
        if gui:
            raise WbcError("the MuJoCo plant has no GUI here (its viewer needs a display): use --video, "
                           "or --plant pybullet --gui")
        if joint_dynamics not in ("none", "urdf"):
            raise WbcError(f"joint_dynamics must be 'none' or 'urdf', got {joint_dynamics!r}")
        self.robot = robot
        self.model = robot.model
        self.dt = float(dt)
        self.time = 0.0
        self.n_steps = 0
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self.fixed_base = bool(fixed_base) or not robot.floating_base
        self.gui = False
        self.joint_dynamics = joint_dynamics
        self._pushes: list[Push] = []
        self._contact_cache, self._contact_cache_step = None, -1
        self._link_cache: dict = {}
        self._cluster_masks: dict = {}
        self._constraints: dict[int, dict] = {}
        self._next_constraint = 0
        self._statics: dict[int, str] = {}  # static id -> MuJoCo body name
        self._excludes: dict[tuple[str, str], object] = {}
        self._renderer = None
        self._closed = False
        self.static_bodies: list[int] = []

        if extra_collisions is None:
            extra_collisions = getattr(robot, "extra_collisions", ())
        self.extra_collisions = [dict(e) for e in extra_collisions]
        patched, self.urdf_notes = patch_urdf(robot.urdf_path, robot.package_dirs, extra_collisions=self.extra_collisions,
                                              inertia_fixes=getattr(robot, "inertia_fixes", None))
        try:
            self.spec = self._load_spec(patched)
        finally:
            os.remove(patched)
        self._configure_spec()
        self.body = 1  # the robot's id among the plant's bodies (0: the ground, 2...: static bodies)
        self.ground = None
        if ground:
            g = self.spec.worldbody.add_geom(name="ground", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05],
                                             rgba=[0.55, 0.6, 0.55, 1.0])
            self._static_geom(g, ground_friction)
            g.material = self._checker_material()
            self.ground = 0
        self._compile(first=True)
        self._index_links()
        self._check_against_model()
        self.reset(robot.q_reference("half_sitting") if "half_sitting" in robot.reference_postures else pin.neutral(self.model))

    # ----------------------------------------------------------------- building
    def _load_spec(self, urdf: str):
        with open(urdf, encoding="utf-8") as fh:
            text = fh.read()
        compiler = ('<mujoco><compiler strippath="false" fusestatic="false" discardvisual="false" '
                    'balanceinertia="false" autolimits="true"/></mujoco>')
        text, n = re.subn(r"(<robot\b[^>]*>)", lambda m_: m_.group(1) + compiler, text, count=1)
        if n != 1:
            raise WbcError(f"{self.robot.urdf_path}: no <robot> element, not a URDF MuJoCo can load")
        try:
            return mujoco.MjSpec.from_string(text)
        except ValueError as exc:  # mujoco's parser errors, with its message
            raise WbcError(f"MuJoCo cannot load {self.robot.urdf_path}: {exc}") from None

    def _configure_spec(self) -> None:
        s = self.spec
        opt = s.option
        opt.timestep = self.dt
        opt.gravity = [0.0, 0.0, -GRAVITY]
        opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
        opt.impratio = CONTACT["impratio"]
        opt.solver = mujoco.mjtSolver.mjSOL_NEWTON
        opt.iterations = CONTACT["iterations"]
        opt.tolerance = CONTACT["tolerance"]
        opt.noslip_iterations = CONTACT["noslip_iterations"]
        opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        if not CONTACT["multiccd"]:  # on by default in MuJoCo 4
            opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_MULTICCD)
        s.visual.global_.offwidth = 1280
        s.visual.global_.offheight = 960
        s.visual.headlight.ambient = [0.4, 0.4, 0.4]
        s.visual.headlight.diffuse = [0.6, 0.6, 0.6]
        sun = s.worldbody.add_light(name="sun", pos=[0.0, 0.0, 6.0], dir=[0.3, 0.2, -1.0], castshadow=False)
        sun.type = mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
        sun.diffuse = [0.5, 0.5, 0.5]
        s.add_texture(name="wbc_sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX, builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
                      rgb1=[0.95, 0.95, 0.97], rgb2=[0.75, 0.8, 0.88], width=64, height=64)
        root = s.worldbody.first_body()
        if root is None:
            raise WbcError(f"MuJoCo found no link in {self.robot.urdf_path}")
        self.base_link_name = root.name
        if self.robot.floating_base:
            root.add_freejoint()
        # the fixed-base case keeps the root welded to the world; reset() moves it
        for j in s.joints:
            if j.type == mujoco.mjtJoint.mjJNT_FREE:
                continue
            if self.joint_dynamics == "none":
                j.damping = [0.0, 0.0, 0.0]
                j.frictionloss = 0.0
            j.armature = 0.0
        for g in s.geoms:
            if g.contype == 0 and g.conaffinity == 0:  # a visual (group 1): drawn, never collides
                continue
            g.contype, g.conaffinity = _ROBOT_CONTYPE, _ROBOT_CONAFFINITY
            g.condim = CONTACT["condim"]
            g.priority = 0
            g.friction = [1.0, 0.0, 0.0]
            g.solref = CONTACT["solref"][:2]
            g.solimp = CONTACT["solimp"]

    def _checker_material(self) -> str:
        s = self.spec
        s.add_texture(name="wbc_checker", type=mujoco.mjtTexture.mjTEXTURE_2D, builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
                      rgb1=[0.59, 0.63, 0.59], rgb2=[0.47, 0.51, 0.47], width=256, height=256)
        mat = s.add_material(name="wbc_ground")
        mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "wbc_checker"
        mat.texrepeat = [0.5, 0.5]  # texuniform: repeats per metre; the checker has 2×2 cells: 1 m cells
        mat.texuniform = True
        return "wbc_ground"

    def _static_geom(self, g, friction: float) -> None:
        g.contype, g.conaffinity = _STATIC_CONTYPE, _STATIC_CONAFFINITY
        g.condim = CONTACT["condim"]
        g.priority = 1
        g.friction = [float(friction), 0.0, 0.0]
        g.solref = CONTACT["solref"][:2]
        g.solimp = CONTACT["solimp"]

    def _compile(self, first: bool = False) -> None:
        try:
            if first:
                self.mj = self.spec.compile()
                self.data = mujoco.MjData(self.mj)
            else:
                self.mj, self.data = self.spec.recompile(self.mj, self.data)
        except ValueError as exc:
            raise WbcError(f"MuJoCo cannot compile the model of {self.robot.urdf_path}: {exc}") from None
        self._dirty = False
        self._kin = mujoco.MjData(self.mj)
        self._kin_step = -1
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if not first:
            self._index_statics()
            mujoco.mj_forward(self.mj, self.data)
            self._contact_cache_step = -1

    def _ensure_compiled(self) -> None:
        if self._dirty:
            self._compile()

    # ----------------------------------------------------------------- indexing
    def _index_links(self) -> None:
        m = self.mj
        root = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, self.base_link_name)
        self._root_body = root
        # robot bodies: the root's subtree, MuJoCo orders parents before children
        bodies = [b for b in range(m.nbody) if b == root or self._is_below(b, root)]
        self._robot_bodies = bodies
        self.link_index: dict[str, int] = {}
        self._link_body: dict[int, int] = {}
        for k, b in enumerate(bodies):
            idx = k - 1  # the base is -1 as in PyBullet
            self.link_index[mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b)] = idx
            self._link_body[idx] = b
        self._body_link = {b: i for i, b in self._link_body.items()}
        self.num_links = len(bodies) - 1
        self._parent = {i: self._body_link.get(int(m.body_parentid[b]), -1) for i, b in self._link_body.items()}
        root_of = {}
        for i in sorted(self._link_body):  # parents before children
            b = self._link_body[i]
            root_of[i] = i if (i == -1 or m.body_jntnum[b] > 0) else root_of[self._parent[i]]
        self._cluster_root = root_of
        self._clusters: dict[int, tuple[int, ...]] = {}
        for j, r in root_of.items():
            self._clusters[r] = self._clusters.get(r, ()) + (j,)
        self._index_statics()

    def _is_below(self, b: int, root: int) -> bool:
        p = int(self.mj.body_parentid[b])
        while p != 0:
            if p == root:
                return True
            p = int(self.mj.body_parentid[p])
        return False

    def _index_statics(self) -> None:
        """geom → robot link index (−2: not the robot) and geom → static id (−1: none)."""
        m = self.mj
        body_link = np.full(m.nbody, -2, dtype=int)
        for b, i in self._body_link.items():
            body_link[b] = i
        self._geom_link = body_link[m.geom_bodyid]
        self._geom_static = np.full(m.ngeom, -1, dtype=int)
        if self.ground is not None:
            gid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "ground")
            if gid >= 0:
                self._geom_static[gid] = 0
        for sid, bname in self._statics.items():
            b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, bname)
            self._geom_static[m.geom_bodyid == b] = sid
        self._eq_ids = {cid: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, f"wbc_grasp_{cid}")
                        for cid in self._constraints}
        for cid, eq in self._eq_ids.items():  # the compiler fills anchors from the reference pose: ours
            m.eq_data[eq] = self._constraints[cid]["data"]

    def _check_against_model(self) -> None:
        model, m = self.model, self.mj
        urdf_links = {l.get("name") for l in ET.parse(self.robot.urdf_path).getroot().findall("link")}
        missing = urdf_links - set(self.link_index)
        if missing:
            raise WbcError(f"MuJoCo did not load links {sorted(missing)} of {self.robot.urdf_path}")
        self._pin_joints = []  # (idx_q, nq, idx_v, mj qposadr, mj dofadr)
        first = 2 if self.robot.floating_base else 1
        names = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j): j for j in range(m.njnt)}
        for jid in range(first, model.njoints):
            jm = model.joints[jid]
            name = model.names[jid]
            if jm.nv != 1:
                raise WbcError(f"joint {name!r} has {jm.nv} dofs: the plant maps 1-dof joints only")
            if name not in names:
                close = difflib.get_close_matches(name, [n for n in names if n], n=5, cutoff=0.5)
                raise UnknownFrameError(name, "MuJoCo " + self.robot.name, close)
            j = names[name]
            self._pin_joints.append((jm.idx_q, jm.nq, jm.idx_v, int(m.jnt_qposadr[j]), int(m.jnt_dofadr[j])))
        mapped = {self._pin_joints[k][3] for k in range(len(self._pin_joints))}
        extra = [n for n, j in names.items() if m.jnt_type[j] != mujoco.mjtJoint.mjJNT_FREE and m.jnt_qposadr[j] not in mapped]
        if extra:
            raise WbcError(f"MuJoCo joints {extra} are not in the Pinocchio model")
        self._one_dof = [k for k, jt in enumerate(self._pin_joints) if jt[1] == 1]
        self._one_dof_q = np.array([self._pin_joints[k][0] for k in self._one_dof], dtype=int)
        self._one_dof_qadr = np.array([self._pin_joints[k][3] for k in self._one_dof], dtype=int)
        self._continuous = [k for k, jt in enumerate(self._pin_joints) if jt[1] != 1]
        self._joint_v = np.array([jt[2] for jt in self._pin_joints], dtype=int)
        self._joint_dof = np.array([jt[4] for jt in self._pin_joints], dtype=int)
        by_name = {model.names[model.getJointId(n)]: n for n in self.robot.actuated_joint_names}
        dof_of = {model.names[model.getJointId(n)]: None for n in by_name}
        for (idx_q, nq, idx_v, qadr, dadr), jid in zip(self._pin_joints, range(first, model.njoints)):
            if model.names[jid] in dof_of:
                dof_of[model.names[jid]] = dadr
        self.actuated_dofs = np.array([dof_of[n] for n in self.robot.actuated_joint_names], dtype=int)
        self.actuated_indices = list(self.actuated_dofs)
        m_mj = float(sum(m.body_mass[b] for b in self._robot_bodies))
        m_pin = pin.computeTotalMass(model)
        if not self.robot.floating_base:  # the root's body is in Pinocchio's universe
            m_mj -= float(m.body_mass[self._root_body])
        if abs(m_mj - m_pin) > 1e-6 * max(1.0, m_pin):
            raise WbcError(f"MuJoCo mass {m_mj:.6f} kg differs from Pinocchio's {m_pin:.6f} kg")
        self.mass = m_pin
        if self.robot.floating_base:
            fj = int(m.body_jntadr[self._root_body])
            self._free_q, self._free_v = int(m.jnt_qposadr[fj]), int(m.jnt_dofadr[fj])

    # ----------------------------------------------------------------- links
    def _link(self, name) -> _LinkRef:
        ref = self._link_cache.get(name) if isinstance(name, str) else None
        if ref is None:
            ref = self._resolve_link(name)
            if isinstance(name, str):
                self._link_cache[name] = ref
        return ref

    def _resolve_link(self, name) -> _LinkRef:
        if isinstance(name, str) and name in self.link_index:
            return _LinkRef(name, self.link_index[name], pin.SE3.Identity())
        model = self.model
        if isinstance(name, str) and model.existFrame(name):
            frame = model.frames[model.getFrameId(name)]
            jid = frame.parentJoint
            if jid <= 1 and self.robot.floating_base or jid == 0:
                idx = -1
            else:
                jname = model.names[jid]
                b = int(self.mj.jnt_bodyid[mujoco.mj_name2id(self.mj, mujoco.mjtObj.mjOBJ_JOINT, jname)])
                idx = self._body_link[b]
            return _LinkRef(name, idx, frame.placement)
        names = list(self.link_index) + [f.name for f in model.frames]
        raise UnknownFrameError(str(name), self.robot.name,
                                difflib.get_close_matches(str(name), sorted(set(names)), n=5, cutoff=0.4))

    def _kinematics(self):
        """An MjData holding the forward kinematics of the current state. ``self.data``'s
        ``xpos``/``xmat`` after ``mj_step`` are those of the state the step started from (with
        which its contacts and constraint forces were computed); the plant's placements are
        those of the state after the step, as PyBullet's are. Recomputed once per step."""
        if self._kin_step != self.n_steps:
            k = self._kin
            k.qpos[:] = self.data.qpos
            mujoco.mj_kinematics(self.mj, k)
            self._kin_step = self.n_steps
        return self._kin

    def _body_frame(self, index: int) -> pin.SE3:
        b = self._link_body[index]
        k = self._kinematics()
        return pin.SE3(k.xmat[b].reshape(3, 3).copy(), k.xpos[b].copy())

    def link_origin(self, link) -> pin.SE3:
        """World placement of a URDF link frame (or of a Pinocchio frame on it)."""
        self._ensure_compiled()
        ref = link if isinstance(link, _LinkRef) else self._link(link)
        return self._body_frame(ref.index) * ref.offset

    # ----------------------------------------------------------------- state
    def reset(self, q, v=None) -> None:
        """Set the base and joints from Pinocchio's ``q`` (nq) and ``v`` (nv, default 0)."""
        self._ensure_compiled()
        self._contact_cache_step = -1
        model, m, d = self.model, self.mj, self.data
        q = check_vector("q", q, model.nq).copy()
        v = np.zeros(model.nv) if v is None else check_vector("v", v, model.nv)
        if self.robot.floating_base:
            nquat = np.linalg.norm(q[3:7])
            if nquat < 1e-9:
                raise WbcError("q[3:7] must be a unit quaternion (x, y, z, w)")
            q[3:7] /= nquat
            a, b = self._free_q, self._free_v
            d.qpos[a:a + 3] = q[:3]
            d.qpos[a + 3:a + 7] = [q[6], q[3], q[4], q[5]]
            R = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
            if self.fixed_base:
                d.qvel[b:b + 6] = 0.0
                self._fixed_pose = q[:7].copy()
            else:
                d.qvel[b:b + 3] = R @ v[0:3]
                d.qvel[b + 3:b + 6] = v[3:6]
        for idx_q, nq, idx_v, qadr, dadr in self._pin_joints:
            d.qpos[qadr] = q[idx_q] if nq == 1 else math.atan2(q[idx_q + 1], q[idx_q])
            d.qvel[dadr] = v[idx_v]
        d.qacc_warmstart[:] = 0.0
        mujoco.mj_forward(m, d)
        self._kin_step = -1

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """``(q, v)`` in Pinocchio's conventions: the exact inverse of :meth:`reset`."""
        self._ensure_compiled()
        model, d = self.model, self.data
        q = np.zeros(model.nq)
        v = np.zeros(model.nv)
        if self.robot.floating_base:
            a, b = self._free_q, self._free_v
            qp = d.qpos
            q[0:3] = qp[a:a + 3]
            q[3:6] = qp[a + 4:a + 7]
            q[6] = qp[a + 3]
            w, x, y, z = qp[a + 3:a + 7].tolist()  # the base's rotation after the step (xmat: before)
            n2 = w * w + x * x + y * y + z * z
            s = 2.0 / n2
            R = np.array([[1 - s * (y * y + z * z), s * (x * y - z * w), s * (x * z + y * w)],
                          [s * (x * y + z * w), 1 - s * (x * x + z * z), s * (y * z - x * w)],
                          [s * (x * z - y * w), s * (y * z + x * w), 1 - s * (x * x + y * y)]])
            v[0:3] = R.T @ d.qvel[b:b + 3]
            v[3:6] = d.qvel[b + 3:b + 6]
        q[self._one_dof_q] = d.qpos[self._one_dof_qadr]
        for k in self._continuous:
            idx_q, _, _, qadr, _ = self._pin_joints[k]
            q[idx_q], q[idx_q + 1] = math.cos(d.qpos[qadr]), math.sin(d.qpos[qadr])
        v[self._joint_v] = d.qvel[self._joint_dof]
        return q, v

    # ----------------------------------------------------------------- stepping
    def step(self, tau_k) -> None:
        """Apply τ^k and the active pushes for one ``dt``. Raises DimensionError / NonFiniteError."""
        self._ensure_compiled()
        k = len(self.actuated_dofs)
        tau = np.asarray(tau_k, dtype=float)
        if tau.ndim != 1 or tau.shape[0] != k:
            raise DimensionError(f"tau_k must be a vector of size k = {k} "
                                 f"(robot.actuated_joint_names order), got shape {tau.shape}")
        if not math.isfinite(tau @ tau) and not np.all(np.isfinite(tau)):
            bad = np.flatnonzero(~np.isfinite(tau))
            names = [self.robot.actuated_joint_names[i] for i in bad[:5]]
            raise NonFiniteError(f"tau_k has NaN or inf at indices {bad.tolist()} ({', '.join(names)}); "
                                 "nothing was sent to MuJoCo")
        m, d = self.mj, self.data
        d.qfrc_applied[:] = 0.0
        d.qfrc_applied[self.actuated_dofs] = tau
        d.xfrc_applied[:] = 0.0
        eps = 1e-6 * self.dt
        for push in self._pushes:
            if push.active(self.time, eps):
                b = self._link_body[push.link_index]
                point = (self._body_frame(push.link_index) * push.offset).translation
                d.xfrc_applied[b, :3] += push.force
                d.xfrc_applied[b, 3:] += np.cross(point - self._kinematics().xipos[b], push.force)
        if self.fixed_base and self.robot.floating_base:
            self._hold_base()
        mujoco.mj_step(m, d)
        if self.fixed_base and self.robot.floating_base:
            self._hold_base()
        self.n_steps += 1
        self.time = self.n_steps * self.dt
        if self._pushes:
            self._pushes = [p for p in self._pushes if self.time < p.start + p.duration - eps]

    def _hold_base(self) -> None:
        """A fixed base: the free joint kept at the reset pose (position and zero velocity)."""
        a, b, q = self._free_q, self._free_v, self._fixed_pose
        self.data.qpos[a:a + 3] = q[:3]
        self.data.qpos[a + 3:a + 7] = [q[6], q[3], q[4], q[5]]
        self.data.qvel[b:b + 6] = 0.0

    # ----------------------------------------------------------------- contacts
    def _contact_arrays(self):
        """This step's robot–environment contacts: (robot link index (n,), contact point (n, 3),
        normal force (n,), friction force ON the robot (n, 3), total force ON the robot (n, 3),
        static id of the environment (n,)), world frame."""
        if self._contact_cache_step == self.n_steps:
            return self._contact_cache
        self._ensure_compiled()
        m, d = self.mj, self.data
        n = d.ncon
        keep = None
        if n:
            con = d.contact
            links = self._geom_link[con.geom[:n]]
            robot = links >= -1
            keep = np.flatnonzero((robot[:, 0] != robot[:, 1]) & (con.efc_address[:n] >= 0))
        if keep is not None and keep.size:
            con = d.contact
            C = con.frame[keep].reshape(-1, 3, 3)  # rows: normal (geom1 → geom2), two tangents
            adr = con.efc_address[keep]
            dim = con.dim[keep]
            if m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC and np.all(dim == 3):  # efc_force: (normal, t1, t2)
                f3 = d.efc_force[adr[:, None] + np.arange(3)]
            else:
                f6 = np.zeros(6)
                f3 = np.empty((keep.size, 3))
                for r, i in enumerate(keep):
                    mujoco.mj_contactForce(m, d, int(i), f6)
                    f3[r] = f6[:3]
            robot_second = robot[keep, 1]  # the robot is geom2: it receives +f
            sign = np.where(robot_second, 1.0, -1.0)
            tot = sign[:, None] * np.einsum("nij,ni->nj", C, f3)
            fn = f3[:, 0].copy()
            fr = tot - (sign[:, None] * C[:, 0, :]) * fn[:, None]
            li = np.where(robot_second, links[keep, 1], links[keep, 0])
            statics = self._geom_static[con.geom[keep]]
            env = np.where(robot_second, statics[:, 0], statics[:, 1])
            P = con.pos[keep].copy()
            dist = con.dist[keep].copy()
            normal = sign[:, None] * C[:, 0, :]  # ON the robot: from the environment to the robot
        else:
            z = np.zeros((0, 3))
            li, P, fn, fr, tot, env = np.zeros(0, dtype=int), z, np.zeros(0), z, z, np.zeros(0, dtype=int)
            dist, normal = np.zeros(0), z
        self._contact_extra = (dist, normal)
        self._contact_cache = (li, P, fn, fr, tot, env)
        self._contact_cache_step = self.n_steps
        return self._contact_cache

    def _robot_contacts(self, link=None):
        li, P, fn, fr, total, _ = self._contact_arrays()
        if link is not None:
            ref = link if isinstance(link, _LinkRef) else self._link(link)
            keep = self._cluster_mask(ref.index)[li + 1]
            li, P, fn, fr, total = li[keep], P[keep], fn[keep], fr[keep], total[keep]
        return [(int(li[i]), P[i], float(fn[i]), fr[i], total[i]) for i in range(len(li))]

    def contact_wrench(self, link, frame_placement: pin.SE3 | None = None) -> np.ndarray:
        """Total wrench ``[f; m]`` the environment applies ON the rigid body of ``link`` (last
        step), at the origin and in the axes of ``frame_placement`` (default: the link's frame)."""
        ref = self._link(link)
        M = self.link_origin(ref) if frame_placement is None else frame_placement
        li, P, _, _, F, _ = self._contact_arrays()
        return wrench_at(P, F, self._cluster_mask(ref.index)[li + 1], M.translation, M.rotation)

    def contact_snapshot(self):
        """This step's parsed contact arrays (link index, point, normal force, friction, total
        force ON the robot), fresh objects every step, for the logger."""
        return self._contact_arrays()[:5]

    def contact_list(self, body: int | None = None) -> list[tuple[str, int, float]]:
        """Every robot–environment contact point of the last step: ``(robot link name, static
        id of the environment (0: the ground), normal force N)``; only those with the static
        body ``body`` when given."""
        li, _, fn, _, _, env = self._contact_arrays()
        names = self._link_names()
        return [(names[int(li[i])], int(env[i]), float(fn[i])) for i in range(len(li)) if body is None or env[i] == body]

    def raw_contact_points(self):
        """This step's robot–environment contact points in the layout of PyBullet's
        ``getContactPoints(bodyA=robot)`` tuples (the contract of
        :meth:`sims.plant.PyBulletPlant.raw_contact_points`): ``(0, robot id, static id of the
        environment, robot link index, -1, point, point, normal ON the robot, signed distance
        (MuJoCo's ``dist``, < 0 penetrating), normal force)``; a fresh list every step, so a
        logger may keep it by reference."""
        li, P, fn, _, _, env = self._contact_arrays()
        dist, normal = self._contact_extra
        b = self.body
        return [(0, b, int(env[i]), int(li[i]), -1, P[i], P[i], normal[i], float(dist[i]), float(fn[i]))
                for i in range(len(li))]

    def closest_distance(self, bodies, exclude_links=(), horizon: float = 0.15) -> float:
        """Smallest signed distance (m, < 0: penetrating) between the static ``bodies`` and the
        robot's links not in ``exclude_links`` (link indices), searched within ``horizon``
        (farther counts as ``horizon``): ``mj_geomDistance`` over the geom pairs whose bounding
        spheres come within ``horizon``, at the current state."""
        self._ensure_compiled()
        m = self.mj
        exclude = set(int(i) for i in exclude_links)
        robot = [g for g in np.flatnonzero(self._geom_link >= -1)
                 if int(self._geom_link[g]) not in exclude and (m.geom_contype[g] or m.geom_conaffinity[g])]
        env = np.flatnonzero(np.isin(self._geom_static, np.asarray(list(bodies), dtype=int)))
        best = float(horizon)
        if not robot or not env.size:
            return best
        kin = self._kinematics()
        R = np.asarray(robot)
        for e in env:
            gap = np.linalg.norm(kin.geom_xpos[R] - kin.geom_xpos[e], axis=1) - m.geom_rbound[R] - m.geom_rbound[e]
            for g in R[gap < best]:
                best = min(best, float(mujoco.mj_geomDistance(m, kin, int(g), int(e), best, None)))
        return best

    def _link_names(self) -> dict[int, str]:
        if not hasattr(self, "_names_by_index"):
            self._names_by_index = {i: n for n, i in self.link_index.items()}
        return self._names_by_index

    def total_contact_force(self) -> np.ndarray:
        """Sum of all environment contact forces on the robot (world, N)."""
        return self._contact_arrays()[4].sum(axis=0) if len(self._contact_arrays()[0]) else np.zeros(3)

    # ----------------------------------------------------------------- static world
    def _new_static(self, position, orientation):
        pos = check_vector("position", position, 3)
        orn = check_vector("orientation", orientation, 4)
        if not np.linalg.norm(orn) > 1e-9:
            raise WbcError(f"orientation must be a unit quaternion (x, y, z, w), got {orn}")
        sid = 2 + len(self._statics)
        name = f"wbc_static_{sid}"
        body = self.spec.worldbody.add_body(name=name, pos=pos.tolist(), quat=_quat_wxyz(orn))
        self._statics[sid] = name
        self.static_bodies.append(sid)
        self._dirty = True
        return sid, body

    def static_scene(self) -> list[dict]:
        """The ground and the static bodies' shapes in the world, as the replay viewer records
        them (``sims.viewer.record.static_scene``): kind, world position, quaternion (x, y, z,
        w), colour, box ``size`` (full extents) or cylinder ``length`` and ``radius``."""
        self._ensure_compiled()
        m = self.mj
        out = []
        if self.ground is not None:
            out.append({"kind": "ground", "position": [0.0, 0.0, 0.0], "quaternion": [0.0, 0.0, 0.0, 1.0]})
        kinds = {int(mujoco.mjtGeom.mjGEOM_BOX): "box", int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
                 int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere"}
        for sid, name in self._statics.items():
            bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)
            for gid in np.flatnonzero(m.geom_bodyid == bid):
                kind = kinds.get(int(m.geom_type[gid]))
                if kind is None:
                    continue
                p, q = np.zeros(3), np.zeros(4)
                mujoco.mju_mulPose(p, q, m.body_pos[bid], m.body_quat[bid], m.geom_pos[gid], m.geom_quat[gid])
                size = m.geom_size[gid]
                d = {"kind": kind, "body": int(sid), "position": p.tolist(), "quaternion": [q[1], q[2], q[3], q[0]],
                     "rgba": m.geom_rgba[gid].tolist()}
                if kind == "box":
                    d["size"] = (2.0 * size).tolist()
                elif kind == "cylinder":
                    d["length"], d["radius"] = float(2.0 * size[1]), float(size[0])
                else:
                    d["radius"] = float(size[0])
                out.append(d)
        return out

    def add_box(self, half_extents, position, orientation_quat=(0.0, 0.0, 0.0, 1.0), friction: float = 1.0,
                color=(0.7, 0.55, 0.35, 1.0)) -> int:
        """A static box (collision + visual); returns its id."""
        he = check_vector("half_extents", half_extents, 3)
        sid, body = self._new_static(position, orientation_quat)
        g = body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=he.tolist(), rgba=list(color))
        self._static_geom(g, friction)
        return sid

    def add_cylinder(self, radius: float, length: float, position, orientation=(0.0, 0.0, 0.0, 1.0),
                     friction: float = 1.0, color=(0.6, 0.6, 0.65, 1.0), segments: int = 1) -> int:
        """A static cylinder along its local z axis; ``segments`` > 1 makes its collision a row
        of that many short cylinders (as the PyBullet plant does for a ladder rung); returns its id."""
        sid, body = self._new_static(position, orientation)
        n = max(1, int(segments))
        seg = float(length) / n
        for k in range(n):
            z = (k + 0.5) * seg - float(length) / 2
            g = body.add_geom(type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[float(radius), seg / 2, 0], pos=[0, 0, z],
                              rgba=list(color))
            self._static_geom(g, friction)
        return sid

    def set_friction(self, body_or_link, mu: float) -> None:
        """Friction of a static body (int id, e.g. ``plant.ground``) or of a robot link (name):
        a static surface's coefficient is the contact's (it has the higher priority); a robot
        link's applies against surfaces of the same priority only, i.e. none, so it is refused."""
        if not isinstance(body_or_link, (int, np.integer)) or int(body_or_link) == self.body:
            raise WbcError("the MuJoCo plant sets the friction of static surfaces (the contact uses theirs); "
                           f"got {body_or_link!r}")
        sid = int(body_or_link)
        if sid == 0 and self.ground is not None:
            geoms = [self.spec.geom("ground")]
        elif sid in self._statics:
            geoms = list(self.spec.body(self._statics[sid]).geoms)
        else:
            raise WbcError(f"no static body with id {sid}; known: {[0] * (self.ground is not None) + sorted(self._statics)}")
        for g in geoms:
            g.friction = [float(mu), 0.0, 0.0]
        self._ensure_compiled()
        ids = np.flatnonzero(self._geom_static == sid)
        self.mj.geom_friction[ids, 0] = float(mu)  # no recompile: a model field read every step

    def set_collision(self, link, body: int, enabled: bool) -> None:
        """Enable/disable contacts between the rigid body of ``link`` and the static ``body``."""
        ref = self._link(link)
        if int(body) not in self._statics:
            raise WbcError(f"set_collision: no static body with id {body} (the ground cannot be filtered here)")
        for li in self._clusters[self._cluster_root[ref.index]]:
            b1 = mujoco.mj_id2name(self.mj, mujoco.mjtObj.mjOBJ_BODY, self._link_body[li])
            key = (b1, self._statics[int(body)])
            if not enabled and key not in self._excludes:
                self._excludes[key] = self.spec.add_exclude(bodyname1=key[0], bodyname2=key[1])
                self._dirty = True
            elif enabled and key in self._excludes:
                self.spec.delete(self._excludes.pop(key))
                self._dirty = True

    # ----------------------------------------------------------------- mass properties
    def scale_masses(self, scale: float) -> None:
        """Every robot link's mass and inertia × ``scale`` (> 0); Pinocchio's model is unchanged."""
        if not scale > 0:
            raise WbcError(f"mass scale must be positive, got {scale}")
        for b in self._robot_bodies:
            sb = self.spec.body(mujoco.mj_id2name(self.mj, mujoco.mjtObj.mjOBJ_BODY, b))
            sb.mass = float(sb.mass) * scale
            if sb.fullinertia is not None and np.any(np.isfinite(sb.fullinertia)) and not np.all(np.asarray(sb.fullinertia) == 0):
                sb.fullinertia = (np.asarray(sb.fullinertia, float) * scale).tolist()
            sb.inertia = (np.asarray(sb.inertia, float) * scale).tolist()
        self.mj.body_mass[self._robot_bodies] *= scale
        self.mj.body_inertia[self._robot_bodies] *= scale
        self.mass *= scale
        self._model_changed()

    def shift_com(self, link: str, offset_xyz) -> None:
        """Move the centre of mass of ``link`` (a URDF link) by ``offset_xyz`` (m, in the link
        frame), its inertia about the COM unchanged; Pinocchio's model is unchanged."""
        off = check_vector("offset_xyz", offset_xyz, 3)
        if link not in self.link_index:
            raise UnknownFrameError(str(link), self.robot.name,
                                    difflib.get_close_matches(str(link), list(self.link_index), n=5, cutoff=0.4))
        b = self._link_body[self.link_index[link]]
        sb = self.spec.body(link)
        sb.ipos = (np.asarray(sb.ipos, float) + off).tolist()
        self.mj.body_ipos[b] += off
        self._model_changed()

    def _model_changed(self) -> None:
        """Derived model constants after a mass edit (mj_setConst works at qpos0: the state is kept)."""
        d = self.data
        qpos, qvel = d.qpos.copy(), d.qvel.copy()
        mujoco.mj_setConst(self.mj, d)
        d.qpos[:], d.qvel[:] = qpos, qvel
        mujoco.mj_forward(self.mj, d)
        self._kin_step = self._contact_cache_step = -1

    # ----------------------------------------------------------------- grasps
    def grasp(self, link, body_id: int | None = None, *, point_world=None, kind: str = "fixed",
              max_force: float = 1e5, collide: bool = False) -> int:
        """Weld ``link`` to the static body ``body_id`` (None: the world) at their current
        relative pose (a MuJoCo ``weld`` equality; ``kind="point"``: a ``connect``, 3-D); returns
        an id for :meth:`release` / :meth:`constraint_force`. Static bodies do not move, so the
        weld is to the world in both cases. ``max_force`` is not enforced (MuJoCo's equality
        constraints are soft, not capped). Unless ``collide``, contacts between ``body_id`` and
        the link's rigid body and every link distal to it are disabled while the grasp lasts."""
        ref = self._link(link)
        if kind not in ("fixed", "point"):
            raise WbcError(f"grasp kind must be 'fixed' or 'point', got {kind!r}")
        if body_id is not None and int(body_id) not in self._statics and int(body_id) != 0:
            raise WbcError(f"grasp: no static body with id {body_id}")
        self._ensure_compiled()
        X = self.link_origin(ref)
        if point_world is not None:
            X = pin.SE3(X.rotation, check_vector("point_world", point_world, 3))
        b = self._link_body[ref.index]
        B = self._body_frame(ref.index)  # MuJoCo body frame = URDF link frame
        rel = B.inverse() * X  # the grasp frame in the body frame
        bname = mujoco.mj_id2name(self.mj, mujoco.mjtObj.mjOBJ_BODY, b)
        cid = self._next_constraint
        self._next_constraint += 1
        if kind == "fixed":
            # weld data: the grasp point in body2's frame (the world), the same point in body1's
            # frame (the link), the orientation of body2 in body1 (the link's current one, inverted)
            qxyzw = pin.Quaternion(B.rotation.T).coeffs()
            data = np.zeros(12)
            data[0:3] = X.translation
            data[3:6] = rel.translation
            data[6:10] = [qxyzw[3], qxyzw[0], qxyzw[1], qxyzw[2]]
            data[10] = 1.0
            eq = self.spec.add_equality(name=f"wbc_grasp_{cid}", type=mujoco.mjtEq.mjEQ_WELD,
                                        objtype=mujoco.mjtObj.mjOBJ_BODY, name1=bname, name2="world", data=data.tolist())
        else:
            data = np.zeros(12)
            data[0:3] = rel.translation
            data[3:6] = X.translation
            data[10] = 1.0
            eq = self.spec.add_equality(name=f"wbc_grasp_{cid}", type=mujoco.mjtEq.mjEQ_CONNECT,
                                        objtype=mujoco.mjtObj.mjOBJ_BODY, name1=bname, name2="world", data=data.tolist())
        eq.solref = [max(CONTACT["weld_timeconst"], 2.0 * self.dt), 1.0]
        eq.solimp = CONTACT["weld_solimp"]
        filtered = []
        if not collide and body_id is not None and int(body_id) in self._statics:
            for li in self._distal_links(ref.index):
                key = (mujoco.mj_id2name(self.mj, mujoco.mjtObj.mjOBJ_BODY, self._link_body[li]), self._statics[int(body_id)])
                if key not in self._excludes:
                    self._excludes[key] = self.spec.add_exclude(bodyname1=key[0], bodyname2=key[1])
                    filtered.append(key)
        self._constraints[cid] = {"link": ref, "body": body_id, "kind": kind, "spec": eq, "filtered": filtered, "data": data,
                                  "offset": self.link_origin(ref).inverse() * X, "point_body": rel.translation}
        self._dirty = True
        return cid

    def _distal_links(self, index: int) -> list[int]:
        root = self._cluster_root[index]
        out = [root]
        for j in sorted(self._link_body):
            if j != root and self._parent.get(j) in out:
                out.append(j)
        return out

    def release(self, constraint_id: int) -> None:
        """Remove a grasp made by :meth:`grasp` (and re-enable its contacts)."""
        info = self._grasp_info(constraint_id)
        self.spec.delete(info["spec"])
        for key in info["filtered"]:
            self.spec.delete(self._excludes.pop(key))
        del self._constraints[constraint_id]
        self._dirty = True

    def constraint_force(self, constraint_id: int) -> np.ndarray:
        """What the grasp applied ON the robot link during the last step, world frame: ``[f; m]``
        (moment about the grasp point) for a fixed grasp, ``f`` for a point grasp. Computed from
        the equality's constraint forces: their generalised force Jᵀλ equals J_pᵀ f + J_ωᵀ m of
        the grasp point's Jacobians (least squares)."""
        info = self._grasp_info(constraint_id)
        self._ensure_compiled()
        m, d = self.mj, self.data
        eq = self._eq_ids.get(constraint_id, -1)
        rows = np.flatnonzero((d.efc_type[:d.nefc] == mujoco.mjtConstraint.mjCNSTR_EQUALITY) & (d.efc_id[:d.nefc] == eq))
        lam = np.zeros(d.nefc)
        lam[rows] = d.efc_force[rows]
        qfrc = np.zeros(m.nv)
        mujoco.mj_mulJacTVec(m, d, qfrc, lam)
        b = self._link_body[info["link"].index]
        # the grasp point at the state the step started from: the one of efc_J and efc_force
        p = d.xpos[b] + d.xmat[b].reshape(3, 3) @ info["point_body"]
        jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        mujoco.mj_jac(m, d, jp, jr, p, b)
        if info["kind"] == "point":
            return np.linalg.lstsq(jp.T, qfrc, rcond=None)[0]
        w = np.linalg.lstsq(np.vstack([jp, jr]).T, qfrc, rcond=None)[0]
        return w

    def constraint_state(self, constraint_id: int) -> np.ndarray:
        """A grasp's last-step force in the layout of PyBullet's raw ``getConstraintState``
        (the contract of :meth:`sims.plant.PyBulletPlant.constraint_state`), so that
        :func:`sims.plant.grasp_wrench` with the grasp frame's rotation turns it back into
        :meth:`constraint_force`: a fixed grasp ``[f (world); m in the grasp frame's axes]``
        (6), a point grasp ``-f`` (3)."""
        info = self._grasp_info(constraint_id)
        w = self.constraint_force(constraint_id)
        if info["kind"] == "point":
            return -w
        R = (self.link_origin(info["link"]) * info["offset"]).rotation
        return np.concatenate([w[:3], R.T @ w[3:6]])

    # ----------------------------------------------------------------- rendering
    def render(self, width: int = 320, height: int = 240, target=None, distance: float = 3.0,
               yaw: float = 45.0, pitch: float = -15.0, fov: float = 50.0) -> np.ndarray:
        """An RGB ``(height, width, 3)`` uint8 image from MuJoCo's offscreen renderer (OpenGL
        through ``MUJOCO_GL``: egl or osmesa), camera as in the PyBullet plant (yaw about z
        from the +y axis, pitch, distance to ``target``, default the base)."""
        self._ensure_compiled()
        if self._renderer is None or self._renderer_size != (int(width), int(height)):
            if self._renderer is not None:
                self._renderer.close()
            try:
                self._renderer = mujoco.Renderer(self.mj, int(height), int(width))
            except (RuntimeError, AttributeError, ImportError, OSError, ValueError) as exc:  # no GL backend
                raise WbcError(f"MuJoCo's offscreen renderer failed (MUJOCO_GL={os.environ.get('MUJOCO_GL')}): {exc}; "
                               "install an OpenGL backend (Debian: libegl-mesa0 for egl, libosmesa6 for osmesa)") from None
            self._renderer_size = (int(width), int(height))
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        kin = self._kinematics()
        cam.lookat[:] = kin.xpos[self._root_body] if target is None else np.asarray(target, float)
        cam.distance = float(distance)
        cam.azimuth = float(yaw) - 90.0  # PyBullet's yaw 0 looks along +y, MuJoCo's azimuth 0 along +x
        cam.elevation = float(pitch)
        self.mj.vis.global_.fovy = float(fov)
        self._renderer.update_scene(kin, cam)
        return np.ascontiguousarray(self._renderer.render()[:, :, :3])

    # ----------------------------------------------------------------- lifetime
    @property
    def closed(self) -> bool:
        return self._closed

    def close(self) -> None:
        self._closed = True
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __repr__(self) -> str:
        return f"MuJoCoPlant({self.robot.name!r}, dt={self.dt}, t={self.time:.3f}, links={self.num_links + 1})"
