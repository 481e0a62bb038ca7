"""The ladder's design parameters, read from the robot's description (its ``[ladder]`` table),
and the controller's gains (docs/ladder.md)."""

from __future__ import annotations

import difflib

import numpy as np

import wbc

from ..common import description, robot_params

SIDES = ("left", "right")
#: Hand grasps: weld (default) or ball joint.
GRASPS = ("fixed", "point")

#: The keys a robot's ``[ladder]`` table must have (docs/extending.md, "A robot"; the values of
#: Talos in wbc/robots/talos.toml); any other key is refused. Optional: ``inclined`` (values blended in below 90°),
#: ``gains`` (per-task changes of :data:`LADDER_GAINS`), ``keep_behind``, ``torso_pitch``,
#: ``com_weight_crouch``, ``foot_y_ground``, ``gripper_keyword`` (the name fragment of the gripper
#: joints, default "gripper"), ``hands_above``, ``pelvis_frame`` / ``torso_frame`` (default: the
#: description's ``[frames]``), ``sole_shape`` (a collision shape the plant adds under each
#: sole for the rungs, the keys of :class:`sims.plant.PyBulletPlant`'s ``extra_collisions``),
#: ``jacobi_scaling`` (the QP's, :class:`wbc.QPController`; default false).
#: Lengths in m, times in s, ``{side}`` in a frame or joint name stands for "left" / "right".
LADDER_KEYS = (
    "spacing", "x_base", "width", "rung_radius", "foot_offset", "ankle_back", "grasp_frame", "grasp_axes",
    "hand_root_joint", "knee_frame", "elbow_frame", "elbow_back", "posture_overrides", "wrist_joints",
    "collision_links", "collision_security", "collision_influence", "key_tolerance", "limb_joints", "foot_y", "hand_y",
    "ground_back", "d_ground", "d_tall", "d_crouch", "knee_clearance", "knee_clearance_tall", "dy_foot", "dy_hand",
    "grip_force", "grip_moment", "line_fraction", "swing_back", "hand_back",
    "t_shift", "t_foot", "t_rise", "t_hand_shift", "t_hand", "t_centre", "ramp",
)
LADDER_OPTIONAL_KEYS = ("inclined", "gains", "keep_behind", "torso_pitch", "com_weight_crouch", "foot_y_ground",
                        "gripper_keyword", "hands_above", "pelvis_frame", "torso_frame", "sole_shape",
                        "jacobi_scaling")

#: The entries the nested tables of ``[ladder]`` must have.
_SUBKEYS = {"grasp_frame": ("parent", "translation"), "grasp_axes": SIDES,
            "limb_joints": ("shoulder", "elbow", "hip", "knee")}


def ladder_table(robot) -> dict:
    """The ``[ladder]`` table of ``robot``'s description with the trunk frames of its
    ``[frames]``; a description without one is refused (the robot has no ladder design)."""
    desc = description(robot)
    if "ladder" not in desc.behaviours:
        raise wbc.WbcError(f"no ladder design for robot {robot.name!r}: its description ({desc.source or 'no file'}) "
                           "has no [ladder] table (docs/extending.md, 'A robot')")
    p = robot_params(robot, "ladder", required=LADDER_KEYS)
    known = set(LADDER_KEYS) | set(LADDER_OPTIONAL_KEYS)
    for key in p:  # a typo would otherwise leave a design value at nothing or be ignored
        if key not in known:
            near = difflib.get_close_matches(key, sorted(known), n=1)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            raise wbc.WbcError(f"{desc.source or 'robot description'}: unknown key 'ladder.{key}'{hint}")
    for key, needs in _SUBKEYS.items():
        missing = [k for k in needs if not isinstance(p[key], dict) or k not in p[key]]
        if missing:
            raise wbc.WbcError(f"{desc.source or 'robot description'}: [ladder.{key}] needs {', '.join(missing)}")
    unknown = set(p.get("inclined", {})) - set(LADDER_KEYS)
    if unknown:
        raise wbc.WbcError(f"{desc.source or 'robot description'}: [ladder.inclined] blends only [ladder] values, "
                           f"not {sorted(unknown)}")
    p.setdefault("pelvis_frame", desc.pelvis)
    p.setdefault("torso_frame", desc.torso)
    p.setdefault("gripper_keyword", "gripper")
    return p


def named(template: str, side: str) -> str:
    """``template`` with ``{side}`` replaced by ``side`` ("left" or "right")."""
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


#: η of the ladder's QP (see :class:`wbc.QPController`): the value the climb was designed and
#: validated at, not the library's default
ENERGY_WEIGHT = 1e-3

#: the phase durations that ``pace`` scales
TIMES = ("t_shift", "t_foot", "t_rise", "t_hand_shift", "t_hand", "t_centre", "ramp")


def design_params(robot, incline_deg: float, *, pace: float, grasp: str, given: dict, overrides: dict) -> dict:
    """The design of ``robot``'s climb: its description's ``[ladder]`` table
    (:func:`ladder_table`), the ``"inclined"`` values blended in
    linearly between 90° and 75° (those below 75°; no switch at one incline), the values
    ``given`` (None: the default) and ``overrides``, every duration scaled by ``pace``."""
    p = ladder_table(robot)
    inclined = p.pop("inclined", {})
    w = min(1.0, max(0.0, (90.0 - float(incline_deg)) / 15.0))
    for key, val in inclined.items():
        p[key] = (1.0 - w) * p[key] + w * val
    for key, val in given.items():
        if val is not None:
            p[key] = val
    p.update(overrides)
    for key in TIMES:
        p[key] *= pace
    p["grasp"] = grasp
    return p


def posture_reference(robot, p: dict) -> tuple[np.ndarray, np.ndarray]:
    """The IK's reference posture (half-sitting with ``posture_overrides``) and its per-joint
    weights: the wrists near their middle (room for the grasp moments), the grippers (joints named
    with ``gripper_keyword``) held."""
    q_ref = robot.q_reference("half_sitting").copy()
    w = np.full(robot.nv - 6, 0.03)
    overrides_q = {named(k, s_): v for k, v in p["posture_overrides"].items() for s_ in SIDES}
    wrists = {named(k, s_) for k in p["wrist_joints"] for s_ in SIDES}
    for i, jn in enumerate(robot.actuated_joint_names):
        jq = robot.model.joints[robot.model.getJointId(jn)].idx_q
        if jn in overrides_q:
            q_ref[jq] = overrides_q[jn]
        if jn in wrists:
            w[i] = 0.1
        if p["gripper_keyword"] in jn:
            w[i] = 1.0
    return q_ref, w
