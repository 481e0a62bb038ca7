"""Walking (§V-B): CoM, swing foot and the orientation of hip (pelvis), chest (torso) and head
as operational-space tasks; the arms free; double ↔ single support with the contact
transitions of §IV.

References come from :class:`sims.gait.WalkingPattern` (ZMP preview control, Kajita 2003, by
default; ``--gait paper`` for the paper's own CoM design). The CoM task tracks the reference
position, velocity and acceleration with PD feedback on the measured CoM.

Contact sequencing, per foot: ``stance`` → ``ramp_out`` (the last ``ramp_out_s`` of double
support: the sole's force bounds, f_min included, go smoothly to zero) → ``swing`` (contact
removed, a pose task follows the swing trajectory; its gains drop to ``landing_gain_ratio``
over the last 30 % of the swing, the compliant approach of §IV) → touch-down *detected in the
plant* (measured normal force above ``touchdown_n`` after 60 % of the swing; if the clock
runs out first the foot keeps descending slowly until it touches) → ``ramp_in`` (contact
added with activation 0 → 1 over ``ramp_in_s``) → ``stance``.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

import wbc
from contacts import foot_contact
from tasks import ComTask, FootMomentTask, FootShearTask, FrameOrientationTask, FramePoseTask, PostureTask

from ..gait import StepAdapter, WalkingPattern, plan_footsteps
from .base import Behaviour
from .stand import ENERGY_WEIGHT, PELVIS_FRAME, TORSO_FRAME, arm_joints, leg_torso_joints

HEAD_FRAME = {"talos": "head_2_link", "g1": None}

#: Gains and weights of the walking controller (QP soft tasks).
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

#: Per-robot changes to WALK_GAINS. G1's soles are 5 cm wide: the CoP has so little room
#: that the CoM task must dominate the orientation and swing tasks to keep the DCM inside.
ROBOT_GAINS = {"g1": {"com": {"weight": 1000.0}}}

#: Walking parameters per robot: step timing and geometry.
WALK_DEFAULTS = {
    "talos": {"step_length": 0.2, "t_single": 0.8, "t_double": 0.3, "step_height": 0.05},
    "g1": {"step_length": 0.15, "t_single": 0.5, "t_double": 0.2, "step_height": 0.05},
}


#: A contact in the controller keeps at least this activation: at exactly 0 its force
#: bounds collapse to f = 0, a degenerate QP; the contact is removed instead.
MIN_ACTIVATION = 0.02


def smoothstep(s: float) -> float:
    s = min(max(s, 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)


def _rz(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class Walk(Behaviour):
    """Walk a sequence of footsteps (§V-B) with ZMP-preview CoM references and §IV transitions."""

    name = "walk"
    help = "walk N steps forward / turning (§V-B)"
    default_duration = None
    replay_timing = True  # the plant is used in update alone (touch-down: the measured normal force)

    @classmethod
    def add_arguments(cls, parser) -> None:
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
        parser.add_argument("--no-step-adaptation", dest="step_adaptation", action="store_false",
                            help="keep the planned footsteps whatever the measured DCM (sims.gait.StepAdapter)")
        parser.add_argument("--step-timing", action="store_true",
                            help="the step adapter may also land a step earlier when the step limits cut it short")

    @classmethod
    def from_args(cls, robot, args):
        return cls(robot, steps=args.steps, step_length=args.step_length, step_width=args.step_width, turn_deg=args.turn,
                   t_single=args.t_single, t_double=args.t_double, step_height=args.step_height, gait=args.gait,
                   controller=args.controller, solver=args.solver, mu=args.mu, step_adaptation=args.step_adaptation,
                   step_timing=args.step_timing)

    def __init__(self, robot, *, steps: int = 10, step_length: float | None = None, step_width: float | None = None,
                 turn_deg: float = 0.0, t_single: float | None = None, t_double: float | None = None,
                 step_height: float | None = None, gait: str = "preview", controller: str = "qp",
                 solver: str = "proxsuite", mu: float = 0.7, ramp_out_s: float = 0.1, ramp_in_s: float = 0.08,
                 touchdown_n: float = 15.0, energy_weight: float = ENERGY_WEIGHT, landing_gain_ratio: float = 0.3,
                 landing_depth: float = 0.01, step_adaptation: bool = True, step_timing: bool = False):
        super().__init__(robot)
        if controller != "qp":
            raise wbc.WbcError(f"{self.name} needs the QP controller (contact transitions and soft tasks)")
        d = WALK_DEFAULTS.get(robot.name, WALK_DEFAULTS["talos"])
        self.params = {
            "steps": steps, "step_length": d["step_length"] if step_length is None else step_length,
            "t_single": d["t_single"] if t_single is None else t_single,
            "t_double": d["t_double"] if t_double is None else t_double,
            "step_height": d["step_height"] if step_height is None else step_height, "turn_deg": turn_deg, "gait": gait,
        }
        self.ramp_out_s, self.ramp_in_s = ramp_out_s, ramp_in_s
        self.touchdown_n, self.landing_gain_ratio = touchdown_n, landing_gain_ratio
        self.landing_depth = landing_depth
        q0 = robot.q_reference("half_sitting")
        robot.update(q0, np.zeros(robot.nv))
        self._com_ref = robot.com.copy()
        self.mu = mu
        f_min = 0.02 * robot.mass * 9.81
        # f_max at 1.5 m g: the §IV ramp of the bounds then bites over the whole ramp time
        f_max = 1.5 * robot.mass * 9.81
        self.contacts = {s: foot_contact(robot, s, mu=mu, f_min=f_min, f_max=f_max) for s in ("left", "right")}
        feet = {s: robot.frame_placement(robot.feet[s]) for s in ("left", "right")}
        self.yaw0 = {s: float(np.arctan2(M.rotation[1, 0], M.rotation[0, 0])) for s, M in feet.items()}
        start = {s: (feet[s].translation.copy(), self.yaw0[s]) for s in feet}
        p = self.params
        self.footsteps = plan_footsteps(start["left"], start["right"], p["steps"], p["step_length"], step_width,
                                        turn=np.radians(turn_deg))
        self.pattern = WalkingPattern(self.footsteps, start["left"], start["right"],
                                      z_c=robot.com[2] - feet["left"].translation[2],
                                      t_single=p["t_single"], t_double=p["t_double"], step_height=p["step_height"], mode=gait,
                                      swing_horizontal_fraction=0.8)
        self.footsteps = self.pattern.footsteps  # one list: the step adapter moves the footsteps in it
        # moves the next footsteps where the measured DCM needs them (preview CoM only: it re-plans from its state)
        self.adapter = StepAdapter(self.pattern, adapt_timing=step_timing) if step_adaptation and gait == "preview" else None
        self.params["step_adaptation"] = self.adapter is not None
        self.duration = self.pattern.duration + 1.0
        g = {k: {**v, **ROBOT_GAINS.get(robot.name, {}).get(k, {})} for k, v in WALK_GAINS.items()}
        self.gains = g
        self.com = ComTask(self._com_ref, kp=g["com"]["kp"], weight=g["com"]["weight"])
        self.swing = {s: FramePoseTask(robot.feet[s], name=f"{s}_swing", kp=g["swing"]["kp"], weight=g["swing"]["weight"])
                      for s in ("left", "right")}
        self._R0 = {}
        orient = []
        for key, frames in (("pelvis", PELVIS_FRAME), ("torso", TORSO_FRAME), ("head", HEAD_FRAME)):
            frame = frames.get(robot.name)
            if frame is None:
                continue
            self._R0[key] = robot.frame_placement(frame).rotation.copy()
            orient.append(FrameOrientationTask(frame, self._R0[key], name=key, kp=g[key]["kp"], weight=g[key]["weight"]))
        self.orientation_tasks = orient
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
        self.controller = wbc.QPController(robot, [self.contacts["left"], self.contacts["right"]],
                                           [self.com, *orient, self.posture, self.arms, *self.double_support_tasks],
                                           solver=solver,
                                           energy_weight=energy_weight)
        self.state = {"left": "stance", "right": "stance"}
        self._touchdown_t = {"left": None, "right": None}
        self._landed_step = {"left": None, "right": None}
        self._descend = {"left": 0.0, "right": 0.0}
        self.touchdowns: list[dict] = []
        self._swing_ref = {s: feet[s].translation.copy() for s in feet}

    # ------------------------------------------------------------------------
    def _measured_normal(self, plant, side) -> float:
        frame = self.robot.feet[side]
        return float(plant.contact_wrench(frame, self.robot.frame_placement(frame))[2])

    def update(self, t, q, v, plant) -> None:
        robot, pat, ctrl = self.robot, self.pattern, self.controller
        robot.update(q, v)
        if self.adapter is not None:
            self.adapter.update(t, robot.com, robot.data.vcom[0])
        ph = pat.phase(t)
        for side in ("left", "right"):
            st = self.state[side]
            contact = self.contacts[side]
            if st in ("stance", "ramp_out"):
                nxt = ph.step_index
                next_side = self.footsteps[nxt].side if nxt < len(self.footsteps) else None
                if ph.kind == "single" and ph.swing_side == side and self._landed_step[side] != ph.step_index:
                    ctrl.remove_contact(contact)
                    contact.activation = 0.0
                    ctrl.add_task(self.swing[side])
                    self.state[side] = "swing"
                    self._descend[side] = 0.0
                elif ph.kind in ("start", "double") and next_side == side and ph.time_to_liftoff < self.ramp_out_s:
                    contact.activation = max(MIN_ACTIVATION, smoothstep(ph.time_to_liftoff / self.ramp_out_s))
                    self.state[side] = "ramp_out"
            elif st == "swing":
                self._track_swing(side, t, ph, plant)
            elif st == "ramp_in":
                contact.activation = max(MIN_ACTIVATION, smoothstep((t - self._touchdown_t[side]) / self.ramp_in_s))
                if contact.activation >= 1.0:
                    self.state[side] = "stance"
        both = all(self.state[s] != "swing" for s in ("left", "right"))
        for task in self.double_support_tasks:
            if both and task not in ctrl.tasks:
                ctrl.add_task(task)
            elif not both and task in ctrl.tasks:
                ctrl.remove_task(task)
        last = getattr(ctrl, "last_result", None)
        forces = last.forces if last is not None else {}
        self.shear.loads = tuple(-float(forces[c.name][2]) if c.name in forces else 0.0
                                 for c in (self.contacts["left"], self.contacts["right"]))
        c = pat.com(t)
        self._com_ref = c.pos
        self.com.set_target(c.pos, c.vel, c.acc)
        yaw = 0.5 * (pat.foot_pose("left", t).yaw + pat.foot_pose("right", t).yaw)
        for task in self.orientation_tasks:
            task.set_target(_rz(yaw - 0.5 * (self.yaw0["left"] + self.yaw0["right"])) @ self._R0[task.name])

    def _track_swing(self, side, t, ph, plant) -> None:
        task = self.swing[side]
        fs = self.pattern.foot_pose(side, t)
        in_swing = ph.kind == "single" and ph.swing_side == side
        progress = ph.progress if in_swing else 1.0
        pos, vel, acc = fs.pos.copy(), fs.vel.copy(), fs.acc.copy()
        # aim slightly below the ground at the end of the swing so the sole meets it with
        # a small, steady pressing force instead of hovering (§IV compliant approach)
        pos[2] -= self.landing_depth * smoothstep((progress - 0.75) / 0.25)
        if not in_swing:  # late: keep descending slowly until the plant reports the touch-down
            self._descend[side] += 0.05 * self.controller_dt
            pos[2] -= self._descend[side]
            vel = np.array([0.0, 0.0, -0.05])
        ratio = 1.0 if progress < 0.7 else 1.0 - (1.0 - self.landing_gain_ratio) * (progress - 0.7) / 0.3
        kp = self.gains["swing"]["kp"] * ratio
        task.kp[:] = kp
        task.kd[:] = 2.0 * np.sqrt(kp)
        v6, a6 = np.zeros(6), np.zeros(6)  # [linear; angular] (np.r_ costs ~10 µs a call)
        v6[:3], v6[5] = vel, fs.yaw_rate
        a6[:3], a6[5] = acc, fs.yaw_acc
        task.set_target(pin.SE3(_rz(fs.yaw), pos), v6, a6)
        self._swing_ref[side] = pos
        if progress > 0.5 and self._measured_normal(plant, side) > self.touchdown_n:
            ctrl = self.controller
            ctrl.remove_task(task)
            contact = self.contacts[side]
            contact.activation = MIN_ACTIVATION
            ctrl.add_contact(contact)
            self._landed_step[side] = ph.step_index if in_swing else None
            self.state[side] = "ramp_in"
            self._touchdown_t[side] = t
            M = self.robot.frame_placement(self.robot.feet[side])
            target = self.footsteps[ph.step_index].position if in_swing else fs.pos
            self.touchdowns.append({"t": t, "side": side, "scheduled": ph.t_end if in_swing else None,
                                    "position": M.translation.tolist(),
                                    "error_m": float(np.linalg.norm(M.translation[:2] - target[:2]))})

    def extra_log(self, t) -> dict:
        out = {"ref/zmp": self.pattern.zmp_reference(t)}
        for s in ("left", "right"):
            out[f"ref/{s}_foot"] = self._swing_ref[s]
            out[f"state/{s}_swing"] = float(self.state[s] == "swing")
        return out

    def camera_target(self, plant):
        return self.robot.com.copy()

    # ------------------------------------------------------------------------
    def metrics(self, log, **kw) -> dict:
        m = super().metrics(log, **kw)
        q = log["q"]
        mid = 0.5 * (log["left_foot/pos"] + log["right_foot/pos"])
        m["distance_m"] = float(np.linalg.norm(mid[-1, :2] - mid[0, :2]))  # where the feet stand
        m["forward_m"] = float(mid[-1, 0] - mid[0, 0])
        m["base_distance_m"] = float(np.linalg.norm(q[-1, :2] - q[0, :2]))
        R_end = pin.Quaternion(q[-1, 6], q[-1, 3], q[-1, 4], q[-1, 5]).toRotationMatrix()
        m["yaw_change_deg"] = float(np.degrees(np.arctan2(R_end[1, 0], R_end[0, 0])))
        m["steps"] = len(self.touchdowns)
        m["steps_planned"] = len(self.footsteps)
        m["touchdown_error_m"] = max((td["error_m"] for td in self.touchdowns), default=None)
        m["touchdowns"] = self.touchdowns
        m["step_adaptations"] = self.adapter.events if self.adapter is not None else None
        m["gait"] = self.params
        return m

    def plots(self, log, out) -> None:
        super().plots(log, out)
        from ..plots import plot_walk

        plot_walk(self, log, out)
