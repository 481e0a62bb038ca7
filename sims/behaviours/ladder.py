"""Climbing a ladder with hands and feet (§V-D).

"The climbing cycle is produced by designing the foot and hand positions at the ladder
contacts. The trajectory of the center of mass is chosen to maintain stable balance at all
times." — the design procedure of walking (§V-B) applied to four limbs.

Contacts
    * a foot on a round rung is a :class:`~contacts.LineContact` (Fig. 2(b)) on the frame
      ``<side>_rung_foot``, added to the sole at the point that rests on the rung (``foot_offset``
      from the sole frame: under the front of the sole, ``ankle_back`` ahead of the ankle); the
      line lies along the frame's y axis, i.e. along the rung, and the foot is free to roll about
      it (no My). Its own friction ``mu`` and moment conditions |Mx| ≤ n·ly/2, |Mz| ≤ μ'n, with
      ly a fraction (``line_fraction``) of the sole's width. On square rungs (``--rung-shape
      square``, not tuned: the foot tips off its 4 cm wide top) the foot is a narrow
      :class:`~contacts.PlaneContact` (lx = rung depth). On the ground (before the first step) a
      foot is the usual sole plane contact.
    * a hand on a rung is a *bilateral* contact (it pulls): a :class:`~contacts.PlaneContact`
      (``--grasp fixed``, 6 rows, default) or :class:`~contacts.PointContact` (``--grasp point``,
      3 rows; Talos's 3–6.6 N·m wrists then have to carry the moments the weld takes, which
      the one-limb phases exceed) with ``unilateral=False`` on the frame ``<side>_grasp``
      (between the gripper's fingers), every force component bounded by ``grip_force`` and every
      moment by ``grip_moment``.
    * **The grasp is simulated, not the fingers**: when the hand arrives at the rung (and is at
      rest) the plant welds the gripper to the rung where it is (``plant.grasp``: a PyBullet
      constraint, fixed or ball joint matching the controller's contact), and removes the
      constraint when the hand opens (``plant.release``). The hands' links (wrist and gripper)
      do not collide with the ladder at all (the fingers would open around the rung); everything
      else does, and any other robot–ladder contact is reported (``unplanned_contact``).
    * in PyBullet a round rung collides as a row of short cylinders
      (:class:`~sims.scene.Ladder`): one long cylinder gives a sole a single contact point and no
      resistance to rolling about the sole's axis.

Transitions (§IV): before a limb leaves, its contact's ``activation`` ramps 1 → 0 (force
bounds, f_min included, go smoothly to zero; for a hand the grasp constraint is removed at the
instant the ramp ends); the limb then follows a swing path with a pose task whose stiffness
along the contact normal drops over the last 30 % of the approach (the placement on the rung
stays stiff); a foot's touch-down is *detected in the plant* (measured normal force above 3 % of
the weight), a hand closes when it is within ``grasp_tolerance`` of the rung and nearly at rest;
the contact is then added with activation 0 (the constraint is made at the same instant) and
ramped to 1.

Climbing cycle (one rung per cycle; feet on rung k, hands on rung k + ``hands_above``):
    1. CoM back and toward the left foot; ramp out the right foot.
    2. right foot up one rung (back out from under the rung above, up behind the ladder,
       forward, down onto the rung).
    3. CoM toward the right foot; ramp out the left foot.
    4. left foot up one rung.
    5. body up: both legs extend, the CoM rises one rung and comes back toward the ladder.
    6–7. CoM toward the left hand; right hand up one rung; grasp.
    8–9. CoM toward the right hand; left hand up one rung; grasp.
    10. CoM centred.
One limb moves at a time while the three others hold. The body rises after the feet and before
the hands (not at the very end of the cycle) because only then can the hands reach the next
rung. A vertical ladder and Talos's short feet force the rest of the design: with the rung under
the front of the sole the ankle is only 9 cm behind the rungs, and a foot placed one rung higher
with its knee kept behind the rungs (a knee between the rungs would trap the rung above it when
the leg straightens) needs the hip about 0.4 m behind the ladder — while a foot moves the body
leans back (CoM ``d_crouch`` behind the rungs), hanging from nearly straight arms, and comes
close again (``d_tall``) for the hand moves, where one bent arm holds. The reach of the arms
between those two postures leaves a window of one rung spacing for the hands' height.

From the ladder (:mod:`sims.behaviours.ladder_design`). Before any IK a ladder is refused
(:class:`~sims.behaviours.ladder_design.LadderOutOfReach`, a ``WbcError``) when its rise per
rung exceeds the arm's or the leg's range (forward kinematics: the elbow, the knee at their
position limit against the straight limb) or when, at an incline, the ladder's plane is beyond
the straight arm from the upright shoulders. ``hands_above`` (hands that many rungs above the
feet) is chosen among the rungs between shoulder height and a straight arm above it (along
the rails) as the one whose extreme key postures the IK reaches best (9 at 0.22 m vertical, 7
at 75°, 8 at 80° or at 0.25 m spacing). Between 90° and 75° the ``"inclined"`` values
(``d_crouch``, ``line_fraction``) are interpolated linearly in the incline. After the IK, a key
posture that leaves a hand or a foot more than ``key_tolerance`` from its rung refuses the
ladder, naming the posture, the frame and the joints the IK left at a position bound.

Collisions (``collisions=True``, ``--collisions``): capsules fitted to the URDF geometry of the
links in ``collision_links`` (thighs, shins, forearms, torso, pelvis) against every rung and
rail (:mod:`sims.behaviours.ladder_collision`) as the QP's collision rows (:mod:`wbc.collision`).

References. Every phase boundary has a *key posture*, solved once at construction by inverse
kinematics with the contact frames as equality constraints (feet and hands on their rungs, the
CoM at the designed place, torso upright, knees, elbows and head kept behind the rungs as
one-sided constraints); a phase interpolates the CoM (task: position, velocity and acceleration
feed-forward), the pelvis orientation and a whole-body posture between its two key postures with
a minimum-jerk profile. Cycles after the first are the first rung-to-rung cycle shifted by one
rung. The internal contact forces (§III end, §V-A) are given to the QP as force tasks: the
static distribution of each key posture that needs the least torque relative to each joint's
limit. A knee that comes within 1 cm of its bound gets a keep-behind task.

Determinism. A run is the same to the last bit in every process (any ``PYTHONHASHSEED``): the
controller's QP and the static force distributions are solved with DAQP (exact active set).
ProxSuite, the package's default, returns results that differ by ~1e-13 from one process to the
next on identical inputs (its vectorised reductions depend on where the heap puts its arrays;
seen as 21 or 28 iterations on the same static-force QP), and the climb — contacts made and
broken, a 100 kg robot hanging from 3–6 N·m wrists — amplifies that into a visibly different
trajectory within a few seconds (``--solver proxsuite`` still works, without that guarantee).

Robots: Talos (the design below, vertical and inclined ladders; ``"inclined"`` holds the
changes for a ladder leaning away, tuned at 75°). G1 was tried and dropped: its feet collide
through four 5 mm spheres, which roll off a rung sideways.

Logging. Per control step the behaviour keeps only references, flags, the hands' predicted
forces and raw plant data (the grasp constraints' states, the plant's contact-point tuples by
reference); :meth:`Ladder.finish_log` computes the hands' positions and measured wrenches and
the unplanned contact forces after the run (:mod:`sims.behaviours.ladder_metrics`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

import wbc
from contacts import LineContact, PlaneContact, PointContact, foot_contact
from tasks import ComTask, ContactForceTask, FrameOrientationTask, FramePoseTask, KeepBehindTask, PostureTask
from wbc.ik import ComTarget, FrameTarget, Posture
from wbc.ik import solve_ik as wbc_ik

from ..gait import min_jerk
from ..scene import Ladder as LadderGeometry
from .base import LOADED_N, SETTLE_S, Behaviour, _quat_to_rot, base_metrics
from .ladder_collision import ladder_collisions
from .ladder_design import RobotDimensions, check_key_postures, check_reachable
from .ladder_metrics import force_peak_ratios, hand_wrenches, unplanned_contact_forces

SIDES = ("left", "right")
_NAN3 = np.full(3, np.nan)
#: Hand grasps: weld (default) or ball joint.
GRASPS = ("fixed", "point")

#: Per-robot design parameters (lengths in m, times in s). Frame and joint names use
#: ``{side}`` for "left"/"right".
LADDER_DEFAULTS = {
    "talos": {
        "spacing": 0.22, "x_base": 0.30, "width": 0.90, "rung_radius": 0.02,
        # the point of the sole that rests on the rung, from the sole frame; and the ankle's
        # horizontal distance behind that point (the rung is under the front of the sole)
        "foot_offset": (0.09, 0.0, -0.003), "ankle_back": 0.09,
        "grasp_frame": ("gripper_{side}_base_link", (0.0, 0.0, -0.10)),  # between the fingers
        "grasp_axes": {"left": ((0, 0, -1), (1, 0, 0), (0, -1, 0)), "right": ((0, 0, -1), (-1, 0, 0), (0, 1, 0))},
        "hand_root_joint": "arm_{side}_7_joint",  # the hand: this joint's subtree (no ladder collisions)
        "knee_frame": "leg_{side}_4_link", "torso_frame": "torso_2_link", "pelvis_frame": "base_link",
        "elbow_frame": "arm_{side}_4_link", "elbow_back": 0.25, "keep_behind": {"head_2_link": 0.20},
        "posture_overrides": {"arm_{side}_4_joint": -0.3},
        "wrist_joints": ("arm_{side}_5_joint", "arm_{side}_6_joint", "arm_{side}_7_joint"),
        # the joints that bound the limbs' segments (RobotDimensions: reach and joint-limit checks)
        # links kept off the rungs and rails by --collisions (capsules fitted to their URDF
        # geometry), the security and influence distances (m)
        "collision_links": ("leg_{side}_3_link", "leg_{side}_4_link", "arm_{side}_4_link", "arm_{side}_5_link",
                            "torso_2_link", "base_link"),
        "collision_security": 0.01, "collision_influence": 0.06,
        # a key posture whose hands or feet the IK leaves farther than this from their rungs
        # refuses the ladder (m): the plant would weld a hand or land a foot off its target
        "key_tolerance": 0.02,
        "limb_joints": {"shoulder": "arm_{side}_2_joint", "elbow": "arm_{side}_4_joint", "wrist": "arm_{side}_5_joint",
                        "hip": "leg_{side}_1_joint", "knee": "leg_{side}_4_joint", "ankle": "leg_{side}_5_joint"},
        "foot_y": 0.14, "hand_y": 0.18,
        "ground_back": 0.20,  # sole centre behind the rung line when standing on the ground
        "d_ground": 0.20,  # CoM behind the ladder's foot when standing on the ground (over the feet)
        "d_tall": 0.20,  # CoM behind the rung line, legs extended
        "d_crouch": 0.36,  # CoM behind the rung line while a foot is one rung up
        "knee_clearance": 0.03,  # knee joint this far behind the ankle when a foot is one rung up
        "knee_clearance_tall": 0.05,  # ... and with the legs extended
        "dy_foot": 0.04, "dy_hand": 0.05,  # lateral CoM shifts toward the limbs that stay
        "grip_force": 450.0, "grip_moment": 25.0,
        "line_fraction": 0.6,  # length of the foot's line contact / sole width
        "swing_back": 0.13, "hand_back": 0.08,
        "t_shift": 1.2, "t_foot": 1.8, "t_rise": 2.2, "t_hand_shift": 1.0, "t_hand": 1.8, "t_centre": 0.8,
        "ramp": 0.4,
        # a ladder leaning away (tuned at 75°): the rungs above recede, the hands need fewer rungs
        # of reach and the knee more room, so the body leans back less while a foot moves; a
        # shorter line under the sole keeps the centre of pressure off the line's ends: with the
        # CoP at an end (the whole 1-hand roll moment there) the plant's sole pivots about that
        # end (yaws by up to 30° and slides 2 cm) when a hand lets go
        "inclined": {"d_crouch": 0.26, "line_fraction": 0.4},
    },
}


def _named(template: str, side: str) -> str:
    return template.replace("{side}", side)


#: Gains and weights of the climbing controller (QP soft tasks).
LADDER_GAINS = {
    "com": {"kp": 60.0, "weight": 100.0},
    "pelvis": {"kp": 60.0, "weight": 5.0},
    "posture": {"kp": 30.0, "weight": 1.0},
    "swing_foot": {"kp": 300.0, "weight": 60.0},
    "swing_hand": {"kp": 200.0, "weight": 30.0},
    "foot_orientation": {"kp": 60.0, "weight": 10.0},
    "internal_force": {"weight": 3e-5},
    "knee": {"kp": 400.0, "weight": 300.0},
}


def _rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


# ============================================================================ IK
#: IK frame weights at or above this are treated as equality constraints (contact frames).
HARD_WEIGHT = 100.0


def solve_ik(robot, q_init, frames, *, com=None, com_weight=3.0, posture_ref=None, posture_weight=0.03,
             posture_weights=None, iters=400, tol=1e-7):
    """The key postures' inverse kinematics (:func:`wbc.ik.solve_ik`, design time only).

    ``frames``: list of ``(frame, pin.SE3 target, weight, mask6)`` or ``(..., "le")``: errors in
    world axes ([position; rotation vector]), ``mask`` selects rows; with ``"le"`` the selected
    position rows are one-sided, x ≤ target (keep a knee or an elbow behind the rungs); a frame
    weighted ``HARD_WEIGHT`` or more (the contact frames) is an equality. ``com``: 3 targets
    (None = free). ``posture_ref``: configuration the actuated joints are pulled toward, with
    ``posture_weight`` (or a per-joint array ``posture_weights``). Returns ``(q, residuals)``;
    residuals[frame] = (position error, rotation error) on the selected rows.
    """
    targets = []
    for f in frames:
        le = len(f) > 4 and f[4] == "le"
        m = f[2] * np.asarray(f[3], float)
        targets.append(FrameTarget(f[0], f[1], weight=f[2], mask=f[3], upper_bound=le,
                                   hard=not le and float(np.max(m)) >= HARD_WEIGHT))
    posture = Posture(q_init if posture_ref is None else posture_ref,
                      posture_weight if posture_weights is None else posture_weights)
    q, result = wbc_ik(robot, q_init, targets, com=None if com is None else ComTarget(com, com_weight),
                       posture=posture, iterations=iters, tolerance=tol)
    return q, result.residuals


# ============================================================================ plan
@dataclass
class Stance:
    """Where each limb is: foot rungs (0 = ground) and hand rungs, plus the CoM design."""

    feet: dict  # side -> rung index (0: ground)
    hands: dict  # side -> rung index
    d: float  # CoM behind the rung line
    dy: float = 0.0  # lateral CoM shift
    crouch: tuple = ()  # legs whose knee must stay behind the rungs (foot one rung up)


@dataclass
class Key:
    """A key posture: configuration, CoM, pelvis orientation, hand grasp orientations."""

    stance: Stance
    q: np.ndarray
    com: np.ndarray
    pelvis_R: np.ndarray
    grasp_R: dict
    residual: float
    misses: dict | None = None  # contact frame -> position error (m)


@dataclass
class Phase:
    kind: str  # "move" | "foot" | "hand"
    key_from: int
    key_to: int
    duration: float
    limb: str | None = None  # side for swings
    from_rung: int | None = None
    to_rung: int | None = None
    ramp_out: str | None = None  # ("foot"|"hand", side) encoded as "foot:left"
    label: str = ""
    start: float | None = None  # filled while running
    end: float | None = None


class ClimbPlan:
    """Key postures and phases of the whole climb (see the module docstring)."""

    def __init__(self, robot, ladder: LadderGeometry, params: dict, rungs: int, build: bool = True):
        self.robot = robot
        self.ladder = ladder
        self.p = params
        self.rungs = rungs
        self.keys: list[Key] = []
        self.phases: list[Phase] = []
        if build:
            self._build()

    def hands_above_residuals(self, candidates) -> dict:
        """{h: worst IK residual (m)} of the extreme key postures with the hands h rungs above
        the feet: standing on the ground, both feet just up onto rung 1 and, rung to rung,
        both feet just up (legs folded, arms at their longest), body up (arms at their
        shortest), one hand one rung higher."""
        out = {}
        for h in candidates:
            p = self.p
            start = Stance({"left": 0, "right": 0}, {"left": h, "right": h}, p["d_ground"], 0.0)
            first, second = self._cycle_stances(0, h), self._cycle_stances(1, 1 + h)
            q = p["q_ref"]
            worst = 0.0
            for st in (start, first[3], second[3], second[4], second[6]):
                key = self.solve_key(st, q)
                q = key.q
                worst = max(worst, key.residual)
            out[int(h)] = float(worst)
        return out

    # ------------------------------------------------------------- geometry
    def foot_target(self, side: str, rung: int) -> pin.SE3:
        """World placement of ``<side>_rung_foot`` on ``rung`` (0: the ground)."""
        sy = 1.0 if side == "left" else -1.0
        if rung == 0:
            x = self.ladder.x_base - self.p["ground_back"] + self.p["foot_offset"][0]
            return pin.SE3(np.eye(3), np.array([x, sy * self.p["foot_y_ground"], 0.0]))
        return pin.SE3(np.eye(3), self.ladder.rung_top(rung, sy * self.p["foot_y"]))

    def knee_bound(self, side: str, rung: int, clearance: float, lean: bool = True) -> float:
        """Largest x of the knee of a foot on ``rung`` (0: the ground): behind the ankle by
        ``clearance`` when the foot is on a rung, which keeps the shank behind the rung above on
        a vertical ladder; on an inclined ladder plus the rung above's recess, spacing·cos α."""
        if rung == 0:
            return self.ladder.x_base - self.p["ankle_back"] - self.p["knee_clearance_tall"]
        # the shank passes the rung above at that rung's height, where the ladder has receded by
        # one rung's run (spacing·cos α = 5.7 cm at 75°), not at the knee's (0.35 m·cot α, 9.4 cm)
        lean = self.ladder.run if lean and self.ladder.incline_deg < 89.9 else 0.0
        return self.foot_target(side, rung).translation[0] - self.p["ankle_back"] - clearance + lean

    def hand_target(self, side: str, rung: int) -> np.ndarray:
        sy = 1.0 if side == "left" else -1.0
        return self.ladder.rung_center(rung) + np.array([0.0, sy * self.p["hand_y"], 0.0])

    def rung_line_x(self, stance: Stance) -> float:
        """x of the rung line the CoM design refers to: the highest rung a foot is on (the
        ladder's foot on the ground)."""
        k = max(stance.feet.values())
        return float(self.ladder.rung_center(k)[0]) if k > 0 else float(self.ladder.x_base)

    # ------------------------------------------------------------- IK
    def solve_key(self, stance: Stance, q_init, hand_R: dict | None = None) -> Key:
        """IK of one key posture. ``hand_R[side]``: an orientation imposed on a hand (None: free,
        chosen by the IK; the plant welds the hand with whatever orientation it arrives with)."""
        robot, p = self.robot, self.p
        hand_R = hand_R or {}
        frames = []
        for side in SIDES:
            k = stance.feet[side]
            T = self.foot_target(side, k)
            frames.append((f"{side}_rung_foot", T, 100.0, [1, 1, 1, 1, 1, 1]))
            R = hand_R.get(side)
            if R is None:  # the hand's orientation is free
                mask, R = [1, 1, 1, 0, 0, 0], np.eye(3)
            else:
                mask = [1, 1, 1, 1, 1, 1]
            frames.append((f"{side}_grasp", pin.SE3(R, self.hand_target(side, stance.hands[side])), 100.0, mask))
        for side in SIDES:
            clear = p["knee_clearance"] if side in stance.crouch else p["knee_clearance_tall"]
            knee_x = self.knee_bound(side, stance.feet[side], clear)
            frames.append((_named(p["knee_frame"], side), pin.SE3(np.eye(3), np.array([knee_x, 0, 0])), 3.0,
                           [1, 0, 0, 0, 0, 0], "le"))
        # elbows well behind the ladder: the forearm then reaches the rung from behind at a
        # shallow angle and stays clear of the rung below the hand
        for side in SIDES:
            ex = self.hand_target(side, stance.hands[side])[0] - p["elbow_back"]
            frames.append((_named(p["elbow_frame"], side), pin.SE3(np.eye(3), np.array([ex, 0, 0])), 2.0,
                           [1, 0, 0, 0, 0, 0], "le"))
        for frame, back in p.get("keep_behind", {}).items():  # e.g. the head: away from the rungs
            fx = min(self.hand_target(s, stance.hands[s])[0] for s in SIDES) - back
            frames.append((frame, pin.SE3(np.eye(3), np.array([fx, 0, 0])), 1.0, [1, 0, 0, 0, 0, 0], "le"))
        frames.append((p["torso_frame"], pin.SE3(_rot_y(p.get("torso_pitch", 0.0)), np.zeros(3)), 3.0, [0, 0, 0, 1, 1, 1]))
        frames.append((p["pelvis_frame"], pin.SE3(np.eye(3), np.zeros(3)), 0.5, [0, 0, 0, 1, 0, 1]))
        x_line = self.rung_line_x(stance)
        com = [x_line - stance.d, stance.dy, None]
        ref = p["q_ref"]
        cw = p.get("com_weight_crouch", 3.0) if stance.crouch else 3.0
        q, res = solve_ik(robot, q_init, frames, com=com, com_weight=cw, posture_ref=ref, posture_weights=p["posture_weights"])
        data = robot.model.createData()
        pin.framesForwardKinematics(robot.model, data, q)
        c = pin.centerOfMass(robot.model, data, q)
        grasp_R = {s: data.oMf[robot.model.getFrameId(f"{s}_grasp")].rotation.copy() for s in SIDES}
        pelvis_R = data.oMf[robot.model.getFrameId(p["pelvis_frame"])].rotation.copy()
        worst = max(v[0] for f, v in res.items() if "rung_foot" in f or "grasp" in f)
        misses = {f: v[0] for f, v in res.items() if "rung_foot" in f or "grasp" in f}
        return Key(stance, q, c.copy(), pelvis_R, grasp_R, worst, misses)

    def shifted(self, key: Key, rungs: int) -> Key:
        """``key`` moved up the ladder by ``rungs`` rungs (a pure translation of the robot)."""
        d = rungs * self.ladder.spacing * self.ladder.axis
        q = key.q.copy()
        q[:3] += d
        st = key.stance
        stance = Stance({s: k + rungs for s, k in st.feet.items()}, {s: k + rungs for s, k in st.hands.items()},
                        st.d, st.dy, st.crouch)
        return Key(stance, q, key.com + d, key.pelvis_R, key.grasp_R, key.residual, key.misses)

    # ------------------------------------------------------------- plan
    def _cycle_stances(self, k: int, j: int) -> list[Stance]:
        p = self.p
        dt, dc, dyf, dyh = p["d_tall"], p["d_crouch"], p["dy_foot"], p["dy_hand"]
        def F(left, right):
            return {"left": left, "right": right}

        return [
            Stance(F(k, k), F(j, j), dc, +dyf),  # 1: back and left, right foot ramps out
            Stance(F(k, k + 1), F(j, j), dc, +dyf / 2, ("right",)),  # 2: right foot up
            Stance(F(k, k + 1), F(j, j), dc, -dyf, ("right",)),  # 3: toward the right foot
            Stance(F(k + 1, k + 1), F(j, j), dc, -dyf / 2, ("left", "right")),  # 4: left foot up
            Stance(F(k + 1, k + 1), F(j, j), dt, 0.0),  # 5: body up
            Stance(F(k + 1, k + 1), F(j, j), dt, +dyh),  # 6: toward the left hand
            Stance(F(k + 1, k + 1), F(j, j + 1), dt, +dyh),  # 7: right hand up
            Stance(F(k + 1, k + 1), F(j, j + 1), dt, -dyh),  # 8: toward the right hand
            Stance(F(k + 1, k + 1), F(j + 1, j + 1), dt, -dyh),  # 9: left hand up
            Stance(F(k + 1, k + 1), F(j + 1, j + 1), dt, 0.0),  # 10: centred
        ]

    def _build(self) -> None:
        p = self.p
        h = p["hands_above"]
        start = Stance({"left": 0, "right": 0}, {"left": h, "right": h}, p["d_ground"], 0.0)
        self.keys.append(self.solve_key(start, p["q_ref"]))
        q = self.keys[0].q
        stances = [st for cycle in range(min(2, self.rungs)) for st in self._cycle_stances(cycle, cycle + h)]
        first = []  # keys of cycle 0 (ground → rung 1) and cycle 1 (rung 1 → 2)
        for st in stances:
            key = self.solve_key(st, q)
            q = key.q
            first.append(key)
        n_per = 10
        cycle_keys = [first[:n_per]]
        if self.rungs > 1:
            cycle_keys.append(first[n_per:])
        for cycle in range(2, self.rungs):
            cycle_keys.append([self.shifted(kk, cycle - 1) for kk in cycle_keys[1]])
        T = p
        for cycle, keys in enumerate(cycle_keys):
            base = len(self.keys)
            self.keys.extend(keys)
            k0 = base - 1  # the last key of the previous cycle (or the start)
            k, j = cycle, cycle + h

            def i(n, base=base):  # key index of stance n (1-based) of this cycle
                return base + n - 1
            self.phases += [
                Phase("move", k0, i(1), T["t_shift"], ramp_out="foot:right", label=f"c{cycle} CoM to left foot"),
                Phase("foot", i(1), i(2), T["t_foot"], "right", k, k + 1, label=f"c{cycle} right foot {k}→{k + 1}"),
                Phase("move", i(2), i(3), T["t_shift"], ramp_out="foot:left", label=f"c{cycle} CoM to right foot"),
                Phase("foot", i(3), i(4), T["t_foot"], "left", k, k + 1, label=f"c{cycle} left foot {k}→{k + 1}"),
                Phase("move", i(4), i(5), T["t_rise"], label=f"c{cycle} body up"),
                Phase("move", i(5), i(6), T["t_hand_shift"], ramp_out="hand:right", label=f"c{cycle} CoM to left hand"),
                Phase("hand", i(6), i(7), T["t_hand"], "right", j, j + 1, label=f"c{cycle} right hand {j}→{j + 1}"),
                Phase("move", i(7), i(8), T["t_hand_shift"], ramp_out="hand:left", label=f"c{cycle} CoM to right hand"),
                Phase("hand", i(8), i(9), T["t_hand"], "left", j, j + 1, label=f"c{cycle} left hand {j}→{j + 1}"),
                Phase("move", i(9), i(10), T["t_centre"], label=f"c{cycle} centre"),
            ]

    @property
    def nominal_duration(self) -> float:
        ramp = self.p["ramp"]
        return sum(ph.duration + (ramp if ph.kind != "move" else 0.0) for ph in self.phases)

    def key_report(self) -> list[dict]:
        return [{"feet": k.stance.feet, "hands": k.stance.hands, "d": k.stance.d, "dy": k.stance.dy,
                 "com": k.com.round(3).tolist(), "ik_residual_m": k.residual} for k in self.keys]


# ============================================================================ swing paths
class SwingPath:
    """A smooth path through waypoints (clamped cubic B-spline on them as control points),
    timed by a minimum-jerk profile over ``duration``: zero velocity at both ends."""

    def __init__(self, waypoints, duration: float):
        from scipy.interpolate import BSpline

        P = np.asarray(waypoints, dtype=float)
        P = np.vstack([P[:1], P, P[-1:]])  # repeated ends: zero tangent at both ends
        n, deg = len(P), 3
        inner = np.linspace(0.0, 1.0, n - deg + 1)
        knots = np.concatenate([[0.0] * deg, inner, [1.0] * deg])
        self.curve = BSpline(knots, P, deg)
        self.d1 = self.curve.derivative(1)
        self.d2 = self.curve.derivative(2)
        self.duration = float(duration)
        self.end = P[-1].copy()

    def __call__(self, t: float):
        s, ds, dds = min_jerk(t / self.duration)
        sd, sdd = ds / self.duration, dds / self.duration**2
        pos = self.curve(s)
        vel = self.d1(s) * sd
        acc = self.d2(s) * sd**2 + self.d1(s) * sdd
        return pos, vel, acc


# ============================================================================ tasks
# ============================================================================ behaviour
#: η of the ladder's QP (see :class:`wbc.QPController`): 1e-3, at which the climb was designed
#: and validated, not the library's default 0.1
ENERGY_WEIGHT = 1e-3


class _RecordingQP(wbc.QPController):
    """The QP controller, keeping its last result (the hands' predicted forces are logged by
    the behaviour, not by the run log's tracked contacts)."""

    last_result = None

    def compute(self, q, v):
        self.last_result = super().compute(q, v)
        return self.last_result


class Ladder(Behaviour):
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
        # round-off, and only DAQP gives the same digits in every process (see Ladder)
        # --warm-active-set (common to every behaviour, applied by sims.cli.make_behaviour)
        # stays off here unless asked for: the climb is sensitive to it (README)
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
        if robot.name not in LADDER_DEFAULTS:
            raise wbc.WbcError(f"no ladder design for robot {robot.name!r}; available: {sorted(LADDER_DEFAULTS)}")
        if grasp not in GRASPS:
            raise wbc.WbcError(f"grasp must be one of {GRASPS}, got {grasp!r}")
        if rungs < 1:
            raise wbc.WbcError(f"rungs must be >= 1, got {rungs}")
        p = dict(LADDER_DEFAULTS[robot.name])
        # between a vertical ladder and 75° the design moves linearly from the vertical values
        # to the "inclined" ones (below 75°: those), no switch at one incline
        inclined = p.pop("inclined", {})
        w = min(1.0, max(0.0, (90.0 - float(incline_deg)) / 15.0))
        for key, val in inclined.items():
            p[key] = (1.0 - w) * p[key] + w * val
        for key, val in (("spacing", spacing), ("rung_radius", rung_radius), ("x_base", ladder_distance),
                         ("width", ladder_width), ("hands_above", hands_above)):
            if val is not None:
                p[key] = val
        p.update(overrides)
        for key in ("t_shift", "t_foot", "t_rise", "t_hand_shift", "t_hand", "t_centre", "ramp"):
            p[key] *= pace
        p["grasp"] = grasp
        self.params = p
        self.rungs = int(rungs)
        self.mu = float(mu)
        self.grasp_kind = grasp
        # a touch-down is a measured normal force above 3 % of the weight (Talos 27 N, G1 10 N)
        self.touchdown_n = 0.03 * robot.mass * 9.81 if touchdown_n is None else float(touchdown_n)
        #: a late foot resting within this distance (m) of its path's end counts as landed
        self.late_touch_tolerance = 0.02
        self.grasp_tolerance = grasp_tolerance
        self.landing_gain_ratio = landing_gain_ratio
        self.incline_deg = float(incline_deg)
        # ---- frames: the sole point on the rung, the grasp point between the fingers
        for side in SIDES:
            sole = robot.feet[side]
            robot.add_frame(f"{side}_rung_foot", sole, p["foot_offset"])
            # x: from the wrist toward the fingertips, y: along the rung (the fingers close about it)
            parent, offset = p["grasp_frame"]
            R = np.column_stack([np.asarray(a, float) for a in p["grasp_axes"][side]])
            robot.add_frame(f"{side}_grasp", _named(parent, side), offset, R)

        # ---- a ladder out of the robot's reach is refused here, before any IK or run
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

        # ---- key postures
        p.setdefault("d_ground", p["d_tall"])
        p.setdefault("foot_y_ground", p["foot_y"])
        q_ref = robot.q_reference("half_sitting").copy()
        w = np.full(robot.nv - 6, 0.03)
        overrides_q = {_named(k, s_): v for k, v in p["posture_overrides"].items() for s_ in SIDES}
        wrists = {_named(k, s_) for k in p["wrist_joints"] for s_ in SIDES}
        for i, jn in enumerate(robot.actuated_joint_names):
            jq = robot.model.joints[robot.model.getJointId(jn)].idx_q
            if jn in overrides_q:
                q_ref[jq] = overrides_q[jn]
            if jn in wrists:
                w[i] = 0.1  # wrists near their middle: room for the grasp moments
            if "gripper" in jn:
                w[i] = 1.0
        p["q_ref"] = q_ref
        p["posture_weights"] = w
        if len(p["hands_above_candidates"]) > 1:
            # the hands' rung: the one whose extreme key postures the IK reaches best
            res = ClimbPlan(robot, self.ladder, p, self.rungs, build=False).hands_above_residuals(p["hands_above_candidates"])
            p["hands_above_residuals_m"] = res
            p["hands_above"] = min(res, key=lambda h: (round(res[h], 3), -h))
        else:
            p["hands_above"] = p["hands_above_candidates"][0]
        # the plant's ladder: the rungs the climb uses (each rung is a body PyBullet collides)
        self.ladder.n_rungs = self.rungs + p["hands_above"] + 2
        self.plan = ClimbPlan(robot, self.ladder, p, self.rungs)
        check_key_postures(robot, self.ladder, self.plan.keys, p["key_tolerance"])
        self.duration = self.plan.nominal_duration + 1.0
        q0 = self.plan.keys[0].q
        robot.update(q0, np.zeros(robot.nv))
        self._com_ref = robot.com.copy()

        # ---- contacts
        self.hand_frames = {s: f"{s}_grasp" for s in SIDES}
        self.foot_frames = {s: f"{s}_rung_foot" for s in SIDES}
        # f_max of a foot: 1.5 × the weight. The §IV ramps scale f_min and f_max by the activation;
        # with the default 5 kN bound a foot would keep its load until the last few per cent of
        # the ramp and drop it at once.
        f_min, f_max = 10.0, 1.5 * robot.mass * 9.81
        self.ground_contacts = {s: foot_contact(robot, s, mu=0.7, f_min=f_min, f_max=f_max, name=f"{s}_sole") for s in SIDES}
        ly = {s: robot.foot_geometry[robot.feet[s]].ly for s in SIDES}
        if rung_shape == "round":
            # the line under the sole, shortened: the rung's collision segments give a few points
            self.rung_contacts = {s: LineContact(self.foot_frames[s], ly=p["line_fraction"] * ly[s], mu=mu, f_min=f_min,
                                                 f_max=f_max, name=f"{s}_rung_foot").bind(robot) for s in SIDES}
        else:
            self.rung_contacts = {s: PlaneContact(self.foot_frames[s], lx=1.6 * self.ladder.rung_radius, ly=0.85 * ly[s], mu=mu,
                                                  f_min=f_min, f_max=f_max, name=f"{s}_rung_foot").bind(robot) for s in SIDES}
        HandContact, hand_kw = {"fixed": (PlaneContact, {"lx": 0.05, "ly": 0.05}), "point": (PointContact, {})}[grasp]
        self.hand_contacts = {s: HandContact(self.hand_frames[s], unilateral=False, grip_force=p["grip_force"],
                                             grip_moment=p["grip_moment"], name=f"{s}_hand", **hand_kw).bind(robot)
                              for s in SIDES}

        # ---- tasks
        g = LADDER_GAINS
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
        self.knee_tasks = {s: KeepBehindTask(_named(p["knee_frame"], s), name=f"{s}_knee_clearance",
                                             kp=g["knee"]["kp"], weight=g["knee"]["weight"]).bind(robot) for s in SIDES}
        self.foot_orient = {s: FrameOrientationTask(self.foot_frames[s], np.eye(3), name=f"{s}_foot_orientation",
                                                    kp=g["foot_orientation"]["kp"], weight=g["foot_orientation"]["weight"])
                            for s in SIDES}
        # Internal forces (§III end, §V-A): with four contacts (22 rows) 16 contact-force
        # directions do not move the robot. The QP is given, as force tasks of small weight, the
        # static distribution that the key postures need with the least torque relative to each
        # joint's limit (Talos's wrists hold 3–6.6 N·m, its knees 300); without it the choice is
        # left to the torque regulariser, which loads the weak joints and jumps between steps when
        # one hand holds. Force tasks of a contact that is not active drop out by themselves.
        self.force_tasks = {}
        for c in [*self.ground_contacts.values(), *self.rung_contacts.values(), *self.hand_contacts.values()]:
            self.force_tasks[c.name] = ContactForceTask(c, {k: 0.0 for k in c.component_names}, name=f"{c.name}_force",
                                                        weight=g["internal_force"]["weight"])
        self._static_cache: dict = {}
        contacts = [self.ground_contacts["left"], self.ground_contacts["right"], self.hand_contacts["left"],
                    self.hand_contacts["right"]]
        # collision avoidance (wbc.collision): the limbs that must stay off the rungs and rails
        self.collisions = None
        if collisions:
            links = [_named(n, s_) for n in p["collision_links"] for s_ in SIDES]
            links = list(dict.fromkeys(links))  # a side-less name once
            self.collisions = ladder_collisions(robot, self.ladder, links, security_distance=p["collision_security"],
                                                influence_distance=p["collision_influence"])
        # ε of the QP's ‖τ − τ_b‖² regularisation: hanging from one hand needs large internal
        # forces (hands against feet) that the default ε = 1e-6 (relative to the Hessian's
        # trace, dominated by the light gripper links) trades for metres/s² of task error.
        self.controller = _RecordingQP(robot, contacts, [self.com_task, self.pelvis_task, self.posture,
                                                         *self.force_tasks.values()],
                                       solver=solver,
                                       # η: the value the climb was designed and validated at
                                       energy_weight=ENERGY_WEIGHT,
                                       regularization=regularization,
                                       solver_options={"eps_abs": 1e-7} if solver == "proxsuite" else None,
                                       # off by default: every active step solved by the back-end, as
                                       # validated; the climb amplifies the ~1e-6 (relative) differences
                                       # between the last active set's exact optimum and DAQP's (README)
                                       warm_active_set=warm_active_set, collisions=self.collisions)

        # ---- state
        self.foot_rung = {s: 0 for s in SIDES}
        self.hand_rung = {s: p["hands_above"] for s in SIDES}
        self.grasp_ids: dict[str, list | None] = {s: None for s in SIDES}
        self._grasp_points: dict[str, list] = {s: [] for s in SIDES}
        self.phase_index = 0
        self.sub = "main"  # "main" | "ramp_in"
        self.phase_t0 = 0.0
        self.ramp_t0 = 0.0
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

    # ------------------------------------------------------------------ set-up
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
            jid = model.getJointId(_named(self.params["hand_root_joint"], side))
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
        self._grasp_points[side] = [np.zeros(3)]

    def _release(self, plant, side) -> None:
        for cid in self.grasp_ids[side] or ():
            plant.release(cid)
        self.grasp_ids[side] = None

    def _grasp_wrench(self, plant, side) -> np.ndarray:
        """What the grasp constraints apply ON the hand, [f; m] at the grasp frame, world axes."""
        M = self.robot.frame_placement(self.hand_frames[side])
        f, m = np.zeros(3), np.zeros(3)
        for cid, pt in zip(self.grasp_ids[side] or (), self._grasp_points[side]):
            w = plant.constraint_force(cid)
            f += w[:3]
            if len(w) == 6:
                m += w[3:]
            else:  # a ball joint acts at its own point
                m += np.cross(M.rotation @ pt, w[:3])
        return np.concatenate([f, m])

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
        ("foot:left", "hand:right", ...) off, minimising Σ (τ_i / τ_max,i)² + 10⁻⁶ ‖f‖²
        (a QP on the contact forces, τ = g + J_cᵀ f at rest). Cached."""
        ck = (key_index, drop)
        if ck in self._static_cache:
            return self._static_cache[ck]
        from contacts import stack_inequalities
        from wbc.solvers import make_backend

        robot = self.robot
        cs = self._key_contacts(key_index, drop)
        saved = [c.activation for c in cs]
        for c in cs:
            c.activation = 1.0
        robot.update(self.plan.keys[key_index].q, np.zeros(robot.nv))
        Jc = np.vstack([c.jacobian(robot) for c in cs])
        C, d = stack_inequalities(cs)
        for c, a in zip(cs, saved):
            c.activation = a
        JTa, ga = Jc.T[6:], robot.g[6:]
        lim = np.where(np.isfinite(robot.torque_limits), robot.torque_limits, 1e6)
        D2 = 1.0 / lim**2
        H = JTa.T @ (D2[:, None] * JTa) + 1e-6 * np.eye(Jc.shape[0])
        gv = JTa.T @ (D2 * ga)
        Cb = np.vstack([C, JTa, -JTa])
        ub = np.concatenate([d, lim - ga, lim + ga])
        scale = H.shape[0] / np.trace(H)
        # DAQP (exact active set): ProxSuite's answer to this ill-conditioned QP changes in the
        # last digits from one process to the next (its SIMD reductions depend on where the heap
        # puts its arrays; 21 or 28 iterations on the same numbers), and the closed loop
        # amplifies a 1e-13 N difference in these force targets into a different climb
        sol = make_backend("daqp").solve(H * scale, gv * scale, Jc.T[:6], -robot.g[:6], Cb, ub, None, None)
        out = {}
        if sol.ok:
            i = 0
            for c in cs:
                out[c.name] = sol.x[i:i + c.dim].copy()
                i += c.dim
        self._static_cache[ck] = out
        return out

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
        if ph.kind == "foot":
            side = ph.limb
            contact = self._foot_contact(side, ph.from_rung)
            if contact in ctrl.contacts:
                ctrl.remove_contact(contact)
            contact.activation = 0.0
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
        elif ph.kind == "hand":
            side = ph.limb
            contact = self.hand_contacts[side]
            if contact in ctrl.contacts:
                ctrl.remove_contact(contact)
            contact.activation = 0.0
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
        g = LADDER_GAINS["swing_foot" if kind == "foot" else "swing_hand"]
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
        ctrl, side = self.controller, ph.limb
        ctrl.remove_task(self.swing_tasks[(ph.kind, side)])
        if ph.kind == "foot":
            contact = self._foot_contact(side, ph.to_rung)
            contact.activation = 0.0
            ctrl.add_contact(contact)
            ori = self.foot_orient[side]
            ori.set_target(self.robot.frame_placement(self.foot_frames[side]).rotation.copy())
            if ph.to_rung > 0 and ori not in ctrl.tasks:
                ctrl.add_task(ori)
            self.foot_rung[side] = ph.to_rung
            M = self.robot.frame_placement(self.foot_frames[side])
            err = float(np.linalg.norm(M.translation - self.plan.foot_target(side, ph.to_rung).translation))
            self.events.append({"t": t, "event": "touchdown", "limb": f"{side}_foot", "rung": ph.to_rung, "error_m": err})
        else:
            contact = self.hand_contacts[side]
            contact.activation = 0.0
            self._make_grasp(plant, side, ph.to_rung)
            ctrl.add_contact(contact)
            self.hand_rung[side] = ph.to_rung
            M = self.robot.frame_placement(self.hand_frames[side])
            err = float(np.linalg.norm(M.translation - self.plan.hand_target(side, ph.to_rung)))
            self.events.append({"t": t, "event": "grasp", "limb": f"{side}_hand", "rung": ph.to_rung, "error_m": err})

    # ------------------------------------------------------------------ per step
    def update(self, t, q, v, plant) -> None:
        robot = self.robot
        robot.update(q, v)
        self._knees()
        if self.done:
            return
        if self.phase_index == 0 and self.plan.phases[0].start is None:
            self._start_phase(t, plant)
        ph = self.plan.phases[self.phase_index]
        tl = t - self.phase_t0
        ramp = self.params["ramp"]
        if ph.kind == "move":
            self._interp(ph, tl)
            s_ph = min_jerk(min(tl / ph.duration, 1.0))[0]
            if ph.ramp_out is not None:
                limb, side = ph.ramp_out.split(":")
                c = self._foot_contact(side, self.foot_rung[side]) if limb == "foot" else self.hand_contacts[side]
                c.activation = min_jerk(min(1.0, (ph.duration - tl) / ramp))[0] if tl > ph.duration - ramp else 1.0
                self._set_force_targets(ph, s_ph, (ph.ramp_out, c.activation))
            else:
                self._set_force_targets(ph, s_ph)
            if tl >= ph.duration:
                self._next_phase(t, plant)
        else:
            if self.sub == "main":
                self._interp(ph, min(tl, ph.duration))
                self._set_force_targets(ph, min_jerk(min(tl / ph.duration, 1.0))[0])
                self._track_swing(ph, tl)
                if self._arrived(ph, tl, plant):
                    self._touch(ph, t, plant)
                    self.sub = "ramp_in"
                    self.ramp_t0 = t
            else:
                c = self._foot_contact(ph.limb, ph.to_rung) if ph.kind == "foot" else self.hand_contacts[ph.limb]
                c.activation = min_jerk((t - self.ramp_t0) / ramp)[0]
                self._set_force_targets(ph, 1.0, (f"{ph.kind}:{ph.limb}", c.activation))
                if c.activation >= 1.0:
                    self._next_phase(t, plant)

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

    def extra_log(self, t) -> dict:
        """What the loop keeps per step: references, contact flags, the hands' predicted forces
        and, raw, the grasp constraints' states and the plant's contact points (kept by
        reference); :meth:`finish_log` turns them into wrenches and contact forces after the
        run. Every ``distance_every`` steps the plant's closest points between the ladder and
        the robot's links other than the planned hands and feet are sampled."""
        out = {"phase": float(self.phase_index)}
        if self.collisions is not None:  # the model's smallest distance this step (inf: none near)
            out["collision/model_distance"] = self.collisions.min_distance
        plant = self._plant
        if plant is not None:
            self._contact_log.append(plant.raw_contact_points())
            self._step_count += 1
            if self._step_count % self.distance_every == 1 or self.distance_every == 1:
                self._distance_log.append((len(self._contact_log) - 1, self._closest_distance(plant)))
        active = self.controller.contacts
        res = self.controller.last_result
        for s in SIDES:
            c = self.hand_contacts[s]
            on = c in active
            out[f"{s}_hand/active"] = float(on)
            out[f"{s}_hand/activation"] = c.activation if on else 0.0
            raw = np.zeros(6)
            ids = self.grasp_ids[s]
            if plant is not None and ids:
                st = plant.constraint_state(ids[0])
                raw[:len(st)] = st
            out[f"{s}_hand/raw"] = raw
            out[f"{s}_hand/held"] = float(bool(ids))
            pred = np.zeros(6)
            if res is not None and on:
                pred[list(c.rows)] = res.forces[c.name]
            out[f"{s}_hand/f_pred"] = pred
            out[f"{s}_foot_rung"] = float(self.foot_rung[s])
            out[f"{s}_hand_rung"] = float(self.hand_rung[s])
            for limb in ("foot", "hand"):
                key = f"{s}_{limb}"
                out[f"ref/{key}"] = self.swing_ref.get(key, _NAN3)
        return out

    #: sample the plant's closest robot–ladder distance every this many control steps (a query
    #: costs ~5 ms: the robot's meshes against every rung and rail)
    distance_every = 500
    #: closest points are searched within this distance (m); farther counts as this
    distance_horizon = 0.15

    def _closest_distance(self, plant) -> float:
        """Smallest signed distance (m, < 0: penetrating) between the ladder's bodies and the
        robot's links other than the planned hands and feet, within ``distance_horizon``:
        PyBullet's ``getClosestPoints``, else the plant's ``closest_distance`` (MuJoCo:
        ``mj_geomDistance``), else NaN (not sampled)."""
        c = getattr(plant, "client", None)
        if c is None:
            fn = getattr(plant, "closest_distance", None)
            if fn is None:
                return float("nan")
            return float(fn(self._ladder_bodies, self._expected_links, self.distance_horizon))
        body, exp = plant.body, self._expected_links
        d = self.distance_horizon
        for b in self._ladder_bodies:
            for pt in c.getClosestPoints(bodyA=body, bodyB=b, distance=self.distance_horizon):
                if pt[3] not in exp and pt[8] < d:
                    d = pt[8]
        return float(d)

    def _index_links(self, plant) -> None:
        """The plant links a planned contact may touch the ladder with (every URDF link of the
        hands' subtrees and of the rigid bodies of the feet) and the ladder's bodies."""
        model = self.robot.model
        exp = set(self._hand_links_all)
        for side in SIDES:  # every URDF link welded to the ankle-roll joint: the foot
            jid = model.frames[self.robot.frame_id(self.robot.feet[side])].parentJoint
            exp.update(plant.link_index[f.name] for f in model.frames
                       if f.type == pin.FrameType.BODY and f.parentJoint == jid and f.name in plant.link_index)
        self._expected_links = exp
        self._ladder_bodies = list(self.ladder.body_ids())
        self._link_names = {i: n for n, i in plant.link_index.items()}

    def finish_log(self, log) -> None:
        """After the run: the hands' positions and measured wrenches (``<side>_hand/pos``,
        ``<side>_hand/f_meas``, robot on the rung in the grasp frame) from the logged
        configurations and grasp states; ``unplanned/force`` and ``unplanned/min_distance``
        (per step) from the plant's contact points; ``collision/distance`` sampled."""
        d = log.data
        n = len(d["t"])
        if n == 0:
            return
        model = self.robot.model
        data = model.createData()
        fids = {s: model.getFrameId(self.hand_frames[s]) for s in SIDES}
        pos = {s: np.zeros((n, 3)) for s in SIDES}
        rot = {s: np.zeros((n, 3, 3)) for s in SIDES}
        for i, q in enumerate(d["q"]):
            pin.framesForwardKinematics(model, data, q)
            for s in SIDES:
                M = data.oMf[fids[s]]
                pos[s][i] = M.translation
                rot[s][i] = M.rotation
        for s in SIDES:
            d[f"{s}_hand/pos"] = pos[s]
            held = d.get(f"{s}_hand/held", np.zeros(n)) > 0.5
            d[f"{s}_hand/f_meas"] = hand_wrenches(self.grasp_kind, d[f"{s}_hand/raw"], rot[s], held)
        snaps = self._contact_log[:n]
        if len(snaps) == n and hasattr(self, "_expected_links"):
            u = unplanned_contact_forces(snaps, self._ladder_bodies, self._expected_links, self._link_names, LOADED_N)
            d["unplanned/force"] = u["force"]
            d["unplanned/min_distance"] = u["min_distance"]
            t = d["t"]
            self.unplanned_links = {k: float(v) for k, v in u["links_max_n"].items()}
            self.unplanned_first = {k: round(float(t[i]), 3) for k, i in u["links_first_step"].items()}
        if self._distance_log:
            idx, dist = zip(*[(i, x) for i, x in self._distance_log if i < n])
            samples = np.full(n, np.nan)
            samples[list(idx)] = dist
            d["collision/distance"] = samples
        self._contact_log = []

    def _unplanned_contacts(self, plant):
        """Total normal force (N) of the ladder on robot links other than the soles and the
        hands now, and the names of those links (knees on rungs, arms on rails, ...)."""
        u = unplanned_contact_forces([plant.raw_contact_points()], self._ladder_bodies, self._expected_links,
                                     self._link_names)
        return float(u["force"][0]), u["links_max_n"]

    def camera_target(self, plant):
        return self.robot.com.copy()

    def fallen(self, q, plant) -> bool:
        """Fallen: the CoM is more than 0.3 m from its reference or the pelvis tilted past 60°."""
        R = _quat_to_rot(q[3:7])
        return bool(np.linalg.norm(self.robot.com - self._com_ref) > 0.3 or R[2, 2] < math.cos(math.radians(60)))

    # ------------------------------------------------------------------ outputs
    def _feet_rungs_in_plant(self) -> dict:
        """{side: sorted rung indices its sole touches now} (0: the ground), from the plant."""
        plant = self._plant
        out = {}
        if plant is None or plant.closed:
            return out
        centres = np.array([self.ladder.rung_center(k) for k in range(1, self.ladder.n_rungs + 1)])
        for side in SIDES:
            rungs = set()
            for p, fn, _ in plant.contact_points(self.robot.feet[side]):
                if fn < LOADED_N / 5:
                    continue
                if p[2] < 0.01:
                    rungs.add(0)
                    continue
                d = np.linalg.norm((centres - p)[:, [0, 2]], axis=1)
                k = int(np.argmin(d))
                if d[k] < self.ladder.rung_radius + 0.02:
                    rungs.add(k + 1)
            out[side] = sorted(rungs)
        return out

    def _contact_conditions(self, log) -> dict:
        """Exact Fig. 2 conditions (circular cone, not the QP's pyramid) of the feet's contacts,
        on the controller's predicted forces and on the forces measured in the plant, over the
        steps each contact is fully active: per contact the minimum normal force, the largest
        friction use ‖F_t‖/(μ n) (predicted against the controller's μ, measured against the
        plant's, i.e. the real slipping limit) and, for the prediction, the smallest margin of
        every condition (≥ 0: inside). ``all_predicted_inside``: every predicted force of every
        foot contact held its conditions (tolerance 1e-6·f_max)."""
        t = log["t"]
        out, ok = {}, True
        pairs = [(f"{s}_foot", self.ground_contacts[s]) for s in SIDES] + \
                [(f"{s}_rung_foot", self.rung_contacts[s]) for s in SIDES]
        for name, c in pairs:
            act = log[f"{name}/active"] & (log[f"{name}/activation"] >= 0.999) & (t >= SETTLE_S)
            if not act.any():
                continue
            P = log[f"{name}/f_pred"][act][:, list(c.rows)]
            M = log[f"{name}/f_meas"][act]
            rows = [c.margins(f) for f in P]
            worst = {k: float(min(r[k] for r in rows)) for k in rows[0] if k != "friction_use"}
            tol = 1e-6 * max(1.0, c.f_max)
            inside = all(v >= -tol for v in worst.values())
            ok &= inside
            n_m = -M[:, 2]
            loaded = n_m > LOADED_N
            use_m = np.hypot(M[loaded, 0], M[loaded, 1]) / (self.contact_friction(name) * n_m[loaded])
            out[name] = {"kind": c.kind, "mu_controller": c.mu, "mu_plant": self.contact_friction(name), "steps": int(act.sum()),
                         "min_normal_pred_n": float(np.min(-P[:, 2])), "min_normal_meas_n": float(np.min(n_m)),
                         "p1_normal_meas_n": float(np.percentile(n_m, 1)),
                         "max_friction_use_pred": float(max(r["friction_use"] for r in rows)),
                         "max_friction_use_meas": float(np.max(use_m)) if use_m.size else None,
                         "p99_friction_use_meas": float(np.percentile(use_m, 99)) if use_m.size else None,
                         "min_margins_pred": worst, "predicted_inside": bool(inside)}
        feet = [e for e in out.values()]
        return {"all_predicted_inside": bool(ok),
                "max_friction_use_pred": max(e["max_friction_use_pred"] for e in feet) if feet else None,
                "max_friction_use_meas": max((e["max_friction_use_meas"] or 0.0) for e in feet) if feet else None,
                "min_normal_pred_n": min(e["min_normal_pred_n"] for e in feet) if feet else None,
                "min_normal_meas_n": min(e["min_normal_meas_n"] for e in feet) if feet else None,
                "per_contact": out}

    def metrics(self, log, *, fell: bool, fell_at, wall_time: float) -> dict:
        """Base metrics plus: ``rungs_climbed`` (rungs both feet went up, checked against the
        rungs the soles touch in the plant at the end), ``com_rise_m`` against the design,
        ``grip`` (largest grip force/moment component, predicted and measured through the
        grasp constraint, against the bounds), ``line_contacts`` (which contacts were line
        contacts and the minimum over time of their exact Fig. 2 margins on the predicted and on
        the measured forces), ``incline_deg``, unplanned contacts, events."""
        m = base_metrics(self, log, fell=fell, fell_at=fell_at, wall_time=wall_time)
        t = log["t"]
        names = [n for n, _ in self.tracked_contacts()]
        # each foot is tracked twice (sole on the ground, rung point on rungs): count a measured
        # force only where that entry is the active contact
        pred_n = sum(-log[f"{n}/f_pred"][:, 2] for n in names)
        meas_n = sum(np.where(log[f"{n}/active"], -log[f"{n}/f_meas"][:, 2], 0.0) for n in names)
        settled = (t >= 0.1) & (meas_n > LOADED_N)
        rel = np.abs(pred_n - meas_n)[settled] / np.maximum(meas_n[settled], 1.0)
        m["normal_force_prediction_error"] = {"median": float(np.median(rel)) if rel.size else None,
                                              "max": float(np.max(rel)) if rel.size else None}
        in_plant = self._feet_rungs_in_plant()
        planned = min(self.foot_rung.values())
        touching = [max(v) for v in in_plant.values() if v]
        m["rungs_climbed"] = int(min(planned, min(touching))) if len(touching) == 2 else 0
        m["rungs_planned"] = self.rungs
        m["feet_rungs_at_end"] = {"controller": dict(self.foot_rung), "plant": in_plant}
        m["hand_rungs_at_end"] = dict(self.hand_rung)
        com = log["com"]
        m["com_rise_m"] = float(com[-1, 2] - com[0, 2])
        m["com_rise_design_m"] = float(m["rungs_climbed"] * self.ladder.rise)
        m["incline_deg"] = self.incline_deg
        m["ladder"] = self.ladder.describe()
        m["grasp"] = self.grasp_kind
        m["phases_completed"] = int(sum(ph.end is not None for ph in self.plan.phases))
        m["phases_planned"] = len(self.plan.phases)
        # ---- hands
        grip = {}
        for s in SIDES:
            act = (log[f"{s}_hand/active"] > 0.5) & (log[f"{s}_hand/activation"] >= 0.999) & (t >= SETTLE_S)
            c = self.hand_contacts[s]
            entry = {"bound_force_n": c.grip_force, "bound_moment_nm": c.grip_moment}
            for kind in ("pred", "meas"):
                f = log[f"{s}_hand/f_{kind}"][act]
                comp = np.max(np.abs(f[:, :3]), axis=1) if f.size else np.zeros(0)
                entry[f"max_force_{kind}_n"] = float(np.max(comp)) if f.size else None
                entry[f"p99_force_{kind}_n"] = float(np.percentile(comp, 99)) if f.size else None
                entry[f"max_moment_{kind}_nm"] = float(np.max(np.abs(f[:, 3:]))) if f.size and c.dim == 6 else None
                entry[f"max_pull_{kind}_n"] = float(np.max(np.linalg.norm(f[:, :3], axis=1))) if f.size else None
                entry[f"steps_over_bound_{kind}"] = int(np.sum(comp > c.grip_force * (1 + 1e-6)))
            entry["force_use"] = entry["max_force_pred_n"] / c.grip_force if entry["max_force_pred_n"] is not None else None
            grip[f"{s}_hand"] = entry
        m["grip"] = grip
        m["grip_max_force_n"] = max((g["max_force_pred_n"] or 0.0) for g in grip.values())
        m["grip_max_force_measured_n"] = max((g["max_force_meas_n"] or 0.0) for g in grip.values())
        m["grip_force_bound_n"] = self.hand_contacts["left"].grip_force
        # ---- exact contact conditions (Fig. 2) of every foot contact, predicted and measured
        m["contact_conditions"] = self._contact_conditions(log)
        # ---- line contacts: exact margins on predicted and measured forces
        line = {}
        for s in SIDES:
            c = self.rung_contacts[s]
            name = f"{s}_rung_foot"
            act = log[f"{name}/active"] & (log[f"{name}/activation"] >= 0.999) & (t >= SETTLE_S)
            entry = {"kind": c.kind, "frame": c.frame, "mu": c.mu, "ly": getattr(c, "ly", None),
                     "mu_torsion": c._torsion(), "steps": int(np.sum(act))}
            for kind in ("pred", "meas"):
                W = log[f"{name}/f_{kind}"][act]
                rows = [c.margins(w[list(c.rows)]) for w in W]
                margins, p1 = {}, {}
                for key in (rows[0] if rows else {}):
                    vals = np.array([r[key] for r in rows], dtype=float)
                    if key == "friction_use":
                        vals = vals[np.isfinite(vals)]
                        margins["max_friction_use"] = float(np.max(vals)) if vals.size else None
                        p1["friction_use_p99"] = float(np.percentile(vals, 99)) if vals.size else None
                    else:
                        margins[key] = float(np.min(vals))
                        p1[key] = float(np.percentile(vals, 1))
                        margins[f"{key}_steps_outside"] = int(np.sum(vals < -1e-6 * max(1.0, c.f_max)))
                entry[f"min_margins_{kind}"] = margins
                entry[f"p1_margins_{kind}"] = p1  # 1st percentile: the minimum without single-step spikes
            if c.kind == "line" and act.any():
                W = log[f"{name}/f_meas"][act]
                n = np.maximum(-W[:, 2], 1e-9)
                entry["max_abs_My_meas_nm"] = float(np.max(np.abs(W[:, 4])))
                # the measured wrench against the PLANT's own limits (not the controller's
                # conservative model): CoP along the rung within the sole's half width, torsion
                # within what the rung's Coulomb friction (μ_plant) can give over that half width
                half_sole = 0.5 * self.robot.foot_geometry[self.robot.feet[s]].ly
                cop = np.abs(W[:, 3]) / n
                arm = np.abs(W[:, 5]) / (self.rung_friction * n)
                entry["measured_vs_plant"] = {
                    "model_half_line_m": c.ly / 2, "sole_half_width_m": half_sole,
                    "cop_along_rung_p99_m": float(np.percentile(cop, 99)), "cop_along_rung_max_m": float(np.max(cop)),
                    "model_torsion_arm_m": c._torsion() / c.mu,
                    "torsion_arm_p99_m": float(np.percentile(arm, 99)), "torsion_arm_max_m": float(np.max(arm)),
                    "fraction_cop_outside_model": float(np.mean(cop > c.ly / 2)),
                    "fraction_cop_outside_sole": float(np.mean(cop > half_sole)),
                    "fraction_torsion_outside_model": float(np.mean(np.abs(W[:, 5]) > c._torsion() * n)),
                    "fraction_torsion_outside_sole": float(np.mean(arm > half_sole)),
                }
            line[name] = entry
        m["line_contacts"] = [n for n, e in line.items() if e["kind"] == "line"]
        m["rung_foot_contacts"] = line
        uf = log["unplanned/force"] if "unplanned/force" in log else np.zeros(len(t))
        weight = self.robot.mass * 9.81
        m["unplanned_contact"] = {"max_force_n": float(np.max(uf)) if uf.size else 0.0,
                                  "fraction_of_time": float(np.mean(uf > LOADED_N)) if uf.size else 0.0,
                                  "median_force_n": float(np.median(uf)) if uf.size else 0.0,
                                  "p90_force_n": float(np.percentile(uf, 90)) if uf.size else 0.0,
                                  "p99_force_n": float(np.percentile(uf, 99)) if uf.size else 0.0,
                                  "p90_fraction_of_weight": float(np.percentile(uf, 90) / weight) if uf.size else 0.0,
                                  "links_max_force_n": {k: round(v, 1) for k, v in sorted(self.unplanned_links.items())},
                                  "links_first_touch_s": dict(sorted(self.unplanned_first.items(), key=lambda kv: kv[1]))}
        m["hands_above"] = self.params["hands_above"]
        m["hands_above_residuals_m"] = self.params.get("hands_above_residuals_m")
        m["collisions"] = self.collisions is not None
        m["unplanned_contact_max_n"] = m["unplanned_contact"]["max_force_n"]
        m["unplanned_contact_max_fraction_of_weight"] = m["unplanned_contact_max_n"] / weight
        m["min_collision_distance_m"] = self._min_collision_distance(log)
        m["contact_force_peak_ratio"] = self._force_peak_ratios(log)
        m["events"] = self.events
        m["key_postures"] = self.plan.key_report()[:12]
        return m

    def _min_collision_distance(self, log) -> dict:
        """Smallest signed distance (m, < 0: penetration depth) between the ladder and the
        robot's links other than the planned hands and feet: from the plant's contact points
        (every step, within PyBullet's contact margin) and its closest points (sampled every
        ``distance_every`` steps, up to ``distance_horizon``)."""
        vals = []
        if "unplanned/min_distance" in log:
            x = log["unplanned/min_distance"]
            vals.append(float(np.min(x)) if x.size else np.inf)
        if "collision/model_distance" in log:  # the QP's collision model (capsules, obstacles)
            x = log["collision/model_distance"]
            x = x[np.isfinite(x)]
            if x.size:
                vals.append(float(np.min(x)))
        if "collision/distance" in log:
            x = log["collision/distance"]
            x = x[np.isfinite(x)]
            if x.size:
                vals.append(float(np.min(x)))
        return float(min(vals)) if vals and np.isfinite(min(vals)) else None

    def _force_peak_ratios(self, log) -> dict:
        """``contact_force_peak_ratio``: per hand and rung foot contact, the measured force peak
        within the ramp-in (plus 0.3 s) after every grasp or touch-down (of any limb), over the
        largest force the controller predicted for that contact (hands: ‖F‖, feet: the normal
        force)."""
        t = log["t"]
        series = {}
        for s in SIDES:
            series[f"{s}_hand"] = (np.linalg.norm(log[f"{s}_hand/f_meas"][:, :3], axis=1),
                                   np.linalg.norm(log[f"{s}_hand/f_pred"][:, :3], axis=1),
                                   log[f"{s}_hand/active"] > 0.5)
            name = f"{s}_rung_foot"
            act = log[f"{name}/active"].astype(bool)
            series[name] = (np.where(act, -log[f"{name}/f_meas"][:, 2], 0.0), -log[f"{name}/f_pred"][:, 2], act)
        events = [e["t"] for e in self.events if e["event"] in ("grasp", "touchdown")]
        return force_peak_ratios(t, events, series, self.params["ramp"] + 0.3)

    def plots(self, log, out) -> None:
        super().plots(log, out)
        from ..plots import plot_ladder

        plot_ladder(self, log, out)
