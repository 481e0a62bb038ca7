"""Plots written next to every run's log (matplotlib, headless Agg backend)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def _save(fig, path) -> Path:
    """Lay out, write (110 dpi) and close ``fig``; returns ``path``."""
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _shade_pushes(ax, pushes):
    for p in pushes or []:
        ax.axvspan(p.start, p.start + p.duration, color="tab:red", alpha=0.15, lw=0)


def plot_standard(beh, log, out, pushes=None) -> list[Path]:
    """``com.png`` (CoM against its reference), ``contacts.png`` (normal force predicted by the
    controller and measured in the plant, with the friction use against its bound) and
    ``feet.png`` (contact frames seen from above)."""
    out = Path(out)
    pushes = pushes if pushes is not None else getattr(beh, "pushes", None)
    t = log["t"]
    files = []

    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for i, (ax, lab) in enumerate(zip(axes, "xyz")):
        ax.plot(t, log["com"][:, i], label="CoM")
        ax.plot(t, log["com_ref"][:, i], "--", label="reference")
        ax.set_ylabel(f"{lab} [m]")
        _shade_pushes(ax, pushes)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="best")
    axes[0].set_title(f"{beh.robot.name} {beh.name}: centre of mass (pushes shaded)")
    axes[-1].set_xlabel("t [s]")
    files.append(_save(fig, out / "com.png"))

    names = [n for n, _ in beh.tracked_contacts()]
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for n in names:
        pred = -log[f"{n}/f_pred"][:, 2]
        meas = -log[f"{n}/f_meas"][:, 2]
        (line,) = axes[0].plot(t, meas, label=f"{n} measured")
        axes[0].plot(t, pred, "--", color=line.get_color(), label=f"{n} predicted")
        fm = log[f"{n}/f_meas"]
        nn = np.maximum(-fm[:, 2], 1e-9)
        use = np.where(-fm[:, 2] > 5.0, np.hypot(fm[:, 0], fm[:, 1]) / (beh.contact_friction(n) * nn), np.nan)
        axes[1].plot(t, use, color=line.get_color(), label=n)
    axes[0].set_ylabel("normal force [N]")
    axes[0].legend(fontsize=7, ncol=2)
    axes[0].set_title("contact forces: plant (solid) vs controller (dashed)")
    axes[1].axhline(1.0, color="k", lw=1, ls=":", label="Coulomb bound")
    axes[1].set_ylabel("|F_t| / (μ F_n)")
    axes[1].set_xlabel("t [s]")
    axes[1].legend(fontsize=7)
    for ax in axes:
        _shade_pushes(ax, pushes)
        ax.grid(alpha=0.3)
    files.append(_save(fig, out / "contacts.png"))

    fig, ax = plt.subplots(figsize=(6, 6))
    ax.plot(log["com"][:, 0], log["com"][:, 1], label="CoM")
    for n in names:
        p = log[f"{n}/pos"]
        ax.plot(p[:, 0], p[:, 1], ".", ms=2, label=n)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("seen from above")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    files.append(_save(fig, out / "feet.png"))
    files.append(plot_controller_time(beh, log, out))
    return files


def plot_controller_time(beh, log, out) -> Path:
    """``timing.png``: the controller's step time in the loop (and, when the run was replayed,
    back to back without the plant, :mod:`sims.replay`), over time and as a distribution,
    against the control-step bound (median and p95). The replay runs after the loop: on a shared
    machine the two can meet different phases of its speed."""
    from .bench import CONTROL_STEP_BOUND_US

    t = log["t"]
    series = [("in the loop", log["ctrl_us"])]
    if "ctrl_replay_us" in log:
        series.append(("replayed without the plant", log["ctrl_replay_us"]))
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(11, 4), gridspec_kw={"width_ratios": [2, 1]})
    win = max(1, min(len(t), 100))
    kernel = np.ones(win) / win
    top = max(float(np.percentile(x, 99.5)) for _, x in series)
    for label, x in series:
        smooth = np.convolve(x, kernel, mode="valid")  # trailing 0.1 s mean at 1 kHz
        (line,) = ax0.plot(t[win - 1:], smooth, lw=1, label=f"{label} (0.1 s mean)")
        ax1.hist(np.clip(x, 0, top), bins=60, range=(0, top), histtype="step", color=line.get_color(),
                 label=f"{label}: {np.median(x):.0f} / {np.percentile(x, 95):.0f} µs")
    for ax in (ax0,):
        ax.axhline(CONTROL_STEP_BOUND_US["median"], color="k", ls="--", lw=1, label="bound: median")
        ax.axhline(CONTROL_STEP_BOUND_US["p95"], color="k", ls=":", lw=1, label="bound: p95")
    ax1.axvline(CONTROL_STEP_BOUND_US["median"], color="k", ls="--", lw=1)
    ax1.axvline(CONTROL_STEP_BOUND_US["p95"], color="k", ls=":", lw=1)
    ax0.set_xlabel("t [s]")
    ax0.set_ylabel("controller step [µs]")
    ax0.set_title(f"{beh.robot.name} {beh.name}: controller time per control step")
    ax0.legend(fontsize=7)
    ax0.grid(alpha=0.3)
    ax1.set_xlabel("controller step [µs] (median / p95)")
    ax1.set_ylabel("steps")
    ax1.legend(fontsize=7)
    ax1.grid(alpha=0.3)
    return _save(fig, Path(out) / "timing.png")


def plot_walk(beh, log, out) -> Path:
    """``walk.png``, like the paper's Fig. 5: CoM (green) and feet seen from above, and x, y
    over time with the single-support phases shaded."""
    out = Path(out)
    t = log["t"]
    fig = plt.figure(figsize=(10, 7))
    ax = fig.add_subplot(2, 1, 1)
    ax.plot(log["com"][:, 0], log["com"][:, 1], color="tab:green", label="CoM")
    ax.plot(log["com_ref"][:, 0], log["com_ref"][:, 1], "--", color="tab:green", lw=0.8, label="CoM reference")
    if "ref/zmp" in log:
        ax.plot(log["ref/zmp"][:, 0], log["ref/zmp"][:, 1], ":", color="k", lw=0.8, label="ZMP reference")
    for side, color in (("left", "tab:blue"), ("right", "tab:red")):
        p = log[f"{side}_foot/pos"]
        ax.plot(p[:, 0], p[:, 1], color=color, lw=1, label=f"{side} foot")
    for fs in getattr(beh, "footsteps", []):
        ax.plot(fs.position[0], fs.position[1], "x", color="tab:blue" if fs.side == "left" else "tab:red")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{beh.robot.name} walking, seen from above (x: planned footsteps)")
    ax.legend(fontsize=7, ncol=3)
    ax.grid(alpha=0.3)
    for i, lab in enumerate("xy"):
        ax = fig.add_subplot(2, 2, 3 + i)
        ax.plot(t, log["com"][:, i], color="tab:green", label="CoM")
        for side, color in (("left", "tab:blue"), ("right", "tab:red")):
            ax.plot(t, log[f"{side}_foot/pos"][:, i], color=color, lw=1, label=f"{side} foot")
            if f"state/{side}_swing" in log:
                sw = log[f"state/{side}_swing"] > 0.5
                ax.fill_between(t, 0, 1, where=sw, transform=ax.get_xaxis_transform(), color=color, alpha=0.08, lw=0)
        ax.set_xlabel("t [s]")
        ax.set_ylabel(f"{lab} [m]")
        ax.grid(alpha=0.3)
    return _save(fig, out / "walk.png")


def plot_jump(beh, log, out) -> Path:
    """``jump.png``, like the paper's Fig. 7: CoM height (with its reference: the designed
    squat/leap trajectory, the ballistic prediction in flight, the landing reference), both
    sole heights, the normal contact forces measured in the plant (solid) and predicted by the
    controller (dashed), and the contact activations of §IV; the flight measured in the plant
    (both soles under 1 N) is shaded."""
    from .behaviours.base import flight_intervals

    out = Path(out)
    t = log["t"]
    fig, axes = plt.subplots(4, 1, figsize=(9, 10), sharex=True,
                             gridspec_kw={"height_ratios": [3, 2, 3, 1.5]})
    ax = axes[0]
    ax.plot(t, log["com"][:, 2], color="tab:green", label="CoM (plant)")
    ax.plot(t, log["com_ref"][:, 2], "--", color="k", lw=0.8, label="CoM reference / ballistic prediction")
    ax.axhline(beh.z_stand, color="gray", lw=0.6, ls=":")
    ax.set_ylabel("CoM height [m]")
    ax.set_title(f"{beh.robot.name} jump (§V-C): flight measured in the plant shaded")
    ax.legend(fontsize=7, loc="lower left")
    ax = axes[1]
    for side, color in (("left", "tab:blue"), ("right", "tab:red")):
        ax.plot(t, 100 * log[f"{side}_foot/pos"][:, 2], color=color, label=f"{side} sole")
        if f"ref/{side}_foot_z" in log:
            ax.plot(t, 100 * log[f"ref/{side}_foot_z"], ":", color=color, lw=0.8, label=f"{side} sole reference")
    ax.set_ylabel("sole height [cm]")
    ax.legend(fontsize=7, ncol=2, loc="upper left")
    ax = axes[2]
    for side, color in (("left", "tab:blue"), ("right", "tab:red")):
        ax.plot(t, -log[f"{side}_foot/f_meas"][:, 2], color=color, lw=1, label=f"{side} measured")
        ax.plot(t, -log[f"{side}_foot/f_pred"][:, 2], "--", color=color, lw=1, label=f"{side} predicted")
    mg = beh.robot.mass * 9.81
    ax.axhline(mg / 2, color="gray", lw=0.6, ls=":")
    meas = np.concatenate([-log[f"{s}_foot/f_meas"][:, 2] for s in ("left", "right")])
    ax.set_ylim(-0.05 * mg, max(1.5 * mg, min(float(np.percentile(meas, 99.8)) * 1.1, 4 * mg)))
    ax.set_ylabel("normal force [N]")
    ax.legend(fontsize=7, ncol=2, loc="upper left")
    ax = axes[3]
    for side, color in (("left", "tab:blue"), ("right", "tab:red")):
        ax.plot(t, log[f"{side}_foot/activation"], color=color, label=f"{side} activation")
    if "state/com_kp" in log:
        kp = log["state/com_kp"]
        ax.plot(t, kp / max(float(np.nanmax(kp)), 1e-9), color="tab:green", lw=0.8, label="CoM kp (normalised)")
    ax.set_ylabel("§IV ramps")
    ax.set_ylim(-0.05, 1.1)
    ax.set_xlabel("t [s]")
    ax.legend(fontsize=7, ncol=3, loc="lower left")
    for a, b in flight_intervals(log):
        for ax in axes:
            ax.axvspan(t[a], t[min(b, len(t) - 1)], color="tab:orange", alpha=0.2, lw=0)
    for ax in axes:
        ax.grid(alpha=0.3)
    return _save(fig, out / "jump.png")


def plot_window(beh, log, out) -> Path:
    """``window.png`` (§V-E, Fig. 9): the normal force of the hand on the glass measured in the
    plant (solid), predicted by the controller (dashed) and its reference with the ±25 % band;
    the hand's (sponge's) path on the window plane (along the walk, height) against the reference
    path; the in-plane path error over time. Standing wiping and walking are shaded."""
    out = Path(out)
    t = log["t"]
    hand = f"{beh.side}_hand"
    fm = log["meas/hand_normal"]
    fref = log["ref/hand_force"]
    fpred = -log[f"{hand}/f_pred"][:, 2]
    pos, ref = log[f"{hand}/pos"], log["ref/hand"]
    t1, t2 = beh.tangents
    t_walk, t_end = beh.t_walk, beh.t_walk + beh.pattern.duration
    in_contact = log["state/hand_contact"] > 0.5
    fig = plt.figure(figsize=(10, 10))
    ax = fig.add_subplot(3, 1, 1)
    ax.fill_between(t, 0.75 * fref, 1.25 * fref, color="tab:green", alpha=0.15, lw=0, label="±25 % of the reference")
    ax.plot(t, fm, color="tab:blue", lw=0.8, label="measured (plant)")
    ax.plot(t, fpred, "--", color="tab:orange", lw=1, label="predicted (controller)")
    ax.plot(t, fref, ":", color="k", lw=1, label="reference")
    if beh.t_touch is not None:
        ax.axvline(beh.t_touch, color="gray", lw=0.8, ls="--")
        ax.text(beh.t_touch, 1.0, " touch", transform=ax.get_xaxis_transform(), fontsize=7, va="top")
    top = max(2.0 * beh.force, float(np.percentile(fm, 99.9)) * 1.05) if len(fm) else 2.0 * beh.force
    ax.set_ylim(-0.05 * top, top)
    ax.set_ylabel("normal force on the glass [N]")
    ax.set_xlabel("t [s]")
    ax.set_title(f"{beh.robot.name}: cleaning a window (§V-E); walking shaded")
    ax.legend(fontsize=7, ncol=2, loc="upper left")
    ax = fig.add_subplot(3, 1, 2)
    wiping = in_contact & (t >= (beh.t_touch or 0.0) + beh.t_press)
    stand = wiping & (t < t_walk)
    walk = wiping & (t >= t_walk)
    ax.plot(ref[wiping] @ t1, ref[wiping] @ t2, ":", color="k", lw=1, label="reference path")
    ax.plot(pos[stand] @ t1, pos[stand] @ t2, color="tab:blue", lw=1, label="hand, standing")
    ax.plot(pos[walk] @ t1, pos[walk] @ t2, color="tab:red", lw=1, label="hand, walking")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("along the window (x) [m]")
    ax.set_ylabel("height (z) [m]")
    ax.legend(fontsize=7, loc="upper left")
    ax = fig.add_subplot(3, 1, 3)
    e = np.where(wiping[:, None], (pos - ref) @ np.stack([t1, t2]).T, np.nan)
    ax.plot(t, 1000 * e[:, 0], lw=0.8, label="error along x")
    ax.plot(t, 1000 * e[:, 1], lw=0.8, label="error along z")
    ax.set_ylabel("path error [mm]")
    ax.set_xlabel("t [s]")
    ax.legend(fontsize=7)
    for ax in fig.axes:
        ax.grid(alpha=0.3)
    for ax in (fig.axes[0], fig.axes[2]):
        ax.axvspan(t_walk, t_end, color="tab:red", alpha=0.07, lw=0)
    return _save(fig, out / "window.png")


def plot_ladder(beh, log, out) -> Path:
    """``ladder.png``: heights of the hands, feet and CoM over time with each limb's swing
    shaded (top), horizontal distance of the CoM behind the ladder (middle), grip forces of the
    hands and normal forces of the feet, predicted (dashed) and measured in the plant, and the
    measured force of unplanned robot–ladder contacts (bottom)."""
    out = Path(out)
    t = log["t"]
    colors = {"left_foot": "tab:blue", "right_foot": "tab:red", "left_hand": "tab:cyan", "right_hand": "tab:orange"}
    fig, axes = plt.subplots(3, 1, figsize=(10, 9), sharex=True, gridspec_kw={"height_ratios": [3, 1.2, 1.8]})
    ax = axes[0]
    for k in range(1, beh.ladder.n_rungs + 1):
        ax.axhline(beh.ladder.rung_top(k)[2], color="0.85", lw=0.6, zorder=0)
    ax.plot(t, log["com"][:, 2], color="tab:green", lw=1.5, label="CoM")
    ax.plot(t, log["com_ref"][:, 2], "--", color="tab:green", lw=0.8, label="CoM reference")
    for side in ("left", "right"):
        ax.plot(t, log[f"{side}_rung_foot/pos"][:, 2], color=colors[f"{side}_foot"], lw=1, label=f"{side} foot")
        ax.plot(t, log[f"{side}_hand/pos"][:, 2], color=colors[f"{side}_hand"], lw=1, label=f"{side} hand")
    for name, color in colors.items():
        side, limb = name.split("_")
        act = log[f"{side}_hand/active"] > 0.5 if limb == "hand" else (log[f"{side}_foot/active"]
                                                                       | log[f"{side}_rung_foot/active"])
        for ax_ in axes:
            ax_.fill_between(t, 0, 1, where=~act, transform=ax_.get_xaxis_transform(), color=color, alpha=0.12, lw=0)
    ax.set_ylabel("height [m]")
    ax.set_title(f"{beh.robot.name} climbing a {beh.ladder.incline_deg:.0f}° ladder (§V-D): rungs in grey, "
                 "a limb's swing shaded in its colour")
    ax.legend(fontsize=7, ncol=3, loc="upper left")
    ax = axes[1]
    # distance of the CoM behind the line through the rungs (along the ladder's normal)
    n = np.array([-np.sin(beh.ladder.alpha), 0.0, np.cos(beh.ladder.alpha)])
    base = np.array([beh.ladder.x_base, 0.0, 0.0])
    ax.plot(t, (log["com"] - base) @ n, color="tab:green", label="CoM")
    ax.plot(t, (log["com_ref"] - base) @ n, "--", color="tab:green", lw=0.8, label="reference")
    ax.set_ylabel("CoM behind\nladder [m]")
    ax.legend(fontsize=7, loc="upper left")
    ax = axes[2]
    for side in ("left", "right"):
        c = colors[f"{side}_hand"]
        ax.plot(t, np.linalg.norm(log[f"{side}_hand/f_meas"][:, :3], axis=1), color=c, lw=1, label=f"{side} hand |F| measured")
        ax.plot(t, np.linalg.norm(log[f"{side}_hand/f_pred"][:, :3], axis=1), "--", color=c, lw=0.8, label="predicted")
        for name in (f"{side}_foot", f"{side}_rung_foot"):
            act = log[f"{name}/active"]
            meas = np.where(act, -log[f"{name}/f_meas"][:, 2], np.nan)
            pred = np.where(act, -log[f"{name}/f_pred"][:, 2], np.nan)
            c = colors[f"{side}_foot"]
            ax.plot(t, meas, color=c, lw=1, label=f"{side} foot normal measured" if name.endswith("rung_foot") else None)
            ax.plot(t, pred, "--", color=c, lw=0.8)
    if "unplanned/force" in log:  # contacts the controller does not know about (shanks on rungs)
        ax.plot(t, log["unplanned/force"], color="0.4", lw=0.8, label="unplanned contact (knees) measured")
    ax.set_ylabel("force [N]")
    ax.set_xlabel("t [s]")
    ax.legend(fontsize=7, ncol=3, loc="upper left")
    for ax_ in axes:
        ax_.grid(alpha=0.3)
    return _save(fig, out / "ladder.png")
