"""Jumping (§V-C, Fig. 6–7): squat, leap, flight and a compliant landing, in place.

The tasks are walking's plus a damping of the centroidal angular momentum in contact; the CoM
height follows a designed trajectory (stand, squat, push, flight, landing, recover), driven by
the clock until take-off and by the plant (measured touch-down) afterwards. Units: m, s, N;
gains kp [1/s²], kd [1/s].

Modules: :mod:`.plan` (the phases, the jump's shape keys, the quintics of the CoM height),
:mod:`.params` (the gains), :mod:`.behaviour` (the :class:`Jump` behaviour: its tasks and QP,
the per-step machine), :mod:`.flight` (take-off, the soles in the air, the lift-off blend),
:mod:`.landing` (touch-down, the compliant landing, the recovery), :mod:`.metrics` (flight,
landing, tilt and torque metrics measured in the plant). Each phase's design is in docs/behaviours.md,
"Jumping: the design".
"""

from .behaviour import Jump  # noqa: F401
from .flight import approach_height, liftoff_blend, time_to_touchdown  # noqa: F401
from .metrics import jump_metrics  # noqa: F401
from .params import FLIGHT_POSTURE_SCALE, JUMP_GAINS  # noqa: F401
from .plan import JUMP_KEYS, PHASES, eval_quintic, quintic  # noqa: F401
