"""The climb's plan: key postures by inverse kinematics, the phases between them, swing paths.

Every phase boundary has a key posture, solved once at construction (:func:`wbc.ik.solve_ik`,
the contact frames as equalities); a phase interpolates between its two key postures. Cycles after
the first are the first rung-to-rung cycle shifted by one rung. See docs/ladder.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from wbc.ik import ComTarget, FrameTarget, Posture, solve_ik

from ...gait import min_jerk
from ...scene import Ladder as LadderGeometry
from .params import SIDES, named


def _rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


#: IK weight of the contact frames (feet and hands on their rungs) while they are soft, in the
#: first half of the iterations; equalities after (``hard``)
CONTACT_WEIGHT = 100.0
X_ONLY = (1, 0, 0, 0, 0, 0)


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
    """Key postures and phases of the whole climb (docs/ladder.md: the climbing cycle)."""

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
        q, result = solve_ik(robot, q_init, self._key_targets(stance, hand_R or {}),
                             com=ComTarget([self.rung_line_x(stance) - stance.d, stance.dy, None],
                                           p.get("com_weight_crouch", 3.0) if stance.crouch else 3.0),
                             posture=Posture(p["q_ref"], p["posture_weights"]))
        res = result.residuals
        data = robot.model.createData()
        pin.framesForwardKinematics(robot.model, data, q)
        c = pin.centerOfMass(robot.model, data, q)
        grasp_R = {s: data.oMf[robot.model.getFrameId(f"{s}_grasp")].rotation.copy() for s in SIDES}
        pelvis_R = data.oMf[robot.model.getFrameId(p["pelvis_frame"])].rotation.copy()
        worst = max(v[0] for f, v in res.items() if "rung_foot" in f or "grasp" in f)
        misses = {f: v[0] for f, v in res.items() if "rung_foot" in f or "grasp" in f}
        return Key(stance, q, c.copy(), pelvis_R, grasp_R, worst, misses)

    def _key_targets(self, stance: Stance, hand_R: dict) -> list:
        """The IK targets of a key posture: feet and hands on their rungs (hard), knees, elbows
        and head behind the rungs (one-sided), the torso upright and the pelvis level (soft)."""
        p = self.p
        targets = []
        for side in SIDES:
            foot = self.foot_target(side, stance.feet[side])
            targets.append(FrameTarget(f"{side}_rung_foot", foot, weight=CONTACT_WEIGHT, hard=True))
            hand, R = self.hand_target(side, stance.hands[side]), hand_R.get(side)
            if R is None:  # the hand's orientation is free
                targets.append(FrameTarget.position(f"{side}_grasp", hand, weight=CONTACT_WEIGHT, hard=True))
            else:
                targets.append(FrameTarget(f"{side}_grasp", pin.SE3(R, hand), weight=CONTACT_WEIGHT, hard=True))
        for side in SIDES:
            clear = p["knee_clearance"] if side in stance.crouch else p["knee_clearance_tall"]
            knee_x = self.knee_bound(side, stance.feet[side], clear)
            targets.append(self._behind(named(p["knee_frame"], side), knee_x, 3.0))
        # elbows well behind the ladder: the forearm then reaches the rung from behind at a
        # shallow angle and stays clear of the rung below the hand
        for side in SIDES:
            ex = self.hand_target(side, stance.hands[side])[0] - p["elbow_back"]
            targets.append(self._behind(named(p["elbow_frame"], side), ex, 2.0))
        for frame, back in p.get("keep_behind", {}).items():  # e.g. the head: away from the rungs
            fx = min(self.hand_target(s, stance.hands[s])[0] for s in SIDES) - back
            targets.append(self._behind(frame, fx, 1.0))
        targets.append(FrameTarget.orientation(p["torso_frame"], _rot_y(p.get("torso_pitch", 0.0)), weight=3.0))
        targets.append(FrameTarget(p["pelvis_frame"], pin.SE3(np.eye(3), np.zeros(3)), weight=0.5, mask=(0, 0, 0, 1, 0, 1)))
        return targets

    @staticmethod
    def _behind(frame: str, x_max: float, weight: float) -> FrameTarget:
        """``frame``'s origin kept at x ≤ ``x_max`` (world), a one-sided IK target."""
        return FrameTarget(frame, pin.SE3(np.eye(3), np.array([x_max, 0, 0])), weight=weight, mask=X_ONLY, upper_bound=True)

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
