"""Walking while cleaning a window (§V-E, Fig. 9): hybrid motion/force control of a hand.

The walking part is the walk's :class:`~sims.behaviours.stepping.Stepping` unchanged; this
behaviour adds the window, the cleaning hand (a sponge, a 1-D sliding normal contact with the
glass's friction in its force model), the hybrid in-plane position / normal force tasks and a
clock (settle, reach, compliant approach, press, wipe, walk).

Modules: :mod:`.design` (the glass's placement, the design-time arm IK), :mod:`.behaviour` (the
:class:`Window` behaviour, its gains and clock), :mod:`.metrics` (force, path, touch and torque
metrics). The design, the scene's geometry, the timeline and the metrics are in
docs/behaviours.md, "Window cleaning: the design".
"""

from contacts import NormalContact  # noqa: F401
from tasks import PlanarPositionTask  # noqa: F401

from .behaviour import PHASES, SLIP_EPS, WINDOW_GAINS, Window  # noqa: F401
from .design import WINDOW_KEYS, WindowPlacement, arm_ik, place_window, square_to  # noqa: F401
from .metrics import LOADED, window_metrics  # noqa: F401
