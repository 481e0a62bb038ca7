"""The ladder-climbing behaviour (§V-D): contacts, tasks and the QP, and the phase machine
that moves one limb at a time through the plan's key postures. See docs/ladder.md."""

from __future__ import annotations

import difflib
import math

import numpy as np
import pinocchio as pin

import wbc
from contacts import LineContact, PlaneContact, PointContact, foot_contact
from tasks import ComTask, ContactForceTask, FrameOrientationTask, FramePoseTask, KeepBehindTask, PostureTask
from wbc.transitions import ContactSchedule

from ...gait import min_jerk
from ...scene import Ladder as LadderGeometry
from ..base import Behaviour, _quat_to_rot, base_metrics
from ..common import merged_gains
from .collision import ladder_collisions
from .design import RobotDimensions, check_key_postures, check_reachable
from .forces import static_distribution
from .metrics import climb_metrics
from .params import (
    ENERGY_WEIGHT,
    GRASPS,
    LADDER_GAINS,
    LADDER_KEYS,
    LADDER_OPTIONAL_KEYS,
    SIDES,
    design_params,
    named,
    posture_reference,
)
from .plan import ClimbPlan, Phase, SwingPath
from .record import ClimbRecording

#: The design values ``Ladder(**overrides)`` may replace: the keys of a ``[ladder]`` table (the
#: ``inclined`` blend is applied before the overrides, so it is not one of them).
OVERRIDE_KEYS = tuple(k for k in (*LADDER_KEYS, *LADDER_OPTIONAL_KEYS) if k != "inclined")


def _check_overrides(overrides: dict) -> None:
    """Refuse an unknown design override, naming it and the known ones (a typo would
    otherwise be ignored and the design value left as it was)."""
    unknown = [k for k in overrides if k not in OVERRIDE_KEYS]
    if unknown:
        hints = []
        for k in unknown:
            near = difflib.get_close_matches(k, OVERRIDE_KEYS, n=1)
            hints.append(f"{k!r}" + (f" (did you mean {near[0]!r}?)" if near else ""))
        raise wbc.WbcError(f"Ladder: unknown design override {', '.join(hints)}; "
                           f"the known ones: {', '.join(sorted(OVERRIDE_KEYS))}")


class Ladder(ClimbRecording, Behaviour):
    """Climb a ladder with hands and feet (§V-D): bilateral hand grasps, line contacts on rungs."""

    name = "ladder"
    help = "climb a ladder with hands and feet (§V-D)"
    default_duration = None

    @classmethod
    def add_arguments(cls, parser) -> None:
        parser.add_argument("--rungs", type=int, default=4, help="number of rungs to climb (one climbing cycle each)")
        parser.add_argument("--spacing", type=float, default=None, help="rung spacing along the rails [m]")
        parser.add_argument("--incline", type=float, default=90.0, help="ladder incline from the ground [deg] (90: vertical)")
        parser.add_argument("--rung-shape", default="round", choices=["round", "square"],
                            help="round rungs (feet: line contacts) or square ones (feet: narrow plane contacts)")
        parser.add_argument("--rung-radius", type=float, default=None, help="rung radius / half-depth [m]")
        parser.add_argument("--ladder-distance", type=float, default=None, help="x of the ladder's foot [m]")
        parser.add_argument("--ladder-width", type=float, default=None, help="rail centre-to-centre width [m]")
        parser.add_argument("--rung-friction", type=float, default=0.8, help="Coulomb coefficient of the rungs in the plant")
        parser.add_argument("--mu", type=float, default=0.6, help="rung friction coefficient assumed by the controller")
        parser.add_argument("--grasp", default="fixed", choices=list(GRASPS),
                            help="hand grasp: weld + bilateral 6-row plane contact (default), or ball joint + "
                                 "bilateral 3-row point contact")
        parser.add_argument("--hands-above", type=int, default=None, help="hands this many rungs above the feet")
        parser.add_argument("--pace", type=float, default=1.0, help="scale every phase duration by this factor")
        parser.add_argument("--collisions", action="store_true",
                            help="keep shins, thighs, forearms and torso off the rungs and rails with collision-avoidance "
                                 "rows in the QP (wbc.collision)")
        # DAQP by default here (not ProxSuite): the climb is a closed loop that amplifies
        # round-off, and only DAQP gives the same digits in every process (docs/ladder.md);
        # --warm-active-set (common to every behaviour, applied by sims.cli.make_behaviour)
        # stays off here unless asked for: the climb is sensitive to it
        parser.set_defaults(solver="daqp")

    @classmethod
    def from_args(cls, robot, args):
        return cls(robot, rungs=args.rungs, spacing=args.spacing, incline_deg=args.incline, rung_shape=args.rung_shape,
                   rung_radius=args.rung_radius, ladder_distance=args.ladder_distance, ladder_width=args.ladder_width,
                   rung_friction=args.rung_friction, mu=args.mu, grasp=args.grasp, hands_above=args.hands_above,
                   pace=args.pace, controller=args.controller, solver=args.solver, collisions=args.collisions)

    def __init__(self, robot, *, rungs: int = 4, spacing: float | None = None, incline_deg: float = 90.0,
                 rung_shape: str = "round", rung_radius: float | None = None, ladder_distance: float | None = None,
                 ladder_width: float | None = None, rung_friction: float = 0.8, mu: float = 0.6, grasp: str = "fixed",
                 hands_above: int | None = None, pace: float = 1.0, controller: str = "qp", solver: str = "daqp",
                 touchdown_n: float | None = None, grasp_tolerance: float = 0.012, landing_gain_ratio: float = 0.25,
                 regularization: float = 1e-7, warm_active_set: bool = False, collisions: bool = False, **overrides):
        super().__init__(robot)
        if controller != "qp":
            raise wbc.WbcError("ladder climbing needs the QP controller (bilateral contacts, transitions, soft tasks)")
        if grasp not in GRASPS:
            raise wbc.WbcError(f"grasp must be one of {GRASPS}, got {grasp!r}")
        if rungs < 1:
            raise wbc.WbcError(f"rungs must be >= 1, got {rungs}")
        _check_overrides(overrides)
        given = {"spacing": spacing, "rung_radius": rung_radius, "x_base": ladder_distance, "width": ladder_width,
                 "hands_above": hands_above}
        p = design_params(robot, incline_deg, pace=pace, grasp=grasp, given=given, overrides=overrides)
        self.params = p
        self.rungs = int(rungs)
        self.mu = float(mu)
        self.grasp_kind = grasp
        # a touch-down is a measured normal force above 3 % of the weight
        self.touchdown_n = 0.03 * robot.mass * 9.81 if touchdown_n is None else float(touchdown_n)
        #: a late foot resting within this distance (m) of its path's end counts as landed
        self.late_touch_tolerance = 0.02
        self.grasp_tolerance = grasp_tolerance
        self.landing_gain_ratio = landing_gain_ratio
        self.incline_deg = float(incline_deg)
        self._add_frames(robot, p)
        self._build_ladder(robot, p, incline_deg, rung_shape, rung_friction)
        self._plan_climb(robot, p)
        self._make_contacts(robot, p, rung_shape, mu, grasp)
        self._make_tasks(robot, p)
        self._make_controller(robot, p, solver, regularization, warm_active_set, collisions)
        self._reset_state(p)

    def _add_frames(self, robot, p) -> None:
        """The sole point that rests on a rung and the grasp point between the fingers."""
        for side in SIDES:
            sole = robot.feet[side]
            robot.add_frame(f"{side}_rung_foot", sole, p["foot_offset"])
            # x: from the wrist toward the fingertips, y: along the rung (the fingers close about it)
            parent, offset = p["grasp_frame"]["parent"], p["grasp_frame"]["translation"]
            R = np.column_stack([np.asarray(a, float) for a in p["grasp_axes"][side]])
            robot.add_frame(f"{side}_grasp", named(parent, side), offset, R)
            if p.get("sole_shape"):  # a sole that cannot rest on a rung by its own shapes (read by the plant)
                spec = {k: named(v, side) if isinstance(v, str) else v for k, v in p["sole_shape"].items()}
                spec.setdefault("name", f"{side}_rung_sole")
                extra = [e for e in getattr(robot, "extra_collisions", []) if e.get("name") != spec["name"]]
                robot.extra_collisions = extra + [spec]

    def _build_ladder(self, robot, p, incline_deg, rung_shape, rung_friction) -> None:
        """Refuse a ladder out of the robot's reach (before any IK), list the candidate rungs
        of the hands and build the ladder's geometry."""
        self.dimensions = RobotDimensions.from_robot(robot, p)
        check_reachable(robot.name, self.dimensions, p["spacing"], incline_deg)
        if p.get("hands_above") is None:
            # hands between shoulder height and a straight arm above it (along the rails)
            d = self.dimensions
            lo = max(1, math.ceil(d.shoulder_height / p["spacing"]))
            hi = max(lo, math.floor((d.shoulder_height + d.arm.longest) / p["spacing"]))
            p["hands_above_candidates"] = list(range(lo, hi + 1))
        else:
            p["hands_above_candidates"] = [int(p["hands_above"])]
        n_rungs = self.rungs + max(p["hands_above_candidates"]) + 2
        try:
            self.ladder = LadderGeometry(n_rungs=n_rungs, spacing=p["spacing"], incline_deg=incline_deg, x_base=p["x_base"],
                                         width=p["width"], rung_radius=p["rung_radius"], shape=rung_shape,
                                         friction=rung_friction)
        except ValueError as exc:
            raise wbc.WbcError(f"bad ladder: {exc}") from None
        self.rung_friction = rung_friction

    def _plan_climb(self, robot, p) -> None:
        """The hands' rung (the candidate whose extreme key postures the IK reaches best), the
        key postures and phases, refused if a key posture misses a rung."""
        p.setdefault("d_ground", p["d_tall"])
        p.setdefault("foot_y_ground", p["foot_y"])
        p["q_ref"], p["posture_weights"] = posture_reference(robot, p)
        if len(p["hands_above_candidates"]) > 1:
            res = ClimbPlan(robot, self.ladder, p, self.rungs, build=False).hands_above_residuals(p["hands_above_candidates"])
            p["hands_above_residuals_m"] = res
            p["hands_above"] = min(res, key=lambda h: (round(res[h], 3), -h))
        else:
            p["hands_above"] = p["hands_above_candidates"][0]
        # the plant's ladder: the rungs the climb uses (each rung is a body PyBullet collides)
        self.ladder.n_rungs = self.rungs + p["hands_above"] + 2
        self.plan = ClimbPlan(robot, self.ladder, p, self.rungs)
        check_key_postures(robot, self.ladder, self.plan.keys, p["key_tolerance"], p["gripper_keyword"])
        self.duration = self.plan.nominal_duration + 1.0
        q0 = self.plan.keys[0].q
        robot.update(q0, np.zeros(robot.nv))
        self._com_ref = robot.com.copy()

    def _make_contacts(self, robot, p, rung_shape, mu, grasp) -> None:
        """Soles on the ground, rung contacts under the feet, bilateral hand grasps."""
        self.hand_frames = {s: f"{s}_grasp" for s in SIDES}
        self.foot_frames = {s: f"{s}_rung_foot" for s in SIDES}
        # f_max of a foot: 1.5 × the weight. The §IV ramps scale f_min and f_max by the activation;
        # with the default 5 kN bound a foot would keep its load until the last few per cent of
        # the ramp and drop it at once.
        f_min, f_max = 10.0, 1.5 * robot.mass * 9.81
        self.ground_contacts = {s: foot_contact(robot, s, mu=0.7, f_min=f_min, f_max=f_max, name=f"{s}_sole") for s in SIDES}
        ly = {s: robot.foot_geometry[robot.feet[s]].ly for s in SIDES}
        # a sole that starts to slip on its rung (yaw: the torsion its friction gives depends on a
        # pressure distribution the controller does not choose) is braked in the contact's rows
        # (Contact.damping) at the rate the foot's orientation task damps the free foot,
        # 2√kp (critical damping), instead of kept turning at the rate it reached
        kp_foot = merged_gains(LADDER_GAINS, p.get("gains"))["foot_orientation"]["kp"]
        damping = 2.0 * math.sqrt(kp_foot)
        if rung_shape == "round":
            # the line under the sole, shortened: the rung's collision segments give a few points.
            # Its ends' friction pyramids have their vertices on the foot's axes (pyramid_phase
            # π/4): the feet push along themselves (the lean on the hands) and, against each
            # other, along the rung (the yaw couple of one hand's pull), where the full μ holds;
            # faces on the axes would keep 1/√2 of it there.
            self.rung_contacts = {s: LineContact(self.foot_frames[s], ly=p["line_fraction"] * ly[s], mu=mu, f_min=f_min,
                                                 f_max=f_max, pyramid_phase=math.pi / 4, damping=damping,
                                                 name=f"{s}_rung_foot").bind(robot)
                                  for s in SIDES}
        else:
            self.rung_contacts = {s: PlaneContact(self.foot_frames[s], lx=1.6 * self.ladder.rung_radius, ly=0.85 * ly[s], mu=mu,
                                                  f_min=f_min, f_max=f_max, damping=damping, name=f"{s}_rung_foot").bind(robot)
                                  for s in SIDES}
        HandContact, hand_kw = {"fixed": (PlaneContact, {"lx": 0.05, "ly": 0.05}), "point": (PointContact, {})}[grasp]
        self.hand_contacts = {s: HandContact(self.hand_frames[s], unilateral=False, grip_force=p["grip_force"],
                                             grip_moment=p["grip_moment"], name=f"{s}_hand", **hand_kw).bind(robot)
                              for s in SIDES}

    def _make_tasks(self, robot, p) -> None:
        """CoM, pelvis, posture, swing, knee-clearance, foot-orientation and force tasks."""
        g = self.gains = merged_gains(LADDER_GAINS, p.get("gains"))
        q0 = self.plan.keys[0].q
        self.com_task = ComTask(self._com_ref, kp=g["com"]["kp"], weight=g["com"]["weight"])
        self.pelvis_task = FrameOrientationTask(p["pelvis_frame"], self.plan.keys[0].pelvis_R, name="pelvis",
                                                kp=g["pelvis"]["kp"], weight=g["pelvis"]["weight"])
        self.posture = PostureTask(robot, q0, kp=g["posture"]["kp"], weight=g["posture"]["weight"])
        self.swing_tasks = {}
        for s in SIDES:
            self.swing_tasks[("foot", s)] = FramePoseTask(self.foot_frames[s], name=f"{s}_foot_swing",
                                                          kp=g["swing_foot"]["kp"], weight=g["swing_foot"]["weight"])
            self.swing_tasks[("hand", s)] = FramePoseTask(self.hand_frames[s], name=f"{s}_hand_swing",
                                                          kp=g["swing_hand"]["kp"], weight=g["swing_hand"]["weight"])
        # knees behind the rung above the foot (a shank resting on it would carry load the model
        # does not know about)
        self.knee_tasks = {s: KeepBehindTask(named(p["knee_frame"], s), name=f"{s}_knee_clearance",
                                             kp=g["knee"]["kp"], weight=g["knee"]["weight"]).bind(robot) for s in SIDES}
        self.foot_orient = {s: FrameOrientationTask(self.foot_frames[s], np.eye(3), name=f"{s}_foot_orientation",
                                                    kp=g["foot_orientation"]["kp"], weight=g["foot_orientation"]["weight"])
                            for s in SIDES}
        # Internal forces (§III end, §V-A): with four contacts (22 rows) 16 contact-force
        # directions do not move the robot. The QP is given, as force tasks of small weight, the
        # static distribution that the key postures need with the least torque relative to each
        # joint's limit (weak wrists, strong knees); without it the choice is left to the torque
        # regulariser, which loads the weak joints and jumps between steps when one hand holds.
        # Force tasks of a contact that is not active drop out by themselves.
        self.force_tasks = {}
        for c in [*self.ground_contacts.values(), *self.rung_contacts.values(), *self.hand_contacts.values()]:
            self.force_tasks[c.name] = ContactForceTask(c, {k: 0.0 for k in c.component_names}, name=f"{c.name}_force",
                                                        weight=g["internal_force"]["weight"])
        self._static_cache: dict = {}

    def _make_controller(self, robot, p, solver, regularization, warm_active_set, collisions) -> None:
        """The QP on the ground contacts and the hands, optionally with collision rows."""
        contacts = [self.ground_contacts["left"], self.ground_contacts["right"], self.hand_contacts["left"],
                    self.hand_contacts["right"]]
        # collision avoidance (wbc.collision): the limbs that must stay off the rungs and rails
        self.collisions = None
        if collisions:
            links = [named(n, s_) for n in p["collision_links"] for s_ in SIDES]
            links = list(dict.fromkeys(links))  # a side-less name once
            self.collisions = ladder_collisions(robot, self.ladder, links, security_distance=p["collision_security"],
                                                influence_distance=p["collision_influence"])
        # ε of the QP's ‖τ − τ_b‖² regularisation: hanging from one hand needs large internal
        # forces (hands against feet) that the default ε = 1e-6 (relative to the Hessian's
        # trace, dominated by the light gripper links) trades for metres/s² of task error.
        self.controller = wbc.QPController(robot, contacts, [self.com_task, self.pelvis_task, self.posture,
                                                             *self.force_tasks.values()],
                                           solver=solver,
                                           # η: the value the climb was designed and validated at
                                           energy_weight=ENERGY_WEIGHT,
                                           regularization=regularization,
                                           solver_options={"eps_abs": 1e-7} if solver == "proxsuite" else None,
                                           # off by default: every active step solved by the back-end; the
                                           # climb amplifies the ~1e-6 (relative) differences between the
                                           # last active set's exact optimum and DAQP's (docs/ladder.md)
                                           warm_active_set=warm_active_set,
                                           jacobi_scaling=bool(p.get("jacobi_scaling", False)),
                                           limits=[self.collisions] if self.collisions is not None else [])
        # §IV: a limb's contact ramps out over the last ``ramp`` of the move phase before its
        # swing (removed at the phase's end) and in from the touch-down or grasp (the ramp's end
        # ends the limb's phase); the activation alone, against each contact's own f_max, from
        # exactly 0 at the contact's first step (its bounds pinned at f = 0 for that step). Each
        # ramp lies within one phase: the schedule runs on the phase's clock (time since the
        # phase began), and a ramp-out, given by its end, ends exactly at the phase's duration.
        self.schedule = ContactSchedule("min_jerk", mode="activation", min_activation=0.0)

    def _reset_state(self, p) -> None:
        """Where the limbs are, the phase, the swing and what the run records."""
        self.foot_rung = {s: 0 for s in SIDES}
        self.hand_rung = {s: p["hands_above"] for s in SIDES}
        self.grasp_ids: dict[str, list | None] = {s: None for s in SIDES}
        self.phase_index = 0
        self.sub = "main"  # "main" | "ramp_in"
        self.phase_t0 = 0.0
        self._ramp = None  # the schedule's transition of the phase's contact, while it runs
        self.path: SwingPath | None = None
        self.swing_ref = {}
        self.events: list[dict] = []
        self.done = False
        self._plant = None
        self.unplanned_links: dict[str, float] = {}
        self.unplanned_first: dict[str, float] = {}
        self._contact_log: list = []  # per step, the plant's raw contact points (see finish_log)
        self._distance_log: list = []  # (step, closest robot–ladder distance) samples
        self._step_count = 0

    def initial_state(self):
        q = self.plan.keys[0].q.copy()
        self._q0 = q.copy()
        return q, np.zeros(self.robot.nv)

    def setup_scene(self, plant) -> None:
        self._plant = plant
        self.ladder.build(plant)
        model = self.robot.model
        self._hand_links = {}
        for side in SIDES:
            jid = model.getJointId(named(self.params["hand_root_joint"], side))
            sub = set(model.subtrees[jid])
            names = [f.name for f in model.frames if f.type == pin.FrameType.BODY and f.parentJoint in sub]
            links = [plant.link_index[n] for n in names if n in plant.link_index]
            self._hand_links[side] = links
            self._hand_links_all = getattr(self, "_hand_links_all", []) + links
            for body in self.ladder.body_ids():
                for n in names:
                    if n in plant.link_index:
                        plant.set_collision(n, body, False)
        self._index_links(plant)
        for side in SIDES:
            self._make_grasp(plant, side, self.hand_rung[side])

    def _make_grasp(self, plant, side, rung) -> None:
        """Close the hand where it is now: weld (or ball-joint) the grasp frame to the rung.
        ``collide=True``: the plant leaves collision filtering alone, the hand's links already
        ignore the whole ladder (see :meth:`setup_scene`)."""
        frame = self.hand_frames[side]
        body = self.ladder.rung_ids[rung - 1]
        M = plant.link_origin(frame)
        self.grasp_ids[side] = [plant.grasp(frame, body, point_world=M.translation, kind=self.grasp_kind, collide=True)]

    def _release(self, plant, side) -> None:
        for cid in self.grasp_ids[side] or ():
            plant.release(cid)
        self.grasp_ids[side] = None

    def tracked_contacts(self):
        out = []
        for s in SIDES:
            out.append((f"{s}_foot", self.robot.feet[s]))
        for s in SIDES:
            out.append((f"{s}_rung_foot", self.foot_frames[s]))
        return out

    def contact_friction(self, name: str) -> float:
        return self.rung_friction if "rung" in name else self.ground_friction

    # ------------------------------------------------------------------ helpers
    def _key_contacts(self, key_index: int, drop: str | None):
        st = self.plan.keys[key_index].stance
        cs = [self._foot_contact(s, st.feet[s]) for s in SIDES if drop != f"foot:{s}"]
        cs += [self.hand_contacts[s] for s in SIDES if drop != f"hand:{s}"]
        return cs

    def static_forces(self, key_index: int, drop: str | None = None) -> dict:
        """{contact name: force} holding key posture ``key_index`` still with the limb ``drop``
        ("foot:left", "hand:right", ...) off (:func:`~.forces.static_distribution`). Cached."""
        ck = (key_index, drop)
        if ck not in self._static_cache:
            self._static_cache[ck] = static_distribution(self.robot, self.plan.keys[key_index].q,
                                                         self._key_contacts(key_index, drop))
        return self._static_cache[ck]

    def _set_force_targets(self, ph: Phase, s: float, blend: tuple | None = None) -> None:
        """Force-task targets: the static distributions of the phase's two keys, interpolated by
        ``s``; ``blend = (drop, a)`` mixes in the distribution with a limb off, weight 1 − a."""
        drop = f"{ph.kind}:{ph.limb}" if ph.kind in ("foot", "hand") and self.sub == "main" else None
        A = self.static_forces(ph.key_from, drop)
        B = self.static_forces(ph.key_to, drop)
        targets = {}
        for name in [*A, *(n for n in B if n not in A)]:  # a fixed order (not a set's: hash-seeded)
            fa = A.get(name, B.get(name))
            fb = B.get(name, fa)
            targets[name] = (1.0 - s) * fa + s * fb
        if blend is not None:
            bdrop, a = blend
            Kb = self.static_forces(ph.key_to, bdrop)
            for name, f in targets.items():
                targets[name] = a * f + (1.0 - a) * Kb.get(name, np.zeros_like(f))
        for name, f in targets.items():
            task = self.force_tasks.get(name)
            if task is not None:  # its components are all of the contact's, in their order
                task.target = np.array(f, dtype=float)

    def _foot_contact(self, side, rung):
        return self.ground_contacts[side] if rung == 0 else self.rung_contacts[side]

    def _interp(self, ph: Phase, t: float):
        """CoM, posture and pelvis references of phase ``ph`` at local time t."""
        A, B = self.plan.keys[ph.key_from], self.plan.keys[ph.key_to]
        s, ds, dds = min_jerk(t / ph.duration)
        sd, sdd = ds / ph.duration, dds / ph.duration**2
        dc = B.com - A.com
        self._com_ref = A.com + s * dc
        self.com_task.set_target(self._com_ref, dc * sd, dc * sdd)
        qa, qb = A.q[7:], B.q[7:]
        q = B.q.copy()
        q[7:] = qa + s * (qb - qa)
        self.posture.set_target(q)
        self.posture.set_velocity_reference(((qb - qa) * sd)[self._posture_idx], None)
        w = pin.log3(B.pelvis_R @ A.pelvis_R.T)
        self.pelvis_task.set_target(pin.exp3(s * w) @ A.pelvis_R)

    @property
    def _posture_idx(self):
        return self.posture.idx_q - 7

    def _start_phase(self, t, plant) -> None:
        ph = self.plan.phases[self.phase_index]
        ph.start = t
        self.phase_t0 = t
        self.sub = "main"
        ctrl, robot = self.controller, self.robot
        self.schedule.clear()  # the last phase's ramp is over; this phase's clock starts at 0
        if ph.kind == "move" and ph.ramp_out is not None:
            # the limb's contact ends its ramp-out, and the schedule removes it, at the phase's end
            self._ramp = self.schedule.ramp_out(self._ramp_contact(ph.ramp_out), None, self.params["ramp"],
                                                end=ph.duration)
        elif ph.kind == "foot":  # the foot's contact was removed at the end of its ramp-out
            side = ph.limb
            if self.foot_orient[side] in ctrl.tasks:
                ctrl.remove_task(self.foot_orient[side])
            M = robot.frame_placement(self.foot_frames[side])
            p0 = M.translation.copy()
            p1 = self.plan.foot_target(side, ph.to_rung).translation.copy()
            # back out from under the rung above before rising (the toe is under it), up behind
            # the ladder, then forward and down onto the new rung
            back = self.params["swing_back"]
            wps = [p0, p0 + np.array([-0.3 * back, 0.0, 0.01]), p0 + np.array([-back, 0.0, 0.03]),
                   p1 + np.array([-back, 0.0, 0.04]), p1 + np.array([0.0, 0.0, 0.04]), p1 + np.array([0.0, 0.0, 0.015]),
                   p1 + np.array([0.0, 0.0, -0.01])]
            self.path = SwingPath(wps, ph.duration)
            self._swing_R = (M.rotation.copy(), np.eye(3))
            task = self.swing_tasks[("foot", side)]
            ctrl.add_task(task)
            self.events.append({"t": t, "event": "lift", "limb": f"{side}_foot", "rung": ph.from_rung})
        elif ph.kind == "hand":  # the hand's contact was removed at the end of its ramp-out
            side = ph.limb
            self._release(plant, side)
            M = robot.frame_placement(self.hand_frames[side])
            p0 = M.translation.copy()
            p1 = self.plan.hand_target(side, ph.to_rung)
            n = np.array([-math.sin(self.ladder.alpha), 0.0, math.cos(self.ladder.alpha)])  # toward the robot
            back = self.params.get("hand_back", 0.08)
            wps = [p0, p0 + back * n, p1 + back * n, p1 + 0.3 * back * n, p1]
            self.path = SwingPath(wps, ph.duration)
            self._swing_R = (M.rotation.copy(), self.plan.keys[ph.key_to].grasp_R[side])
            ctrl.add_task(self.swing_tasks[("hand", side)])
            self.events.append({"t": t, "event": "release", "limb": f"{side}_hand", "rung": ph.from_rung})

    def _track_swing(self, ph: Phase, t_local: float):
        kind, side = ph.kind, ph.limb
        task = self.swing_tasks[(kind, side)]
        progress = t_local / ph.duration
        if t_local <= ph.duration:
            pos, vel, acc = self.path(t_local)
        else:  # late: keep approaching slowly
            late = t_local - ph.duration
            pos, vel, acc = self.path.end.copy(), np.zeros(3), np.zeros(3)
            if kind == "foot":
                pos = pos - np.array([0.0, 0.0, min(0.05 * late, 0.05)])
                vel = np.array([0.0, 0.0, -0.05 if late < 1.0 else 0.0])
        R0, R1 = self._swing_R
        s = min_jerk(min(progress, 1.0))[0]
        R = pin.exp3(s * pin.log3(R1 @ R0.T)) @ R0
        g = self.gains["swing_foot" if kind == "foot" else "swing_hand"]
        ratio = 1.0 if progress < 0.7 else max(self.landing_gain_ratio,
                                               1.0 - (1.0 - self.landing_gain_ratio) * (progress - 0.7) / 0.3)
        # compliant approach (§IV): low stiffness along the contact normal only, the placement on
        # the rung (x, y) and the orientation stay stiff
        kp = np.full(6, g["kp"])
        kp[2] *= ratio
        task.kp[:] = kp
        task.kd[:] = 2.0 * np.sqrt(kp)
        v6, a6 = np.zeros(6), np.zeros(6)  # [linear; angular] (np.r_ costs ~10 µs a call)
        v6[:3], a6[:3] = vel, acc
        task.set_target(pin.SE3(R, pos), v6, a6)
        self.swing_ref[f"{side}_{kind}"] = pos

    def _arrived(self, ph: Phase, t_local: float, plant) -> bool:
        side = ph.limb
        progress = t_local / ph.duration
        if ph.kind == "foot":
            if progress < 0.7:
                return False
            frame = self.foot_frames[side]
            M = self.robot.frame_placement(frame)
            fz = plant.contact_wrench(frame, M)[2]
            if fz > self.touchdown_n:
                return True
            # late, at rest on its target with a contact: a soft contact (MuJoCo's) carries only
            # what the landing gain presses, which can stay below touchdown_n; a rigid one
            # (PyBullet's) exceeds it at the first touch
            if t_local <= ph.duration or not plant.links_in_contact(frame):
                return False
            speed = np.linalg.norm(self.robot.frame_velocity(frame)[:3])
            return speed < 0.03 and np.linalg.norm(M.translation - self.path.end) < self.late_touch_tolerance
        target = self.plan.hand_target(side, ph.to_rung)
        dist = np.linalg.norm(self.robot.frame_placement(self.hand_frames[side]).translation - target)
        speed = np.linalg.norm(self.robot.frame_velocity(self.hand_frames[side])[:3])
        # close the hand only when it is at the rung and (nearly) at rest: the contact model
        # assumes a stationary contact, and a moving hand welded at once would get an impulse
        return speed < 0.03 and (progress >= 0.9 and dist < self.grasp_tolerance
                                 or progress >= 1.3 and dist < 2 * self.grasp_tolerance)

    def _touch(self, ph: Phase, t, plant) -> None:
        """The limb has landed: its swing task goes, its contact ramps in from this step (the
        schedule adds it), a hand closes on the rung first."""
        ctrl, side = self.controller, ph.limb
        ctrl.remove_task(self.swing_tasks[(ph.kind, side)])
        if ph.kind == "foot":
            contact = self._foot_contact(side, ph.to_rung)
            self._ramp = self.schedule.ramp_in(contact, None, self.params["ramp"])
            ori = self.foot_orient[side]
            ori.set_target(self.robot.frame_placement(self.foot_frames[side]).rotation.copy())
            if ph.to_rung > 0 and ori not in ctrl.tasks:
                ctrl.add_task(ori)
            self.foot_rung[side] = ph.to_rung
            M = self.robot.frame_placement(self.foot_frames[side])
            err = float(np.linalg.norm(M.translation - self.plan.foot_target(side, ph.to_rung).translation))
            self.events.append({"t": t, "event": "touchdown", "limb": f"{side}_foot", "rung": ph.to_rung, "error_m": err})
        else:
            self._make_grasp(plant, side, ph.to_rung)
            self._ramp = self.schedule.ramp_in(self.hand_contacts[side], None, self.params["ramp"])
            self.hand_rung[side] = ph.to_rung
            M = self.robot.frame_placement(self.hand_frames[side])
            err = float(np.linalg.norm(M.translation - self.plan.hand_target(side, ph.to_rung)))
            self.events.append({"t": t, "event": "grasp", "limb": f"{side}_hand", "rung": ph.to_rung, "error_m": err})

    # ------------------------------------------------------------------ per step
    def update(self, t, q, v, plant) -> None:
        """One control step at ``t``: the knees' tasks, the contact ramps (the schedule), and the
        phase's references; a move phase ends at its duration (or with its ramp-out), a limb's
        phase when the ramp-in after its touch-down or grasp ends."""
        robot = self.robot
        robot.update(q, v)
        self._knees()
        if self.done:
            return
        if self.phase_index == 0 and self.plan.phases[0].start is None:
            self._start_phase(t, plant)
        ph = self.plan.phases[self.phase_index]
        tl = t - self.phase_t0
        self._run_schedule(tl)
        if ph.kind == "move":
            self._interp(ph, tl)
            s_ph = min_jerk(min(tl / ph.duration, 1.0))[0]
            if ph.ramp_out is not None:
                # the internal-force targets follow the ramp: the distribution without the limb
                # mixed in as its activation falls (a task-side blend, not the contact's bounds)
                self._set_force_targets(ph, s_ph, (ph.ramp_out, self._ramp.contact.activation))
                if self._ramp.state == "done":
                    self._next_phase(t, plant)
            else:
                self._set_force_targets(ph, s_ph)
                if tl >= ph.duration:
                    self._next_phase(t, plant)
        elif self.sub == "main":
            self._interp(ph, min(tl, ph.duration))
            self._set_force_targets(ph, min_jerk(min(tl / ph.duration, 1.0))[0])
            self._track_swing(ph, tl)
            if self._arrived(ph, tl, plant):
                self._touch(ph, t, plant)
                self._run_schedule(tl)  # the contact in the QP from this step
                self.sub = "ramp_in"
        else:
            self._set_force_targets(ph, 1.0, (f"{ph.kind}:{ph.limb}", self._ramp.contact.activation))
            if self._ramp.state == "done":
                self._next_phase(t, plant)

    def _run_schedule(self, tl) -> None:
        """The contact transitions at the phase's time ``tl``: a ramp-in ends on the control step
        nearest its end, a ramp-out (given by its end) at the first step at or after it."""
        self.schedule.time_tolerance = 0.5 * self.controller_dt
        self.schedule.update(self.controller, tl)

    def _ramp_contact(self, limb: str):
        """The contact of ``limb`` ("foot:left", "hand:right", ...) where it is now."""
        kind, side = limb.split(":")
        return self._foot_contact(side, self.foot_rung[side]) if kind == "foot" else self.hand_contacts[side]

    def _knees(self) -> None:
        """Add a knee's keep-behind task while its foot stands on a rung and the knee comes within
        ``margin`` of the design bound (the ankle's x minus the clearance); remove it once clear."""
        ctrl, p = self.controller, self.params
        ph = self.plan.phases[self.phase_index]
        for side in SIDES:
            task = self.knee_tasks[side]
            k = self.foot_rung[side]
            swinging = ph.kind == "foot" and ph.limb == side and self.sub == "main" and ph.start is not None
            on_rung = k > 0 and self._foot_contact(side, k) in ctrl.contacts
            if swinging:  # the knee of the moving leg stays behind the rungs it passes
                task.x_max = self.plan.knee_bound(side, ph.to_rung, p["knee_clearance"], lean=False)
            elif on_rung:
                task.x_max = self.plan.knee_bound(side, k, 0.5 * p["knee_clearance_tall"])
            if swinging or on_rung:
                x = task.x(self.robot)
                if task not in ctrl.tasks and x > task.x_max - task.margin:
                    ctrl.add_task(task)
                elif task in ctrl.tasks and x < task.x_max - 2.0 * task.margin:
                    ctrl.remove_task(task)
            elif task in ctrl.tasks:
                ctrl.remove_task(task)

    def _next_phase(self, t, plant) -> None:
        ph = self.plan.phases[self.phase_index]
        ph.end = t
        self.phase_index += 1
        if self.phase_index >= len(self.plan.phases):
            self.done = True
            self.phase_index -= 1
            return
        self._start_phase(t, plant)

    def camera_target(self, plant):
        return self.robot.com.copy()

    def fallen(self, q, plant) -> bool:
        """Fallen: the CoM is more than 0.3 m from its reference or the pelvis tilted past 60°."""
        R = _quat_to_rot(q[3:7])
        return bool(np.linalg.norm(self.robot.com - self._com_ref) > 0.3 or R[2, 2] < math.cos(math.radians(60)))

    # ------------------------------------------------------------------ outputs
    def metrics(self, log, *, fell: bool, fell_at, wall_time: float) -> dict:
        """Base metrics plus the climb's (:func:`~.metrics.climb_metrics`)."""
        m = base_metrics(self, log, fell=fell, fell_at=fell_at, wall_time=wall_time)
        return climb_metrics(self, log, m)

    def plots(self, log, out) -> None:
        super().plots(log, out)
        from ...plots import plot_ladder

        plot_ladder(self, log, out)
