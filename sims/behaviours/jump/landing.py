"""The jump's landing and recovery (§V-C): the touch-down's contact ramp-in and its compliant
CoM reference (small gains, then back to the standing ones), the return to the standing
height. The design: docs/behaviours.md, "Jumping: the design". Units: m, s.
"""

from __future__ import annotations

import numpy as np

from ..common import GRAVITY, set_pd_gains, smoothstep
from .params import JUMP_GAINS
from .plan import eval_quintic, quintic


class JumpLanding:
    """The :class:`~sims.behaviours.jump.Jump`'s touch-downs, landing and recovery."""

    def _set_landing_gains(self, s: float) -> None:
        """Gains of the CoM and trunk-orientation tasks from the landing's (s = 0: CoM kp =
        ``land_kp``, the orientations scaled by the same ratio) to the standing ones (s = 1);
        kd = 2√kp (critical damping) throughout."""
        kp0 = JUMP_GAINS["com"]["kp"]
        r0 = min(1.0, self.land_kp / kp0)
        ratio = r0 + s * (1.0 - r0)
        for task, key in ((self.com, "com"), *((t, t.name) for t in self.orientation_tasks)):
            kp = JUMP_GAINS[key]["kp"] * ratio
            set_pd_gains(task, kp)

    def _touch_down(self, t, side, late=False) -> None:
        robot, ctrl = self.robot, self.controller
        # the schedule adds the contact now, at the floor activation, and removes the foot's task
        self._transition[side] = self.schedule.ramp_in(self.contacts[side], t, self.ramp_in_s, then_remove=(self.feet[side],))
        self.schedule.update(ctrl, t)
        self.foot_state[side] = "ramp_in"
        self._touchdown_t[side] = t
        M = robot.frame_placement(robot.feet[side])
        self.touchdowns.append({"t": t, "side": side, "late": late, "position": M.translation.tolist(),
                                "offset_m": float(np.linalg.norm(M.translation[:2] - self._feet0[side].translation[:2])),
                                "com_vz": float((robot.Jcom @ robot.v)[2])})
        if self.first_touchdown is None:
            self.first_touchdown = t
            self.phase = "landing"
            self._set_landing_gains(0.0)
            # the landing reference: from the touch-down state (still in free fall: the
            # contact forces are only being ramped in) to rest at the landing squat
            vz = float((robot.Jcom @ robot.v)[2])
            z = float(robot.com[2])
            z_end = self.z_stand - self.land_depth
            T = min(max(2.2 * (z - z_end) / max(abs(vz), 0.1), 0.12), 0.6)
            self._land_plan = (t, T, quintic(T, z, vz, -GRAVITY, z_end, 0.0, 0.0))
            self._com_land_ref(t)
            ctrl.add_task(self.com)
            for task in self.orientation_tasks:
                task.weight = JUMP_GAINS[task.name]["weight"]
                if task not in ctrl.tasks:
                    ctrl.add_task(task)
            if self._momentum_removed:
                ctrl.add_task(self.momentum)
            self.posture.weight = JUMP_GAINS["posture"]["weight"]
            ctrl.energy_weight = self.energy_weight

    def _com_land_ref(self, t) -> None:
        """CoM reference after the touch-down: the landing quintic, a pause at the landing
        squat, then the recovery quintic back to the standing height (continuous in
        position, velocity and acceleration, so the gain changes alone shape the compliance)."""
        t0, T, c = self._land_plan
        t_rec = t0 + T + self.land_hold_s
        if t < t_rec:
            z, vz, az = eval_quintic(c, T, t - t0)
        else:
            if self._recover is None:
                self.phase = "recover"
                self._recover = (t_rec, quintic(self.recover_s, self.z_stand - self.land_depth, 0.0, 0.0, self.z_stand, 0.0, 0.0))
            z, vz, az = eval_quintic(self._recover[1], self.recover_s, t - t_rec)
        ref = self._com0.copy()
        ref[2] = z
        self._com_ref = ref
        self.com.set_target(ref, np.array([0.0, 0.0, vz]), np.array([0.0, 0.0, az]))

    def _after_landing(self, t) -> None:
        since = t - self.first_touchdown
        self._set_landing_gains(smoothstep((since - self.soft_s) / self.gain_ramp_s))
        self._com_land_ref(t)
