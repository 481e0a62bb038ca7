"""Contacts of Fig. 2 (point, line, plane) and a normal-only contact. Convention: f_c is the
force of the robot on the environment (the paper's), so a foot pressing the ground has F_z < 0."""

from .base import Contact, LineContact, PlaneContact, PointContact, split_forces, stack_inequalities  # noqa: F401
from .feet import foot_contact  # noqa: F401
from .normal import NormalContact  # noqa: F401
