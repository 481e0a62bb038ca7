"""The window's metrics: the hand's normal force against its reference and the contact losses,
the wiping path's in-plane error, the touch's force peak and the cleaning arm's torques.

The metrics' definitions: docs/behaviours.md, "Window cleaning: the design". Units: N, m.
"""

from __future__ import annotations

import numpy as np

#: The hand counts as loaded (for the friction-use statistic) above this normal force [N].
LOADED = 5.0


def window_metrics(beh, log, m: dict) -> dict:
    """The window's metrics added to ``m`` (the base's and the walk's metrics of the run):
    the feet's friction use, the events, the IK report, the hand's normal force against its
    reference, the wiping path's error, the touch's peak force and the arm's torques."""
    hand = f"{beh.side}_hand"
    feet = [n for n, _ in beh.tracked_contacts() if n.endswith("foot")]
    m["max_friction_use"] = max(m["contacts"][n]["max_friction_use"] for n in feet)
    m["min_normal_force_n"] = min((m["contacts"][n]["min_normal_force_n"] for n in feet
                                   if m["contacts"][n]["min_normal_force_n"] is not None), default=None)
    # the walk records its touch-downs on its own clock: copies on the run's (the walk's own
    # records stay as they are, so the metrics can be computed again)
    m["touchdowns"] = [_on_run_clock(td, beh.t_walk) for td in m.get("touchdowns", [])]
    m["events"] = beh.events
    m["ik"] = beh.ik_report
    m["window"] = {"plane_y_m": beh.window_y, "normal": beh.normal.tolist(), "friction": beh.window_friction,
                   "force_n": beh.force, "radius_m": beh.radius, "period_s": beh.period, "t_walk_s": beh.t_walk}
    m["t_touch_s"] = beh.t_touch
    m["hand_touching_links"] = dict(beh.touch_links)  # which robot links touched the glass (steps)
    m["sponge"] = {"radius_m": beh.standoff, "friction_model": beh.friction_model} if beh.sponge else None
    fm = log["meas/hand_normal"]
    fref = log["ref/hand_force"]
    fpred = -log[f"{hand}/f_pred"][:, 2]
    m.update({"normal_force_error_rms_n": None, "normal_force_within_25pct": None, "path_error_rms_m": None,
              "lost_contact": True, "lost_contact_s": None})
    if beh.t_touch is None:
        return m
    m.update(_force_metrics(beh, log, hand, fm, fref, fpred))
    m.update(_path_metrics(beh, log, hand))
    m.update(_touch_and_torque_metrics(beh, log, fm))
    return m


def _on_run_clock(td: dict, t_walk: float) -> dict:
    """A copy of a walk's touch-down record with its times on the run's clock."""
    td = dict(td)
    td["t"] += t_walk
    if td.get("scheduled") is not None:
        td["scheduled"] += t_walk
    return td


def _force_metrics(beh, log, hand, fm, fref, fpred) -> dict:
    """The hand's normal force against its reference once the force ramp is over, and the
    contact losses."""
    m = {}
    t = log["t"]
    after = t >= beh.t_touch + beh.t_press  # the force ramp is over
    if after.any():
        err = fm[after] - fref[after]
        m["normal_force_error_rms_n"] = float(np.sqrt(np.mean(err**2)))
        m["normal_force_within_25pct"] = float(np.mean(np.abs(err) <= 0.25 * fref[after]))
        # the same over 10 ms means (consecutive blocks of the log): what a 100 Hz force sensor reads
        k = max(1, int(round(0.01 / (t[1] - t[0])))) if len(t) > 1 else 1
        nb = len(err) // k
        if nb:
            eb, rb = err[:nb * k].reshape(nb, k).mean(axis=1), fref[after][:nb * k].reshape(nb, k).mean(axis=1)
            m["normal_force_within_25pct_10ms"] = float(np.mean(np.abs(eb) <= 0.25 * rb))
        m["normal_force_mean_n"] = float(np.mean(fm[after]))
        m["normal_force_min_n"] = float(np.min(fm[after]))
        m["normal_force_max_n"] = float(np.max(fm[after]))
        m["normal_force_prediction_rms_n"] = float(np.sqrt(np.mean((fpred[after] - fm[after]) ** 2)))
        # raw plant values, every control step: no filtering
        dev = np.abs(err) / fref[after]
        m["normal_force_max_deviation_n"] = float(np.max(np.abs(err)))
        m["normal_force_max_deviation_pct"] = float(100.0 * np.max(dev))
        lost = fm[after] < beh.lost_n
        m["lost_contact"] = bool(lost.any())
        m["lost_contact_s"] = float(lost.sum() * (t[1] - t[0])) if len(t) > 1 else 0.0
        walking = after & (t >= beh.t_walk) & (t < beh.t_walk + beh.pattern.duration)
        if walking.any():
            ew = fm[walking] - fref[walking]
            m["normal_force_within_25pct_walking"] = float(np.mean(np.abs(ew) <= 0.25 * fref[walking]))
        fmeas = log[f"{hand}/f_meas"]
        ft = np.hypot(fmeas[after, 0], fmeas[after, 1])
        loaded = fm[after] > LOADED
        use = ft[loaded] / (beh.window_friction * fm[after][loaded])
        m["hand_friction_use"] = float(np.median(use)) if loaded.any() else None  # ≈ 1: sliding
    return m


def _path_metrics(beh, log, hand) -> dict:
    """The wiping path's in-plane error (standing and walking)."""
    m = {}
    t = log["t"]
    wiping = t >= beh.t_touch + beh.t_press
    if wiping.any():
        e = (log[f"{hand}/pos"] - log["ref/hand"]) @ beh.tangents.T
        en = np.linalg.norm(e[wiping], axis=1)
        m["path_error_rms_m"] = float(np.sqrt(np.mean(en**2)))
        m["path_error_max_m"] = float(np.max(en))
        walking = wiping & (t >= beh.t_walk)
        if walking.any():
            m["path_error_rms_walking_m"] = float(np.sqrt(np.mean(np.linalg.norm(e[walking], axis=1) ** 2)))
    return m


def _touch_and_torque_metrics(beh, log, fm) -> dict:
    """The force peak of the touch and the cleaning arm's largest torque ratio."""
    m = {}
    t = log["t"]
    before = (t >= beh.t_touch) & (t < beh.t_touch + 0.1)
    m["touch_peak_force_n"] = float(np.max(fm[before])) if before.any() else None
    tau = np.abs(log["tau"])
    lim = np.asarray(beh.controller.torque_limits) if beh.controller.torque_limits is not None else None
    if lim is not None:
        idx = [beh.robot.actuated_joint_names.index(j) for j in beh.arm_joints]
        m["arm_max_torque_ratio"] = float(np.max(tau[:, idx] / lim[idx]))
    return m
