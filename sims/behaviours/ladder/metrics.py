"""A climb's metrics (docs/ladder.md: metrics) and the post-run analysis they need.

The control loop keeps raw data per step (the plant's contact-point tuples, the grasp
constraints' states, the configuration); these functions turn it into wrenches, contact forces
and the metrics after the run. Forces in N, distances in m, times in s; contact tuples in the
layout of PyBullet's ``getContactPoints(bodyA=robot)`` ([2] the other body, [3] the robot
link index, [8] the signed distance, negative when penetrating, [9] the normal force), as both
plants' ``raw_contact_points()`` return them; grasp states as both plants'
``constraint_state()`` return them.
"""

from __future__ import annotations

import numpy as np

from ...plant import grasp_wrench
from ..base import LOADED_N, SETTLE_S
from .params import SIDES


def unplanned_contact_forces(snapshots, ladder_bodies, expected_links, link_names=None, threshold_n: float = 5.0):
    """Per step, the total normal force of the ladder (``ladder_bodies``) on robot links not in
    ``expected_links`` (the planned hands and feet): ``force`` (N,), ``min_distance`` (N,) the
    smallest signed distance of those contact points (+inf where there is none), and per link
    (named by ``link_names[index]`` when given) the largest force ``links_max_n`` and the first
    step index above ``threshold_n``, ``links_first_step``."""
    ladder_bodies = set(ladder_bodies)
    expected = set(expected_links)
    n = len(snapshots)
    force = np.zeros(n)
    dmin = np.full(n, np.inf)
    links_max, links_first = {}, {}
    for i, points in enumerate(snapshots):
        per_link = {}
        for pt in points:
            if pt[2] in ladder_bodies and pt[3] not in expected:
                force[i] += pt[9]
                dmin[i] = min(dmin[i], pt[8])
                per_link[pt[3]] = per_link.get(pt[3], 0.0) + pt[9]
        for li, f in per_link.items():
            name = link_names.get(li, str(li)) if link_names is not None else li
            if f > links_max.get(name, 0.0):
                links_max[name] = f
            if f > threshold_n and name not in links_first:
                links_first[name] = i
    return {"force": force, "min_distance": dmin, "links_max_n": links_max, "links_first_step": links_first}


def hand_wrenches(kind: str, raw: np.ndarray, R_frames: np.ndarray, held: np.ndarray) -> np.ndarray:
    """(N, 6) wrench of the hand on the rung, ``[F; M]`` in the grasp frame's axes (the paper's
    sign: robot on the environment), from the grasp constraint's raw states ``raw`` (N, 6;
    zeros-padded for a point grasp), the grasp frame's rotations ``R_frames`` (N, 3, 3; world
    ← frame) and ``held`` (N,) whether a grasp existed at that step (zeros elsewhere). The grasp
    constraint's frame has the orientation of the grasp frame (the constraint is made where the
    frame is), so its moment rows are already in the frame's axes."""
    out = np.zeros((len(raw), 6))
    for i in np.flatnonzero(held):
        R = R_frames[i]
        w = grasp_wrench(kind, raw[i], R)
        out[i, :3] = -(R.T @ w[:3])
        if len(w) == 6:
            out[i, 3:] = -(R.T @ w[3:])
    return out


def force_peak_ratios(t, event_times, series, window_s: float, mean_window_s: float = 0.01, labels=None) -> dict:
    """Per contact, the measured force peak at the moments contacts are made against the
    largest force the controller predicted for it: ``series[name] = (measured (N,), predicted
    (N,), active (N,) bool)`` magnitudes in N; ``event_times`` the times of every grasp and
    touch-down (of any limb: a touch-down's impulse reaches the hands through the body), named
    by ``labels`` (same length) if given. For each event the measured peak of a contact is taken
    over [t_event, t_event + ``window_s``] while that contact is active; the predicted peak over
    every step it is active. Returns {name: {"ratio", "measured_peak_n", "predicted_peak_n",
    "at_s", "peak_s", "event", "events", "ratio_mean", "measured_peak_mean_n"}} (the event
    with the largest measured peak, the time of that peak; ``events``: how many windows found
    the contact active) and ``"max_ratio"`` over all contacts.

    ``*_mean``: the same with the measured force averaged over ``mean_window_s`` (centred;
    the impulse over that time divided by it): a one-step spike of a rigid plant's constraint
    force (a weld's reaction in the step its solver reshuffles a closed loop's internal forces)
    counts with the impulse it carries, a force held for longer than the window with its full
    value; ``"max_ratio_mean"`` over all contacts."""
    t = np.asarray(t, dtype=float)
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    k = max(1, int(round(mean_window_s / dt))) if dt > 0 else 1
    kernel = np.full(k, 1.0 / k)
    out, worst, worst_mean = {}, None, None
    for name, (meas, pred, active) in series.items():
        active = np.asarray(active, dtype=bool)
        meas = np.asarray(meas, dtype=float)
        mean = np.convolve(np.where(active, meas, 0.0), kernel, mode="same") if k > 1 else meas
        pred_peak = float(np.max(pred[active])) if np.any(active) else 0.0
        best, best_t, best_at, best_label, best_mean, n = 0.0, None, None, None, 0.0, 0
        for j, te in enumerate(event_times):
            sel = (t >= te) & (t <= te + window_s) & active
            if sel.any():
                n += 1
                idx = np.flatnonzero(sel)
                i = idx[np.argmax(meas[idx])]
                peak = float(meas[i])
                if peak > best:
                    best, best_t, best_at = peak, float(te), float(t[i])
                    best_label = labels[j] if labels is not None else None
                best_mean = max(best_mean, float(np.max(mean[idx])))
        if n == 0:
            continue
        ratio = best / pred_peak if pred_peak > 0 else None
        ratio_mean = best_mean / pred_peak if pred_peak > 0 else None
        out[name] = {"ratio": ratio, "measured_peak_n": best, "predicted_peak_n": pred_peak, "at_s": best_t,
                     "peak_s": best_at, "event": best_label, "events": n,
                     "ratio_mean": ratio_mean, "measured_peak_mean_n": best_mean}
        if ratio is not None and (worst is None or ratio > worst):
            worst = ratio
        if ratio_mean is not None and (worst_mean is None or ratio_mean > worst_mean):
            worst_mean = ratio_mean
    out["max_ratio"] = worst
    out["max_ratio_mean"] = worst_mean
    out["mean_window_s"] = k * dt
    return out


def climb_metrics(beh, log, m: dict) -> dict:
    """``m`` (the base metrics) plus the climb's: progress (``rungs_climbed`` checked against
    the rungs the soles touch in the plant at the end, ``com_rise_m`` against the design), the
    normal-force prediction error, ``grip``, the feet's exact Fig. 2 conditions, the rung
    contacts' margins, unplanned contacts, collision distance, force peaks, events."""
    m["normal_force_prediction_error"] = normal_force_prediction_error(beh, log)
    m.update(climb_progress(beh, log))
    grip = grip_metrics(beh, log)
    m["grip"] = grip
    m["grip_max_force_n"] = max((g["max_force_pred_n"] or 0.0) for g in grip.values())
    m["grip_max_force_measured_n"] = max((g["max_force_meas_n"] or 0.0) for g in grip.values())
    m["grip_force_bound_n"] = beh.hand_contacts["left"].grip_force
    m["contact_conditions"] = contact_conditions(beh, log)
    line = {f"{s}_rung_foot": rung_foot_metrics(beh, log, s) for s in SIDES}
    m["line_contacts"] = [n for n, e in line.items() if e["kind"] == "line"]
    m["rung_foot_contacts"] = line
    m["unplanned_contact"] = unplanned_contact_metrics(beh, log)
    m["hands_above"] = beh.params["hands_above"]
    m["hands_above_residuals_m"] = beh.params.get("hands_above_residuals_m")
    m["collisions"] = beh.collisions is not None
    m["unplanned_contact_max_n"] = m["unplanned_contact"]["max_force_n"]
    m["unplanned_contact_max_fraction_of_weight"] = m["unplanned_contact_max_n"] / (beh.robot.mass * 9.81)
    m["min_collision_distance_m"] = min_collision_distance(log)
    m["contact_force_peak_ratio"] = contact_force_peak_ratios(beh, log)
    m["events"] = beh.events
    m["key_postures"] = beh.plan.key_report()[:12]
    return m


def normal_force_prediction_error(beh, log) -> dict:
    """Median and largest relative error of the predicted total normal force of the feet
    against the measured one, over the loaded steps after 0.1 s."""
    t = log["t"]
    names = [n for n, _ in beh.tracked_contacts()]
    # each foot is tracked twice (sole on the ground, rung point on rungs): count a measured
    # force only where that entry is the active contact
    pred_n = sum(-log[f"{n}/f_pred"][:, 2] for n in names)
    meas_n = sum(np.where(log[f"{n}/active"], -log[f"{n}/f_meas"][:, 2], 0.0) for n in names)
    settled = (t >= 0.1) & (meas_n > LOADED_N)
    rel = np.abs(pred_n - meas_n)[settled] / np.maximum(meas_n[settled], 1.0)
    return {"median": float(np.median(rel)) if rel.size else None, "max": float(np.max(rel)) if rel.size else None}


def climb_progress(beh, log) -> dict:
    """Rungs climbed (both feet, in the controller and in the plant), where the limbs ended,
    the CoM's rise against the design, the ladder and the phases completed."""
    m = {}
    in_plant = beh.feet_rungs_in_plant()
    planned = min(beh.foot_rung.values())
    touching = [max(v) for v in in_plant.values() if v]
    m["rungs_climbed"] = int(min(planned, min(touching))) if len(touching) == 2 else 0
    m["rungs_planned"] = beh.rungs
    m["feet_rungs_at_end"] = {"controller": dict(beh.foot_rung), "plant": in_plant}
    m["hand_rungs_at_end"] = dict(beh.hand_rung)
    com = log["com"]
    m["com_rise_m"] = float(com[-1, 2] - com[0, 2])
    m["com_rise_design_m"] = float(m["rungs_climbed"] * beh.ladder.rise)
    m["incline_deg"] = beh.incline_deg
    m["ladder"] = beh.ladder.describe()
    m["grasp"] = beh.grasp_kind
    m["phases_completed"] = int(sum(ph.end is not None for ph in beh.plan.phases))
    m["phases_planned"] = len(beh.plan.phases)
    return m


def grip_metrics(beh, log) -> dict:
    """Per hand, the largest grip force and moment components, predicted and measured through
    the grasp constraint, over the steps the hand's contact is fully active, against the bounds."""
    t = log["t"]
    grip = {}
    for s in SIDES:
        act = (log[f"{s}_hand/active"] > 0.5) & (log[f"{s}_hand/activation"] >= 0.999) & (t >= SETTLE_S)
        c = beh.hand_contacts[s]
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
    return grip


def contact_conditions(beh, log) -> dict:
    """Exact Fig. 2 conditions (circular cone, not the QP's pyramid) of the feet's contacts,
    on the controller's predicted forces and on the forces measured in the plant, over the
    steps each contact is fully active: per contact the minimum normal force, the largest
    friction use ‖F_t‖/(μ n) (predicted against the controller's μ, measured against the
    plant's, i.e. the real slipping limit) and, for the prediction, the smallest margin of
    every condition (≥ 0: inside). ``all_predicted_inside``: every predicted force of every
    foot contact held its conditions (tolerance 1e-6·f_max)."""
    t = log["t"]
    out, ok = {}, True
    pairs = [(f"{s}_foot", beh.ground_contacts[s]) for s in SIDES] + \
            [(f"{s}_rung_foot", beh.rung_contacts[s]) for s in SIDES]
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
        use_m = np.hypot(M[loaded, 0], M[loaded, 1]) / (beh.contact_friction(name) * n_m[loaded])
        out[name] = {"kind": c.kind, "mu_controller": c.mu, "mu_plant": beh.contact_friction(name), "steps": int(act.sum()),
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


def rung_foot_metrics(beh, log, side: str) -> dict:
    """The rung contact of one foot: the minimum (and 1st percentile) over time of its exact
    Fig. 2 margins on the predicted and on the measured forces, over the steps it is fully
    active, the sole's largest yaw on the rung then (``max_yaw_deg``); for a line contact also
    the measured wrench against the plant's own limits."""
    t = log["t"]
    c = beh.rung_contacts[side]
    name = f"{side}_rung_foot"
    act = log[f"{name}/active"] & (log[f"{name}/activation"] >= 0.999) & (t >= SETTLE_S)
    entry = {"kind": c.kind, "frame": c.frame, "mu": c.mu, "ly": getattr(c, "ly", None), "steps": int(np.sum(act))}
    # the sole's yaw on its rung (the frame's x axis from the world's x, about the vertical; the
    # rung lies along the world's y on every ladder): how far the contact line turned off the rung
    R = log[f"{name}/rot"][act]
    entry["max_yaw_deg"] = float(np.degrees(np.max(np.abs(np.arctan2(R[:, 1, 0], R[:, 0, 0]))))) if R.size else None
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
        entry["max_abs_My_meas_nm"] = float(np.max(np.abs(W[:, 4])))
        entry["measured_vs_plant"] = _line_against_plant(beh, c, W, side)
    return entry


def _line_against_plant(beh, c, W, side: str) -> dict:
    """The measured wrenches ``W`` of a line contact against the PLANT's own limits (not the
    controller's conservative model): the CoP along the rung within the sole's half width, and
    the friction the wrench needs at the end points of the sole's width on the rung
    (``contacts.base.line_end_margins`` with the sole's width and the rung's μ: its
    ``friction_use`` ≥ 1 means no pressure distribution on that line holds the wrench without
    sliding), beside the same use on the controller's line and μ."""
    from contacts.base import line_end_margins

    n = np.maximum(-W[:, 2], 1e-9)
    sole = beh.robot.foot_geometry[beh.robot.feet[side]].ly
    cop = np.abs(W[:, 3]) / n
    rows = [list(w[list(c.rows)]) for w in W]
    use_plant = np.array([line_end_margins(sole, r, 1.0, 0.0, beh.rung_friction)["friction_use"] for r in rows])
    use_model = np.array([line_end_margins(c.ly, r, 1.0, 0.0, c.mu)["friction_use"] for r in rows])
    return {
        "model_half_line_m": c.ly / 2, "sole_half_width_m": sole / 2,
        "cop_along_rung_p99_m": float(np.percentile(cop, 99)), "cop_along_rung_max_m": float(np.max(cop)),
        "fraction_cop_outside_model": float(np.mean(cop > c.ly / 2)),
        "fraction_cop_outside_sole": float(np.mean(cop > sole / 2)),
        "end_friction_use_plant_p99": float(np.percentile(np.minimum(use_plant, 1e3), 99)),
        "fraction_end_friction_use_plant_over_1": float(np.mean(use_plant > 1.0)),
        "fraction_outside_model": float(np.mean(use_model > 1.0)),
    }


def unplanned_contact_metrics(beh, log) -> dict:
    """Statistics of the total normal force of the ladder on links other than the planned
    hands and feet (``unplanned/force`` of :meth:`Ladder.finish_log`), and per link."""
    uf = log["unplanned/force"] if "unplanned/force" in log else np.zeros(len(log["t"]))
    weight = beh.robot.mass * 9.81
    return {"max_force_n": float(np.max(uf)) if uf.size else 0.0,
            "fraction_of_time": float(np.mean(uf > LOADED_N)) if uf.size else 0.0,
            "median_force_n": float(np.median(uf)) if uf.size else 0.0,
            "p90_force_n": float(np.percentile(uf, 90)) if uf.size else 0.0,
            "p99_force_n": float(np.percentile(uf, 99)) if uf.size else 0.0,
            "p90_fraction_of_weight": float(np.percentile(uf, 90) / weight) if uf.size else 0.0,
            "links_max_force_n": {k: round(v, 1) for k, v in sorted(beh.unplanned_links.items())},
            "links_first_touch_s": dict(sorted(beh.unplanned_first.items(), key=lambda kv: kv[1]))}


def min_collision_distance(log) -> dict:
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


def contact_force_peak_ratios(beh, log) -> dict:
    """``contact_force_peak_ratio``: per hand and rung foot contact, the measured force peak
    within the ramp-in (plus 0.3 s) after every grasp or touch-down (of any limb), over the
    largest force the controller predicted for that contact (hands: ‖F‖, feet: the normal
    force), and the same with the measured force averaged over 10 ms (``*_mean``, see
    :func:`force_peak_ratios`)."""
    t = log["t"]
    series = {}
    for s in SIDES:
        series[f"{s}_hand"] = (np.linalg.norm(log[f"{s}_hand/f_meas"][:, :3], axis=1),
                               np.linalg.norm(log[f"{s}_hand/f_pred"][:, :3], axis=1),
                               log[f"{s}_hand/active"] > 0.5)
        name = f"{s}_rung_foot"
        act = log[f"{name}/active"].astype(bool)
        series[name] = (np.where(act, -log[f"{name}/f_meas"][:, 2], 0.0), -log[f"{name}/f_pred"][:, 2], act)
    made = [e for e in beh.events if e["event"] in ("grasp", "touchdown")]
    return force_peak_ratios(t, [e["t"] for e in made], series, beh.params["ramp"] + 0.3,
                             labels=[f"{e['event']} {e['limb']} rung {e['rung']}" for e in made])
