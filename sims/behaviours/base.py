"""Behaviour interface and the metrics every behaviour reports."""

from __future__ import annotations

import numpy as np

from sims.bench import CONTROL_STEP_BOUND_US

#: A contact counts as loaded in the plant when its measured normal force exceeds this (N).
LOADED_N = 5.0
#: A sole counts as airborne in the plant when its measured normal force is below this (N).
AIRBORNE_N = 1.0
#: Contact metrics ignore the first instants, while the plant's contacts settle (s).
SETTLE_S = 0.05
_COS_45 = float(np.cos(np.radians(45)))


class Behaviour:
    """Base class: owns the controller; the runner calls :meth:`update` before each step.

    Subclasses set ``self.controller`` and implement :meth:`update`; they may override the
    scene, the tracked contacts, the metrics and the plots.
    """

    name = "behaviour"
    help = ""
    ground_friction = 1.0
    #: None: the behaviour decides (``self.duration``); a number: the CLI default [s].
    default_duration: float | None = 5.0
    #: replay the run's control steps without the plant afterwards (``--replay-timing``
    #: default; see :mod:`sims.replay`): only for behaviours that use the plant in
    #: ``setup_scene`` and ``update`` alone
    replay_timing = False
    #: the control period [s]; the runner sets it from the plant step and ``--rate`` before the
    #: first update (1 kHz when a behaviour is stepped by hand)
    controller_dt = 1e-3

    @classmethod
    def add_arguments(cls, parser) -> None:
        """Behaviour-specific command-line options (the common ones are in sims.cli)."""

    @classmethod
    def from_args(cls, robot, args) -> "Behaviour":
        """Build the behaviour from parsed command-line arguments."""
        return cls(robot, controller=args.controller, solver=args.solver)

    def __init__(self, robot):
        self.robot = robot
        self.controller = None
        self._com_ref = np.zeros(3)
        self._q0 = None

    # -------------------------------------------------------------- set-up
    def initial_state(self):
        q = self.robot.q_reference("half_sitting")
        self._q0 = q.copy()
        return q, np.zeros(self.robot.nv)

    def setup_scene(self, plant) -> None:
        """Add static geometry to the plant (ladders, windows)."""

    def tracked_contacts(self) -> list[tuple[str, str]]:
        """(log name, frame) of every contact frame to log, active or not."""
        return [(f"{side}_foot", frame) for side, frame in self.robot.feet.items()]

    def contact_friction(self, name: str) -> float:
        """Coulomb coefficient of the surface under a tracked contact (for metrics)."""
        return self.ground_friction

    # -------------------------------------------------------------- per step
    def update(self, t, q, v, plant) -> None:
        raise NotImplementedError

    def com_reference(self) -> np.ndarray:
        return self._com_ref.copy()

    def extra_log(self, t) -> dict:
        return {}

    def finish_log(self, log) -> None:
        """After the run, before the metrics: derive log keys from what :meth:`extra_log` kept
        raw (analysis the control loop should not pay for); ``log.data`` is writable."""

    def camera_target(self, plant):
        return self.robot.com.copy()

    def fallen(self, q, plant) -> bool:
        """Fallen: the base dropped below 60 % of its initial height or tilted past 45°."""
        z0 = self._q0[2] if self._q0 is not None else 1.0
        height, x, y, z, w = q[2:7].tolist()  # floats: NumPy scalars cost ~10× more per operation
        up = 1.0 - 2.0 * (x * x + y * y) / (x * x + y * y + z * z + w * w)  # R[2, 2]
        return height < 0.6 * z0 or up < _COS_45

    # -------------------------------------------------------------- outputs
    def metrics(self, log, *, fell: bool, fell_at, wall_time: float) -> dict:
        return base_metrics(self, log, fell=fell, fell_at=fell_at, wall_time=wall_time)

    def plots(self, log, out) -> None:
        from ..plots import plot_standard

        plot_standard(self, log, out)


def _quat_to_rot(qxyzw):
    x, y, z, w = qxyzw / np.linalg.norm(qxyzw)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def contact_segments(active: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) index ranges where ``active`` is True."""
    segs, start = [], None
    for i, a in enumerate(active):
        if a and start is None:
            start = i
        elif not a and start is not None:
            segs.append((start, i))
            start = None
    if start is not None:
        segs.append((start, len(active)))
    return segs


def flight_intervals(log, threshold: float = AIRBORNE_N) -> list[tuple[int, int]]:
    """[start, end) index ranges where both soles carry less than ``threshold`` newtons in the
    plant (measured contact forces)."""
    n_l = -log["left_foot/f_meas"][:, 2]
    n_r = -log["right_foot/f_meas"][:, 2]
    return contact_segments((n_l < threshold) & (n_r < threshold))


def base_metrics(beh, log, *, fell, fell_at, wall_time) -> dict:
    """The keys every behaviour reports (see README, "metrics.json")."""
    t = log["t"]
    duration = float(t[-1] + (t[1] - t[0] if len(t) > 1 else 0.0)) if len(t) else 0.0
    max_use, min_normal, max_slip, max_tilt = 0.0, np.inf, 0.0, 0.0
    per_contact = {}
    for name, frame in beh.tracked_contacts():
        fm = log[f"{name}/f_meas"]
        active = log[f"{name}/active"] & (log[f"{name}/activation"] >= 0.999) & (t >= SETTLE_S)
        n = -fm[:, 2]
        ft = np.hypot(fm[:, 0], fm[:, 1])
        mu = beh.contact_friction(name)
        loaded = active & (n > LOADED_N)
        use = float(np.max(ft[loaded] / (mu * n[loaded]))) if loaded.any() else 0.0
        mn = float(np.min(n[active])) if active.any() else np.inf
        slip = tilt = 0.0
        pos, rot = log[f"{name}/pos"], log[f"{name}/rot"]
        for a, b in contact_segments(active):
            a2 = min(a + 20, b - 1)  # let the touch-down settle 20 control steps
            if b - a2 < 2:
                continue
            slip = max(slip, float(np.max(np.linalg.norm(pos[a2:b, :2] - pos[a2, :2], axis=1))))
            z_axis = rot[a2:b, :, 2]
            tilt = max(tilt, float(np.degrees(np.max(np.arccos(np.clip(z_axis @ rot[a2, :, 2], -1, 1))))))
        per_contact[name] = {"max_friction_use": use, "min_normal_force_n": mn, "max_slip_m": slip, "max_tilt_deg": tilt}
        max_use = max(max_use, use)
        min_normal = min(min_normal, mn)
        if name.endswith("foot"):
            max_slip = max(max_slip, slip)
            max_tilt = max(max_tilt, tilt)
    pred_n = sum(-log[f"{name}/f_pred"][:, 2] for name, _ in beh.tracked_contacts())
    meas_n = sum(-log[f"{name}/f_meas"][:, 2] for name, _ in beh.tracked_contacts())
    settled = t >= 0.1
    rel = np.abs(pred_n - meas_n)[settled] / np.maximum(meas_n[settled], 1.0)
    err = log["com"] - log["com_ref"]
    ctrl = log["ctrl_us"]
    return {
        "behaviour": beh.name,
        "robot": beh.robot.name,
        "fell": bool(fell),
        "fell_at_s": fell_at,
        "duration_s": duration,
        "max_friction_use": max_use,
        "min_normal_force_n": None if not np.isfinite(min_normal) else min_normal,
        "max_foot_slip_m": max_slip,
        "max_foot_tilt_deg": max_tilt,
        "com_error_rms_m": float(np.sqrt(np.mean(np.sum(err**2, axis=1)))),
        "normal_force_prediction_error": {"median": float(np.median(rel)) if rel.size else None,
                                          "max": float(np.max(rel)) if rel.size else None},
        "controller_time_us": {"median": float(np.median(ctrl)), "p95": float(np.percentile(ctrl, 95))},
        "controller_time_bound_us": dict(CONTROL_STEP_BOUND_US),
        "controller_time_within_bound": _within_bound(ctrl),
        **_replayed_time(log),
        "qp_failures": int(np.sum(~log["qp_ok"])),
        "fallbacks": int(np.sum(log["fallback"])),
        "qp_direct_fraction": float(np.mean(log["qp_direct"])) if len(t) else 0.0,
        "first_failures": [{"t": t_, "message": msg} for t_, msg in log.failures[:5]],
        "real_time_factor": duration / wall_time if wall_time > 0 else None,
        "contacts": per_contact,
        "joint_limits": joint_limit_metrics(beh.robot, log["q"]),
    }


#: a joint counts as at its limit in the plant within this distance of its URDF bound (rad)
AT_LIMIT_RAD = 1e-3


def joint_limit_metrics(robot, q_log) -> dict:
    """How the plant's joints used their URDF position limits (which PyBullet enforces; the
    controller knows them only with ``limits=[wbc.JointLimits()]``): ``fraction_at_limit``, of the
    control steps, with at least one actuated joint within :data:`AT_LIMIT_RAD` of a bound (or
    beyond); ``joints_at_limit``, that fraction per joint (the joints that reach one);
    ``max_beyond_rad``, the largest excursion past a bound (0 when none). A joint already at a
    bound in the first logged state (Talos's grippers rest on theirs) is not counted, and is
    listed in ``joints_starting_at_limit``."""
    model = robot.model
    idx, lo, hi, names = [], [], [], []
    for name in robot.actuated_joint_names:
        j = model.joints[model.getJointId(name)]
        if j.nq != 1:
            continue
        a, b = model.lowerPositionLimit[j.idx_q], model.upperPositionLimit[j.idx_q]
        if np.isfinite(a) and np.isfinite(b) and b > a:
            idx.append(j.idx_q), lo.append(a), hi.append(b), names.append(name)
    if not idx or not len(q_log):
        return {"fraction_at_limit": 0.0, "joints_at_limit": {}, "max_beyond_rad": 0.0, "joints_starting_at_limit": []}
    qj = np.asarray(q_log)[:, idx]
    gap = np.minimum(qj - np.array(lo), np.array(hi) - qj)  # < 0: past a bound
    at = gap < AT_LIMIT_RAD
    start = at[0].copy()
    at[:, start] = False
    per_joint = at.mean(axis=0)
    moving = gap[:, ~start]
    return {"fraction_at_limit": float(at.any(axis=1).mean()),
            "joints_at_limit": {n: float(f) for n, f in zip(names, per_joint) if f > 0},
            "max_beyond_rad": float(max(0.0, -moving.min())) if moving.size else 0.0,
            "joints_starting_at_limit": [n for n, s0 in zip(names, start) if s0]}


def _within_bound(times) -> bool:
    return bool(np.median(times) <= CONTROL_STEP_BOUND_US["median"] and np.percentile(times, 95) <= CONTROL_STEP_BOUND_US["p95"])


def _replayed_time(log) -> dict:
    """The controller time of the run's steps replayed back to back (:mod:`sims.replay`), when
    the run recorded it: the benchmark's conditions, the control-step bound's own."""
    if "ctrl_replay_us" not in log:
        return {}
    rep = log["ctrl_replay_us"]
    return {"controller_time_replayed_us": {"median": float(np.median(rep)), "p95": float(np.percentile(rep, 95))},
            "controller_time_replayed_within_bound": _within_bound(rep),
            "controller_time_replayed_by_step_us": replayed_time_by_step(log)}


def replayed_time_by_step(log) -> dict:
    """The replayed controller time split by kind of step: by the number of active tracked
    contacts (``contacts``: "1", "2", ...), the steps during a contact ramp (a tracked contact's
    activation strictly between 0 and 1), and the steps the back-end solved (``backend``: no
    direct answer, see ``qp_direct_fraction``); each {steps, median, p95} in µs: which steps a
    walk's median and p95 come from."""
    rep = np.asarray(log["ctrl_replay_us"], dtype=float)
    keys = [k[: -len("/active")] for k in log.keys() if k.endswith("/active")]
    n_active = np.zeros(len(rep), dtype=int)
    ramp = np.zeros(len(rep), dtype=bool)
    for k in keys:
        n_active += np.asarray(log[k + "/active"], dtype=bool)
        a = np.asarray(log[k + "/activation"], dtype=float)
        ramp |= (a > 0.0) & (a < 1.0)

    def stats(mask):
        x = rep[mask]
        return {"steps": int(mask.sum()), "median": float(np.median(x)) if x.size else None,
                "p95": float(np.percentile(x, 95)) if x.size else None}

    out = {"contacts": {str(n): stats(n_active == n) for n in sorted(set(n_active.tolist()))}, "ramp": stats(ramp)}
    if "qp_direct" in log:
        out["backend"] = stats(~np.asarray(log["qp_direct"], dtype=bool))
    return out
