"""The :class:`Jump` behaviour (§V-C): its contacts, tasks and QP, and the per-step state machine
(before take-off on the clock; flight, touch-down and landing on the plant's measurements, in
:mod:`.flight` and :mod:`.landing`).

The design of each phase: docs/behaviours.md, "Jumping: the design". Units: m, s, N; gains
kp [1/s²], kd [1/s].
"""

from __future__ import annotations

import math

import numpy as np

import wbc
from contacts import foot_contact
from tasks import AngularMomentumTask, ComTask, FootMomentTask, FrameOrientationTask, FramePoseTask, PostureTask

from ..base import Behaviour
from ..common import (
    ENERGY_WEIGHT,
    GRAVITY,
    SIDES,
    arm_joints,
    contact_schedule,
    leg_torso_joints,
    measured_normal,
    pelvis_frame,
    robot_params,
    torso_frame,
)
from .flight import JumpFlight
from .landing import JumpLanding
from .metrics import jump_metrics
from .params import JUMP_GAINS
from .plan import JUMP_KEYS, PHASES, eval_quintic, quintic


class Jump(JumpFlight, JumpLanding, Behaviour):
    """Jump in place (§V-C): squat, leap, flight with the feet driven to the landing pose, and a
    compliant landing with contacts ramped in (§IV)."""

    name = "jump"
    help = "jump in place: squat, leap, flight, compliant landing (§V-C)"
    default_duration = None

    @classmethod
    def add_arguments(cls, parser) -> None:
        parser.add_argument("--height", type=float, default=0.05,
                            help="planned CoM apex above the standing CoM height [m]")
        parser.add_argument("--squat", type=float, default=None, help="squat depth of the CoM [m] (default per robot)")
        parser.add_argument("--takeoff-extension", type=float, default=None,
                            help="CoM height above standing at take-off [m] (default per robot)")
        parser.add_argument("--push-time", type=float, default=None, help="duration of the leap (push-off) [s]")
        parser.add_argument("--land-kp", type=float, default=20.0, help="CoM stiffness at the beginning of the landing [1/s²]")
        parser.add_argument("--ramp-in", type=float, default=0.08, help="contact ramp-in time after touch-down [s]")
        parser.add_argument("--land-depth", type=float, default=None,
                            help="CoM depth below standing at the end of the landing [m] (default: the squat depth)")
        parser.add_argument("--flight-orientation", type=float, default=1.0,
                            help="weight scale of the trunk orientation tasks in flight (0: removed)")
        parser.add_argument("--no-angular-momentum", action="store_true",
                            help="drop the centroidal angular-momentum damping task")
        parser.add_argument("--mu", type=float, default=0.7, help="friction coefficient assumed by the controller")

    @classmethod
    def from_args(cls, robot, args):
        return cls(robot, height=args.height, squat=args.squat, takeoff_extension=args.takeoff_extension,
                   push_s=args.push_time, land_kp=args.land_kp, ramp_in_s=args.ramp_in, land_depth=args.land_depth,
                   flight_orientation_scale=args.flight_orientation, angular_momentum=not args.no_angular_momentum,
                   controller=args.controller, solver=args.solver, mu=args.mu)

    def __init__(self, robot, *, height: float = 0.05, squat: float | None = None,
                 takeoff_extension: float | None = None, push_s: float | None = None,
                 land_extension: float | None = None, controller: str = "qp", solver: str = "proxsuite",
                 mu: float = 0.7, settle_s: float = 0.3, squat_s: float = 0.6, hold_s: float = 0.1,
                 ramp_out_s: float = 0.04, ramp_in_s: float = 0.08, touchdown_n: float = 15.0,
                 land_kp: float = 20.0, land_depth: float | None = None, land_hold_s: float = 0.1, soft_s: float = 0.15,
                 gain_ramp_s: float = 0.3,
                 recover_s: float = 1.0, stand_s: float = 0.8, landing_gain_ratio: float = 0.3, landing_speed: float = 0.2,
                 f_max_mg: float = 3.0, energy_weight: float = ENERGY_WEIGHT, angular_momentum: bool = True,
                 flight_orientation_scale: float = 1.0, liftoff_s: float = 0.03, flight_energy_scale: float = 3.0):
        super().__init__(robot)
        if controller != "qp":
            raise wbc.WbcError("jumping needs the QP controller (no-contact phase, contact transitions, soft tasks)")
        self._set_shape(robot_params(robot, "jump", required=JUMP_KEYS), height, squat, takeoff_extension, push_s,
                        land_extension, land_depth)
        self.settle_s, self.squat_s, self.hold_s = settle_s, squat_s, hold_s
        self.ramp_out_s, self.ramp_in_s, self.touchdown_n = ramp_out_s, ramp_in_s, touchdown_n
        self.land_kp, self.soft_s, self.gain_ramp_s = land_kp, soft_s, gain_ramp_s
        self.land_hold_s = land_hold_s
        self.recover_s, self.stand_s, self.landing_gain_ratio = recover_s, stand_s, landing_gain_ratio
        self.landing_speed = landing_speed
        self.flight_orientation_scale = float(flight_orientation_scale)
        if not (math.isfinite(liftoff_s) and liftoff_s >= 0):
            raise wbc.WbcError(f"liftoff_s must be finite and >= 0 (0: no lift-off blend), got {liftoff_s}")
        self.liftoff_s = float(liftoff_s)
        self.energy_weight = float(energy_weight)
        self.flight_energy_scale = float(flight_energy_scale)
        self.mu = mu
        q0 = robot.q_reference("half_sitting")
        robot.update(q0, np.zeros(robot.nv))
        self.z_stand = float(robot.com[2])
        self._com0 = robot.com.copy()
        self._com_ref = robot.com.copy()
        feet = {s: robot.frame_placement(robot.feet[s]).copy() for s in SIDES}
        self._feet0 = feet
        self._com0[:2] = 0.5 * (feet["left"].translation[:2] + feet["right"].translation[:2])
        self.h_stand = {s: self.z_stand - feet[s].translation[2] for s in feet}
        self._plan_leap()
        self._build_controller(q0, feet, mu, f_max_mg, solver, angular_momentum)
        self._reset_state(feet)

    def _set_shape(self, d, height, squat, takeoff_extension, push_s, land_extension, land_depth) -> None:
        """The jump's shape [m, s]: the arguments given, else the robot description's ``[jump]``."""
        self.squat = d["squat"] if squat is None else float(squat)
        self.height = float(height)
        if takeoff_extension is None:  # leave at least 40 % of the apex to the ballistic rise
            takeoff_extension = min(d["takeoff_extension"], 0.6 * self.height)
        self.takeoff_extension = float(takeoff_extension)
        self.push_s = d["push_s"] if push_s is None else float(push_s)
        self.land_extension = d["land_extension"] if land_extension is None else float(land_extension)
        if not self.height > self.takeoff_extension:
            raise wbc.WbcError(f"--height ({self.height} m) must exceed the take-off extension ({self.takeoff_extension} m): "
                               "the CoM apex is the take-off height plus the ballistic rise")
        if not (self.squat > 0 and self.push_s > 0):
            raise wbc.WbcError("squat depth and push time must be > 0")
        self.land_depth = self.squat if land_depth is None else float(land_depth)

    def _plan_leap(self) -> None:
        """The take-off velocity for the ballistic apex and the clock of the phases."""
        self.v0 = math.sqrt(2 * GRAVITY * (self.height - self.takeoff_extension))
        self.t_squat = self.settle_s
        self.t_push = self.settle_s + self.squat_s + self.hold_s
        self.t_takeoff = self.t_push + self.push_s
        self._squat_c = quintic(self.squat_s, 0.0, 0.0, 0.0, -self.squat, 0.0, 0.0)
        self._push_c = quintic(self.push_s, -self.squat, 0.0, 0.0, self.takeoff_extension, self.v0, -GRAVITY)
        # predicted flight: from take-off to the CoM back at z_s (the soles touch down with the
        # legs in their standing shape)
        self.flight_pred = (self.v0 + math.sqrt(self.v0**2 + 2 * GRAVITY * self.takeoff_extension)) / GRAVITY
        self.duration = self.t_takeoff + self.flight_pred + 0.3 + self.land_hold_s + self.recover_s + self.stand_s

    def _build_controller(self, q0, feet, mu, f_max_mg, solver, angular_momentum) -> None:
        """The soles' contacts, the tasks, the QP, and the soles' ramp-out before take-off."""
        robot, g = self.robot, JUMP_GAINS
        f_min = 0.02 * robot.mass * GRAVITY
        f_max = f_max_mg * robot.mass * GRAVITY
        self.contacts = {s: foot_contact(robot, s, mu=mu, f_min=f_min, f_max=f_max) for s in SIDES}
        self.com = ComTask(self._com0, kp=g["com"]["kp"], weight=g["com"]["weight"])
        self.feet = {s: FramePoseTask(robot.feet[s], feet[s], name=f"{s}_foot_pose", kp=g["feet"]["kp"],
                                      weight=g["feet"]["weight"]) for s in SIDES}
        self.orientation_tasks = [
            FrameOrientationTask(frame, robot.frame_placement(frame).rotation.copy(), name=key,
                                 kp=g[key]["kp"], weight=g[key]["weight"])
            for key, frame in (("pelvis", pelvis_frame(robot)), ("torso", torso_frame(robot)))]
        self.posture = PostureTask(robot, q0, joints=leg_torso_joints(robot), kp=g["posture"]["kp"],
                                   weight=g["posture"]["weight"])
        self.arms = PostureTask(robot, q0, joints=arm_joints(robot), name="arms", kp=g["arms"]["kp"], weight=g["arms"]["weight"])
        self.moments = FootMomentTask(self.contacts["left"], self.contacts["right"], weight=g["foot_moments"]["weight"])
        # the moment task drops by itself while a sole is out of the controller (Controller._active_tasks)
        self.momentum = AngularMomentumTask(robot, kd=g["angular_momentum"]["kd"], weight=g["angular_momentum"]["weight"])
        tasks = [self.com, *self.orientation_tasks, self.posture, self.arms, self.moments]
        if angular_momentum:
            tasks.append(self.momentum)
        self.controller = wbc.QPController(robot, [self.contacts["left"], self.contacts["right"]], tasks, solver=solver,
                                           energy_weight=self.energy_weight)
        # §IV: both soles' bounds ramp to zero over the last ramp_out_s of the push; at the
        # take-off the contacts go and the feet's pose tasks come
        self.schedule = contact_schedule()
        self._transition = {s: self.schedule.ramp_out(self.contacts[s], self.t_takeoff - self.ramp_out_s, self.ramp_out_s,
                                                      then_add=(self.feet[s],)) for s in SIDES}

    def _reset_state(self, feet) -> None:
        self.phase = "stand"
        self.foot_state = {"left": "stance", "right": "stance"}  # stance / ramp_out / air / ramp_in
        self._airborne_seen = {"left": False, "right": False}
        self._touchdown_t = {"left": None, "right": None}
        self.takeoff_time: float | None = None
        self.takeoff_state: dict | None = None
        self.first_touchdown: float | None = None
        self.touchdowns: list[dict] = []
        self._momentum_removed = False
        self._land_plan = None  # (t0, T, coefficients) of the landing CoM reference
        self._recover = None  # (t0, coefficients) of the return to the standing height
        self._foot_ref_z = {s: float(feet[s].translation[2]) for s in feet}
        self._descend = dict(self._foot_ref_z)
        self._plant_touch = {"left": 1.0, "right": 1.0}
        self._meas_n = {"left": 0.0, "right": 0.0}

    # ------------------------------------------------------------------ helpers
    def planned_com_height(self, t: float) -> tuple[float, float, float]:
        """(z, ż, z̈) of the designed CoM height up to take-off (standing, squat, push)."""
        zs = self.z_stand
        if t < self.t_squat:
            return zs, 0.0, 0.0
        if t < self.t_push:
            p, v, a = eval_quintic(self._squat_c, self.squat_s, t - self.t_squat)
            return zs + p, v, a
        p, v, a = eval_quintic(self._push_c, self.push_s, t - self.t_push)
        return zs + p, v, a

    # ------------------------------------------------------------------ per step
    def update(self, t, q, v, plant) -> None:
        robot = self.robot
        robot.update(q, v)
        for s in SIDES:
            self._meas_n[s] = measured_normal(plant, robot, robot.feet[s])
            self._plant_touch[s] = float(plant.links_in_contact(robot.feet[s]))
        self._run_schedule(t)
        if self.phase in ("stand", "squat", "push"):
            self._before_takeoff(t)
        if self.phase == "flight" or any(st == "air" for st in self.foot_state.values()):
            self._flight(t)
        if self.phase in ("landing", "recover"):
            self._after_landing(t)

    def _before_takeoff(self, t) -> None:
        if t < self.t_squat:
            self.phase = "stand"
        elif t < self.t_push:
            self.phase = "squat"
        else:
            self.phase = "push"
        z, vz, az = self.planned_com_height(t)
        ref = self._com0.copy()
        ref[2] = z
        self._com_ref = ref
        self.com.set_target(ref, np.array([0.0, 0.0, vz]), np.array([0.0, 0.0, az]))
        if self.phase == "push" and all(self.foot_state[s] == "air" for s in SIDES):
            self._take_off(t)

    def _run_schedule(self, t) -> None:
        """The contact transitions at ``t`` (ramps end on the control step nearest their end)
        and each sole's state from them: ramping out, in the air, ramping in, in stance."""
        self.schedule.time_tolerance = 0.5 * self.controller_dt
        self.schedule.update(self.controller, t)
        for s in SIDES:
            tr = self._transition[s]
            if tr is None or tr.state == "pending":
                continue
            if tr.state == "running":
                self.foot_state[s] = "ramp_out" if tr.kind == "out" else "ramp_in"
                continue
            self._transition[s] = None
            self.foot_state[s] = "air" if tr.kind == "out" else "stance"

    # ------------------------------------------------------------------ outputs
    def extra_log(self, t) -> dict:
        com_kp = float(self.com.kp[0]) if self.com in self.controller.tasks else np.nan
        out = {"state/phase": float(PHASES.index(self.phase)), "state/com_kp": com_kp}
        for s in ("left", "right"):
            out[f"ref/{s}_foot_z"] = self._foot_ref_z[s] if self.foot_state[s] == "air" else np.nan
            out[f"state/{s}_air"] = float(self.foot_state[s] == "air")
            out[f"plant/{s}_touch"] = self._plant_touch[s]
        return out

    def metrics(self, log, **kw) -> dict:
        m = super().metrics(log, **kw)
        m.update(jump_metrics(self, log, fell=kw["fell"]))
        return m

    def plots(self, log, out) -> None:
        super().plots(log, out)
        from ...plots import plot_jump

        plot_jump(self, log, out)
