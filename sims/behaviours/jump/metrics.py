"""Jump metrics, all measured in the plant: the flight, the apex, the landing (slip, peak force,
rebounds), the base's tilt and the joint torques against their limits.

The metrics' definitions are in docs/behaviours.md, "Jumping: the design".
"""

from __future__ import annotations

import numpy as np

from ..base import AIRBORNE_N, LOADED_N, contact_segments, flight_intervals
from ..common import SIDES


def jump_metrics(beh, log, *, fell: bool) -> dict:
    """Jump metrics, all measured in the plant: ``flight_time_s`` (longest interval with both
    soles under 1 N), ``flight_time_no_contact_points_s`` (longest interval with no contact
    point at all on either foot), ``apex_height_m`` (CoM apex above the standing CoM height),
    ``foot_clearance_m`` (lowest sole's highest lift), ``landed`` (both soles loaded with full
    activation, CoM still (least-squares vertical speed < 5 cm/s, height spread < 1 cm) and
    within 2 cm of its standing height over the last 0.1 s),
    ``max_foot_slip_m`` (horizontal, from 20 ms after the last touch-down to the end),
    ``landing_peak_force_n``, ``landing_rebounds`` (a sole unloaded again after its
    touch-down), ``max_base_tilt_deg``, ``max_torque_ratio`` (|τ|/τ_max, with the joint and
    when, and every joint tied at it) and ``push_torque_ratio`` (the six most loaded joints during the push-off)."""
    t = log["t"]
    dt = float(t[1] - t[0]) if len(t) > 1 else 1e-3
    i0 = int(np.searchsorted(t, min(beh.t_squat, t[-1])))
    z_stand = float(np.mean(log["com"][max(0, i0 - 50): i0 + 1, 2]))
    td = beh.touchdowns
    first = min((x["t"] for x in td), default=None)
    flight = _flight_metrics(log, dt, i0, z_stand)
    landing = _landing_metrics(beh, log, dt, z_stand, fell)
    tilt = _base_tilt_deg(log["q"])
    return {
        **flight,
        "flight_time_predicted_s": float(beh.flight_pred),
        "apex_height_planned_m": float(beh.height),
        "takeoff_velocity_planned_mps": float(beh.v0),
        "takeoff_velocity_mps": float(beh.takeoff_state["vcom"][2]) if beh.takeoff_state else None,
        "takeoff_time_s": beh.takeoff_time,
        **landing,
        "touchdowns": td,
        "max_base_tilt_deg": float(tilt.max()),
        "base_tilt_at_touchdown_deg": float(tilt[int(np.searchsorted(t, first))]) if first is not None else None,
        **_torque_metrics(beh, log),
        "jump": {"height": beh.height, "squat": beh.squat, "takeoff_extension": beh.takeoff_extension,
                 "push_s": beh.push_s, "land_extension": beh.land_extension, "land_kp": beh.land_kp,
                 "ramp_in_s": beh.ramp_in_s},
    }


def _flight_metrics(log, dt, i0, z_stand) -> dict:
    """The flight (both soles under 1 N; no contact point at all), the apex and the clearance."""
    t = log["t"]
    segs = flight_intervals(log)
    longest = max(segs, key=lambda ab: ab[1] - ab[0], default=None)
    if "plant/left_touch" in log:
        free = (log["plant/left_touch"] < 0.5) & (log["plant/right_touch"] < 0.5)
        flight_p = max(((b - a) * dt for a, b in contact_segments(free)), default=0.0)
    else:
        flight_p = None
    feet_z = np.minimum(log["left_foot/pos"][:, 2], log["right_foot/pos"][:, 2])
    return {
        "flight_time_s": float((longest[1] - longest[0]) * dt if longest else 0.0),
        "flight_start_s": float(t[longest[0]]) if longest else None,
        "flight_time_no_contact_points_s": flight_p,
        "apex_height_m": float(np.max(log["com"][:, 2]) - z_stand),
        "foot_clearance_m": float(np.max(feet_z) - np.min(feet_z[: max(i0, 1)])),
    }


def _landing_metrics(beh, log, dt, z_stand, fell) -> dict:
    """Landed or not, the slip after the last touch-down, the peak force and the rebounds."""
    t, com, td = log["t"], log["com"], beh.touchdowns
    # after landing: from 20 ms after the last touch-down to the end
    landed_at = max((x["t"] for x in td), default=None) if len(td) >= 2 else None
    slip = None
    landed = False
    if landed_at is not None:
        j = int(np.searchsorted(t, landed_at + 0.02))
        if j < len(t) - 1:
            slip = 0.0
            for side in SIDES:
                p = log[f"{side}_foot/pos"][j:, :2]
                slip = max(slip, float(np.max(np.linalg.norm(p - p[0], axis=1))))
        end = slice(max(0, len(t) - 100), len(t))
        # still: the least-squares vertical CoM speed over the window and its height's spread;
        # a 1 ms finite difference of a state read with sensor noise (--state-noise) is noise
        tz, zz = t[end], com[end, 2]
        slope = float(np.polyfit(tz - tz[0], zz, 1)[0]) if len(tz) > 2 else 0.0
        still = abs(slope) < 0.05 and float(np.ptp(zz)) < 0.01 if len(zz) else True
        loaded = all(np.all(-log[f"{s}_foot/f_meas"][end, 2] > LOADED_N) for s in SIDES)
        active = all(np.all(log[f"{s}_foot/activation"][end] >= 0.999) for s in SIDES)
        landed = bool(not fell and loaded and active and still
                      and abs(com[-1, 2] - z_stand) < 0.02)
    # the landing: peak measured force and rebounds (a sole unloaded again after its touch-down)
    peak, rebounds, rebound_s = None, 0, 0.0
    first = min((x["t"] for x in td), default=None)
    if first is not None:
        w = (t >= first) & (t < first + 0.3)
        n_tot = -log["left_foot/f_meas"][:, 2] - log["right_foot/f_meas"][:, 2]
        peak = float(np.max(n_tot[w])) if w.any() else None
        for x in td:
            k0 = int(np.searchsorted(t, x["t"]))
            n = -log[f"{x['side']}_foot/f_meas"][k0:, 2]
            segs_r = contact_segments(n < AIRBORNE_N)
            rebounds += len(segs_r)
            rebound_s = max(rebound_s, max(((b - a) * dt for a, b in segs_r), default=0.0))
    return {"landed": landed, "landed_at_s": landed_at, "max_foot_slip_m": slip,
            "landing_offset_m": max((x["offset_m"] for x in td), default=None),
            "landing_peak_force_n": peak, "landing_rebounds": rebounds, "longest_rebound_s": rebound_s}


def _base_tilt_deg(q) -> np.ndarray:
    """The base's tilt from the vertical [deg] (the trunk spins in flight if the take-off
    momentum is large)."""
    qw = q[:, 3:7]
    qw = qw / np.linalg.norm(qw, axis=1, keepdims=True)
    zz = 1.0 - 2.0 * (qw[:, 0] ** 2 + qw[:, 1] ** 2)  # R[2, 2]
    return np.degrees(np.arccos(np.clip(zz, -1.0, 1.0)))


#: torque ratios within this of the largest are tied: joints at their limit, which the QP holds
#: to its solver's tolerance, differ by round-off only (so which one is "the" largest would
#: change from one process to the next)
RATIO_TIE = 1e-6


def _ranked(r: np.ndarray) -> list[int]:
    """Joint indices by decreasing ratio; those tied with the largest (:data:`RATIO_TIE`) in
    model order."""
    top = float(r.max())
    snapped = np.where(r >= top - RATIO_TIE, top, r)
    return sorted(range(len(r)), key=lambda j: (-snapped[j], j))


def _torque_metrics(beh, log) -> dict:
    """|τ|/τ_max: the largest (the first joint in model order of those tied at it, when it
    first reaches it, and every tied joint) and the six most loaded joints of the push-off."""
    t = log["t"]
    names = beh.robot.actuated_joint_names
    ratio = np.abs(log["tau"]) / beh.robot.torque_limits
    per_joint = ratio.max(axis=0)
    order = _ranked(per_joint)
    j, top = order[0], float(per_joint.max())
    k = int(np.argmax(ratio[:, j] >= top - RATIO_TIE))
    tied = [names[i] for i in order if per_joint[i] >= top - RATIO_TIE]
    push = (t >= beh.t_push) & (t < beh.t_takeoff)
    per_joint_push = {}
    if push.any():
        rp = ratio[push].max(axis=0)
        for idx in _ranked(rp)[:6]:
            per_joint_push[names[idx]] = float(rp[idx])
    return {"max_torque_ratio": {"ratio": float(per_joint[j]), "joint": names[j], "t": float(t[k]), "joints_at_max": tied},
            "push_torque_ratio": per_joint_push}
