"""Walking pattern generator for a biped: footsteps, swing feet, CoM and ZMP.

A pure NumPy/SciPy reference generator (no robot model, no feedback): a footstep plan along an
arc, quintic swing feet with a height bump, a ZMP reference on the support feet, and the CoM by
Kajita's ZMP preview control (``mode="preview"``) or the paper's quintic chain
(``mode="paper"``). World frame, z up, x forward, y left; metres, seconds, radians. The
formulas are in docs/gait.md.
"""
from __future__ import annotations

import bisect
from dataclasses import dataclass
from typing import NamedTuple, Optional

import numpy as np
from scipy.linalg import solve_discrete_are

__all__ = ["Footstep", "plan_footsteps", "GaitPhase", "FootState", "CoMState",
           "WalkingPattern", "GaitTimeline", "dcm_step_offset", "clamp_footstep", "StepLimits", "StepAdapter"]

SIDES = ("left", "right")


def _other(side: str) -> str:
    return "right" if side == "left" else "left"


def _wrap(a: float) -> float:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def min_jerk(s: float) -> tuple[float, float, float]:
    """10s³ − 15s⁴ + 6s⁵ and its first two derivatives (w.r.t. s), s clamped to [0, 1]
    (a scalar profile for behaviours; :func:`_minjerk` is the unclamped, array form)."""
    if s <= 0.0:
        return 0.0, 0.0, 0.0
    if s >= 1.0:
        return 1.0, 0.0, 0.0
    return (10 * s**3 - 15 * s**4 + 6 * s**5, 30 * s**2 - 60 * s**3 + 30 * s**4, 60 * s - 180 * s**2 + 120 * s**3)


def _minjerk(s):
    """q(s) = 10s^3 - 15s^4 + 6s^5 and its first two s-derivatives."""
    return (s**3 * (10 - 15 * s + 6 * s**2), 30 * s**2 * (1 - s) ** 2,
            60 * s * (1 - s) * (1 - 2 * s))


@dataclass
class Footstep:
    """A foot placement: ``side`` "left"/"right", sole centre ``position`` (3,)
    in world [m], ``yaw`` about world z [rad]."""
    side: str
    position: np.ndarray
    yaw: float

    def __post_init__(self):
        if self.side not in SIDES:
            raise ValueError(f"side must be 'left' or 'right', got {self.side!r}")
        self.position = np.asarray(self.position, dtype=float).reshape(3)
        self.yaw = float(self.yaw)


def _as_pose(foot):
    """``(xyz, yaw)``, ``(x, y, z, yaw)`` or Footstep -> (position (3,), yaw)."""
    if isinstance(foot, Footstep):
        return foot.position.copy(), foot.yaw
    if len(foot) == 2:
        return np.asarray(foot[0], dtype=float).reshape(3).copy(), float(foot[1])
    a = np.asarray(foot, dtype=float).reshape(4)
    return a[:3].copy(), float(a[3])


def plan_footsteps(left_foot, right_foot, n_steps, step_length, step_width=None,
                   turn=0.0, first_side="right"):
    """Plan ``n_steps`` alternating footsteps (see module docstring).

    left_foot, right_foot: current poses ``(xyz, yaw)`` (or ``(x, y, z, yaw)``).
    step_length [m]: mid-line advance per step along the current heading.
    step_width [m]: lateral foot separation (default: the initial one).
    turn [rad]: total heading change, spread evenly over the first
    ``n_steps - 1`` steps (needs ``n_steps >= 2``). The last step brings the
    feet side by side. Returns a list of :class:`Footstep`.
    """
    if first_side not in SIDES:
        raise ValueError(f"first_side must be 'left' or 'right', got {first_side!r}")
    n = int(n_steps)
    if n <= 0:
        return []
    pl, yl = _as_pose(left_foot)
    pr, yr = _as_pose(right_foot)
    th = float(np.arctan2(np.sin(yl) + np.sin(yr), np.cos(yl) + np.cos(yr)))
    mid = 0.5 * (pl + pr)
    if step_width is None:
        step_width = float((pl - pr) @ np.array([-np.sin(th), np.cos(th), 0.0]))
    dth = turn / (n - 1) if n > 1 else 0.0
    frames = [(mid[:2].copy(), th)]
    for _ in range(n - 1):
        m, a = frames[-1]
        am = a + 0.5 * dth
        frames.append((m + step_length * np.array([np.cos(am), np.sin(am)]), a + dth))
    steps, side = [], first_side
    for i in range(1, n + 1):
        m, a = frames[min(i, n - 1)]
        sgn = 1.0 if side == "left" else -1.0
        xy = m + sgn * 0.5 * step_width * np.array([-np.sin(a), np.cos(a)])
        steps.append(Footstep(side, np.array([xy[0], xy[1], mid[2]]), a))
        side = _other(side)
    return steps


@dataclass
class GaitPhase:
    """Gait phase at a time t.

    kind: "start" | "single" | "double" | "end"; contact: "both" | "left" |
    "right" (feet on the ground); swing_side: swinging foot or None;
    step_index: the step being executed (single support) or the next one
    (start/double support; ``len(footsteps)`` in the end phase);
    progress in [0, 1] within [t_begin, t_end] of the phase;
    time_to_liftoff / time_to_touchdown [s]: until the next event (inf if none).
    """
    kind: str
    contact: str
    swing_side: Optional[str]
    step_index: int
    progress: float
    t_begin: float
    t_end: float
    time_to_liftoff: float
    time_to_touchdown: float


class FootState(NamedTuple):
    """Foot trajectory sample: position/velocity/acceleration (3,) in world
    [m, m/s, m/s^2], yaw [rad], yaw rate [rad/s], yaw acceleration [rad/s^2]."""
    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    yaw: float
    yaw_rate: float
    yaw_acc: float


class CoMState(NamedTuple):
    """CoM sample (3,) each: position [m], velocity [m/s], acceleration [m/s^2]."""
    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray


def _quintic_to_rest(p0, v0, a0, p1, T, tau):
    """p, p_d, p_dd at tau in [0, T] of the quintic from (p0, v0, a0) to (p1, 0, 0) over T
    (scalars or arrays)."""
    tau = min(max(tau, 0.0), T)
    d = p1 - p0
    c3 = (20 * d - 12 * v0 * T - 3 * a0 * T**2) / (2 * T**3)
    c4 = (-30 * d + 16 * v0 * T + 3 * a0 * T**2) / (2 * T**4)
    c5 = (12 * d - 6 * v0 * T - a0 * T**2) / (2 * T**5)
    p = p0 + v0 * tau + a0 / 2 * tau**2 + c3 * tau**3 + c4 * tau**4 + c5 * tau**5
    v = v0 + a0 * tau + 3 * c3 * tau**2 + 4 * c4 * tau**3 + 5 * c5 * tau**4
    a = a0 + 6 * c3 * tau + 12 * c4 * tau**2 + 20 * c5 * tau**3
    return p, v, a


def _retimed_swing(retimed, t):
    """A swing re-timed at t_a (see WalkingPattern.retime_step): quintics from its state then."""
    t_a, t_h, t_b, s0, (p1, y1) = retimed
    pos, vel, acc = np.empty(3), np.empty(3), np.empty(3)
    for ax in range(2):
        pos[ax], vel[ax], acc[ax] = _quintic_to_rest(s0.pos[ax], s0.vel[ax], s0.acc[ax], p1[ax], t_h - t_a, t - t_a)
    pos[2], vel[2], acc[2] = _quintic_to_rest(s0.pos[2], s0.vel[2], s0.acc[2], p1[2], t_b - t_a, t - t_a)
    y0 = s0.yaw
    y, dy, ddy = _quintic_to_rest(y0, s0.yaw_rate, s0.yaw_acc, y0 + _wrap(y1 - y0), t_h - t_a, t - t_a)
    return FootState(pos, vel, acc, y, dy, ddy)


# quintic Hermite basis (coefficients of s^0..s^5) for p0, T v0, p1, T v1 (zero end accelerations)
_HERMITE = np.array([[1, 0, 0, -10, 15, -6],
                     [0, 1, 0, -6, 8, -3],
                     [0, 0, 0, 10, -15, 6],
                     [0, 0, 0, -4, 7, -3]], dtype=float)


class WalkingPattern:
    """Time-indexed walking reference: gait phases, feet, ZMP and CoM.

    footsteps: list of :class:`Footstep` (e.g. from :func:`plan_footsteps`);
    left_foot, right_foot: initial poses ``(xyz, yaw)``. Keyword parameters:
    z_c [m] CoM height above ground, t_single / t_double [s] phase durations,
    t_start / t_end [s] initial / final double support, step_height [m] swing
    apex, mode "preview" | "paper" (see module docstring), dt [s] preview
    sampling, preview_time [s], q_zmp / r_jerk LQ weights, g [m/s^2],
    swing_horizontal_fraction: share of the swing over which the foot moves
    horizontally (1: the whole swing; < 1: it then comes straight down).
    """

    def __init__(self, footsteps, left_foot, right_foot, *, z_c=0.87, t_single=0.8,
                 t_double=0.2, t_start=1.0, t_end=1.0, step_height=0.05, mode="preview",
                 dt=0.005, preview_time=1.6, q_zmp=1.0, r_jerk=1e-6, g=9.81, swing_horizontal_fraction=1.0):
        if mode not in ("preview", "paper"):
            raise ValueError(f"mode must be 'preview' or 'paper', got {mode!r}")
        if not 0.0 < swing_horizontal_fraction <= 1.0:
            raise ValueError(f"swing_horizontal_fraction must be in (0, 1], got {swing_horizontal_fraction}")
        self.swing_horizontal_fraction = float(swing_horizontal_fraction)
        self.footsteps = list(footsteps)
        self.z_c, self.g, self.mode, self.dt = float(z_c), float(g), mode, float(dt)
        self.t_single, self.t_double = float(t_single), float(t_double)
        self.t_start, self.t_end, self.step_height = float(t_start), float(t_end), float(step_height)
        pose = {"left": _as_pose(left_foot), "right": _as_pose(right_foot)}
        self.initial_feet = dict(pose)
        self.z_ground = 0.5 * (pose["left"][0][2] + pose["right"][0][2])
        self._swing_shifts = {}  # (side, swing index) -> [(t_from, t_to, delta_xy (2,))], see shift_footsteps
        self._swing_retimed = {}  # (side, swing index) -> (t_a, t_h, t_b, start FootState, end pose), see retime_step
        self._t_single_k = [self.t_single] * len(self.footsteps)  # per step (retime_step shortens one)
        self._build_timeline()
        if mode == "preview":
            self._build_preview(self._mid0[:2], float(preview_time), float(q_zmp), float(r_jerk))
        else:
            self._build_paper()

    def _build_timeline(self):
        """Phases, swings, ZMP windows and way-points from ``self.footsteps`` (timing fixed)."""
        pose = dict(self.initial_feet)
        mid0 = self._mid0 = 0.5 * (pose["left"][0] + pose["right"][0])
        steps, n = self.footsteps, len(self.footsteps)

        # phases: (kind, t0, t1, step_index, contact, swing, zmp_from, zmp_to)
        self._swings = {"left": [], "right": []}  # (t0, t1, (p0, yaw0), (p1, yaw1))
        self._swing_of_step = []  # step i -> (side, index in self._swings[side])
        sup = pose[_other(steps[0].side)][0] if n else mid0
        ph = [("start", 0.0, self.t_start, 0, "both", None, mid0, sup)]
        self._waypoints = [(0.0, mid0, 0.0)]  # (t, point, heading) for mode="paper"
        t = self.t_start
        for i, st in enumerate(steps):
            sw = st.side
            p_sup, yaw_sup = pose[_other(sw)]
            self._waypoints.append((t, p_sup, yaw_sup))
            ts = self._t_single_k[i]
            ph.append(("single", t, t + ts, i, _other(sw), sw, p_sup, p_sup))
            self._swing_of_step.append((sw, len(self._swings[sw])))
            self._swings[sw].append((t, t + ts, pose[sw], (st.position, st.yaw)))
            pose[sw] = (st.position.copy(), st.yaw)
            t += ts
            if i < n - 1:
                nxt = pose[_other(steps[i + 1].side)][0]
                ph.append(("double", t, t + self.t_double, i + 1, "both", None, p_sup, nxt))
                t += self.t_double
        self.final_midpoint = 0.5 * (pose["left"][0] + pose["right"][0])
        ph.append(("end", t, t + self.t_end, n, "both", None, ph[-1][7], self.final_midpoint))
        self.duration = t + self.t_end
        self._waypoints.append((self.duration, self.final_midpoint, 0.0))
        self._phases = ph
        self._t0 = np.array([p[1] for p in ph])
        self._t1 = np.array([p[2] for p in ph])
        self._t1_list = self._t1.tolist()  # for the per-step (float) phase lookup
        self._zfrom = np.array([p[6][:2] for p in ph])
        self._zto = np.array([p[7][:2] for p in ph])
        # ZMP blend windows: second half of the start phase, first half of the end phase
        self._b0, self._b1 = self._t0.copy(), self._t1.copy()
        self._b0[0] += 0.5 * self.t_start
        self._b1[-1] -= 0.5 * self.t_end
        self._zmp_rows = list(zip(self._b0.tolist(), self._b1.tolist(), self._zfrom.tolist(), self._zto.tolist()))
        self._lift = {s: [w[0] for w in self._swings[s]] for s in SIDES}
        self._lift_all = sorted(self._lift["left"] + self._lift["right"])
        self._touch_all = sorted(w[1] for s in SIDES for w in self._swings[s])

    # ------------------------------------------------------------------ phases
    def _phase_index(self, t):
        if isinstance(t, float):  # the per-step call: bisect on floats (np.clip on a scalar ≈ 10 µs)
            return min(bisect.bisect_right(self._t1_list, t), len(self._t1_list) - 1)
        return np.clip(np.searchsorted(self._t1, t, side="right"), 0, len(self._t1) - 1)

    def phase(self, t) -> GaitPhase:
        """Gait phase at time t [s] (clamped to [0, duration])."""
        t = float(t)
        i = int(self._phase_index(t))
        kind, t0, t1, k, contact, swing = self._phases[i][:6]
        prog = min(max((t - t0) / (t1 - t0), 0.0), 1.0) if t1 > t0 else 1.0
        j = bisect.bisect_right(self._lift_all, t)
        lift = self._lift_all[j] - t if j < len(self._lift_all) else np.inf
        j = bisect.bisect_right(self._touch_all, t)
        touch = self._touch_all[j] - t if j < len(self._touch_all) else np.inf
        return GaitPhase(kind, contact, swing, k, prog, t0, t1, lift, touch)

    # ------------------------------------------------------------------- feet
    def foot_pose(self, side, t) -> FootState:
        """Pose, velocity and acceleration of foot ``side`` at time t [s]."""
        if side not in SIDES:
            raise ValueError(f"side must be 'left' or 'right', got {side!r}")
        t = float(t)
        i = bisect.bisect_right(self._lift[side], t) - 1
        z3 = np.zeros(3)
        if i < 0:
            p, y = self.initial_feet[side]
            return FootState(p.copy(), z3, z3.copy(), y, 0.0, 0.0)
        t0, t1, (p0, y0), (p1, y1) = self._swings[side][i]
        if t >= t1:
            return FootState(p1.copy(), z3, z3.copy(), y1, 0.0, 0.0)
        retimed = self._swing_retimed.get((side, i))
        if retimed is not None and t >= retimed[0]:
            return _retimed_swing(retimed, t)
        T = t1 - t0
        s = (t - t0) / T
        # horizontal motion and yaw over the first `swing_horizontal_fraction` of the swing,
        # so the foot comes down vertically onto its footstep
        fr = self.swing_horizontal_fraction
        q, dq, ddq = _minjerk(min(s / fr, 1.0))
        dq, ddq = dq / fr, ddq / fr**2
        b = 64 * s**3 * (1 - s) ** 3
        db = 192 * s**2 * (1 - s) ** 2 * (1 - 2 * s)
        ddb = 384 * s * (1 - s) * (1 - 5 * s + 5 * s**2)
        dy = _wrap(y1 - y0)
        # p0 + d q + h b, (d q' + h b') / T, (d q'' + h b'') / T² with d = p1 − p0 and h = (0, 0,
        # step height): per axis in floats, the same operations in the same order as on the
        # 3-vectors (NumPy's elementwise operations round as Python's), without ~15 array calls
        T2 = T**2
        pos, vel, acc = [], [], []
        for a, b_, h in zip(p0.tolist(), p1.tolist(), (0.0, 0.0, self.step_height)):
            d = b_ - a
            pos.append(a + d * q + h * b)
            vel.append((d * dq + h * db) / T)
            acc.append((d * ddq + h * ddb) / T2)
        pos, vel, acc = np.array(pos), np.array(vel), np.array(acc)
        shifts = self._swing_shifts.get((side, i))
        if shifts:
            # a target moved at t_a by delta: the path is the old one plus delta m((t - t_a) / (t_b - t_a)),
            # m the min-jerk 0 -> 1 (C2 at t_a); the nominal part above already ends at the new target
            for t_a, t_b, delta in shifts:
                m, dm, ddm = _minjerk(min(max((t - t_a) / (t_b - t_a), 0.0), 1.0)) if t >= t_a else (0.0, 0.0, 0.0)
                Tm = t_b - t_a
                pos[:2] += delta * (m - q)
                vel[:2] += delta * (dm / Tm - dq / T)
                acc[:2] += delta * (ddm / Tm**2 - ddq / T**2)
        return FootState(pos, vel, acc, y0 + dy * q, dy * dq / T, dy * ddq / T**2)

    def foot_yaw(self, side, t) -> float:
        """``foot_pose(side, t).yaw`` alone, by the same arithmetic (the same float), without
        the arrays: the walk reads both feet's yaw at every control step."""
        t = float(t)
        i = bisect.bisect_right(self._lift[side], t) - 1
        if i < 0:
            return self.initial_feet[side][1]
        t0, t1, (_, y0), (_, y1) = self._swings[side][i]
        if t >= t1:
            return y1
        retimed = self._swing_retimed.get((side, i))
        if retimed is not None and t >= retimed[0]:
            return _retimed_swing(retimed, t).yaw
        q = _minjerk(min((t - t0) / (t1 - t0) / self.swing_horizontal_fraction, 1.0))[0]
        return y0 + _wrap(y1 - y0) * q

    # ------------------------------------------------------- step adaptation
    def dcm(self, t) -> np.ndarray:
        """Divergent component of motion of the reference, xi = c + c_d / omega (2,),
        omega = sqrt(g / z_c)."""
        c = self.com(t)
        return c.pos[:2] + c.vel[:2] / np.sqrt(self.g / self.z_c)

    def shift_footsteps(self, first, delta_xy, t):
        """Move footstep ``first`` and every later one by ``delta_xy`` (2,) [m] in world, at time
        ``t`` [s], timing unchanged. The swing of step ``first`` (if under way) bends smoothly
        towards the new target over what is left of its horizontal motion; the ZMP reference
        follows the new footsteps, and the CoM is re-planned from its reference state at t (so it
        stays continuous). Needs ``mode="preview"``."""
        if self.mode != "preview":
            raise ValueError("shift_footsteps needs mode='preview' (the paper's CoM chain has no state to re-plan from)")
        first = int(first)
        if not 0 <= first < len(self.footsteps):
            raise ValueError(f"footstep index {first} out of range 0..{len(self.footsteps) - 1}")
        delta = np.asarray(delta_xy, dtype=float).reshape(2)
        t = float(t)
        d3 = np.array([delta[0], delta[1], 0.0])
        for i in range(first, len(self.footsteps)):
            st = self.footsteps[i]
            self.footsteps[i] = Footstep(st.side, st.position + d3, st.yaw)
        side, j = self._swing_of_step[first]
        t0, t1 = self._swings[side][j][:2]
        self._build_timeline()
        t_h = t0 + self.swing_horizontal_fraction * (t1 - t0)  # end of the horizontal motion
        if (side, j) in self._swing_retimed and t >= self._swing_retimed[(side, j)][0]:
            # a re-timed swing: quintics again from its state now to the moved footstep, same touch-down
            self.retime_step(first, t1, t)
            return
        if t >= t0:  # under way: bend the path (a swing not yet started just gets the new end)
            if t >= t_h:
                raise ValueError(f"step {first}'s foot no longer moves horizontally at t = {t:.3f} s")
            self._swing_shifts.setdefault((side, j), []).append((t, t_h, delta))
        self._simulate_preview(min(int(np.ceil(t / self.dt)), self._M))

    def retime_step(self, k, t_touch, t):
        """Move the touch-down of step ``k`` to ``t_touch`` [s], at time ``t`` [s] during its
        swing (or before it): the phases after it move by the same amount. A swing under way
        leaves its current state at t on quintics to the footstep (horizontal and yaw over the
        ``swing_horizontal_fraction`` of the time left, height at the touch-down), so it stays
        C2; the ZMP reference follows and the CoM is re-planned from t (as in
        :meth:`shift_footsteps`). Needs ``mode="preview"``."""
        if self.mode != "preview":
            raise ValueError("retime_step needs mode='preview'")
        k, t, t_touch = int(k), float(t), float(t_touch)
        if not 0 <= k < len(self.footsteps):
            raise ValueError(f"footstep index {k} out of range 0..{len(self.footsteps) - 1}")
        side, j = self._swing_of_step[k]
        t0, t1 = self._swings[side][j][:2]
        if not (t < t_touch <= t1 and t0 < t_touch):
            raise ValueError(f"cannot move step {k}'s touch-down to {t_touch:.3f} s at t = {t:.3f} s "
                             f"(its swing {t0:.3f}-{t1:.3f} s; only earlier, after t)")
        if t >= t0:
            start = self.foot_pose(side, t)
            st = self.footsteps[k]
            self._swing_retimed[(side, j)] = (t, t + self.swing_horizontal_fraction * (t_touch - t), t_touch, start,
                                              (st.position.copy(), st.yaw))
        self._t_single_k[k] = t_touch - t0
        self._build_timeline()  # a shorter walk: the preview horizon it was built with covers it
        self._simulate_preview(min(int(np.ceil(t / self.dt)), self._M))

    # -------------------------------------------------------------------- ZMP
    def _zmp_ref_xy(self, t):
        i = self._phase_index(t)
        t = np.asarray(t, dtype=float)
        span = np.maximum(self._b1[i] - self._b0[i], 1e-12)
        q = _minjerk(np.clip((t - self._b0[i]) / span, 0.0, 1.0))[0]
        return self._zfrom[i] + (self._zto[i] - self._zfrom[i]) * np.asarray(q)[..., None]

    def zmp_reference(self, t):
        """Reference ZMP (3,) on the ground at time t [s]."""
        t = float(t)  # one time: plain floats (the array path costs ~10 NumPy calls on scalars)
        i = self._phase_index(t)
        b0, b1, (x0, y0), (x1, y1) = self._zmp_rows[i]
        s = min(max((t - b0) / max(b1 - b0, 1e-12), 0.0), 1.0)
        q = s**3 * (10 - 15 * s + 6 * s**2)
        return np.array([x0 + (x1 - x0) * q, y0 + (y1 - y0) * q, self.z_ground])

    def zmp(self, t):
        """Cart-table ZMP (3,) of the generated CoM: p = c - z_c/g c_dd."""
        c, _, a = self.com(t)
        return np.array([c[0] - self.z_c / self.g * a[0], c[1] - self.z_c / self.g * a[1],
                         self.z_ground])

    # -------------------------------------------------------------------- CoM
    def _build_preview(self, c0, preview_time, q, r):
        dt, h = self.dt, self.z_c / self.g
        A = np.array([[1, dt, dt**2 / 2], [0, 1, dt], [0, 0, 1]])
        B = np.array([[dt**3 / 6], [dt**2 / 2], [dt]])
        C = np.array([[1, 0, -h]])
        P = solve_discrete_are(A, B, q * C.T @ C, np.array([[r]]))
        S = r + float((B.T @ P @ B)[0, 0])
        K = (B.T @ P @ A / S).ravel()
        Ac_T = (A - B @ K[None, :]).T
        N = max(1, int(round(preview_time / dt)))
        f, v = np.empty(N), C.T * q
        for j in range(N):
            f[j] = float((B.T @ v)[0, 0]) / S
            v = Ac_T @ v
        # tail sum_{j>N} f_j (reference assumed constant beyond the horizon)
        f[-1] += float((B.T @ np.linalg.solve(np.eye(3) - Ac_T, v))[0, 0]) / S
        M = int(np.ceil(self.duration / dt)) + N  # simulate past the end to settle
        X = np.zeros((M + 1, 3, 2))
        X[0, 0] = c0
        self._X, self._U, self._M = X, np.zeros((M, 2)), M
        self._A, self._B = A, B
        self.gains = {"K": K, "f": f}
        self._simulate_preview(0)

    def _simulate_preview(self, k0):
        """Run the preview tracker from sample ``k0`` (state ``_X[k0]`` kept) to the end, on the
        current ZMP reference."""
        dt, M, X, U = self.dt, self._M, self._X, self._U
        K, f = self.gains["K"], self.gains["f"]
        N = len(f)
        ref = self._zmp_ref_xy(np.arange(k0, M + N + 1) * dt)  # samples k0 .. M+N
        ff = np.stack([np.correlate(ref[1:, a], f, mode="valid")[:M - k0] for a in range(2)], 1)
        A, B = self._A, self._B
        Acl = A - B @ K[None, :]
        for k in range(k0, M):  # x_{k+1} = (A - B K) x_k + B ff_k, u_k = ff_k - K x_k
            X[k + 1] = Acl @ X[k] + B @ ff[k - k0][None, :]
        U[k0:] = ff - np.einsum("i,kia->ka", K, X[k0:M])

    def _build_paper(self):
        wp = self._waypoints
        ts = np.array([w[0] for w in wp])
        pts = np.array([w[1][:2] for w in wp])
        vel = np.zeros_like(pts)
        for k in range(1, len(wp) - 1):
            d = (pts[k + 1] - pts[k - 1]) / (ts[k + 1] - ts[k - 1])
            hd = np.array([np.cos(wp[k][2]), np.sin(wp[k][2])])
            vel[k] = (d @ hd) * hd
        self._seg_t = ts
        T = np.diff(ts)[:, None]
        # per-segment coefficients of s^0..s^5, shape (n_seg, 6, 2)
        self._seg_c = (np.einsum("m,sa->sma", _HERMITE[0], pts[:-1])
                       + np.einsum("m,sa->sma", _HERMITE[1], T * vel[:-1])
                       + np.einsum("m,sa->sma", _HERMITE[2], pts[1:])
                       + np.einsum("m,sa->sma", _HERMITE[3], T * vel[1:]))

    def _preview_xy(self, t, X, U):
        """((cx, cy), (vx, vy), (ax, ay)) at t of the piecewise-constant-jerk samples X, U, in floats
        (the per-step call: NumPy on 2-vectors costs ~1 µs an operation)."""
        tc = min(max(t, 0.0), self._M * self.dt)
        k = min(int(tc / self.dt), self._M - 1)
        tau = tc - k * self.dt
        (cx, cy), (vx, vy), (ax, ay) = X[k].tolist()
        ux, uy = U[k].tolist()
        h2, h3 = tau * tau / 2, tau**3 / 6
        return ((cx + vx * tau + ax * h2 + ux * h3, cy + vy * tau + ay * h2 + uy * h3),
                (vx + ax * tau + ux * h2, vy + ay * tau + uy * h2), (ax + ux * tau, ay + uy * tau))

    def com(self, t) -> CoMState:
        """CoM position, velocity, acceleration (3,) at time t [s] (z constant)."""
        t = float(t)
        if self.mode == "preview":
            (cx, cy), (vx, vy), (ax, ay) = self._preview_xy(t, self._X, self._U)
            z = self.z_ground + self.z_c
            return CoMState(np.array([cx, cy, z]), np.array([vx, vy, 0.0]), np.array([ax, ay, 0.0]))
        else:
            ts = self._seg_t
            tc = min(max(t, ts[0]), ts[-1])
            i = int(min(max(np.searchsorted(ts, tc, side="right") - 1, 0), len(ts) - 2))
            T = ts[i + 1] - ts[i]
            s = (tc - ts[i]) / T
            cf = self._seg_c[i]
            pw = s ** np.arange(6)
            m = np.arange(6)
            dpw = np.concatenate([[0.0], m[1:] * s ** (m[1:] - 1)])
            ddpw = np.concatenate([[0.0, 0.0], m[2:] * (m[2:] - 1) * s ** (m[2:] - 2)])
            xy = (pw @ cf, dpw @ cf / T, ddpw @ cf / T**2)
        z = self.z_ground + self.z_c
        return CoMState(np.array([xy[0][0], xy[0][1], z]), np.array([xy[1][0], xy[1][1], 0.0]),
                        np.array([xy[2][0], xy[2][1], 0.0]))


GaitTimeline = WalkingPattern


# ----------------------------------------------------------------------------- step adaptation
def dcm_step_offset(xi_error, tau, omega, zmp_margin=(0.0, 0.0)) -> np.ndarray:
    """How far to move the next footstep so the DCM lands at its nominal offset from it.

    Linear inverted pendulum, xi = c + c_d / omega, xi_d = omega (xi - p): with the ZMP p on its
    nominal path, a DCM error e = xi - xi_nom grows as e(t + tau) = e(t) exp(omega tau). The ankle
    may move the ZMP by up to ``zmp_margin`` = (d_x, d_y) [m] per axis from its nominal place, which
    holds an error |e| <= d and slows a larger one to d + (|e| - d) exp(omega tau); the step then
    takes the rest, per axis

        delta = sign(e) max(|e| - d, 0) exp(omega tau).

    xi_error (2,) [m] in the frame the margins are given in (the support foot's), tau [s] the time
    left to touch-down, omega [1/s]. With d = 0 this is the plain capture-point shift."""
    e = np.asarray(xi_error, dtype=float).reshape(2)
    d = np.asarray(zmp_margin, dtype=float).reshape(2)
    if tau < 0.0 or omega <= 0.0 or np.any(d < 0.0):
        raise ValueError(f"need tau >= 0, omega > 0, zmp_margin >= 0 (got {tau}, {omega}, {d.tolist()})")
    return np.sign(e) * np.maximum(np.abs(e) - d, 0.0) * np.exp(omega * tau)


@dataclass
class StepLimits:
    """Where a swing foot may land, in the support foot's frame (x along its heading, y to its
    left) [m]: ``-max_backward <= x <= max_forward``, and the lateral distance on the swing foot's
    own side ``min_width <= +-y <= max_width`` (+ for a left swing foot): ``min_width > 0`` keeps
    the legs from crossing."""
    max_forward: float
    max_backward: float
    min_width: float
    max_width: float

    def __post_init__(self):
        if not (self.max_forward >= 0 and self.max_backward >= 0 and 0 < self.min_width <= self.max_width):
            raise ValueError(f"inconsistent step limits {self}")

    @classmethod
    def for_pattern(cls, pattern) -> "StepLimits":
        """Limits scaled to a pattern: forward 0.5 z_c, backward 0.3 z_c, width from 0.85 to
        1 + 0.35 z_c / w of the initial foot separation w."""
        (pl, yl), (pr, _) = pattern.initial_feet["left"], pattern.initial_feet["right"]
        w = abs(float((pl - pr)[:2] @ np.array([-np.sin(yl), np.cos(yl)])))
        return cls(0.5 * pattern.z_c, 0.3 * pattern.z_c, 0.85 * w, w + 0.35 * pattern.z_c)


def clamp_footstep(target_xy, support_xy, support_yaw, side, limits: StepLimits) -> np.ndarray:
    """``target_xy`` (2,) [m, world] clipped to ``limits`` around the support foot at ``support_xy``
    with yaw ``support_yaw`` [rad], for a swing foot on ``side`` ("left"/"right")."""
    if side not in SIDES:
        raise ValueError(f"side must be 'left' or 'right', got {side!r}")
    c, s = np.cos(support_yaw), np.sin(support_yaw)
    R = np.array([[c, -s], [s, c]])
    r = R.T @ (np.asarray(target_xy, dtype=float).reshape(2) - np.asarray(support_xy, dtype=float).reshape(2))
    sgn = 1.0 if side == "left" else -1.0
    r[0] = min(max(r[0], -limits.max_backward), limits.max_forward)
    r[1] = sgn * min(max(sgn * r[1], limits.min_width), limits.max_width)
    return np.asarray(support_xy, dtype=float).reshape(2) + R @ r


class StepAdapter:
    """DCM step adjustment on a :class:`WalkingPattern` (``mode="preview"``), from the measured
    CoM state (capture-point stepping as in Englsberger et al. 2015, Khadiv et al. 2016, the
    step adapter of Romualdi et al. 2022; position only, the timing is kept).

    Call :meth:`update` at each control step with the measured CoM position and velocity.
    During the single support of step k, while its swing foot still moves horizontally
    (``min_time`` [s] or more before that motion ends), the DCM error against the plan as it
    stood when the step began, rotated into the support foot's frame, gives the offset of
    :func:`dcm_step_offset` (tau = time to the scheduled touch-down). The target (the planned
    footstep + offset) is clipped by ``limits`` (:class:`StepLimits`; default
    :meth:`StepLimits.for_pattern`); when it differs from the current one by more than
    ``threshold`` [m], footstep k and all later ones move by the difference
    (:meth:`WalkingPattern.shift_footsteps`: swing path, ZMP and CoM re-planned). ``events``
    lists the shifts."""

    def __init__(self, pattern, *, zmp_margin=(0.03, 0.02), limits: StepLimits | None = None,
                 threshold: float = 0.01, min_time: float = 0.15, adapt_timing: bool = False,
                 min_step_time: float = 0.25):
        if pattern.mode != "preview":
            raise ValueError("StepAdapter needs a pattern with mode='preview'")
        self.pattern = pattern
        self.omega = float(np.sqrt(pattern.g / pattern.z_c))
        self.zmp_margin = np.asarray(zmp_margin, dtype=float).reshape(2)
        if np.any(self.zmp_margin < 0):
            raise ValueError(f"zmp_margin must be >= 0, got {self.zmp_margin.tolist()}")
        self.limits = limits if limits is not None else StepLimits.for_pattern(pattern)
        self.threshold, self.min_time = float(threshold), float(min_time)
        self.adapt_timing, self.min_step_time = bool(adapt_timing), float(min_step_time)
        self._retimed_step = None
        self.events: list[dict] = []
        self._step = None  # (index, reference X, U, planned footstep xy, support xy, support yaw, cos, sin)
        self._shifted_in_step = None  # the step index the last shift moved
        self._margin = tuple(self.zmp_margin.tolist())
        self._build_windows()

    def _build_windows(self):
        """Adaptation windows (lift-off, latest time, step, touch-down), again after a retiming."""
        pattern = self.pattern
        self._windows = []
        for k, (side, j) in enumerate(pattern._swing_of_step):
            t0, t1 = pattern._swings[side][j][:2]
            self._windows.append((t0, t0 + pattern.swing_horizontal_fraction * (t1 - t0) - self.min_time, k, t1))
        self._win_t0 = [w[0] for w in self._windows]

    def _begin_step(self, k, t):
        pat = self.pattern
        side, j = pat._swing_of_step[k]
        support = pat._phases[pat._phase_index(t)]
        sup_xy = support[6][:2].copy()
        sup_yaw = pat.foot_pose(_other(side), t).yaw
        self._step = (k, pat._X.copy(), pat._U.copy(), pat.footsteps[k].position[:2].copy(), sup_xy, sup_yaw,
                      float(np.cos(sup_yaw)), float(np.sin(sup_yaw)))

    def _window(self, t):
        """(step index, touch-down time) if t is in a step's adaptation window, else None."""
        i = bisect.bisect_right(self._win_t0, t) - 1
        if i < 0 or t > self._windows[i][1]:
            return None
        return self._windows[i][2], self._windows[i][3]

    def _offset(self, t, com, com_vel):
        """(step index, offset (2,) world, or None when it is zero) in a window; None outside."""
        w = self._window(t)
        if w is None:
            return None
        k, t_touch = w
        if self._step is None or self._step[0] != k:
            self._begin_step(k, t)
        _, X, U, _, _, _, c, s = self._step
        dt, om = self.pattern.dt, self.omega
        tc = min(max(t, 0.0), self.pattern._M * dt)
        i = min(int(tc / dt), self.pattern._M - 1)
        tau = tc - i * dt
        (cx, cy), (vx, vy), (ax, ay) = X[i].tolist()
        ux, uy = U[i].tolist()
        # DCM error against the step's reference, floats (this runs at every control step)
        ex = com[0] + com_vel[0] / om - (cx + vx * tau + ax * tau**2 / 2 + ux * tau**3 / 6
                                         + (vx + ax * tau + ux * tau**2 / 2) / om)
        ey = com[1] + com_vel[1] / om - (cy + vy * tau + ay * tau**2 / 2 + uy * tau**3 / 6
                                         + (vy + ay * tau + uy * tau**2 / 2) / om)
        e_sx, e_sy = c * ex + s * ey, -s * ex + c * ey  # in the support foot's frame
        dx, dy = self._margin
        if abs(e_sx) <= dx and abs(e_sy) <= dy:
            return k, None
        off = dcm_step_offset((e_sx, e_sy), t_touch - t, om, self.zmp_margin)
        return k, np.array([c * off[0] - s * off[1], s * off[0] + c * off[1]])

    def target(self, t, com, com_vel):
        """(step index, adapted target xy (2,), offset before limits (2,)) at time t, or None
        outside an adaptation window. Does not change the pattern."""
        r = self._offset(float(t), com, com_vel)
        if r is None:
            return None
        k, offset = r
        _, _, _, planned, sup_xy, sup_yaw = self._step[:6]
        side = self.pattern._swing_of_step[k][0]
        if offset is None:
            offset = np.zeros(2)
        return k, clamp_footstep(planned + offset, sup_xy, sup_yaw, side, self.limits), offset

    def update(self, t, com, com_vel):
        """Adapt the pattern to the measured CoM ``com`` (3,) [m] and ``com_vel`` (3,) [m/s] at
        time t [s]; returns the event dict if a footstep moved, else None."""
        t = float(t)
        r = self._offset(t, com, com_vel)
        if r is None:
            return None
        if r[1] is None and self._shifted_in_step != r[0]:
            return None  # the usual case: no error beyond the margins, nothing moved in this step
        k, xy, offset = self.target(t, com, com_vel)
        t_new = None
        if self.adapt_timing and float(np.hypot(*(self._step[3] + offset - xy))) > self.threshold:
            # the limits cut the step short: land earlier, where the DCM error is smaller
            t_touch = self._window(t)[1]
            tau = t_touch - t
            room = self._room(offset)
            tau_new = max(self.min_step_time, tau + np.log(room) / self.omega if room > 0 else -np.inf)
            if tau_new < tau - 0.01:
                t_new = t + tau_new
                offset = offset * np.exp(self.omega * (tau_new - tau))
                _, _, _, planned, sup_xy, sup_yaw = self._step[:6]
                xy = clamp_footstep(planned + offset, sup_xy, sup_yaw, self.pattern._swing_of_step[k][0], self.limits)
        current = self.pattern.footsteps[k].position[:2]
        delta = xy - current
        if float(np.hypot(*delta)) <= self.threshold and t_new is None:
            return None
        self.pattern.shift_footsteps(k, delta, t)
        self._shifted_in_step = k
        ev = {"t": float(t), "step": k, "delta": delta.tolist(), "target": xy.tolist(), "offset": offset.tolist()}
        if t_new is not None:
            self.pattern.retime_step(k, t_new, t)
            self._retimed_step = k
            self._build_windows()
            ev["touchdown"] = float(t_new)
        self.events.append(ev)
        return ev

    def _room(self, offset) -> float:
        """The largest s in [0, 1] with planned + s offset inside the limits (support frame)."""
        _, _, _, planned, sup_xy, _, c, s = self._step
        k = self._step[0]
        side = self.pattern._swing_of_step[k][0]
        px, py = planned - sup_xy
        pr = (c * px + s * py, -s * px + c * py)
        orr = (c * offset[0] + s * offset[1], -s * offset[0] + c * offset[1])
        L = self.limits
        lo_hi = ((-L.max_backward, L.max_forward),
                 (L.min_width, L.max_width) if side == "left" else (-L.max_width, -L.min_width))
        room = 1.0
        for p, o, (lo, hi) in zip(pr, orr, lo_hi):
            if abs(o) > 1e-12:
                room = min(room, max(((hi if o > 0 else lo) - p) / o, 0.0))
        return room
