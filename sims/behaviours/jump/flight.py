"""The jump's flight (§V-C): the take-off, the soles' references in the air (the lift-off blend,
the body-relative landing shape, the approach) and the touch-downs the plant reports. The design:
docs/behaviours.md, "Jumping: the design". Units: m, s.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from ..base import AIRBORNE_N
from ..common import GRAVITY, SIDES, set_pd_gains, smoothstep
from .params import FLIGHT_POSTURE_SCALE, JUMP_GAINS


def time_to_touchdown(z: float, vz: float, z_td: float) -> tuple[float, float]:
    """The ballistic time τ [s] for the CoM at height ``z`` with vertical speed ``vz`` to fall
    to ``z_td``, and its speed |ż| there: τ = (ż + √(ż² + 2g (z − z_td))) / g, 0 once at or
    below ``z_td``."""
    dz = z - z_td
    tau = (vz + math.sqrt(max(vz ** 2 + 2 * GRAVITY * dz, 0.0))) / GRAVITY if dz > 0 else 0.0
    return tau, abs(vz - GRAVITY * tau)


def approach_height(h_stand: float, e: float, tau: float, v_td: float, landing_speed: float):
    """(h, ḣ, ḧ, T_a): the CoM-to-sole height over the approach, h = h_stand + e (1 − s²) with
    s = 1 − τ / T_a clamped to [0, 1] (ṡ = 1 / T_a: ḣ = −2 e s / T_a, ḧ = −2 e / T_a²), so that
    the sole, held e above its standing height until the last T_a, meets the ground at
    ``landing_speed``: T_a = 2e / (v_td − landing_speed), the speed difference at least
    0.1 m/s and T_a within [0.02, 0.1] s."""
    T_a = min(max(2 * e / max(v_td - landing_speed, 0.1), 0.02), 0.1)
    sa = min(max(1.0 - tau / T_a, 0.0), 1.0) if e > 0 else 1.0
    h = h_stand + e * (1.0 - sa * sa)
    hd = -2.0 * e * sa / T_a if e > 0 and sa > 0 else 0.0
    hdd = -2.0 * e / T_a**2 if e > 0 and sa > 0 else 0.0
    return h, hd, hdd, T_a


def liftoff_blend(since: float, liftoff_s: float) -> tuple[float, float, float]:
    """(w, ẇ, ẅ) of the lift-off blend ``since`` seconds after take-off: the sole's reference
    is z_ground + w (z_body − z_ground), w = 3x² − 2x³ with x = since / ``liftoff_s`` clamped
    to [0, 1] (ẇ = (6x − 6x²) / liftoff_s, ẅ = (6 − 12x) / liftoff_s², both 0 from x = 1).
    ``liftoff_s = 0``: no blend, w = 1 from the take-off (a step of the sole's speed target
    from rest to the CoM's)."""
    if liftoff_s <= 0.0:
        return 1.0, 0.0, 0.0
    x = min(since / liftoff_s, 1.0)
    w, wd, wdd = 3 * x**2 - 2 * x**3, (6 * x - 6 * x**2) / liftoff_s, (6 - 12 * x) / liftoff_s**2
    if x >= 1.0:
        wd = wdd = 0.0
    return w, wd, wdd


class JumpFlight:
    """The :class:`~sims.behaviours.jump.Jump`'s take-off and flight: the tasks that change at
    the take-off, the soles' references in the air and the touch-down detection."""

    def _take_off(self, t) -> None:
        """Both soles are off (the schedule removed their contacts and added the feet's pose
        tasks): the CoM task goes, the trunk's weights and η change for the flight."""
        robot, ctrl = self.robot, self.controller
        for s in SIDES:
            self._airborne_seen[s] = False
        ctrl.remove_task(self.com)
        # the trunk's world orientation is controllable in flight only through counter-motions
        # of the limbs (the angular momentum is conserved): with a large take-off momentum,
        # holding it spins the arms and head as reaction wheels up to their torque limits;
        # with none, dropping it lets the legs' folding pitch the trunk. Scaled, or removed (0).
        for task in self.orientation_tasks:
            if self.flight_orientation_scale > 0:
                task.weight = JUMP_GAINS[task.name]["weight"] * self.flight_orientation_scale
            else:
                ctrl.remove_task(task)
        if self.momentum in ctrl.tasks:
            ctrl.remove_task(self.momentum)
            self._momentum_removed = True
        # the legs fold and unfold fast in flight: the posture's damping would fight the feet
        self.posture.weight = JUMP_GAINS["posture"]["weight"] * FLIGHT_POSTURE_SCALE
        ctrl.energy_weight = self.energy_weight * self.flight_energy_scale
        self.phase = "flight"
        self.takeoff_time = t
        vcom = robot.Jcom @ robot.v
        self.takeoff_state = {"t": t, "com": robot.com.copy(), "vcom": vcom.copy()}

    def _ballistic(self, t) -> tuple[np.ndarray, np.ndarray]:
        s = self.takeoff_state
        dt = t - s["t"]
        g = np.array([0.0, 0.0, -GRAVITY])
        return s["com"] + s["vcom"] * dt + 0.5 * g * dt * dt, s["vcom"] + g * dt

    def _flight(self, t) -> None:
        """Feet to the expected landing pose (:meth:`_sole_height`), their gains lowered over the
        approach (§IV), and the touch-downs the plant reports."""
        robot = self.robot
        com = robot.com
        vcom = robot.Jcom @ robot.v
        self._com_ref = self._ballistic(t)[0]
        since = t - self.takeoff_time
        late = since > 2.0 * self.flight_pred + 0.1
        for side in SIDES:
            if self.foot_state[side] != "air":
                continue
            task = self.feet[side]
            M0 = self._feet0[side]
            z, vz, az, tau, T_a = self._sole_height(side, com, vcom, since, late)
            pos = M0.translation.copy()
            pos[2] = z
            # compliant approach (§IV): the feet's gains drop over the approach
            ratio = 1.0 - (1.0 - self.landing_gain_ratio) * smoothstep(1.0 - tau / (2.0 * T_a))
            set_pd_gains(task, JUMP_GAINS["feet"]["kp"] * ratio)
            task.set_target(pin.SE3(M0.rotation, pos), np.array([0.0, 0.0, vz, 0.0, 0.0, 0.0]),
                            np.array([0.0, 0.0, az, 0.0, 0.0, 0.0]))
            self._foot_ref_z[side] = pos[2]
            n = self._meas_n[side]
            if n < AIRBORNE_N:
                self._airborne_seen[side] = True
            if n > self.touchdown_n and (self._airborne_seen[side] or late):
                self._touch_down(t, side, late=not self._airborne_seen[side])
            elif since > 2.0 * self.flight_pred + 0.5:
                # the clock ran out long ago: the sole must be on the ground; let it press
                self._touch_down(t, side, late=True)

    def _sole_height(self, side, com, vcom, since, late):
        """(z, ż, z̈) of a sole in flight, with the ballistic time to touch-down τ and the
        approach time T_a: flat above its take-off footprint, at h(t) below the measured
        (ballistic) CoM, with h = h_stand + land_extension until the last T_a before the
        predicted touch-down, then retracting to h_stand by h = h_stand + e (1 − s²) so that the
        sole meets the ground at ``landing_speed`` instead of the CoM's speed
        (T_a = 2e / (|ż_td| − landing_speed)); past the predicted touch-down it descends slowly."""
        z_ground = self._feet0[side].translation[2]
        h_stand = self.h_stand[side]
        tau, v_td = time_to_touchdown(com[2], vcom[2], z_ground + h_stand)
        h, hd, hdd, T_a = approach_height(h_stand, self.land_extension, tau, v_td, self.landing_speed)
        if not (tau > 0 and not late):  # past the predicted touch-down: descend until the plant reports it
            self._descend[side] -= self.landing_speed * self.controller_dt
            return max(self._descend[side], z_ground - 0.03), -self.landing_speed, 0.0, tau, T_a
        zr, vr, ar = com[2] - h, vcom[2] - hd, -GRAVITY - hdd
        # lift-off: blend from the sole at rest on the ground into the body-relative reference
        # over liftoff_s, instead of asking the resting sole for the CoM's speed at once (a
        # torque burst that the trunk and arms would have to react)
        w, wd, wdd = liftoff_blend(since, self.liftoff_s)
        dzr = zr - z_ground
        z = z_ground + w * dzr
        self._descend[side] = z
        return z, wd * dzr + w * vr, wdd * dzr + 2 * wd * vr + w * ar, tau, T_a
