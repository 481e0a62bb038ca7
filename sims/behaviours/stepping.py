"""The stepping of §V-B as a component: footsteps, CoM and swing references, the walking tasks
and QP, and the §IV contact sequence of each foot. :class:`~sims.behaviours.walk.Walk` is this
component alone; :class:`~sims.behaviours.window.Window` adds a cleaning hand to it.

Contact sequencing, per foot: ``stance`` → ``ramp_out`` (the last ``ramp_out_s`` of double
support: the sole's force bounds, f_min included, go smoothly to zero) → ``swing`` (contact
removed, a pose task follows the swing trajectory; its gains drop to ``landing_gain_ratio``
over the last 30 % of the swing, the compliant approach of §IV) → touch-down *detected in the
plant* (measured normal force above ``touchdown_n`` after 50 % of the swing; if the clock runs
out first the foot keeps descending slowly until it touches) → ``ramp_in`` (contact added with
activation 0 → 1 over ``ramp_in_s``) → ``stance``. The ramps are a
:class:`~wbc.transitions.ContactSchedule` (:func:`~sims.behaviours.common.contact_schedule`).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

import wbc
from contacts import foot_contact
from tasks import ComTask, FootMomentTask, FootShearTask, FrameOrientationTask, FramePoseTask, PostureTask

from ..gait import StepAdapter, WalkingPattern, plan_footsteps
from .common import (
    ENERGY_WEIGHT,
    SIDES,
    arm_joints,
    contact_schedule,
    head_frame,
    leg_torso_joints,
    measured_normal,
    merged_gains,
    pelvis_frame,
    robot_params,
    rot_z,
    set_pd_gains,
    smoothstep,
    torso_frame,
    yaw_of,
)

#: Gains and weights of the walking controller (QP soft tasks); a robot's description may
#: override them per task (``[walk.gains]``).
WALK_GAINS = {
    "com": {"kp": 100.0, "weight": 100.0},
    "swing": {"kp": 600.0, "weight": 30.0},
    "pelvis": {"kp": 100.0, "weight": 3.0},
    "torso": {"kp": 50.0, "weight": 1.0},
    "head": {"kp": 10.0, "weight": 0.1},
    "posture": {"kp": 10.0, "weight": 1e-3},
    "arms": {"kp": 10.0, "weight": 0.1},
    "foot_moments": {"weight": 1e-4},
    "foot_shear": {"weight": 1e-3},
}

#: The gait parameters a robot's description gives in ``[walk]`` (defaults of the CLI flags).
GAIT_KEYS = ("step_length", "t_single", "t_double", "step_height")


def add_gait_arguments(parser) -> None:
    """The command-line options of the stepping (walk, window)."""
    parser.add_argument("--steps", type=int, default=10, help="number of footsteps")
    parser.add_argument("--step-length", type=float, default=None, help="step length [m] (default per robot)")
    parser.add_argument("--step-width", type=float, default=None, help="lateral foot separation [m] (default: initial)")
    parser.add_argument("--turn", type=float, default=0.0, help="total turn over the walk [deg] (left positive)")
    parser.add_argument("--t-single", type=float, default=None, help="single-support time [s]")
    parser.add_argument("--t-double", type=float, default=None, help="double-support time [s]")
    parser.add_argument("--step-height", type=float, default=None, help="swing apex height [m]")
    parser.add_argument("--gait", default="preview", choices=["preview", "paper"],
                        help="CoM reference: ZMP preview control (default) or the paper's design")
    parser.add_argument("--mu", type=float, default=0.7, help="friction coefficient assumed by the controller")


def gait_kwargs(args) -> dict:
    """The :class:`Stepping` keywords of :func:`add_gait_arguments`' options."""
    return dict(steps=args.steps, step_length=args.step_length, step_width=args.step_width, turn_deg=args.turn,
                t_single=args.t_single, t_double=args.t_double, step_height=args.step_height, gait=args.gait,
                controller=args.controller, solver=args.solver, mu=args.mu)


class Stepping:
    """Walk a sequence of footsteps (§V-B) with ZMP-preview CoM references and §IV transitions.

    Owns the contacts, tasks and :class:`wbc.QPController` of the walk; :meth:`update` sets
    their references at the gait's clock ``t`` (the behaviour updates the robot's state first).
    """

    def __init__(self, robot, *, steps: int = 10, step_length: float | None = None, step_width: float | None = None,
                 turn_deg: float = 0.0, t_single: float | None = None, t_double: float | None = None,
                 step_height: float | None = None, gait: str = "preview", controller: str = "qp",
                 solver: str = "proxsuite", mu: float = 0.7, ramp_out_s: float = 0.1, ramp_in_s: float = 0.08,
                 touchdown_n: float = 15.0, energy_weight: float = ENERGY_WEIGHT, landing_gain_ratio: float = 0.3,
                 landing_depth: float = 0.01, step_adaptation: bool = False, step_timing: bool = False,
                 name: str = "walk"):
        if controller != "qp":
            raise wbc.WbcError(f"{name} needs the QP controller (contact transitions and soft tasks)")
        self.robot = robot
        d = robot_params(robot, "walk", required=GAIT_KEYS)
        given = {"step_length": step_length, "t_single": t_single, "t_double": t_double, "step_height": step_height}
        self.params = {"steps": steps, **{k: d[k] if given[k] is None else given[k] for k in GAIT_KEYS},
                       "turn_deg": turn_deg, "gait": gait}
        self.ramp_out_s, self.ramp_in_s = ramp_out_s, ramp_in_s
        self.touchdown_n, self.landing_gain_ratio = touchdown_n, landing_gain_ratio
        self.landing_depth = landing_depth
        self.mu = mu
        self.controller_dt = 1e-3  # the behaviour sets its own control period here
        self.gains = merged_gains(WALK_GAINS, d.get("gains"))
        q0 = robot.q_reference("half_sitting")
        robot.update(q0, np.zeros(robot.nv))
        self.com_ref = robot.com.copy()
        feet = {s: robot.frame_placement(robot.feet[s]) for s in SIDES}
        self._plan(feet, step_width, turn_deg, gait)
        # moves the next footsteps where the measured DCM needs them (preview CoM only: it re-plans from its state)
        self.adapter = StepAdapter(self.pattern, adapt_timing=step_timing) if step_adaptation and gait == "preview" else None
        self.params["step_adaptation"] = self.adapter is not None
        self._build_tasks(q0, feet, mu)
        self.controller = wbc.QPController(robot, [self.contacts["left"], self.contacts["right"]],
                                           [self.com, *self.orientation_tasks, self.posture, self.arms,
                                            *self.double_support_tasks],
                                           solver=solver, energy_weight=energy_weight)
        self.schedule = contact_schedule()
        self.state = {"left": "stance", "right": "stance"}
        self._transition = {"left": None, "right": None}
        self._descend = {"left": 0.0, "right": 0.0}
        self.touchdowns: list[dict] = []
        self._swing_ref = {s: feet[s].translation.copy() for s in feet}
        self._trunk_yaw = None  # the yaw the trunk's orientation targets were last set for

    # ------------------------------------------------------------------ set-up
    def _plan(self, feet, step_width, turn_deg, gait) -> None:
        """Footsteps from the initial soles and the CoM reference of the walk."""
        p = self.params
        self.yaw0 = {s: yaw_of(M.rotation) for s, M in feet.items()}
        start = {s: (feet[s].translation.copy(), self.yaw0[s]) for s in feet}
        self.footsteps = plan_footsteps(start["left"], start["right"], p["steps"], p["step_length"], step_width,
                                        turn=np.radians(turn_deg))
        self.pattern = WalkingPattern(self.footsteps, start["left"], start["right"],
                                      z_c=self.robot.com[2] - feet["left"].translation[2],
                                      t_single=p["t_single"], t_double=p["t_double"], step_height=p["step_height"], mode=gait,
                                      swing_horizontal_fraction=0.8)
        self.footsteps = self.pattern.footsteps  # one list: the step adapter moves the footsteps in it
        self.duration = self.pattern.duration + 1.0

    def _build_tasks(self, q0, feet, mu) -> None:
        """The soles' contacts and the walk's tasks (CoM, swing feet, trunk orientations,
        postures, the double-support force tasks)."""
        robot, g = self.robot, self.gains
        f_min = 0.02 * robot.mass * 9.81
        # f_max at 1.5 m g: the §IV ramp of the bounds then bites over the whole ramp time
        f_max = 1.5 * robot.mass * 9.81
        self.contacts = {s: foot_contact(robot, s, mu=mu, f_min=f_min, f_max=f_max) for s in SIDES}
        self.com = ComTask(self.com_ref, kp=g["com"]["kp"], weight=g["com"]["weight"])
        self.swing = {s: FramePoseTask(robot.feet[s], name=f"{s}_swing", kp=g["swing"]["kp"], weight=g["swing"]["weight"])
                      for s in SIDES}
        self.R0 = {}
        self.orientation_tasks = []
        for key, frame in (("pelvis", pelvis_frame(robot)), ("torso", torso_frame(robot)), ("head", head_frame(robot))):
            if frame is None:
                continue
            self.R0[key] = robot.frame_placement(frame).rotation.copy()
            self.orientation_tasks.append(FrameOrientationTask(frame, self.R0[key], name=key, kp=g[key]["kp"],
                                                               weight=g[key]["weight"]))
        self.posture = PostureTask(robot, q0, joints=leg_torso_joints(robot), kp=g["posture"]["kp"],
                                   weight=g["posture"]["weight"])
        # the arms carry no operational task (§V-B); a low-gain posture only keeps them from
        # drifting over many steps, still compliant to a push
        self.arms = PostureTask(robot, q0, joints=arm_joints(robot), name="arms", kp=g["arms"]["kp"], weight=g["arms"]["weight"])
        self.moments = FootMomentTask(self.contacts["left"], self.contacts["right"], weight=g["foot_moments"]["weight"])
        # the internal force left free by §V-A's moment condition (the squeeze along the
        # foot-to-foot axis) would otherwise go wherever the torque regulariser puts it, up
        # to the friction bound of a sole that has just landed: share the shear by load
        self.shear = FootShearTask(self.contacts["left"], self.contacts["right"], weight=g["foot_shear"]["weight"])
        self.double_support_tasks = [self.moments, self.shear]

    # ------------------------------------------------------------------ per step
    def update(self, t, plant) -> None:
        """References of every task at the gait's time ``t`` [s]; the contact transitions."""
        if self.adapter is not None:
            self.adapter.update(t, self.robot.com, self.robot.data.vcom[0])
        ph = self.pattern.phase(t)
        for side in SIDES:
            if self.state[side] == "stance":
                self._plan_liftoff(side, t, ph)
            elif self.state[side] == "swing":
                self._track_swing(side, t, ph, plant)
        self.schedule.update(self.controller, t)
        self._follow_transitions()
        self._update_double_support()
        c = self.pattern.com(t)
        self.com_ref = c.pos
        self.com.set_target(c.pos, c.vel, c.acc)
        yaw = 0.5 * (self.pattern.foot_yaw("left", t) + self.pattern.foot_yaw("right", t))
        if yaw != self._trunk_yaw:  # the same yaw, the same targets (walking straight: every step)
            turn = rot_z(yaw - 0.5 * (self.yaw0["left"] + self.yaw0["right"]))
            for task in self.orientation_tasks:
                task.set_target(turn @ self.R0[task.name])
            self._trunk_yaw = yaw

    def set_trunk_reference(self, key: str, R) -> None:
        """The orientation target of trunk task ``key`` ("pelvis", "torso", "head") before the
        walk's turn; the turn with the feet's yaw is applied on top at the next update."""
        if key not in self.R0:
            raise KeyError(f"no trunk orientation task {key!r}; known: {sorted(self.R0)}")
        self.R0[key] = R
        self._trunk_yaw = None  # the targets are re-set at the next update even at the same yaw

    def _plan_liftoff(self, side, t, ph) -> None:
        """In the double support before this foot's swing: ramp its contact out over the last
        ``ramp_out_s``; the schedule removes it at the lift-off and adds the swing task."""
        nxt = ph.step_index
        next_side = self.footsteps[nxt].side if nxt < len(self.footsteps) else None
        if ph.kind in ("start", "double") and next_side == side and ph.time_to_liftoff < self.ramp_out_s:
            start = t + ph.time_to_liftoff - self.ramp_out_s
            self._transition[side] = self.schedule.ramp_out(self.contacts[side], start, self.ramp_out_s,
                                                            then_add=(self.swing[side],))
            self.state[side] = "ramp_out"

    def _follow_transitions(self) -> None:
        """Each foot's state from its finished transition: ramped out → swing, in → stance."""
        for side in SIDES:
            tr = self._transition[side]
            if tr is None or tr.state != "done":
                continue
            self._transition[side] = None
            if self.state[side] == "ramp_out":
                self.state[side] = "swing"
                self._descend[side] = 0.0
            elif self.state[side] == "ramp_in":
                self.state[side] = "stance"

    def _update_double_support(self) -> None:
        """The double-support force tasks in the QP while no foot swings; the shear's loads
        from the last solution's normal forces."""
        ctrl = self.controller
        both = all(self.state[s] != "swing" for s in SIDES)
        for task in self.double_support_tasks:
            if both and task not in ctrl.tasks:
                ctrl.add_task(task)
            elif not both and task in ctrl.tasks:
                ctrl.remove_task(task)
        last = getattr(ctrl, "last_result", None)
        forces = last.forces if last is not None else {}
        fl, fr = forces.get(self.contacts["left"].name), forces.get(self.contacts["right"].name)
        self.shear.loads = (-float(fl[2]) if fl is not None else 0.0, -float(fr[2]) if fr is not None else 0.0)

    def _swing_target(self, side, t, progress, in_swing):
        """Swing reference (position, velocity, acceleration, foot state) at ``t``."""
        fs = self.pattern.foot_pose(side, t)
        pos, vel, acc = fs.pos.copy(), fs.vel.copy(), fs.acc.copy()
        # aim slightly below the ground at the end of the swing so the sole meets it with
        # a small, steady pressing force instead of hovering (§IV compliant approach)
        pos[2] -= self.landing_depth * smoothstep((progress - 0.75) / 0.25)
        if not in_swing:  # late: keep descending slowly until the plant reports the touch-down
            self._descend[side] += 0.05 * self.controller_dt
            pos[2] -= self._descend[side]
            vel = np.array([0.0, 0.0, -0.05])
        return pos, vel, acc, fs

    def _track_swing(self, side, t, ph, plant) -> None:
        task = self.swing[side]
        in_swing = ph.kind == "single" and ph.swing_side == side
        progress = ph.progress if in_swing else 1.0
        pos, vel, acc, fs = self._swing_target(side, t, progress, in_swing)
        ratio = 1.0 if progress < 0.7 else 1.0 - (1.0 - self.landing_gain_ratio) * (progress - 0.7) / 0.3
        set_pd_gains(task, self.gains["swing"]["kp"] * ratio)
        # [linear; angular], one conversion each (np.r_ costs ~10 µs a call)
        v6 = np.array([*vel.tolist(), 0.0, 0.0, fs.yaw_rate])
        a6 = np.array([*acc.tolist(), 0.0, 0.0, fs.yaw_acc])
        task.set_target(pin.SE3(rot_z(fs.yaw), pos), v6, a6)
        self._swing_ref[side] = pos
        if progress > 0.5 and measured_normal(plant, self.robot, self.robot.feet[side]) > self.touchdown_n:
            self._touch_down(side, t, ph, fs, in_swing)

    def _touch_down(self, side, t, ph, fs, in_swing) -> None:
        """The plant reports the sole on the ground: ramp its contact in (the schedule adds it
        and removes the swing task) and record where it landed."""
        self._transition[side] = self.schedule.ramp_in(self.contacts[side], t, self.ramp_in_s,
                                                       then_remove=(self.swing[side],))
        self.state[side] = "ramp_in"
        M = self.robot.frame_placement(self.robot.feet[side])
        target = self.footsteps[ph.step_index].position if in_swing else fs.pos
        self.touchdowns.append({"t": t, "side": side, "scheduled": ph.t_end if in_swing else None,
                                "position": M.translation.tolist(),
                                "error_m": float(np.linalg.norm(M.translation[:2] - target[:2]))})

    # ------------------------------------------------------------------ outputs
    def extra_log(self, t) -> dict:
        out = {"ref/zmp": self.pattern.zmp_reference(t)}
        for s in SIDES:
            out[f"ref/{s}_foot"] = self._swing_ref[s]
            out[f"state/{s}_swing"] = float(self.state[s] == "swing")
        return out

    def metrics(self, log) -> dict:
        """The walk's own metrics: distances, yaw change, steps, touch-down errors."""
        q = log["q"]
        mid = 0.5 * (log["left_foot/pos"] + log["right_foot/pos"])
        R_end = pin.Quaternion(q[-1, 6], q[-1, 3], q[-1, 4], q[-1, 5]).toRotationMatrix()
        return {
            "distance_m": float(np.linalg.norm(mid[-1, :2] - mid[0, :2])),  # where the feet stand
            "forward_m": float(mid[-1, 0] - mid[0, 0]),
            "base_distance_m": float(np.linalg.norm(q[-1, :2] - q[0, :2])),
            "yaw_change_deg": float(np.degrees(yaw_of(R_end))),
            "steps": len(self.touchdowns),
            "steps_planned": len(self.footsteps),
            "touchdown_error_m": max((td["error_m"] for td in self.touchdowns), default=None),
            "touchdowns": self.touchdowns,
            "step_adaptations": self.adapter.events if self.adapter is not None else None,
            "gait": self.params,
        }


class GaitView:
    """Read-only views of a behaviour's :class:`Stepping` (``self.gait``): the plan and the
    contacts, for plots, tests and metrics."""

    @property
    def footsteps(self):
        return self.gait.footsteps

    @property
    def pattern(self):
        """The :class:`~sims.gait.WalkingPattern` (on the walk's own clock)."""
        return self.gait.pattern

    @property
    def touchdowns(self):
        return self.gait.touchdowns

    @property
    def contacts(self):
        return self.gait.contacts

    @property
    def params(self):
        return self.gait.params

    @property
    def yaw0(self):
        return self.gait.yaw0

    @property
    def adapter(self):
        """The :class:`~sims.gait.StepAdapter` moving the footsteps, or None (the plan kept)."""
        return self.gait.adapter

