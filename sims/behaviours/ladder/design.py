"""What a robot can climb, from its kinematic model: limb lengths and ranges, and the checks
that refuse a ladder before the run (:class:`LadderOutOfReach`, a :class:`wbc.WbcError`).

The body rises r = spacing · sin α per climbing cycle while the hands hold their rungs and the
feet theirs, so r must fit in the arm's range and in the leg's (each the longest minus the
shortest end-to-end distance of the limb as its middle hinge sweeps its joint range, by forward
kinematics), and at an incline the ladder's plane must be within the longest arm from the
upright shoulders. Each is computed from the robot's model, not from constants. See
docs/ladder.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

import wbc


class LadderOutOfReach(wbc.WbcError):
    """A ladder the robot cannot climb with this design: the message names the limit."""


@dataclass
class LimbDimensions:
    """A limb from a proximal joint to an end frame: its longest and shortest end-to-end
    distance as its middle hinge sweeps the hinge's position range (the other joints neutral),
    by forward kinematics; ``flex_max`` the hinge angle (rad, absolute) of the shortest.

    The range is scanned rather than taken between the neutral configuration and a bound: a
    robot's neutral limb need not be straight (G1's neutral elbow is bent 90°), and the limb
    is longest where the segments line up, wherever that falls in the hinge's range."""

    longest: float
    shortest: float
    flex_max: float

    #: hinge angles sampled over its range (the length is smooth in the angle: 0.2° steps on a
    #: 3 rad range leave the extremes within ~1e-6 of the segments' length)
    SAMPLES = 801

    @property
    def range(self) -> float:
        return self.longest - self.shortest

    @classmethod
    def measure(cls, model, root_joint: str, hinge: str, end_frame: str) -> LimbDimensions:
        data = model.createData()
        j = model.joints[model.getJointId(hinge)]
        lo, hi = float(model.lowerPositionLimit[j.idx_q]), float(model.upperPositionLimit[j.idx_q])
        if not (np.isfinite(lo) and np.isfinite(hi) and hi > lo):
            raise wbc.WbcError(f"the ladder's limb hinge {hinge!r} has no finite position range ({lo}, {hi}): "
                               "its reach range cannot be measured")
        root, end = model.getJointId(root_joint), model.getFrameId(end_frame)
        q = pin.neutral(model)
        angles = np.linspace(lo, hi, cls.SAMPLES)
        lengths = np.empty_like(angles)
        for i, a in enumerate(angles):
            q[j.idx_q] = a
            pin.framesForwardKinematics(model, data, q)
            lengths[i] = np.linalg.norm(data.oMf[end].translation - data.oMi[root].translation)
        i_min = int(np.argmin(lengths))
        return cls(float(lengths.max()), float(lengths[i_min]), abs(float(angles[i_min])))


@dataclass
class RobotDimensions:
    arm: LimbDimensions  # shoulder joint to the grasp frame, hinge: the elbow
    leg: LimbDimensions  # hip joint to the sole's rung point, hinge: the knee
    shoulder_height: float  # above the sole, reference posture (m)
    ankle_back: float  # the ankle's distance behind the rung under the sole (m)

    @classmethod
    def from_robot(cls, robot, params: dict) -> RobotDimensions:
        """The limbs by forward kinematics (:meth:`LimbDimensions.measure`), the shoulder's
        height from the reference posture. ``params["limb_joints"]`` names the joints
        (``{side}`` = left); the frames ``left_grasp`` and ``left_rung_foot`` must exist."""
        model = robot.model
        names = {k: v.replace("{side}", "left") for k, v in params["limb_joints"].items()}
        arm = LimbDimensions.measure(model, names["shoulder"], names["elbow"], "left_grasp")
        leg = LimbDimensions.measure(model, names["hip"], names["knee"], "left_rung_foot")
        data = model.createData()
        pin.framesForwardKinematics(model, data, robot.q_reference("half_sitting"))
        h_s = float(data.oMi[model.getJointId(names["shoulder"])].translation[2]
                    - data.oMf[model.getFrameId("left_rung_foot")].translation[2])
        return cls(arm, leg, h_s, float(params["ankle_back"]))


def check_reachable(robot_name: str, dims: RobotDimensions, spacing: float, incline_deg: float) -> None:
    """Raise :class:`LadderOutOfReach` naming the first limit the ladder exceeds (see the
    module docstring)."""
    alpha = math.radians(incline_deg)
    rise = spacing * math.sin(alpha)
    lad = f"a ladder of {spacing:.3g} m rung spacing at {incline_deg:.3g}°"
    arm, leg = dims.arm, dims.leg
    if rise > arm.range:
        raise LadderOutOfReach(
            f"{robot_name} cannot climb {lad}: the body rises {rise:.3f} m per rung while the hands hold, more than "
            f"the arm's reach range {arm.range:.3f} m (shoulder to grasp {arm.shortest:.3f} m with the elbow at "
            f"{arm.flex_max:.2f} rad, {arm.longest:.3f} m at its longest)")
    if rise > leg.range:
        raise LadderOutOfReach(
            f"{robot_name} cannot climb {lad}: a foot rises {rise:.3f} m per rung, more than the leg's reach range "
            f"{leg.range:.3f} m (hip to sole {leg.shortest:.3f} m with the knee at {leg.flex_max:.2f} rad, "
            f"{leg.longest:.3f} m at its longest)")
    if incline_deg < 90.0:
        gap = (dims.shoulder_height / math.tan(alpha) + dims.ankle_back) * math.sin(alpha)
        if gap > arm.longest:
            raise LadderOutOfReach(
                f"{robot_name} cannot climb {lad}: with the torso upright above the ankles the ladder's plane is "
                f"{gap:.3f} m from the shoulders, beyond the arm's reach {arm.longest:.3f} m (straight arm)")


def joints_at_limits(model, q, tol: float = 1e-4) -> list[str]:
    """Names of the 1-DoF joints within ``tol`` (rad) of a position bound at ``q``."""
    out = []
    for j in range(1, model.njoints):
        jm = model.joints[j]
        if jm.nq != 1:
            continue
        i = jm.idx_q
        lo, hi = model.lowerPositionLimit[i], model.upperPositionLimit[i]
        if np.isfinite(lo) and np.isfinite(hi) and hi > lo and (q[i] - lo < tol or hi - q[i] < tol):
            out.append(model.names[j])
    return out


def check_key_postures(robot, ladder, keys, tolerance: float, gripper_keyword: str = "gripper") -> None:
    """Raise :class:`LadderOutOfReach` when the IK of a key posture leaves a hand or a foot
    farther than ``tolerance`` (m) from its rung: the message names the posture (where the feet
    and hands are), the frame and its miss, and the joints the IK left at a position limit
    (the limit that stopped it; the grippers, joints named with ``gripper_keyword``, excluded:
    they rest on theirs)."""
    for i, k in enumerate(keys):
        if k.residual <= tolerance:
            continue
        frame, miss = max((k.misses or {"?": k.residual}).items(), key=lambda kv: kv[1])
        limits = [n for n in joints_at_limits(robot.model, k.q) if gripper_keyword not in n]
        st = k.stance
        where = (f"feet on rungs {st.feet['left']}/{st.feet['right']}, hands on {st.hands['left']}/{st.hands['right']}, "
                 f"CoM {st.d:.2f} m behind the rungs")
        cause = f"joint limit: {', '.join(limits)} at a position bound" if limits else "reach: no joint at a limit"
        raise LadderOutOfReach(
            f"{robot.name} cannot climb a ladder of {ladder.spacing:.3g} m rung spacing at {ladder.incline_deg:.3g}°: "
            f"key posture {i} ({where}) leaves {frame} {miss:.3f} m from its rung (tolerance {tolerance:.3f} m); "
            f"{cause}")
