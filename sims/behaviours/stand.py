"""Standing on two feet (§V-A): the CoM is the only balance task, posture and torso at low
gain, internal foot forces controlled, the arms free.

Both soles are plane contacts. The main task is the CoM position; the pelvis and torso
orientations and a leg/torso posture at low gain keep the shape; the §V-A internal-force
task sets the foot moments to zero except about the foot-to-foot axis. The arms carry no
operational task: the acceleration-energy objective holds them against gravity and a push
moves them while the CoM returns — the compliance the paper describes. A posture at low gain
(the walking's) brings them back afterwards; without it (``--no-arm-posture``) nothing does
and repeated pushes leave them on their URDF limits (``joint_limits`` in metrics.json).
"""

from __future__ import annotations

import numpy as np

import wbc
from contacts import foot_contact
from tasks import ComTask, FootMomentTask, FrameOrientationTask, PostureTask

from .base import Behaviour
from .common import ENERGY_WEIGHT, arm_joints, leg_torso_joints, pelvis_frame, torso_frame

#: Gains and weights of the standing controller (QP soft tasks).
STAND_GAINS = {
    "com": {"kp": 100.0, "weight": 100.0},
    "pelvis": {"kp": 30.0, "weight": 1.0},
    "torso": {"kp": 30.0, "weight": 1.0},
    "posture": {"kp": 10.0, "weight": 0.05},
    "arms": {"kp": 10.0, "weight": 0.1},
    "foot_moments": {"weight": 1e-4},
}


class Stand(Behaviour):
    """Stand on two feet from half-sitting; CoM balance absorbs pushes (§V-A)."""

    name = "stand"
    help = "stand on two feet, CoM balance, absorbs pushes (§V-A)"

    @classmethod
    def add_arguments(cls, parser) -> None:
        parser.add_argument("--mu", type=float, default=0.7, help="friction coefficient assumed by the controller")
        parser.add_argument("--no-internal-forces", action="store_true", help="drop the §V-A foot-moment task")
        parser.add_argument("--no-arm-posture", action="store_true",
                            help="drop the arms' low-gain posture (the arms then carry no task at all)")

    @classmethod
    def from_args(cls, robot, args):
        return cls(robot, controller=args.controller, solver=args.solver, mu=args.mu,
                   internal_forces=not args.no_internal_forces, arm_posture=not args.no_arm_posture)

    def __init__(self, robot, *, controller: str = "qp", solver: str = "proxsuite", mu: float = 0.7,
                 internal_forces: bool = True, arm_posture: bool = True):
        super().__init__(robot)
        self.mu = mu
        # f_min keeps both soles loaded (no lift-off) while the load shifts between them
        f_min = 0.05 * robot.mass * 9.81
        self.left = foot_contact(robot, "left", mu=mu, f_min=f_min)
        self.right = foot_contact(robot, "right", mu=mu, f_min=f_min)
        g = STAND_GAINS
        q_ref = robot.q_reference("half_sitting")
        robot.update(q_ref, np.zeros(robot.nv))
        self._com_ref = robot.com.copy()
        self.com = ComTask(self._com_ref, kp=g["com"]["kp"], weight=g["com"]["weight"])
        pelvis, torso = pelvis_frame(robot), torso_frame(robot)
        self.pelvis = FrameOrientationTask(pelvis, robot.frame_placement(pelvis).rotation,
                                           name="pelvis", kp=g["pelvis"]["kp"], weight=g["pelvis"]["weight"])
        self.torso = FrameOrientationTask(torso, robot.frame_placement(torso).rotation,
                                          name="torso", kp=g["torso"]["kp"], weight=g["torso"]["weight"])
        self.posture = PostureTask(robot, q_ref, joints=leg_torso_joints(robot), kp=g["posture"]["kp"],
                                   weight=g["posture"]["weight"])
        self.arms = PostureTask(robot, q_ref, joints=arm_joints(robot), name="arms", kp=g["arms"]["kp"],
                                weight=g["arms"]["weight"])
        task_list = [self.com, self.pelvis, self.torso, self.posture] + ([self.arms] if arm_posture else [])
        if internal_forces:
            task_list.append(FootMomentTask(self.left, self.right, weight=g["foot_moments"]["weight"]))
        contacts = [self.left, self.right]
        if controller == "qp":
            self.controller = wbc.QPController(robot, contacts, task_list, solver=solver, energy_weight=ENERGY_WEIGHT)
        elif controller == "closed_form":
            for t in task_list:
                t.hard = True
            # Talos's torso has no roll joint: pelvis and torso orientations as one hard task are
            # singular (rank 8 of 9 rows with the CoM), so the torso goes with the postures
            self.torso.priority = self.posture.priority = self.arms.priority = 1
            self.controller = wbc.ClosedFormController(robot, contacts, task_list)
        else:
            raise wbc.WbcError(f"unknown controller {controller!r}: 'qp' or 'closed_form'")

    def update(self, t, q, v, plant) -> None:
        pass

    def metrics(self, log, **kw) -> dict:
        """Base metrics plus push recovery: ``com_max_excursion_m``, ``com_return_error_m``
        (CoM error 3 s after the last push ends, or at the end of the run) and
        ``com_drift_m`` (CoM error at the end)."""
        m = super().metrics(log, **kw)
        t = log["t"]
        err = np.linalg.norm(log["com"] - log["com_ref"], axis=1)
        pushes = getattr(self, "pushes", None) or []
        t_ret = max((p.start + p.duration for p in pushes), default=0.0) + 3.0
        i = min(np.searchsorted(t, t_ret), len(t) - 1)
        m["com_max_excursion_m"] = float(err.max())
        m["com_return_error_m"] = float(err[i])
        m["com_return_time_s"] = float(t[i])
        m["com_drift_m"] = float(err[-1])
        return m
