"""Climbing a ladder with hands and feet (§V-D).

The design procedure of walking (§V-B) applied to four limbs: the climbing cycle is produced by
designing the foot and hand positions at the ladder's rungs, and the CoM's trajectory keeps the
balance at all times. One limb moves at a time while the three others hold; a foot on a rung
is a line contact, a hand a bilateral contact welded to the rung in the plant.

Modules: :mod:`.params` (the design, read from the robot's description, and the gains), :mod:`.design` (what a robot can climb,
refusals), :mod:`.plan` (key postures by IK, phases, swing paths), :mod:`.forces` (static
contact-force targets), :mod:`.behaviour` (the :class:`Ladder` behaviour), :mod:`.record` and
:mod:`.metrics` (logging and metrics), :mod:`.collision` (the ladder as collision obstacles).
The design, its conventions and its results: docs/ladder.md.
"""

from .behaviour import Ladder  # noqa: F401
from .design import LadderOutOfReach  # noqa: F401
from .params import GRASPS, LADDER_GAINS, LADDER_KEYS, ladder_table  # noqa: F401
from .plan import ClimbPlan, Key, Phase, Stance, SwingPath  # noqa: F401
