"""Contact-consistent whole-body control (Park & Khatib, ICRA 2006).

Layers: :mod:`wbc.robot` (the free-floating model, S^k), :mod:`wbc.dynamics` (eq. (4)–(18)),
:mod:`wbc.formulation` (everything affine in Γ^k), :mod:`wbc.closed_form` (eq. (21)–(40)) and
:mod:`wbc.qp` (the same problem as one quadratic program, with the inequality rows of
:mod:`wbc.limits`). docs/controllers.md.
"""

from .closed_form import ClosedFormController  # noqa: F401
from .collision import Capsule, CollisionAvoidance, Obstacle, Sphere  # noqa: F401
from .dynamics import ContactDynamics, OperationalSpace, constrained_dynamics, contact_dynamics, operational_space  # noqa: F401
from .exceptions import *  # noqa: F401,F403
from .formulation import TorqueProblem, build_problem  # noqa: F401
from .limits import JointLimits, Limit, VelocityLimits  # noqa: F401
from .qp import QPController  # noqa: F401
from .result import ControlResult, ControlStatus  # noqa: F401
from .robot import FootGeometry, Robot, load_robot, load_urdf  # noqa: F401
