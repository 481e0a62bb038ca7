"""Parts the behaviours share: the QP's energy weight, the ramp shape, the contact schedule, PD
gains, and what a behaviour knows of a robot (its frames, joint groups and per-robot
parameters, read from the robot's description: wbc/robots/*.toml, docs/extending.md)."""

from __future__ import annotations

import math

import numpy as np

import wbc
from wbc.robots import DEFAULT_ARM_KEYWORDS
from wbc.transitions import ContactSchedule

#: η of the QP: the acceleration energy against the soft tasks. Too small and the free
#: limbs are used as reaction wheels up to their torque limits; too large and the tasks lag.
ENERGY_WEIGHT = 0.1

#: A contact in the controller keeps at least this activation: at exactly 0 its force
#: bounds collapse to f = 0, a degenerate QP; the contact is removed instead.
MIN_ACTIVATION = 0.02

GRAVITY = 9.81

SIDES = ("left", "right")


def smoothstep(s: float) -> float:
    """3s² − 2s³ on [0, 1], clamped outside: zero slope at both ends."""
    s = min(max(s, 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)


def rot_z(yaw: float) -> np.ndarray:
    """Rotation matrix of ``yaw`` [rad] about the world z axis."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def yaw_of(R) -> float:
    """The yaw [rad] of a rotation matrix's x axis in the world's xy plane."""
    return float(np.arctan2(R[1, 0], R[0, 0]))


def set_pd_gains(task, kp: float) -> None:
    """``task``'s stiffness to ``kp`` [1/s²] with critical damping kd = 2√kp [1/s]."""
    task.kp[:] = kp
    task.kd[:] = 2.0 * math.sqrt(kp)


def contact_schedule() -> ContactSchedule:
    """The §IV transitions of the behaviours: smoothstep ramps of the activation against each
    contact's own f_max, never below :data:`MIN_ACTIVATION` while the contact is in."""
    return ContactSchedule("smoothstep", mode="activation", min_activation=MIN_ACTIVATION)


def measured_normal(plant, robot, frame: str) -> float:
    """The normal force [N] the plant measures on ``frame``'s link, in the frame's placement
    (negative: pushing on the ground): the force part alone where the plant gives it
    (``contact_force``, the same number as ``contact_wrench``'s without its moments)."""
    force = getattr(plant, "contact_force", None)
    if force is not None:
        return float(force(frame, robot.frame_placement(frame))[2])
    return float(plant.contact_wrench(frame, robot.frame_placement(frame))[2])


def merged_gains(gains: dict, overrides: dict | None, where: str = "gains") -> dict:
    """``gains`` ({task: {kp, weight, ...}}) with a robot's overrides merged in, per task.

    An override naming a task or a gain that ``gains`` does not have is refused, naming it and
    the known ones: nothing would read it, so a misspelt name would leave the default on silently.
    ``where`` names the overrides' table in the error (e.g. the description file and ``[walk.gains]``)."""
    import difflib

    def near(name, known) -> str:
        close = difflib.get_close_matches(str(name), sorted(known), n=1)
        return f" (did you mean {close[0]!r}?)" if close else ""

    overrides = overrides or {}
    for task, values in overrides.items():
        if task not in gains:
            raise wbc.WbcError(f"{where}: unknown task {task!r}{near(task, gains)}; known tasks: {sorted(gains)}")
        if not isinstance(values, dict):
            raise wbc.WbcError(f"{where}.{task} must be a table of gains ({sorted(gains[task])}), got {values!r}")
        for key in values:
            if key not in gains[task]:
                raise wbc.WbcError(f"{where}.{task}: unknown gain {key!r}{near(key, gains[task])}; "
                                   f"{task} has {sorted(gains[task])}")
    return {k: {**v, **overrides.get(k, {})} for k, v in gains.items()}


# ---------------------------------------------------------------------- the robot
def description(robot):
    """The robot's :class:`~wbc.robots.RobotDescription` (``wbc.load_robot`` attaches it)."""
    desc = getattr(robot, "description", None)
    if desc is None:
        raise wbc.WbcError(f"robot {robot.name!r} has no description: load it with wbc.load_robot(NAME or FILE.toml) "
                           "(docs/extending.md, 'Add a robot')")
    return desc


def robot_params(robot, behaviour: str, required=()) -> dict:
    """The description's table for ``behaviour`` (e.g. ``"walk"``); ``required`` keys must be
    in it (the error names the description and the key)."""
    desc = description(robot)
    params = desc.params(behaviour)
    for key in required:
        if key not in params:
            raise wbc.WbcError(f"{behaviour} needs [{behaviour}] {key} in the description of robot {robot.name!r} "
                               f"({desc.source or 'no file'})")
    return params


def pelvis_frame(robot) -> str:
    return description(robot).pelvis


def torso_frame(robot) -> str:
    return description(robot).torso


def head_frame(robot) -> str | None:
    return description(robot).head


def arm_joints(robot) -> list[str]:
    """The actuated arm, hand and gripper joints: the description's list, or the joints whose
    names contain one of its ``arm_keywords`` (case-insensitive)."""
    desc = getattr(robot, "description", None)
    listed = desc.arm_joints if desc is not None else None
    if listed is not None:
        return [j for j in robot.actuated_joint_names if j in set(listed)]
    keys = [k.lower() for k in (desc.arm_keywords if desc is not None else DEFAULT_ARM_KEYWORDS)]
    return [j for j in robot.actuated_joint_names if any(k in j.lower() for k in keys)]


def leg_torso_joints(robot) -> list[str]:
    """The actuated joints :func:`arm_joints` leaves out: legs, torso, neck."""
    arms = set(arm_joints(robot))
    return [j for j in robot.actuated_joint_names if j not in arms]
