"""The :class:`Window` behaviour (§V-E): the sponge, the cleaning hand's tasks and contact on top
of the walk, the scene's glass, the clock (settle, reach, approach, press, wipe, walk, end) and
the per-step hybrid position/force control of the hand.

The design, the timeline and the gains: docs/behaviours.md, "Window cleaning: the design".
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

import wbc
from contacts import NormalContact
from tasks import AxisTask, ContactForceTask, FrameOrientationTask, FramePositionTask, PlanarPositionTask, PostureTask

from ...gait import min_jerk
from ..base import Behaviour
from ..common import arm_joints, contact_schedule, robot_params, set_pd_gains, smoothstep
from ..stepping import GaitView, Stepping, add_gait_arguments, gait_kwargs
from .design import WINDOW_KEYS, arm_ik, place_window, square_to
from .metrics import window_metrics

#: Gains and weights of the cleaning hand (QP soft tasks; the walk's own tasks are unchanged).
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


class Window(GaitView, Behaviour):
    """Clean a window with one hand while standing, then while walking along it (§V-E)."""

    name = "window"
    replay_timing = False  # reads the plant's link table and PyBullet client directly: no replay
    help = "wipe a window with a hand (normal force + in-plane path) standing, then walking along it (§V-E)"
    default_duration = None

    @classmethod
    def add_arguments(cls, parser) -> None:
        add_gait_arguments(parser)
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
        gait = gait_kwargs(args)
        del gait["turn_deg"]
        return cls(robot, **gait, force=args.force, side=args.side, radius=args.radius, period=args.period,
                   stand_wipe=args.stand_wipe, end_wipe=args.end_wipe, window_distance=args.window_distance,
                   window_friction=args.window_friction)

    def __init__(self, robot, *, steps: int = 6, step_length: float | None = 0.15, force: float = 20.0, side: str = "right",
                 radius: float = 0.07, period: float = 3.0, stand_wipe: float = 4.0, end_wipe: float = 1.0,
                 window_distance: float | None = None, window_friction: float = 0.2,
                 hand_ahead: float | None = None, hand_height: float | None = None, gap: float = 0.02,
                 approach_speed: float = 0.02, touch_n: float = 3.0, lost_n: float = 1.0, t_settle: float = 0.2,
                 t_reach: float = 1.5, t_press: float = 0.6, contact_ramp_s: float = 0.3, wipe_ramp_s: float = 1.0,
                 contact_damping: float = 0.0, lean: bool = True, shear_control: bool = True, sponge: bool = True,
                 joint_limits: bool = True, friction_model: bool = True, slip_from_reference: bool = True,
                 force_feedback: dict | None = None, **gait):
        """``gait``: further keywords of :class:`~sims.behaviours.stepping.Stepping` (the walk)."""
        super().__init__(robot)
        d = robot_params(robot, "window", required=WINDOW_KEYS)
        if side not in ("left", "right"):
            raise wbc.WbcError(f"side must be 'left' or 'right', got {side!r}")
        if not (force > 0 and math.isfinite(force)):
            raise wbc.WbcError(f"force must be > 0, got {force}")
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
        self.force_feedback = dict(force_feedback or {})
        self._add_sponge(d, sponge)
        self.gait = Stepping(robot, steps=steps, step_length=step_length, name=self.name, **gait)
        self.controller = self.gait.controller
        self._com_ref = self.gait.com_ref.copy()
        self._com_start = self.gait.pattern.com(0.0)  # the walk's CoM at its own t = 0 (the circles' origin)
        q0 = robot.q_reference("half_sitting")
        robot.update(q0, np.zeros(robot.nv))
        self._place_window(d, window_distance, hand_ahead, hand_height)
        self._design_arm(d, q0)
        self._q0 = q0.copy()
        self._arm_start = q0.copy()
        self._build_hand(q0, joint_limits, friction_model, slip_from_reference, contact_damping)
        self._plan_clock(steps)
        self._reset_state()

    def _add_sponge(self, d, sponge: bool) -> None:
        """The sponge and the contact frame at its end (before any controller or plant is built)."""
        robot, side = self.robot, self.side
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
    def _place_window(self, d, window_distance, hand_ahead, hand_height) -> None:
        """The glass plane beside the feet and the wiping circle's centre and first point."""
        (self.normal, self.tangents, self.window_y, self.ground_z, self.centre0,
         self.start_point) = place_window(self.robot, self.side, self.radius, d, window_distance, hand_ahead, hand_height)

    def _design_arm(self, d, q0) -> None:
        """Design-time IK: the pre-contact and wiping-centre postures of the arm and chest yaw."""
        robot, side = self.robot, self.side
        self.arm_joints = [j for j in arm_joints(robot)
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
        self.hand_R = square_to(data.oMf[model.getFrameId(self.hand_frame)].rotation, self.normal)
        self._R0_walk = dict(self.gait.R0)  # the walk's orientation targets; the chest (and head) turn by torso_yaw

    def _build_hand(self, q0, joint_limits, friction_model, slip_from_reference, contact_damping) -> None:
        """The cleaning hand's tasks and contact, and the walk's arm posture on the other arm."""
        robot, side, g, ctrl, walk = self.robot, self.side, WINDOW_GAINS, self.controller, self.gait
        if hasattr(ctrl, "joint_limits"):  # the QP's q̈ bounds that stop the joints before their limits
            ctrl.joint_limits = bool(joint_limits)
        ctrl.remove_task(walk.arms)  # the walk's arm posture: keep it on the other arm (and grippers) only
        others = [j for j in walk.arms.joints if j not in self.arm_joints]
        walk.arms = PostureTask(robot, q0, joints=others, name="arms", kp=walk.arms.kp[0], weight=walk.arms.weight)
        ctrl.add_task(walk.arms)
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
                                           **self.force_feedback)
        self.hand_schedule = contact_schedule()
        walk.shear.weight = g["foot_shear"]["weight"]
        if not self.shear_control:
            walk.double_support_tasks.remove(walk.shear)
            if walk.shear in ctrl.tasks:
                ctrl.remove_task(walk.shear)

    def _plan_clock(self, steps: int) -> None:
        """The timeline: settle, reach, approach (with its time budget), press, wipe, walk, end."""
        self.t_touch_budget = self.t_settle + self.t_reach + (self.gap + 0.01) / self.approach_speed + 0.3
        self.t_walk = self.t_touch_budget + self.t_press + self.stand_wipe
        self.duration = self.t_walk + (self.gait.pattern.duration if steps > 0 else 0.0) + self.end_wipe

    def _reset_state(self) -> None:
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
        robot.update(q, v)
        self.gait.controller_dt = self.controller_dt
        self.gait.update(self._walk_clock(t), plant)  # feet, CoM, orientations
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
                set_pd_gains(self.arm, g["kp"])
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
        self.gait.com.set_target(self._com_ref, c.vel, c.acc)

    def _turn_chest(self, s: float) -> None:
        """Chest (and head) orientation targets of the walk turned by s · torso_yaw about z, and
        the leg/torso posture's chest-yaw reference with them."""
        Rz = pin.exp3(np.array([0.0, 0.0, s * self.torso_yaw]))
        for key in ("torso", "head"):
            if key in self._R0_walk:
                self.gait.set_trunk_reference(key, Rz @ self._R0_walk[key])
        q = self._q0.copy()
        jq = self.robot.model.joints[self.robot.model.getJointId(self.torso_joint)].idx_q
        q[jq] = s * self.torso_yaw
        self.gait.posture.set_target(q)

    def _event(self, t, name, **kw):
        self.events.append({"t": float(t), "event": name, **kw})

    def _make_contact(self, t):
        ctrl = self.controller
        self.t_touch = t
        self.touch_point = self.robot.frame_placement(self.hand_frame).translation.copy()
        ctrl.remove_task(self.approach)
        self.wipe.set_target(self.touch_point, np.zeros(3), np.zeros(3))
        ctrl.add_task(self.wipe)
        self.hand_schedule.ramp_in(self.hand_contact, t, self.contact_ramp_s)
        self.hand_schedule.update(ctrl, t)  # the contact comes in now, at the floor activation
        ctrl.add_task(self.force_task)
        self.phase = "press"
        self._event(t, "touch", position=self.touch_point.tolist(), measured_n=self._f_meas)

    def _update_contact(self, t, f_meas):
        tc = t - self.t_touch
        self.hand_schedule.update(self.controller, t)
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
        out = self.gait.extra_log(self._walk_clock(t))
        out["ref/hand"] = self._path_ref
        out["ref/hand_force"] = self._f_ref
        out["meas/hand_normal"] = self._f_meas
        out["state/window_phase"] = float(PHASES.index(self.phase))
        out["state/hand_contact"] = float(self.t_touch is not None)
        return out

    def camera_target(self, plant):
        """Between the CoM and the window (the video's camera, see :meth:`setup_scene`)."""
        return self.robot.com.copy() - 0.2 * self.normal + np.array([0.0, 0.0, 0.1])

    def metrics(self, log, **kw) -> dict:
        m = super().metrics(log, **kw)
        m.update(self.gait.metrics(log))
        return window_metrics(self, log, m)

    def plots(self, log, out) -> None:
        super().plots(log, out)
        from ...plots import plot_walk, plot_window

        plot_walk(self.gait, log, out)
        plot_window(self, log, out)
