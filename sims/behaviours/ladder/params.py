"""The ladder's design parameters per robot and the controller's gains (docs/ladder.md)."""

from __future__ import annotations

import numpy as np

SIDES = ("left", "right")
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


def design_params(robot_name: str, incline_deg: float, *, pace: float, grasp: str, given: dict, overrides: dict) -> dict:
    """The design of ``robot_name``'s climb: its defaults, the ``"inclined"`` values blended in
    linearly between 90° and 75° (those below 75°; no switch at one incline), the values
    ``given`` (None: the default) and ``overrides``, every duration scaled by ``pace``."""
    p = dict(LADDER_DEFAULTS[robot_name])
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
    weights: the wrists near their middle (room for the grasp moments), the grippers held."""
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
        if "gripper" in jn:
            w[i] = 1.0
    return q_ref, w
