"""Walking while cleaning a window (§V-E, Fig. 9): hybrid motion/force control of a hand.

The walking part is :class:`~sims.behaviours.walk.Walk` unchanged; this behaviour adds the
window, the cleaning hand (a sponge, a 1-D sliding normal contact with the glass's friction in
its force model), the hybrid in-plane position / normal force tasks and a clock (settle, reach,
compliant approach, press, wipe, walk). The design, the scene's geometry, the timeline and the
metrics are in docs/behaviours.md, "Window cleaning: the design".
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

import wbc
from contacts import Contact
from tasks import ContactForceTask, FrameOrientationTask, FramePositionTask, MotionTask, PostureTask
from wbc.robot import WORLD_ALIGNED

from ..gait import min_jerk
from .walk import MIN_ACTIVATION, Walk, smoothstep

#: Per-robot geometry of the cleaning task (lengths in m).
WINDOW_DEFAULTS = {
    "talos": {
        "tip_offset": 0.152,  # fingertips' end below gripper_<side>_base_link (collision meshes)
        # the wiping sponge held between the open fingertips (which are 9.2 cm apart, their
        # ends 0.152 m below the gripper frame): a ball of this radius centred on the gripper's
        # axis at this depth, reaching 2.85 cm beyond the fingertips
        "sponge_radius": 0.045,
        "sponge_centre": 0.135,
        "window_distance": 0.68,  # glass plane from the feet midpoint, sideways
        "hand_ahead": 0.0,  # wiping centre ahead of the feet midpoint
        "hand_height": 1.10,  # wiping centre above the ground
        "torso_joint": "torso_1_joint",  # chest yaw, turned toward the window (IK variable)
        "max_torso_yaw": 0.6,  # rad
        # IK seed (right side): torso yaw, arm_right_1..7 (chest turned 35° to the window,
        # elbow bent ~95°, forearm forward-outward, wrist bent toward the glass)
        "seed": (-0.61, -0.18, -0.34, 0.27, -1.69, -0.73, -1.04, -0.35),
        # mirror signs of the seed for the left side (yaw/roll joints flip, pitch joints keep)
        "mirror": (-1, -1, -1, -1, 1, -1, -1, 1),
    },
}

#: Gains and weights of the cleaning hand (QP soft tasks; Walk's own tasks are unchanged).
WINDOW_GAINS = {
    "reach": {"kp": 100.0, "weight": 1.0},  # arm joint trajectory to the pre-contact posture
    "approach": {"kp": 30.0, "weight": 10.0},  # §IV compliant approach: very low position gain
    "wipe": {"kp": 400.0, "weight": 10.0},  # in-plane motion while in contact
    "hand_orientation": {"kp": 100.0, "weight": 1.0},
    "arm_posture": {"kp": 25.0, "weight": 0.1},  # the arm's null space while in contact
    "force": {"weight": 1.0},
    "foot_shear": {"weight": 1e-3},  # double-support internal shear (see FootShearTask)
}

PHASES = ("settle", "reach", "approach", "press", "wipe", "walk", "end")

#: Below this sliding speed [m/s] the modelled friction fades linearly to 0 (Coulomb's law
#: regularised: at the start of the wiping, the plant's friction is partly static).
SLIP_EPS = 0.005

#: The hand counts as loaded (for the friction-use statistic) above this normal force [N].
LOADED = 5.0


# ============================================================================ contact
class NormalContact(Contact):
    """A 1-D unilateral contact: only the normal motion of a point is constrained, optionally
    with the kinetic (Coulomb) friction of the sliding point in its force.

    The frame's origin may slide freely in the contact plane; along the fixed world direction
    ``normal`` (the environment's outward normal, pointing into the robot) its acceleration is
    constrained, ``nᵀ(J_p q̈ + J̇_p q̇) = −damping · nᵀ ṗ`` (``damping`` = 0: the rigid contact of
    the paper; > 0 damps a residual normal velocity). One force component ``Fz`` = nᵀ f, the
    force of the robot on the environment along n (pushing: Fz < 0), with the conditions
    ``a f_min ≤ −Fz ≤ a f_max`` (``a`` the §IV activation).

    ``friction`` = 0: no friction, tangential forces are outside the model. ``friction`` = μ > 0:
    a *sliding* contact. The glass then pushes on the robot with −Fz n and rubs it with the
    kinetic friction μ Fz ŝ against the sliding velocity of the touching point (ŝ its in-plane
    velocity over max(|v|, ``slip_eps``): Coulomb's law, regularised at rest), so the force of
    the robot on the environment is f = Fz (n − μ ŝ), applied at the touching point, ``offset``
    along −n from the frame's origin (a ball's centre: its radius). In eq. (2) the force enters
    through J_fᵀ Fz, J_f = nᵀ J_p − μ ŝᵀ J_t (J_t the touching point's Jacobian); the contact's
    one row must both carry the force and state the constraint, so the row is J_f and its drift
    is chosen so that J_f q̈ + drift = 0 is the normal constraint when the touching point's
    tangential acceleration is ``expected_acceleration`` (world; the behaviour sets its path's),
    nᵀ p̈ = μ ŝᵀ(p̈_t − expected) instead of 0: small, and 0 along a path at constant speed.
    The friction is then in the controller's model instead of a disturbance for the feedback
    of the other tasks to reject (through the arm's dynamics, the wrist's above all).
    """

    rows = (2,)
    component_names = ("Fz",)
    kind = "normal"

    def __init__(self, frame: str, normal, *, f_min: float = 1.0, f_max: float = 200.0, damping: float = 0.0,
                 friction: float = 0.0, offset: float = 0.0, slip_eps: float = 0.01, **kwargs):
        n = np.asarray(normal, dtype=float).reshape(3)
        if not np.linalg.norm(n) > 0:
            raise wbc.WbcError(f"{frame}: the contact normal must be a non-zero 3-vector, got {normal}")
        if not (friction >= 0 and math.isfinite(friction)) or not slip_eps > 0:
            raise wbc.WbcError(f"{frame}: friction must be ≥ 0 and slip_eps > 0, got {friction}, {slip_eps}")
        kwargs.setdefault("mu", 1.0)
        super().__init__(frame, f_min=f_min, f_max=f_max, **kwargs)
        self.normal = tuple(float(x) for x in n / np.linalg.norm(n))  # a tuple: the QP caches blocks by value
        self.damping = float(damping)
        self.friction = float(friction)
        self.offset = float(offset)
        self.slip_eps = float(slip_eps)
        self.expected_acceleration = np.zeros(3)
        self.qdd_estimate = None
        self.slip_velocity = None

    def slip_direction(self, robot) -> np.ndarray:
        """ŝ: the sliding velocity over max(|v|, slip_eps) (|ŝ| ≤ 1); the velocity is
        ``slip_velocity`` if set (the commanded one: see :class:`Window`), else the touching
        point's, from the state."""
        n = np.asarray(self.normal)
        if self.slip_velocity is not None:
            v = np.array(self.slip_velocity, dtype=float)
        else:
            V = robot.frame_velocity(self.frame_id(robot), WORLD_ALIGNED)
            v = V[:3] + np.cross(V[3:], -self.offset * n)
        v -= (n @ v) * n
        return v / max(float(np.linalg.norm(v)), self.slip_eps)

    def jacobian(self, robot) -> np.ndarray:
        J = robot.frame_jacobian(self.frame_id(robot), WORLD_ALIGNED)
        n = np.asarray(self.normal)
        row = n @ J[:3]
        if self.friction:
            s = self.slip_direction(robot)
            # the touching point o = −offset n from the origin: v_t = v + ω × o, so
            # ŝᵀ J_t = ŝᵀ J_p + (o × ŝ)ᵀ J_ω
            row = row - self.friction * (s @ J[:3] + np.cross(-self.offset * n, s) @ J[3:])
        return row[None, :]

    def drift(self, robot) -> np.ndarray:
        n = np.asarray(self.normal)
        fid = self.frame_id(robot)
        d = robot.frame_drift(fid, WORLD_ALIGNED)[:3]
        a = n @ d
        if self.damping:
            a += self.damping * float(n @ robot.frame_velocity(fid, WORLD_ALIGNED)[:3])
        if self.friction:
            s = self.slip_direction(robot)
            if self.qdd_estimate is not None:  # ŝᵀ J_t q̈ as the controller's last q̈ makes it
                J = robot.frame_jacobian(fid, WORLD_ALIGNED)
                o = -self.offset * n
                a += self.friction * float((s @ J[:3] + np.cross(o, s) @ J[3:]) @ self.qdd_estimate)
            else:
                a += self.friction * float(s @ (self.expected_acceleration - d))
        return np.array([a])

    def friction_force(self, robot, Fz: float) -> np.ndarray:
        """The modelled friction part of f (robot on environment, world): −μ Fz ŝ."""
        if not self.friction:
            return np.zeros(3)
        return -self.friction * float(Fz) * self.slip_direction(robot)

    def inequalities(self):
        fmin, fmax = self.normal_bounds()
        rows, rhs = [[1.0], [-1.0]], [-fmin, fmax]  # Fz ≤ −a f_min, −Fz ≤ a f_max
        if not math.isfinite(fmax):
            rows, rhs = rows[:1], rhs[:1]
        return np.array(rows), np.array(rhs)

    def margins(self, f) -> dict[str, float]:
        """``normal`` (n − a f_min) and ``normal_max`` (a f_max − n), n = −Fz."""
        f = np.asarray(f, dtype=float).reshape(-1)
        n = -float(f[0])
        fmin, fmax = self.normal_bounds()
        return {"normal": n - fmin, "normal_max": fmax - n}

    def __repr__(self):
        fr = f", friction={self.friction:g}" if self.friction else ""
        return f"NormalContact({self.frame!r}, normal={self.normal}{fr})"


# ============================================================================ task
class PlanarPositionTask(MotionTask):
    """Position of a frame's origin along chosen world directions (the rows of ``axes``,
    orthonormal, m × 3): x = P p, with P = ``axes``, J = P J_p (LOCAL_WORLD_ALIGNED).
    Here the two tangent directions of the window: the motion half of hybrid control."""

    def __init__(self, frame: str, axes, *, name: str | None = None, **kwargs):
        P = np.atleast_2d(np.asarray(axes, dtype=float))
        if P.shape[1] != 3:
            raise wbc.WbcError(f"axes must be m x 3, got shape {P.shape}")
        super().__init__(name or f"{frame}_planar", P.shape[0], **kwargs)
        self.frame = frame
        self.P = P
        self.target = None  # a world point (3,)
        self._fid = None

    def bind(self, robot):
        self._fid = robot.frame_id(self.frame)
        return self

    def _frame(self, robot):
        if self._fid is None:
            self.bind(robot)
        return self._fid

    def set_target(self, point, velocity=None, acceleration=None) -> None:
        """World point (3,), velocity and acceleration (3,): only their in-plane parts count."""
        self.target = np.asarray(point, dtype=float).reshape(3).copy()
        self.set_velocity_reference(None if velocity is None else self.P @ np.asarray(velocity, float),
                                    None if acceleration is None else self.P @ np.asarray(acceleration, float))

    def error(self, robot):
        p = robot.frame_placement(self._frame(robot)).translation
        if self.target is None:
            self.target = p.copy()
        return self.P @ (self.target - p)

    def jacobian(self, robot):
        return self.P @ robot.frame_jacobian(self._frame(robot), WORLD_ALIGNED)[:3]

    def drift(self, robot):
        return self.P @ robot.frame_drift(self._frame(robot), WORLD_ALIGNED)[:3]

    def __repr__(self):
        return f"PlanarPositionTask({self.frame!r}, dim={self.dim}, kp={self.kp[0]:g}, weight={self.weight:g})"


class AxisTask(MotionTask):
    """Direction of a frame's z axis: it along the world unit vector ``axis`` (2 rows, the
    rotation's components on the rows of ``tangents``, an orthonormal 2 × 3 basis of the plane
    ⟂ ``axis``); the rotation about ``axis`` stays free. Error z × axis (the rotation vector
    taking z to ``axis``, exact in direction, sin of the angle in size), J = P J_ω.
    Here: the hand's axis square to the glass, its spin about the normal left to the arm (a
    ball touches the glass the same whatever the spin)."""

    def __init__(self, frame: str, axis, tangents, *, name: str | None = None, **kwargs):
        P = np.atleast_2d(np.asarray(tangents, dtype=float))
        super().__init__(name or f"{frame}_axis", P.shape[0], **kwargs)
        self.frame = frame
        self.axis = np.asarray(axis, dtype=float).reshape(3) / np.linalg.norm(axis)
        self.P = P
        self._fid = None

    def _frame(self, robot):
        if self._fid is None:
            self._fid = robot.frame_id(self.frame)
        return self._fid

    def error(self, robot):
        z = robot.frame_placement(self._frame(robot)).rotation[:, 2]
        return self.P @ np.cross(z, self.axis)

    def jacobian(self, robot):
        return self.P @ robot.frame_jacobian(self._frame(robot), WORLD_ALIGNED)[3:]

    def drift(self, robot):
        return self.P @ robot.frame_drift(self._frame(robot), WORLD_ALIGNED)[3:]

    def __repr__(self):
        return f"AxisTask({self.frame!r}, axis={self.axis.tolist()}, kp={self.kp[0]:g}, weight={self.weight:g})"


# ============================================================================ IK
def arm_ik(robot, q_ref, joints, frame, position, normal, seeds, *, push=0.0, margins=0.35, max_yaw=None,
           yaw_index=None):
    """Design-time IK (the rest of the body at ``q_ref``): ``frame`` at ``position`` with its z
    axis along ``normal``, over ``joints`` (an arm, optionally with a torso joint), by bounded
    least squares; secondary terms keep the joints ``margins`` rad away from their limits and
    the static torques (gravity + a push of ``push`` N along −normal) small relative to the
    torque limits; ``max_yaw`` softly bounds joint ``yaw_index``. Returns (q, position error,
    axis error in degrees, max static torque / limit)."""
    from scipy.optimize import least_squares

    model = robot.model
    data = model.createData()
    fid = model.getFrameId(frame)
    jid = [model.getJointId(j) for j in joints]
    iq = np.array([model.joints[j].idx_q for j in jid])
    iv = np.array([model.joints[j].idx_v for j in jid])
    lo, hi = model.lowerPositionLimit[iq], model.upperPositionLimit[iq]
    lim = np.array([robot.torque_limits[robot.actuated_joint_names.index(j)] for j in joints])
    marg = np.broadcast_to(np.asarray(margins, float), lo.shape)
    position = np.asarray(position, float)
    normal = np.asarray(normal, float)
    q = np.array(q_ref, dtype=float)

    def fk(x):
        q[iq] = x
        pin.framesForwardKinematics(model, data, q)
        return data.oMf[fid]

    def static_torque(x):
        q[iq] = x
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)[:3, iv]
        return (pin.computeGeneralizedGravity(model, data, q)[iv] - J.T @ (push * normal)) / lim

    def residual(x):
        M = fk(x)
        m = np.minimum(x - lo, hi - x)
        out = [100.0 * (M.translation - position), 30.0 * (M.rotation[:, 2] - normal),
               np.maximum(0.0, marg - m) / marg, 0.5 * static_torque(x)]
        if max_yaw is not None:
            out.append([3.0 * max(0.0, abs(x[yaw_index]) - max_yaw)])
        return np.concatenate(out)

    best = None
    for s in seeds:
        sol = least_squares(residual, np.clip(np.asarray(s, float), lo + 1e-6, hi - 1e-6), bounds=(lo, hi))
        if best is None or sol.cost < best.cost:
            best = sol
    M = fk(best.x)
    out = q.copy()
    err = float(np.linalg.norm(M.translation - position))
    ang = float(np.degrees(np.arccos(np.clip(M.rotation[:, 2] @ normal, -1.0, 1.0))))
    ratio = float(np.max(np.abs(static_torque(best.x))))
    return out, err, ang, ratio


def _square(R, n):
    """R turned by the smallest rotation that brings its z axis onto n."""
    z = R[:, 2]
    axis = np.cross(z, n)
    s, c = np.linalg.norm(axis), float(z @ n)
    if s < 1e-12:
        return R.copy()
    return pin.exp3(axis / s * math.atan2(s, c)) @ R


# ============================================================================ behaviour
class Window(Walk):
    """Clean a window with one hand while standing, then while walking along it (§V-E)."""

    name = "window"
    replay_timing = False  # reads the plant's link table and PyBullet client directly: no replay
    help = "wipe a window with a hand (normal force + in-plane path) standing, then walking along it (§V-E)"
    default_duration = None

    @classmethod
    def add_arguments(cls, parser) -> None:
        super().add_arguments(parser)
        parser.set_defaults(steps=6, step_length=0.15)
        parser.add_argument("--force", type=float, default=20.0, help="normal force the hand applies on the glass [N]")
        parser.add_argument("--side", default="right", choices=["right", "left"], help="hand (and side of the window)")
        parser.add_argument("--radius", type=float, default=0.07, help="radius of the wiping circles [m]")
        parser.add_argument("--period", type=float, default=3.0, help="period of one wiping circle [s]")
        parser.add_argument("--stand-wipe", type=float, default=4.0, help="wiping time standing before the walk [s]")
        parser.add_argument("--end-wipe", type=float, default=1.0, help="wiping time after the last step [s]")
        parser.add_argument("--window-distance", type=float, default=None, help="glass plane from the feet midpoint [m]")
        parser.add_argument("--window-friction", type=float, default=0.2, help="Coulomb coefficient of the glass")

    @classmethod
    def from_args(cls, robot, args):
        if args.turn:
            raise wbc.WbcError("window: the walk follows the straight window, --turn is not supported")
        return cls(robot, steps=args.steps, step_length=args.step_length, step_width=args.step_width,
                   t_single=args.t_single, t_double=args.t_double, step_height=args.step_height, gait=args.gait,
                   controller=args.controller, solver=args.solver, mu=args.mu, force=args.force, side=args.side,
                   radius=args.radius, period=args.period, stand_wipe=args.stand_wipe, end_wipe=args.end_wipe,
                   window_distance=args.window_distance, window_friction=args.window_friction)

    def __init__(self, robot, *, steps: int = 6, step_length: float | None = 0.15, force: float = 20.0, side: str = "right",
                 radius: float = 0.07, period: float = 3.0, stand_wipe: float = 4.0, end_wipe: float = 1.0,
                 window_distance: float | None = None, window_friction: float = 0.2,
                 hand_ahead: float | None = None, hand_height: float | None = None, gap: float = 0.02,
                 approach_speed: float = 0.02, touch_n: float = 3.0, lost_n: float = 1.0, t_settle: float = 0.2,
                 t_reach: float = 1.5, t_press: float = 0.6, contact_ramp_s: float = 0.3, wipe_ramp_s: float = 1.0,
                 contact_damping: float = 0.0, lean: bool = True, shear_control: bool = True, sponge: bool = True,
                 joint_limits: bool = True, friction_model: bool = True, slip_from_reference: bool = True,
                 force_feedback: dict | None = None, **walk_kwargs):
        if robot.name not in WINDOW_DEFAULTS:
            raise wbc.WbcError(f"window: no cleaning-hand geometry for robot {robot.name!r}; known: {sorted(WINDOW_DEFAULTS)}")
        if side not in ("left", "right"):
            raise wbc.WbcError(f"side must be 'left' or 'right', got {side!r}")
        if not (force > 0 and math.isfinite(force)):
            raise wbc.WbcError(f"force must be > 0, got {force}")
        d = WINDOW_DEFAULTS[robot.name]
        self.side = side
        self.force = float(force)
        self.radius, self.period = float(radius), float(period)
        self.stand_wipe, self.end_wipe = float(stand_wipe), float(end_wipe)
        self.window_friction = float(window_friction)
        self.gap, self.approach_speed = float(gap), float(approach_speed)
        self.touch_n, self.lost_n = float(touch_n), float(lost_n)
        self.t_settle, self.t_reach, self.t_press = float(t_settle), float(t_reach), float(t_press)
        self.contact_ramp_s, self.wipe_ramp_s = float(contact_ramp_s), float(wipe_ramp_s)
        self.lean = bool(lean)
        self.shear_control = bool(shear_control)
        # ---- the sponge and the contact frame at its end (before any controller or plant is built)
        self.hand_frame = f"{side}_wipe"
        gripper = robot.hands[side]
        self.sponge = bool(sponge)
        if self.sponge:
            # the contact frame at the ball's centre: a sphere on a plane keeps its centre at the
            # distance r from the plane whatever the hand's orientation, so the 1-D contact
            # constraint nᵀ p̈ = 0 holds exactly for it (at the touching point it would not when
            # the hand tilts); in the plane, the centre and the touching point coincide
            tip = d["sponge_centre"]
            self.standoff = d["sponge_radius"]  # the frame's distance from the glass in contact
            spec = {"link": gripper, "sphere": d["sponge_radius"], "xyz": (0.0, 0.0, -d["sponge_centre"]),
                    "name": f"{side}_sponge", "rgba": (0.95, 0.85, 0.2, 1.0)}
            extra = [e for e in getattr(robot, "extra_collisions", []) if e.get("name") != spec["name"]]
            robot.extra_collisions = extra + [spec]  # read by the plant when it loads the URDF
        else:
            tip = d["tip_offset"]
            self.standoff = 0.0
        if not robot.model.existFrame(self.hand_frame):
            robot.add_frame(self.hand_frame, gripper, (0.0, 0.0, -tip))
        super().__init__(robot, steps=steps, step_length=step_length, **walk_kwargs)
        self._com_start = self.pattern.com(0.0)  # the walk's CoM at its own t = 0 (the circles' origin)
        # ---- window geometry
        q0 = robot.q_reference("half_sitting")
        robot.update(q0, np.zeros(robot.nv))
        feet = [robot.frame_placement(robot.feet[s]).translation for s in ("left", "right")]
        mid = 0.5 * (feet[0] + feet[1])
        sgn = -1.0 if side == "right" else 1.0  # the window's side in y
        self.normal = np.array([0.0, -sgn, 0.0])  # out of the glass, into the robot
        self.tangents = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
        dist = d["window_distance"] if window_distance is None else float(window_distance)
        self.window_y = float(mid[1] + sgn * dist)
        self.ground_z = float(mid[2])
        ahead = d["hand_ahead"] if hand_ahead is None else float(hand_ahead)
        height = d["hand_height"] if hand_height is None else float(hand_height)
        self.centre0 = np.array([mid[0] + ahead, self.window_y, self.ground_z + height])  # wiping centre on the glass
        self.start_point = self.centre0 + self.radius * self.tangents[0]  # the circle's first point
        # ---- design-time IK: pre-contact and wiping-centre postures of the arm and chest yaw
        self.arm_joints = [j for j in robot.actuated_joint_names
                           if side in j and any(k in j for k in ("arm", "shoulder", "elbow", "wrist"))]
        self.torso_joint = d["torso_joint"]
        ik_joints = [self.torso_joint] + self.arm_joints
        model = robot.model
        ik_iq = [model.joints[model.getJointId(j)].idx_q for j in ik_joints]
        seed = np.array(d["seed"], float)
        if side == "left":
            seed = seed * np.array(d["mirror"], float)
        ik = dict(push=self.force, margins=[0.1] + [0.35] * len(self.arm_joints), max_yaw=d["max_torso_yaw"], yaw_index=0)
        self.q_pre, e_pre, a_pre, r_pre = arm_ik(robot, q0, ik_joints, self.hand_frame,
                                                 self.start_point + (self.gap + self.standoff) * self.normal, self.normal,
                                                 [seed, q0[ik_iq]], **ik)
        self.q_centre, e_c, a_c, r_c = arm_ik(robot, q0, ik_joints, self.hand_frame,
                                              self.centre0 + self.standoff * self.normal, self.normal,
                                              [self.q_pre[ik_iq]], **ik)
        self.ik_report = {"pre_contact": {"position_error_m": e_pre, "axis_error_deg": a_pre, "static_torque_ratio": r_pre},
                          "centre": {"position_error_m": e_c, "axis_error_deg": a_c, "static_torque_ratio": r_c}}
        self.torso_yaw = float(self.q_centre[model.joints[model.getJointId(self.torso_joint)].idx_q])
        data = model.createData()
        pin.framesForwardKinematics(model, data, self.q_pre)
        self.hand_R = _square(data.oMf[model.getFrameId(self.hand_frame)].rotation, self.normal)
        self._R0_walk = dict(self._R0)  # Walk's orientation targets; the chest (and head) turn by torso_yaw
        self._q0 = q0.copy()
        self._arm_start = q0.copy()
        # ---- tasks and contact of the cleaning hand
        g = WINDOW_GAINS
        ctrl = self.controller
        if hasattr(ctrl, "joint_limits"):  # the QP's q̈ bounds that stop the joints before their limits
            ctrl.joint_limits = bool(joint_limits)
        ctrl.remove_task(self.arms)  # Walk's arm posture: keep it on the other arm (and grippers) only
        others = [j for j in self.arms.joints if j not in self.arm_joints]
        ga = {"kp": self.arms.kp[0], "weight": self.arms.weight}
        self.arms = PostureTask(robot, q0, joints=others, name="arms", kp=ga["kp"], weight=ga["weight"])
        ctrl.add_task(self.arms)
        self.arm = PostureTask(robot, q0, joints=self.arm_joints, name=f"{side}_arm", kp=g["reach"]["kp"],
                               weight=g["reach"]["weight"])
        ctrl.add_task(self.arm)
        self.approach = FramePositionTask(self.hand_frame, name=f"{side}_hand_approach", kp=g["approach"]["kp"],
                                          weight=g["approach"]["weight"])
        if self.sponge:  # the ball's contact does not depend on the hand's spin about the normal
            self.hand_orientation = AxisTask(self.hand_frame, self.normal, self.tangents, name=f"{side}_hand_orientation",
                                             kp=g["hand_orientation"]["kp"], weight=g["hand_orientation"]["weight"])
        else:
            self.hand_orientation = FrameOrientationTask(self.hand_frame, self.hand_R, name=f"{side}_hand_orientation",
                                                         kp=g["hand_orientation"]["kp"], weight=g["hand_orientation"]["weight"])
        self.wipe = PlanarPositionTask(self.hand_frame, self.tangents, name=f"{side}_hand_wipe", kp=g["wipe"]["kp"],
                                       weight=g["wipe"]["weight"])
        self.friction_model = bool(friction_model)
        self.slip_from_reference = bool(slip_from_reference)
        self.hand_contact = NormalContact(self.hand_frame, self.normal, f_min=1.0, f_max=max(4.0 * self.force, 50.0),
                                          damping=contact_damping, friction=self.window_friction if friction_model else 0.0,
                                          offset=self.standoff, slip_eps=SLIP_EPS, name=f"{side}_hand").bind(robot)
        # force_feedback: the hand force task's feedback law on the measured normal force
        # (tasks.force.ContactForceTask: kp_force, ki_force, filter_tau, integral_limit)
        self.force_task = ContactForceTask(self.hand_contact, {"Fz": 0.0}, weight=g["force"]["weight"],
                                           **(force_feedback or {}))
        self.shear.weight = g["foot_shear"]["weight"]
        if not shear_control:
            self.double_support_tasks.remove(self.shear)
            if self.shear in self.controller.tasks:
                self.controller.remove_task(self.shear)
        # ---- schedule
        self.t_touch_budget = self.t_settle + self.t_reach + (self.gap + 0.01) / self.approach_speed + 0.3
        self.t_walk = self.t_touch_budget + self.t_press + self.stand_wipe
        self.duration = self.t_walk + (self.pattern.duration if steps > 0 else 0.0) + self.end_wipe
        self.phase = "settle"
        self.t_touch = None
        self.touch_point = None
        self._approach_start = None
        self._f_meas = 0.0
        self._f_ref = 0.0
        self._path_ref = self.start_point + self.standoff * self.normal
        self._lean = np.zeros(3)
        self._touching: tuple[str, ...] = ()
        self.touch_links: dict[str, int] = {}  # link set touching the glass -> control steps, after the touch
        self.events: list[dict] = []

    # ------------------------------------------------------------------ scene
    def setup_scene(self, plant) -> None:
        t = 0.01  # glass thickness (half 0.005)
        sgn = -1.0 if self.side == "right" else 1.0
        centre = [1.0, self.window_y + sgn * t / 2, 1.0]
        self.window_body = plant.add_box([1.6, t / 2, 0.45], centre, friction=self.window_friction,
                                         color=(0.55, 0.75, 0.95, 1.0))
        # The glass is opaque to TinyRenderer and the runner's default camera (yaw 45°) looks at
        # the robot through it: this plant's renders default to a view from the front, on the
        # side away from the window (the runner has no camera hook; only this plant changes).
        render = plant.render
        yaw = 110.0 if self.side == "right" else 70.0

        def render_window_view(width=320, height=240, target=None, **kw):
            kw.setdefault("yaw", yaw)
            kw.setdefault("distance", 2.6)
            return render(width, height, target=target, **kw)

        plant.render = render_window_view

    def tracked_contacts(self):
        return super().tracked_contacts() + [(f"{self.side}_hand", self.hand_frame)]

    def contact_friction(self, name):
        return self.window_friction if name == f"{self.side}_hand" else self.ground_friction

    # ------------------------------------------------------------------ clock
    def _walk_clock(self, t: float) -> float:
        return max(0.0, t - self.t_walk)

    def _measured_hand_normal(self, plant) -> float:
        """nᵀ f of the glass on the gripper's rigid body (the sponge), from the plant [N] (≥ 0 pushing)."""
        M = pin.SE3(np.eye(3), self.robot.frame_placement(self.hand_frame).translation.copy())
        return float(self.normal @ plant.contact_wrench(self.hand_frame, M)[:3])

    def _window_links(self, plant) -> tuple[str, ...]:
        """The robot links touching the glass after the last plant step (names)."""
        body = getattr(self, "window_body", None)
        if body is None:
            return ()
        return tuple(sorted({name for name, _, _ in plant.contact_list(body)}))

    def path_reference(self, t: float):
        """In-plane reference of the ball centre (world point, velocity, acceleration) at time t."""
        if self.t_touch is None:
            return self.start_point + self.standoff * self.normal, np.zeros(3), np.zeros(3)
        t1, t2 = self.tangents
        tau = t - (self.t_touch + self.t_press)
        p = self.touch_point.copy()
        v = np.zeros(3)
        a = np.zeros(3)
        if tau > 0:
            T = self.wipe_ramp_s
            w = 2 * math.pi / self.period
            if tau < T:
                u = tau / T
                g, gd, gdd = T * (u**3 - u**4 / 2), u * u * (3 - 2 * u), 6 * u * (1 - u) / T
            else:
                g, gd, gdd = tau - T / 2, 1.0, 0.0
            ph, phd, phdd = w * g, w * gd, w * gdd
            r = self.radius
            c, s = math.cos(ph), math.sin(ph)
            p = p + r * ((c - 1.0) * t1 + s * t2)
            v = r * phd * (-s * t1 + c * t2)
            a = r * phdd * (-s * t1 + c * t2) - r * phd**2 * (c * t1 + s * t2)
        if t >= self.t_walk:  # the circles' centre travels with the CoM reference
            tw = self._walk_clock(t)
            c, c0 = self.pattern.com(tw), self._com_start
            p = p + (c.pos[0] - c0.pos[0]) * t1
            v = v + c.vel[0] * t1
            a = a + c.acc[0] * t1
        return p, v, a

    # ------------------------------------------------------------------ per step
    def update(self, t, q, v, plant) -> None:
        robot, ctrl = self.robot, self.controller
        super().update(self._walk_clock(t), q, v, plant)  # robot.update, feet, CoM, orientations
        f_meas = self._measured_hand_normal(plant)
        self._f_meas = f_meas
        self._touching = self._window_links(plant)
        # -------- the arm and the hand
        if self.phase == "settle" and t >= self.t_settle:
            self.phase = "reach"
            self._arm_start = robot.q.copy()
            self._event(t, "reach")
        if self.phase == "reach":
            s, ds, dds = min_jerk((t - self.t_settle) / self.t_reach)
            iq = self.arm.idx_q
            dq = self.q_pre[iq] - self._arm_start[iq]
            qt = self._q0.copy()
            qt[iq] = self._arm_start[iq] + s * dq
            self.arm.set_target(qt)
            self.arm.set_velocity_reference(ds * dq / self.t_reach, dds * dq / self.t_reach**2)
            self._turn_chest(s)
            if s >= 1.0:
                self.phase = "approach"
                self._approach_start = (t, robot.frame_placement(self.hand_frame).translation.copy())
                g = WINDOW_GAINS["arm_posture"]
                self._set_gains(self.arm, g["kp"])
                self.arm.weight = g["weight"]
                self.arm.set_target(self.q_centre)
                self.arm.set_velocity_reference(np.zeros(self.arm.dim), np.zeros(self.arm.dim))
                ctrl.add_task(self.approach)
                ctrl.add_task(self.hand_orientation)
                self._event(t, "approach")
        if self.phase == "approach":
            t0, p0 = self._approach_start
            travel = min(self.approach_speed * (t - t0), self.gap + 0.05)  # at most 5 cm through the glass
            moving = travel < self.gap + 0.05
            self.approach.set_target(p0 - travel * self.normal, -self.approach_speed * self.normal * moving, np.zeros(3))
            if f_meas > self.touch_n:
                self._make_contact(t)
        if self.phase in ("press", "wipe", "walk", "end"):
            self._update_contact(t, f_meas)
            key = "+".join(self._touching) or "none"
            self.touch_links[key] = self.touch_links.get(key, 0) + 1
        # -------- CoM lean against the hand force
        c = self.pattern.com(self._walk_clock(t))
        if self.lean:
            h = robot.frame_placement(self.hand_frame).translation[2] - self.ground_z
            self._lean = -(self._f_ref * h / (robot.mass * 9.81)) * self.normal
            self._lean[2] = 0.0
        self._com_ref = c.pos + self._lean
        self.com.set_target(self._com_ref, c.vel, c.acc)

    def _turn_chest(self, s: float) -> None:
        """Chest (and head) orientation targets of Walk turned by s · torso_yaw about z, and the
        leg/torso posture's chest-yaw reference with them."""
        Rz = pin.exp3(np.array([0.0, 0.0, s * self.torso_yaw]))
        for key in ("torso", "head"):
            if key in self._R0_walk:
                self._R0[key] = Rz @ self._R0_walk[key]
        q = self._q0.copy()
        jq = self.robot.model.joints[self.robot.model.getJointId(self.torso_joint)].idx_q
        q[jq] = s * self.torso_yaw
        self.posture.set_target(q)

    def _set_gains(self, task, kp):
        task.kp[:] = kp
        task.kd[:] = 2.0 * np.sqrt(kp)

    def _event(self, t, name, **kw):
        self.events.append({"t": float(t), "event": name, **kw})

    def _make_contact(self, t):
        ctrl = self.controller
        self.t_touch = t
        self.touch_point = self.robot.frame_placement(self.hand_frame).translation.copy()
        ctrl.remove_task(self.approach)
        self.wipe.set_target(self.touch_point, np.zeros(3), np.zeros(3))
        ctrl.add_task(self.wipe)
        self.hand_contact.activation = MIN_ACTIVATION
        ctrl.add_contact(self.hand_contact)
        ctrl.add_task(self.force_task)
        self.phase = "press"
        self._event(t, "touch", position=self.touch_point.tolist(), measured_n=self._f_meas)

    def _update_contact(self, t, f_meas):
        tc = t - self.t_touch
        self.hand_contact.activation = max(MIN_ACTIVATION, smoothstep(tc / self.contact_ramp_s))
        ramp = smoothstep(tc / self.t_press)
        self._f_ref = self.force * ramp
        if ramp >= 1.0 and self.phase == "press":
            self.phase = "wipe"
            self._event(t, "wipe")
        if self.phase == "wipe" and t >= self.t_walk:
            self.phase = "walk"
            self._event(t, "walk")
        if self.phase == "walk" and self._walk_clock(t) >= self.pattern.duration:
            self.phase = "end"
            self._event(t, "end of walk")
        self.force_task.set_target({"Fz": -self._f_ref})
        if self.force_task.feedback:
            self.force_task.set_measured({"Fz": -f_meas}, getattr(self, "controller_dt", 1e-3))
        p, v, a = self.path_reference(t)
        self._path_ref = p
        self.wipe.set_target(p, v, a)
        self.hand_contact.expected_acceleration = a
        self.hand_contact.slip_velocity = v if self.slip_from_reference else None
        last = getattr(self.controller, "last_result", None)
        self.hand_contact.qdd_estimate = None if last is None else last.qdd

    # ------------------------------------------------------------------ log
    def extra_log(self, t) -> dict:
        out = super().extra_log(self._walk_clock(t))
        out["ref/hand"] = self._path_ref
        out["ref/hand_force"] = self._f_ref
        out["meas/hand_normal"] = self._f_meas
        out["state/window_phase"] = float(PHASES.index(self.phase))
        out["state/hand_contact"] = float(self.t_touch is not None)
        return out

    def camera_target(self, plant):
        """Between the CoM and the window (the video's camera, see :meth:`setup_scene`)."""
        return self.robot.com.copy() - 0.2 * self.normal + np.array([0.0, 0.0, 0.1])

    # ------------------------------------------------------------------ metrics
    def metrics(self, log, **kw) -> dict:
        m = super().metrics(log, **kw)
        t = log["t"]
        hand = f"{self.side}_hand"
        feet = [n for n, _ in self.tracked_contacts() if n.endswith("foot")]
        m["max_friction_use"] = max(m["contacts"][n]["max_friction_use"] for n in feet)
        m["min_normal_force_n"] = min((m["contacts"][n]["min_normal_force_n"] for n in feet
                                       if m["contacts"][n]["min_normal_force_n"] is not None), default=None)
        for td in m.get("touchdowns", []):  # Walk records them on its own clock
            td["t"] += self.t_walk
            if td.get("scheduled") is not None:
                td["scheduled"] += self.t_walk
        m["events"] = self.events
        m["ik"] = self.ik_report
        m["window"] = {"plane_y_m": self.window_y, "normal": self.normal.tolist(), "friction": self.window_friction,
                       "force_n": self.force, "radius_m": self.radius, "period_s": self.period, "t_walk_s": self.t_walk}
        m["t_touch_s"] = self.t_touch
        m["hand_touching_links"] = dict(self.touch_links)  # which robot links touched the glass (steps)
        m["sponge"] = {"radius_m": self.standoff, "friction_model": self.friction_model} if self.sponge else None
        fm = log["meas/hand_normal"]
        fref = log["ref/hand_force"]
        fpred = -log[f"{hand}/f_pred"][:, 2]
        m.update({"normal_force_error_rms_n": None, "normal_force_within_25pct": None, "path_error_rms_m": None,
                  "lost_contact": True, "lost_contact_s": None})
        if self.t_touch is None:
            return m
        after = t >= self.t_touch + self.t_press  # the force ramp is over
        if after.any():
            err = fm[after] - fref[after]
            m["normal_force_error_rms_n"] = float(np.sqrt(np.mean(err**2)))
            m["normal_force_within_25pct"] = float(np.mean(np.abs(err) <= 0.25 * fref[after]))
            # the same over 10 ms means (consecutive blocks of the log): what a 100 Hz force sensor reads
            k = max(1, int(round(0.01 / (t[1] - t[0])))) if len(t) > 1 else 1
            nb = len(err) // k
            if nb:
                eb, rb = err[:nb * k].reshape(nb, k).mean(axis=1), fref[after][:nb * k].reshape(nb, k).mean(axis=1)
                m["normal_force_within_25pct_10ms"] = float(np.mean(np.abs(eb) <= 0.25 * rb))
            m["normal_force_mean_n"] = float(np.mean(fm[after]))
            m["normal_force_min_n"] = float(np.min(fm[after]))
            m["normal_force_max_n"] = float(np.max(fm[after]))
            m["normal_force_prediction_rms_n"] = float(np.sqrt(np.mean((fpred[after] - fm[after]) ** 2)))
            # raw plant values, every control step: no filtering
            dev = np.abs(err) / fref[after]
            m["normal_force_max_deviation_n"] = float(np.max(np.abs(err)))
            m["normal_force_max_deviation_pct"] = float(100.0 * np.max(dev))
            lost = fm[after] < self.lost_n
            m["lost_contact"] = bool(lost.any())
            m["lost_contact_s"] = float(lost.sum() * (t[1] - t[0])) if len(t) > 1 else 0.0
            walking = after & (t >= self.t_walk) & (t < self.t_walk + self.pattern.duration)
            if walking.any():
                ew = fm[walking] - fref[walking]
                m["normal_force_within_25pct_walking"] = float(np.mean(np.abs(ew) <= 0.25 * fref[walking]))
            fmeas = log[f"{hand}/f_meas"]
            ft = np.hypot(fmeas[after, 0], fmeas[after, 1])
            loaded = fm[after] > LOADED
            use = ft[loaded] / (self.window_friction * fm[after][loaded])
            m["hand_friction_use"] = float(np.median(use)) if loaded.any() else None  # ≈ 1: sliding
        wiping = t >= self.t_touch + self.t_press
        if wiping.any():
            e = (log[f"{hand}/pos"] - log["ref/hand"]) @ self.tangents.T
            en = np.linalg.norm(e[wiping], axis=1)
            m["path_error_rms_m"] = float(np.sqrt(np.mean(en**2)))
            m["path_error_max_m"] = float(np.max(en))
            walking = wiping & (t >= self.t_walk)
            if walking.any():
                m["path_error_rms_walking_m"] = float(np.sqrt(np.mean(np.linalg.norm(e[walking], axis=1) ** 2)))
        before = (t >= self.t_touch) & (t < self.t_touch + 0.1)
        m["touch_peak_force_n"] = float(np.max(fm[before])) if before.any() else None
        tau = np.abs(log["tau"])
        lim = np.asarray(self.controller.torque_limits) if self.controller.torque_limits is not None else None
        if lim is not None:
            idx = [self.robot.actuated_joint_names.index(j) for j in self.arm_joints]
            m["arm_max_torque_ratio"] = float(np.max(tau[:, idx] / lim[idx]))
        return m

    def plots(self, log, out) -> None:
        super().plots(log, out)
        from ..plots import plot_window

        plot_window(self, log, out)

