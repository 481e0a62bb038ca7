"""Composable tasks: each gives (J, J̇q̇, f*) for a coordinate, or rows on contact forces."""

from .axis import AxisTask  # noqa: F401
from .base import ForceTask, MotionTask, Task  # noqa: F401
from .com import ComTask  # noqa: F401
from .force import ContactForceTask, FootMomentTask, FootShearTask  # noqa: F401
from .frame import FrameOrientationTask, FramePoseTask, FramePositionTask  # noqa: F401
from .keep_behind import KeepBehindTask  # noqa: F401
from .momentum import AngularMomentumTask  # noqa: F401
from .planar import PlanarPositionTask  # noqa: F401
from .posture import PostureTask  # noqa: F401
