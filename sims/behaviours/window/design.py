"""The window's design: where the glass and the wiping circle are, and the design-time IK of the
cleaning arm (the pre-contact and wiping-centre postures).

See docs/behaviours.md, "Window cleaning: the design", and docs/ik.md. Lengths in m.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from wbc.ik import AxisTarget, FrameTarget, solve_ik
from wbc.robot import WORLD_ALIGNED

from ..common import SIDES

#: The cleaning task's geometry a robot's description gives in ``[window]`` (lengths in m;
#: the IK seed of the right arm with the torso yaw first, and its mirror signs for the left).
WINDOW_KEYS = ("tip_offset", "sponge_radius", "sponge_centre", "window_distance", "hand_ahead", "hand_height",
               "torso_joint", "max_torso_yaw", "seed", "mirror")



class WindowPlacement(NamedTuple):
    """The glass plane and the wiping circle (world frame, m)."""

    normal: np.ndarray  # out of the glass, into the robot
    tangents: np.ndarray  # the glass plane's in-plane axes (rows): x, then z
    window_y: float  # the glass plane's y
    ground_z: float  # the ground's height under the feet
    centre0: np.ndarray  # the wiping circle's centre on the glass
    start_point: np.ndarray  # the circle's first point


def place_window(robot, side, radius, d, window_distance=None, hand_ahead=None, hand_height=None) -> WindowPlacement:
    """The glass plane beside the feet (at ``robot``'s current posture) on ``side``, and the
    wiping circle of ``radius``; ``d`` is the robot description's ``[window]``, overridden by the
    arguments given."""
    feet = [robot.frame_placement(robot.feet[s]).translation for s in SIDES]
    mid = 0.5 * (feet[0] + feet[1])
    sgn = -1.0 if side == "right" else 1.0  # the window's side in y
    normal = np.array([0.0, -sgn, 0.0])
    tangents = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    dist = d["window_distance"] if window_distance is None else float(window_distance)
    window_y = float(mid[1] + sgn * dist)
    ground_z = float(mid[2])
    ahead = d["hand_ahead"] if hand_ahead is None else float(hand_ahead)
    height = d["hand_height"] if hand_height is None else float(hand_height)
    centre0 = np.array([mid[0] + ahead, window_y, ground_z + height])
    start_point = centre0 + radius * tangents[0]
    return WindowPlacement(normal, tangents, window_y, ground_z, centre0, start_point)


def arm_ik(robot, q_ref, joints, frame, position, normal, seeds, *, push=0.0, margins=0.35, max_yaw=None,
           yaw_index=None):
    """Design-time IK (the rest of the body at ``q_ref``, :func:`wbc.ik.solve_ik`): ``frame`` at
    ``position`` with its z axis along ``normal``, over ``joints`` (an arm, optionally with a
    torso joint), from each of ``seeds`` (the lowest cost wins); secondary terms keep the joints
    ``margins`` rad away from their limits and the static torques (gravity + a push of ``push``
    N along −normal) small relative to the torque limits; ``max_yaw`` softly bounds joint
    ``yaw_index``. Returns (q, position error, axis error in degrees, max static torque / limit)."""
    model = robot.model
    data = model.createData()
    fid = robot.frame_id(frame)
    jid = [model.getJointId(j) for j in joints]
    iq = np.array([model.joints[j].idx_q for j in jid])
    iv = np.array([model.joints[j].idx_v for j in jid])
    lo, hi = model.lowerPositionLimit[iq], model.upperPositionLimit[iq]
    lim = np.array([robot.torque_limits[robot.actuated_joint_names.index(j)] for j in joints])
    marg = np.broadcast_to(np.asarray(margins, float), lo.shape)
    normal = np.asarray(normal, float)

    def static_torque(q):
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        J = pin.getFrameJacobian(model, data, fid, WORLD_ALIGNED)[:3, iv]
        return (pin.computeGeneralizedGravity(model, data, q)[iv] - J.T @ (push * normal)) / lim

    def secondary(q):
        x = q[iq]
        m = np.minimum(x - lo, hi - x)
        out = [np.maximum(0.0, marg - m) / marg, 0.5 * static_torque(q)]
        if max_yaw is not None:
            out.append([3.0 * max(0.0, abs(x[yaw_index]) - max_yaw)])
        return np.concatenate(out)

    targets = [FrameTarget.position(frame, position, weight=100.0), AxisTarget(frame, normal, weight=30.0)]
    best = None
    for s in seeds:
        q0 = np.array(q_ref, dtype=float)
        q0[iq] = np.clip(np.asarray(s, float), lo + 1e-6, hi - 1e-6)
        q, res = solve_ik(robot, q0, targets, joints=joints, extra=secondary)
        if best is None or res.cost < best[1].cost:
            best = (q, res)
    q, res = best
    ang = float(np.degrees(res.residuals[frame][1]))
    ratio = float(np.max(np.abs(static_torque(q))))
    return q, res.residuals[frame][0], ang, ratio


def square_to(R, n):
    """R turned by the smallest rotation that brings its z axis onto n."""
    z = R[:, 2]
    axis = np.cross(z, n)
    s, c = np.linalg.norm(axis), float(z @ n)
    if s < 1e-12:
        return R.copy()
    return pin.exp3(axis / s * math.atan2(s, c)) @ R
