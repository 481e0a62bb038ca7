"""Walking (§V-B): CoM, swing foot and the orientation of hip (pelvis), chest (torso) and head
as operational-space tasks; the arms free; double ↔ single support with the contact
transitions of §IV.

References come from :class:`sims.gait.WalkingPattern` (ZMP preview control, Kajita 2003, by
default; ``--gait paper`` for the paper's own CoM design). The CoM task tracks the reference
position, velocity and acceleration with PD feedback on the measured CoM. The tasks, the QP
and each foot's contact sequence are :class:`~sims.behaviours.stepping.Stepping`'s.
"""

from __future__ import annotations

from .base import Behaviour
from .stepping import GaitView, Stepping, add_gait_arguments, gait_kwargs


class Walk(GaitView, Behaviour):
    """Walk a sequence of footsteps (§V-B) with ZMP-preview CoM references and §IV transitions."""

    name = "walk"
    help = "walk N steps forward / turning (§V-B)"
    default_duration = None
    replay_timing = True  # the plant is used in update alone (touch-down: the measured normal force)

    @classmethod
    def add_arguments(cls, parser) -> None:
        add_gait_arguments(parser)
        parser.add_argument("--no-step-adaptation", dest="step_adaptation", action="store_false",
                            help="keep the planned footsteps whatever the measured DCM (sims.gait.StepAdapter)")
        parser.add_argument("--step-timing", action="store_true",
                            help="the step adapter may also land a step earlier when the step limits cut it short")

    @classmethod
    def from_args(cls, robot, args):
        return cls(robot, step_adaptation=args.step_adaptation, step_timing=args.step_timing, **gait_kwargs(args))

    def __init__(self, robot, *, step_adaptation: bool = True, step_timing: bool = False, **gait):
        """``step_adaptation``: footsteps moved from the measured DCM (:class:`sims.gait.StepAdapter`);
        ``step_timing``: it may also land a step earlier; ``gait``: the keywords of
        :class:`~sims.behaviours.stepping.Stepping`."""
        super().__init__(robot)
        self.gait = Stepping(robot, name=self.name, step_adaptation=step_adaptation, step_timing=step_timing, **gait)
        self.controller = self.gait.controller
        self.duration = self.gait.duration

    def update(self, t, q, v, plant) -> None:
        self.robot.update(q, v)
        self.gait.controller_dt = self.controller_dt
        self.gait.update(t, plant)

    def com_reference(self):
        return self.gait.com_ref.copy()

    def extra_log(self, t) -> dict:
        return self.gait.extra_log(t)

    def metrics(self, log, **kw) -> dict:
        m = super().metrics(log, **kw)
        m.update(self.gait.metrics(log))
        return m

    def plots(self, log, out) -> None:
        super().plots(log, out)
        from ..plots import plot_walk

        plot_walk(self, log, out)
