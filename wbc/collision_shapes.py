"""Collision shapes for :mod:`wbc.collision`: robot shapes fixed to frames, obstacles in the world.

Robot shapes: :func:`Capsule` and :func:`Sphere` in a frame's coordinates, :func:`urdf_shapes`
(the URDF's collision geometry, meshes as convex hulls), :func:`fitted_capsules` (the smallest
capsule along a few axes that contains a link's collision geometry) and :class:`RobotShape`
for any coal geometry. Obstacles: :class:`Obstacle` (``box``, ``cylinder``, ``capsule``,
``sphere``, ``ground`` a half-space). Lengths in metres; a coal capsule or cylinder has its
axis along its placement's z. Also the bounding segments the prefilter of
:class:`~wbc.collision.CollisionAvoidance` uses (:func:`bounding_segment`).
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

from .exceptions import UnknownFrameError, WbcError


class CollisionSetupError(WbcError, ValueError):
    """A collision shape, obstacle, pair or damper setting that cannot be used."""


def _finite_positive(name: str, value, *, allow_zero: bool = False) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise CollisionSetupError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(x) or x < 0 or (x == 0 and not allow_zero):
        raise CollisionSetupError(f"{name} must be finite and {'>= 0' if allow_zero else '> 0'}, got {value!r}")
    return x


def _point(name: str, p) -> np.ndarray:
    a = np.asarray(p, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise CollisionSetupError(f"{name} must be a finite 3-vector, got {p!r}")
    return a


def _se3(name: str, placement) -> pin.SE3:
    if placement is None:
        return pin.SE3.Identity()
    if isinstance(placement, pin.SE3):
        return pin.SE3(placement)
    return pin.SE3(np.eye(3), _point(name, placement))


def _segment_placement(p0: np.ndarray, p1: np.ndarray) -> tuple[pin.SE3, float]:
    """The placement of a coal capsule/cylinder (axis z, centred) from p0 to p1, and its length."""
    axis = p1 - p0
    length = float(np.linalg.norm(axis))
    z = axis / length if length > 0 else np.array([0.0, 0.0, 1.0])
    R = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), z).matrix()
    return pin.SE3(R, 0.5 * (p0 + p1)), length


_POINT_SEGMENT = (np.array([-1e-6, 0.0, 0.0]), np.array([1e-6, 0.0, 0.0]))


def bounding_segment(geometry) -> tuple[np.ndarray, np.ndarray, float]:
    """(e0, e1, r) in the geometry's frame: every point of the geometry is within r of the
    segment e0–e1 (exact for spheres, capsules and cylinders; a box's longest axis with its
    cross-section's half-diagonal; a mesh's bounding capsule)."""
    if isinstance(geometry, coal.Sphere):
        return _POINT_SEGMENT[0], _POINT_SEGMENT[1], float(geometry.radius)
    if isinstance(geometry, (coal.Capsule, coal.Cylinder)):
        h = max(float(geometry.halfLength), 1e-6)
        return np.array([0.0, 0.0, -h]), np.array([0.0, 0.0, h]), float(geometry.radius)
    if isinstance(geometry, coal.Box):
        half = np.asarray(geometry.halfSide, dtype=float)
        k = int(np.argmax(half))
        e = np.zeros(3)
        e[k] = half[k]
        return -e, e, float(np.sqrt((half**2).sum() - half[k] ** 2))
    try:
        e0, e1, r = _bounding_capsule(_hull_points(geometry))
    except CollisionSetupError:
        geometry.computeLocalAABB()
        e0 = e1 = np.array(geometry.aabb_center)
        r = float(geometry.aabb_radius)
    if np.linalg.norm(e1 - e0) < 2e-6:
        e0, e1 = e0 + _POINT_SEGMENT[0], e0 + _POINT_SEGMENT[1]
    return e0, e1, r


def swept_radius(geometry) -> float:
    """ρ of a sphere-swept shape (sphere, capsule): its surface is at ρ from a centre or axis."""
    if isinstance(geometry, (coal.Sphere, coal.Capsule)):
        return float(geometry.radius)
    return 0.0


@dataclass
class RobotShape:
    """A coal geometry fixed to a frame of the robot; ``placement`` in that frame's coordinates."""

    name: str
    frame: str
    geometry: object
    placement: pin.SE3 | None = None

    def __post_init__(self):
        self.placement = _se3(f"placement of shape {self.name!r}", self.placement)


def Capsule(frame: str, p0, p1, radius: float, name: str | None = None) -> RobotShape:
    """A capsule of ``radius`` (m) around the segment p0–p1, given in ``frame``'s coordinates."""
    p0, p1 = _point("capsule p0", p0), _point("capsule p1", p1)
    radius = _finite_positive("capsule radius", radius)
    M, length = _segment_placement(p0, p1)
    return RobotShape(name or f"{frame}_capsule", frame, coal.Capsule(radius, length), M)


def Sphere(frame: str, center, radius: float, name: str | None = None) -> RobotShape:
    """A sphere of ``radius`` (m) centred at ``center`` in ``frame``'s coordinates."""
    c = _point("sphere center", center)
    radius = _finite_positive("sphere radius", radius)
    return RobotShape(name or f"{frame}_sphere", frame, coal.Sphere(radius), pin.SE3(np.eye(3), c))


def urdf_shapes(robot, links=None, *, convex: bool = True) -> list[RobotShape]:
    """The URDF's collision geometry (``pin.buildGeomFromUrdf``), one shape per geometry, named
    as Pinocchio names them (``<link>_0``); ``links`` keeps only those links' shapes.
    ``convex``: meshes are replaced by their convex hulls (GJK/EPA then give signed distances
    and smooth normals)."""
    gm = _urdf_geometry(robot)
    wanted = None if links is None else set(links)
    if wanted is not None:
        _check_links(robot, gm, sorted(wanted))
    shapes = []
    for g in gm.geometryObjects:
        frame = robot.model.frames[g.parentFrame]
        if wanted is not None and frame.name not in wanted:
            continue
        geom = g.geometry
        if convex and isinstance(geom, coal.BVHModelBase):
            geom.buildConvexRepresentation(False)
            geom = geom.convex
        # geometry placement is relative to the joint; express it in the frame
        shapes.append(RobotShape(g.name, frame.name, geom, frame.placement.actInv(g.placement)))
    return shapes


def _urdf_geometry(robot):
    import warnings

    if not getattr(robot, "urdf_path", None):
        raise CollisionSetupError(f"robot {robot.name!r} has no URDF path to read collision geometry from")
    with warnings.catch_warnings():  # Pinocchio warns that package dirs are also taken from the URDF
        warnings.simplefilter("ignore")
        return pin.buildGeomFromUrdf(robot.model, robot.urdf_path, pin.GeometryType.COLLISION, list(robot.package_dirs))


def _check_links(robot, gm, links):
    have = {robot.model.frames[g.parentFrame].name for g in gm.geometryObjects}
    for link in links:
        if link not in have:
            raise UnknownFrameError(link, robot.name, difflib.get_close_matches(link, sorted(have), n=5, cutoff=0.5))


def _hull_points(geometry) -> np.ndarray:
    """Points (in the geometry's frame) whose convex hull contains the geometry."""
    if isinstance(geometry, coal.BVHModelBase):
        return np.array(geometry.vertices(), dtype=float)
    if isinstance(geometry, coal.ConvexBase):
        return np.array(geometry.points(), dtype=float)
    if isinstance(geometry, coal.Box):
        h = np.asarray(geometry.halfSide)
        return np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
    if isinstance(geometry, (coal.Sphere, coal.Capsule, coal.Cylinder)):
        r = float(geometry.radius)
        hz = float(getattr(geometry, "halfLength", 0.0)) + (r if isinstance(geometry, (coal.Sphere, coal.Capsule)) else 0.0)
        # the bounding prism of the round section (a circumscribed octagon), at both ends
        ang = np.arange(8) * (np.pi / 4)
        rr = r / math.cos(np.pi / 8)
        ring = np.stack([rr * np.cos(ang), rr * np.sin(ang)], axis=1)
        return np.concatenate([np.c_[ring, np.full(8, z)] for z in (-hz, hz)])
    raise CollisionSetupError(f"cannot bound a {type(geometry).__name__} by a capsule")


def _bounding_capsule(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """(p0, p1, R) of the smallest-volume capsule containing the points ``x`` among those along
    the principal axes of ``x`` and the frame's own axes (see :func:`fitted_capsules`)."""
    m = x.mean(axis=0)
    axes = np.concatenate([np.linalg.eigh(np.cov((x - m).T))[1].T, np.eye(3)])
    best = None
    for a in axes:
        t = (x - m) @ a
        rho = np.linalg.norm((x - m) - np.outer(t, a), axis=1)
        R = rho.max()
        reach = np.sqrt(np.maximum(R * R - rho * rho, 0.0))
        t1, t0 = (t - reach).max(), (t + reach).min()
        if t0 > t1:  # compact: the sphere about the range's centre
            c = m + 0.5 * (t.min() + t.max()) * a
            p0 = p1 = c
            R = np.linalg.norm(x - c, axis=1).max()
        else:
            p0, p1 = m + t0 * a, m + t1 * a
        volume = math.pi * R * R * float(np.linalg.norm(p1 - p0)) + 4.0 / 3.0 * math.pi * R**3
        if best is None or volume < best[0]:
            best = (volume, p0, p1, float(R))
    return best[1], best[2], best[3]


def fitted_capsules(robot, links, *, margin: float = 0.0, suffix: str = "_capsule") -> list[RobotShape]:
    """One capsule per link that contains all of the link's URDF collision geometry (+ ``margin``
    m), the smallest by volume along the principal axes of its hull points or the link frame's
    axes, named ``<link><suffix>``.

    A capsule's distance to a primitive obstacle is cheaper than a mesh's convex hull's
    (docs/collision.md, Cost) and smooth. With points x projected on the axis a through their
    mean m, t = (x − m)·a and radial offset ρ, the radius is R = max ρ and the segment [t₀, t₁]
    is the shortest that keeps every point inside: t₁ = max(t − √(R² − ρ²)),
    t₀ = min(t + √(R² − ρ²)); when t₀ > t₁ (a compact link) it is the sphere about the range's
    centre."""
    margin = _finite_positive("margin", margin, allow_zero=True)
    links = list(links)
    gm = _urdf_geometry(robot)
    _check_links(robot, gm, links)
    shapes = []
    for link in links:
        frame = robot.model.frames[robot.frame_id(link)]
        pts = []
        for g in gm.geometryObjects:
            if robot.model.frames[g.parentFrame].name != link:
                continue
            M = frame.placement.actInv(g.placement)  # geometry in the link frame's coordinates
            pts.append(_hull_points(g.geometry) @ M.rotation.T + M.translation)
        if not pts:
            raise CollisionSetupError(f"link {link!r} has no collision geometry to fit a capsule to")
        p0, p1, R = _bounding_capsule(np.concatenate(pts))
        shapes.append(Capsule(link, p0, p1, R + margin, name=f"{link}{suffix}"))
    return shapes


@dataclass
class Obstacle:
    """A coal geometry fixed in the world at ``placement`` (world coordinates)."""

    name: str
    geometry: object
    placement: pin.SE3

    @classmethod
    def box(cls, name: str, size, placement=None) -> Obstacle:
        """A box of full side lengths ``size`` (x, y, z), centred at ``placement``."""
        s = _point("box size", size)
        for v in s:
            _finite_positive("box size", v)
        return cls(name, coal.Box(*s), _se3("box placement", placement))

    @classmethod
    def cylinder(cls, name: str, radius: float, length: float, placement=None) -> Obstacle:
        """A cylinder of ``radius`` and full ``length`` along the placement's z axis."""
        return cls(name, coal.Cylinder(_finite_positive("cylinder radius", radius), _finite_positive("cylinder length", length)),
                   _se3("cylinder placement", placement))

    @classmethod
    def capsule(cls, name: str, p0, p1, radius: float) -> Obstacle:
        """A capsule of ``radius`` around the world segment p0–p1."""
        M, length = _segment_placement(_point("capsule p0", p0), _point("capsule p1", p1))
        return cls(name, coal.Capsule(_finite_positive("capsule radius", radius), length), M)

    @classmethod
    def sphere(cls, name: str, center, radius: float) -> Obstacle:
        return cls(name, coal.Sphere(_finite_positive("sphere radius", radius)),
                   pin.SE3(np.eye(3), _point("sphere center", center)))

    @classmethod
    def ground(cls, name: str = "ground", height: float = 0.0, normal=(0.0, 0.0, 1.0)) -> Obstacle:
        """The half-space below the plane n·x = height (n unit, pointing out of the ground)."""
        n = _point("ground normal", normal)
        norm = float(np.linalg.norm(n))
        if norm == 0:
            raise CollisionSetupError("ground normal must be non-zero")
        h = float(height)
        if not math.isfinite(h):
            raise CollisionSetupError(f"ground height must be finite, got {height!r}")
        return cls(name, coal.Halfspace(n / norm, h), pin.SE3.Identity())


__all__ = [
    "Capsule",
    "CollisionSetupError",
    "Obstacle",
    "RobotShape",
    "Sphere",
    "bounding_segment",
    "fitted_capsules",
    "swept_radius",
    "urdf_shapes",
]
