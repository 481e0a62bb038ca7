"""Ready-made contacts for a robot's soles, sized from its foot geometry."""

from __future__ import annotations

from wbc.exceptions import WbcError

from .base import PlaneContact

#: Fraction of the sole's rectangle the controller may use for the CoP: a margin so that
#: model errors do not tip the foot on its edge.
COP_SAFETY = 0.85


def foot_contact(robot, side: str, *, cop_safety: float = COP_SAFETY, **kwargs) -> PlaneContact:
    """A :class:`PlaneContact` on ``robot``'s ``side`` ("left"/"right") sole, with the sole's
    rectangle from the robot description shrunk by ``cop_safety`` and the description's sole
    conditions (``[feet] conditions``: Fig. 2's separate bounds or the corner pyramids of
    :mod:`contacts.plane_corners`); keywords override (``lx``, ``ly``, ``mu``, ``f_min``,
    ``conditions``, ...)."""
    if side not in robot.feet:
        raise WbcError(f"robot {robot.name!r} has no {side!r} foot; known: {sorted(robot.feet)}")
    frame = robot.feet[side]
    geom = robot.foot_geometry.get(frame)
    if geom is not None:
        kwargs.setdefault("lx", cop_safety * geom.lx)
        kwargs.setdefault("ly", cop_safety * geom.ly)
        kwargs.setdefault("conditions", geom.conditions)
    kwargs.setdefault("name", f"{side}_foot")
    return PlaneContact(frame, **kwargs).bind(robot)
