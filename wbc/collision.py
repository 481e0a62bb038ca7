"""Collision avoidance as inequality rows on q̈: a second-order velocity damper on distances.

Robot shapes (:mod:`wbc.collision_shapes`: :func:`Capsule`, :func:`Sphere`, :class:`RobotShape`,
:func:`urdf_shapes`, :func:`fitted_capsules`) and obstacles (:class:`Obstacle`) live in one
``pin.GeometryModel``; coal gives each pair's signed distance d, witness points and normal n.
Each pair within the influence distance d_i gives one row (a :class:`~wbc.limits.Limit` of the
QP), d̈ ≥ −k_p max(d − d_s, −a_push/k_p) − k_d ḋ with k_p = 2/h², k_d = 2√k_p, where
∂d/∂q = nᵀ(J_{p₂} − J_{p₁}) and the drift is the witness points' (or their centres of
curvature's) classical acceleration. A step these rows make infeasible is re-solved with them
relaxed to what the safe command achieves. Distances in metres, accelerations in m/s².
The derivation, the invariance argument, the prefilter and the references: docs/collision.md.
"""

from __future__ import annotations

import difflib
import math
import time
from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

from .collision_shapes import (
    Capsule,
    CollisionSetupError,
    Obstacle,
    RobotShape,
    Sphere,
    _finite_positive,
    _se3,
    bounding_segment,
    fitted_capsules,
    swept_radius,
    urdf_shapes,
)
from .exceptions import WbcError
from .limits import Limit, LimitRows

_GJK_TOLERANCE = 1e-9  # coal's default 1e-6 leaves ~1e-5 of relative error in a cylinder's normal

#: up to this many pairs left by the boxes, coal is called on them directly (the segment
#: stage costs what ~15 coal calls do, and saves only the calls it rules out)
_SEGMENT_STAGE_MIN_PAIRS = 24

def _segment_distances(p1, q1, p2, q2) -> np.ndarray:
    """Distances between the segments p1–q1 and p2–q2, row by row (Ericson, Real-Time
    Collision Detection §5.1.9, vectorised). Segments must have a non-zero length (the
    bounding segments of points are 2 µm long: a longer segment only lowers the bound)."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    X = np.stack((d1, d2, r), axis=1)
    G = X @ X.transpose(0, 2, 1)  # every dot product at once
    a, b, c, e, f = G[:, 0, 0], G[:, 0, 1], G[:, 0, 2], G[:, 1, 1], G[:, 1, 2]
    denom = a * e - b * b
    parallel = denom <= 1e-12 * a * e
    s = np.clip((b * f - c * e) / np.where(parallel, 1.0, denom), 0.0, 1.0)
    s[parallel] = 0.0
    t = (b * s + f) / e
    s = np.where(t < 0.0, np.clip(-c / a, 0.0, 1.0), np.where(t > 1.0, np.clip((b - c) / a, 0.0, 1.0), s))
    np.clip(t, 0.0, 1.0, out=t)
    gap = r + d1 * s[:, None] - d2 * t[:, None]
    return np.sqrt(np.einsum("ij,ij->i", gap, gap))


@dataclass
class PairDistance:
    """One pair's distance at the current state (n from shape 1 to shape 2, d = nᵀ(p₂ − p₁)):
    ``jacobian`` ∂d/∂q (nv), ``drift`` the part of d̈ at q̈ = 0, ``rate`` ḋ (m/s), and the
    pair's ``security_distance``."""

    first: str
    second: str
    distance: float
    point1: np.ndarray
    point2: np.ndarray
    normal: np.ndarray
    jacobian: np.ndarray | None = None
    drift: float = 0.0
    rate: float = 0.0
    security_distance: float = 0.0


class CollisionAvoidance(Limit):
    """Distances between robot shapes and obstacles (and between robot shapes) kept above the
    security distance by the damper of the module docstring, as rows J q̈ ≥ lower.

    Parameters
    ----------
    robot : :class:`wbc.Robot` whose frames the shapes are attached to.
    shapes : robot shapes (:func:`Capsule`, :func:`Sphere`, :func:`urdf_shapes`, ...), unique names.
    obstacles : :class:`Obstacle` s in the world, unique names (distinct from the shapes').
    pairs : (shape, obstacle) name pairs; ``None`` (default) every shape with every obstacle.
    self_pairs : (shape, shape) name pairs for self-collision (on two different joints).
    security_distance : d_s ≥ 0 (m), the smallest distance allowed (per pair: :meth:`set_security_distance`).
    influence_distance : d_i > d_s (m); a pair gives a row only while d < d_i.
    horizon : h > 0 (s) of the spring k_p = 2/h², k_d = 2√k_p (the joint limits' default).
    max_push_acceleration : a_push > 0 (m/s²), the largest d̈ the spring asks of a pair
        inside d_s.

    A :class:`~wbc.limits.Limit`: ``QPController(..., limits=[CollisionAvoidance(...)])``
    (relaxable rows, see :class:`~wbc.qp.QPController`). After each step
    ``last_pairs`` holds the pairs within d_i and ``min_distance`` the smallest distance
    computed (exact when a pair is within d_i; ``inf`` when no pair is near),
    ``last_compute_us`` what computing them took (µs).
    """

    def __init__(self, robot, shapes, obstacles=(), *, pairs=None, self_pairs=(), security_distance: float = 0.02,
                 influence_distance: float = 0.10, horizon: float = 0.05, max_push_acceleration: float = 5.0):
        self.robot = robot
        self._set_gains(security_distance, influence_distance, horizon, max_push_acceleration)
        shapes, obstacles = list(shapes), list(obstacles)
        names = self._check_names(shapes, obstacles)
        self.shapes, self.obstacles = shapes, obstacles
        gm, index = self._geometry_model(shapes, obstacles)
        self._index = index
        all_pairs = self._pair_list(names, pairs, self_pairs)
        for a, b in all_pairs:
            gm.addCollisionPair(pin.CollisionPair(index[a], index[b]))
        self.pairs = all_pairs
        self.geometry_model = gm
        self.geometry_data = pin.GeometryData(gm)
        for req in self.geometry_data.distanceRequests:
            req.enable_signed_distance = True
            req.gjk_tolerance = req.epa_tolerance = _GJK_TOLERANCE
        self._geometry_tables(gm)
        self._first = np.array([index[a] for a, _ in all_pairs], dtype=int)
        self._second = np.array([index[b] for _, b in all_pairs], dtype=int)
        self._n_shapes = len(shapes)
        if any(self._halfspace[self._first]):
            raise CollisionSetupError("a half-space can only be an obstacle")
        self._refresh_obstacles()
        self._enabled = np.ones(len(all_pairs), dtype=bool)
        self._security = [self.security_distance] * len(all_pairs)
        self.last_pairs: list[PairDistance] = []
        self.min_distance = math.inf
        self.last_compute_us = 0.0

    def _set_gains(self, security_distance, influence_distance, horizon, max_push_acceleration) -> None:
        """Check d_s, d_i, h and a_push; the spring's gains k_p = 2/h², k_d = 2√k_p."""
        self.security_distance = _finite_positive("security_distance", security_distance, allow_zero=True)
        self.influence_distance = _finite_positive("influence_distance", influence_distance)
        if not self.influence_distance > self.security_distance:
            raise CollisionSetupError(f"influence_distance ({influence_distance}) "
                                      f"must be > security_distance ({security_distance})")
        self.horizon = _finite_positive("horizon", horizon)
        self.max_push_acceleration = _finite_positive("max_push_acceleration", max_push_acceleration)
        self.kp = 2.0 / self.horizon**2
        self.kd = 2.0 * math.sqrt(self.kp)

    def _check_names(self, shapes, obstacles) -> dict:
        """Check the shapes' and obstacles' types, frames and unique names; name -> (kind, object)."""
        names = {}
        for s in shapes:
            if not isinstance(s, RobotShape):
                raise CollisionSetupError(f"shapes must be RobotShape (Capsule, Sphere, urdf_shapes), got {type(s).__name__}")
            if s.name in names:
                raise CollisionSetupError(f"two collision shapes are named {s.name!r}")
            self.robot.frame_id(s.frame)  # UnknownFrameError with near matches
            names[s.name] = ("shape", s)
        for o in obstacles:
            if not isinstance(o, Obstacle):
                raise CollisionSetupError(f"obstacles must be Obstacle, got {type(o).__name__}")
            if o.name in names:
                raise CollisionSetupError(f"an obstacle and a shape, or two obstacles, are named {o.name!r}")
            names[o.name] = ("obstacle", o)
        return names

    def _geometry_model(self, shapes, obstacles):
        """The Pinocchio geometry model of the shapes (on their frames' joints) and the obstacles
        (on the universe), and each one's geometry index by name."""
        robot = self.robot
        model = robot.model
        gm = pin.GeometryModel()
        index = {}
        for s in shapes:
            frame = model.frames[robot.frame_id(s.frame)]
            g = pin.GeometryObject(s.name, frame.parentJoint, robot.frame_id(s.frame), frame.placement * s.placement, s.geometry)
            index[s.name] = gm.addGeometryObject(g)
        for o in obstacles:
            index[o.name] = gm.addGeometryObject(pin.GeometryObject(o.name, 0, 0, pin.SE3(o.placement), o.geometry))
        return gm, index

    def _pair_list(self, names: dict, pairs, self_pairs) -> list:
        """The (shape, obstacle) pairs then the self pairs, checked: known names of the right
        kind, self pairs on two different joints, no pair twice."""
        robot = self.robot
        model = robot.model

        def lookup(name, kind):
            got = names.get(name)
            if got is None or got[0] != kind:
                pool = [n for n, (k, _) in names.items() if k == kind]
                close = difflib.get_close_matches(str(name), pool, n=5, cutoff=0.5)
                hint = f"; similar: {', '.join(close)}" if close else f"; known: {', '.join(pool[:10])}"
                raise CollisionSetupError(f"unknown collision {kind} {name!r}{hint}")
            return got[1]

        if pairs is None:
            plist = [(s.name, o.name) for s in self.shapes for o in self.obstacles]
        else:
            plist = [tuple(p) for p in pairs]
            for a, b in plist:
                lookup(a, "shape"), lookup(b, "obstacle")
        slist = [tuple(p) for p in self_pairs]
        for a, b in slist:
            sa, sb = lookup(a, "shape"), lookup(b, "shape")
            ja = model.frames[robot.frame_id(sa.frame)].parentJoint
            jb = model.frames[robot.frame_id(sb.frame)].parentJoint
            if ja == jb:
                raise CollisionSetupError(f"self-collision pair ({a!r}, {b!r}) is on one rigid body "
                                          f"(joint {model.names[ja]!r}): its distance never changes")
        all_pairs = plist + slist
        if len(set(all_pairs)) != len(all_pairs):
            raise CollisionSetupError("a collision pair is listed twice")
        return all_pairs

    def _geometry_tables(self, gm) -> None:
        """Per geometry: parent joint, swept radius, the velocity coordinates that move its body,
        bounding segment (ends in the geometry's frame) and radius, whether it is a half-space."""
        model = self.robot.model
        geoms = gm.geometryObjects
        self._joint = np.array([g.parentJoint for g in geoms], dtype=int)
        self._rho = np.array([swept_radius(g.geometry) for g in geoms])
        # per geometry: 1 on the velocity coordinates of the joints that move its body
        self._support_rows = np.zeros((len(geoms), model.nv))
        for gi, j in enumerate(self._joint):
            for k in model.supports[int(j)] if j else ():
                if k:
                    jm = model.joints[k]
                    self._support_rows[gi, jm.idx_v:jm.idx_v + jm.nv] = 1.0
        ends, radii, half = [], [], []
        for g in geoms:
            if isinstance(g.geometry, coal.Halfspace):
                ends.append(np.zeros((2, 3)))
                radii.append(0.0)
                half.append(True)
                continue
            e0, e1, r = bounding_segment(g.geometry)
            ends.append(np.array([e0, e1]))
            radii.append(r)
            half.append(False)
        self._ends_local = np.array(ends).reshape(-1, 2, 3)
        self._radius = np.array(radii)
        self._halfspace = np.array(half)

    # ------------------------------------------------------------------ pairs
    def _matching(self, first, second) -> np.ndarray:
        if first is None and second is None:
            raise CollisionSetupError("name a shape, an obstacle or both")
        known = set(self._index)
        for name in (first, second):
            if name is not None and name not in known:
                close = difflib.get_close_matches(str(name), sorted(known), n=5, cutoff=0.5)
                raise CollisionSetupError(f"unknown collision shape or obstacle {name!r}"
                                          + (f"; similar: {', '.join(close)}" if close else ""))
        hit = np.array([(first is None or first in p) and (second is None or second in p) for p in self.pairs], dtype=bool)
        if not hit.any():
            raise CollisionSetupError(f"no collision pair matches ({first!r}, {second!r})")
        return hit

    def disable(self, first=None, second=None) -> None:
        """Stop avoiding the pairs that involve ``first`` (and ``second``), in either role: e.g.
        a hand and the rung it is about to grasp, a foot and the ground it stands on (a planned
        contact must not be pushed away)."""
        self._enabled[self._matching(first, second)] = False

    def enable(self, first=None, second=None) -> None:
        """Avoid again the pairs that :meth:`disable` switched off."""
        self._enabled[self._matching(first, second)] = True

    def set_security_distance(self, value: float, first=None, second=None) -> None:
        """A security distance of its own (0 ≤ value < d_i, m) for the pairs that involve
        ``first`` (and ``second``): e.g. smaller for a foot and the rung next to the one it
        stands on."""
        value = _finite_positive("security distance", value, allow_zero=True)
        if not value < self.influence_distance:
            raise CollisionSetupError(f"security distance {value} must be < influence_distance ({self.influence_distance})")
        for k in np.flatnonzero(self._matching(first, second)):
            self._security[k] = value

    def enabled(self, first: str, second: str) -> bool:
        """Whether the pair (first, second) is avoided."""
        try:
            return bool(self._enabled[self.pairs.index((first, second))])
        except ValueError:
            raise CollisionSetupError(f"no collision pair ({first!r}, {second!r})") from None

    # ------------------------------------------------------------------ world
    def set_obstacle_placement(self, name: str, placement) -> None:
        """Move an obstacle (world placement; a 3-vector moves it without rotation)."""
        i = self._index.get(name)
        if i is None or i < self._n_shapes:
            raise CollisionSetupError(f"unknown obstacle {name!r}; obstacles: {[o.name for o in self.obstacles]}")
        M = _se3(f"placement of {name!r}", placement)
        self.geometry_model.geometryObjects[i].placement = M
        self.obstacles[i - self._n_shapes].placement = M
        self._refresh_obstacles()

    def _refresh_obstacles(self) -> None:
        """The static part of the prefilter: the obstacles' world bounding segments and boxes,
        half-space planes, and the pair tables over (robot shape, geometry)."""
        geoms = self.geometry_model.geometryObjects
        ns, ng = self._n_shapes, len(geoms)
        self._obs_ends = np.zeros((ng, 2, 3))
        plane_n, plane_d = np.zeros((ng, 3)), np.zeros(ng)
        for i in range(ns, ng):
            M = geoms[i].placement
            if self._halfspace[i]:
                hs = geoms[i].geometry
                n = M.rotation @ np.asarray(hs.n)
                plane_n[i] = n
                plane_d[i] = float(hs.d) + n @ M.translation
            else:
                self._obs_ends[i] = self._ends_local[i] @ M.rotation.T + M.translation
        r = self._radius[:, None]
        lo = np.minimum(self._obs_ends[:, 0], self._obs_ends[:, 1]) - r
        hi = np.maximum(self._obs_ends[:, 0], self._obs_ends[:, 1]) + r
        # pair index of (shape i, geometry j), −1 for none; solid columns and half-space columns
        table = np.full((ns, ng), -1, dtype=int)
        table[self._first, self._second] = np.arange(len(self.pairs))
        used = np.zeros(ng, dtype=bool)
        used[self._second] = True
        self._solid = np.flatnonzero(~self._halfspace & used)  # the columns some pair uses
        self._half = np.flatnonzero(self._halfspace & used)
        self._lo_t, self._hi_t = lo[self._solid].T.copy(), hi[self._solid].T.copy()
        # robot shapes among those columns (self pairs): where they sit, which shape they are
        self._solid_shape_pos = np.flatnonzero(self._solid < ns)
        self._solid_shape_idx = self._solid[self._solid_shape_pos]
        self._table_solid = table[:, self._solid]
        self._table_half = table[:, self._half]
        self._plane_n_half = plane_n[self._half].T.copy()  # 3 × n_half
        self._plane_d_half = plane_d[self._half]
        # the robot shapes' bounding segments, ends as columns (ns × 3 × 2)
        self._ends_cols = self._ends_local[:ns].transpose(0, 2, 1).copy()
        self._pair_radius = self._radius[self._first] + np.where(self._halfspace[self._second], 0.0, self._radius[self._second])

    # ------------------------------------------------------------------ per step
    def _bounds(self):
        """Lower bounds of the distances over the pair tables (placements must be up to date):
        every shape lies within its radius r of a segment, so the gap between the world-aligned
        boxes around the swept segments bounds d (0 where they overlap: the shapes may even
        interpenetrate), and against a half-space d ≥ min over the segment's ends of
        (n·e − offset) − r. Broadcast over (robot shape, geometry): no per-pair indexing. One
        placement read per robot shape. Returns (box gaps² ns × solid, plane bounds ns × half,
        world ends ns × 2 × 3)."""
        ns = self._n_shapes
        # one bulk copy of the placements (tolist), not one container read per shape
        H = np.array([M.homogeneous for M in self.geometry_data.oMg.tolist()[:ns]])
        ends = (H[:, :3, :3] @ self._ends_cols + H[:, :3, 3:]).transpose(0, 2, 1)  # ns × 2 × 3
        r = self._radius[:ns, None]
        lo_s = (np.minimum(ends[:, 0], ends[:, 1]) - r).T  # 3 × ns: the reductions run over rows
        hi_s = (np.maximum(ends[:, 0], ends[:, 1]) + r).T
        lo, hi = self._lo_t, self._hi_t  # 3 × solid columns (the obstacles' are static)
        if len(self._solid_shape_pos):
            lo, hi = lo.copy(), hi.copy()
            lo[:, self._solid_shape_pos] = lo_s[:, self._solid_shape_idx]
            hi[:, self._solid_shape_pos] = hi_s[:, self._solid_shape_idx]
        gap = np.maximum(lo[:, None, :] - hi_s[:, :, None], lo_s[:, :, None] - hi[:, None, :])
        np.maximum(gap, 0.0, out=gap)
        gap *= gap
        gap2 = gap[0] + gap[1] + gap[2]
        if len(self._half):
            plane = np.minimum(ends[:, 0] @ self._plane_n_half, ends[:, 1] @ self._plane_n_half) - self._plane_d_half - r
        else:
            plane = np.zeros((ns, 0))
        return gap2, plane, ends

    def _candidates(self) -> list:
        """The enabled pairs whose lower bound is below d_i, as pair indices."""
        if not self.pairs:
            return []
        di = self.influence_distance
        gap2, plane, ends = self._bounds()
        near = self._table_solid[gap2 < di * di]
        near = near[near >= 0]
        if len(near) > _SEGMENT_STAGE_MIN_PAIRS:
            # tighter: the segments' distance minus both radii
            i, j = self._first[near], self._second[near]
            e2 = self._obs_ends[j]
            robot_j = j < self._n_shapes
            if robot_j.any():
                e2[robot_j] = ends[j[robot_j]]
            d = _segment_distances(ends[i, 0], ends[i, 1], e2[:, 0], e2[:, 1]) - self._pair_radius[near]
            near = near[d < di]
        if plane.size:
            half = self._table_half[plane < di]
            near = np.concatenate([near, half[half >= 0]])
        return near[self._enabled[near]].tolist()

    def _lower_bounds(self, robot) -> np.ndarray:
        """Every pair's lower bound as the prefilter sees it (−inf where the boxes overlap),
        segment stage included (for tests and diagnostics)."""
        gap2, plane, ends = self._bounds()
        lb = np.full(len(self.pairs), np.inf)
        box = np.sqrt(gap2)
        box[box == 0.0] = -np.inf
        t = self._table_solid
        lb[t[t >= 0]] = box[t >= 0]
        t = self._table_half
        lb[t[t >= 0]] = plane[t >= 0]
        solid = np.flatnonzero(~self._halfspace[self._second])
        i, j = self._first[solid], self._second[solid]
        e2 = self._obs_ends[j]
        robot_j = j < self._n_shapes
        e2[robot_j] = ends[j[robot_j]]
        seg = _segment_distances(ends[i, 0], ends[i, 1], e2[:, 0], e2[:, 1]) - self._pair_radius[solid]
        lb[solid] = np.maximum(lb[solid], seg)
        return lb

    def compute(self, robot=None, *, every_pair: bool = False) -> list[PairDistance]:
        """The enabled pairs closer than the influence distance at the robot's current state
        (after ``robot.update``), with their Jacobian, drift and rate; ``every_pair``: every
        pair's distance, enabled or not (no Jacobian), for reports and tests."""
        t0 = time.perf_counter()
        robot = self.robot if robot is None else robot
        if robot.q is None:
            raise WbcError("call robot.update(q, v) before computing collision distances")
        gm, gd = self.geometry_model, self.geometry_data
        pin.updateGeometryPlacements(robot.model, robot.data, gm, gd)
        di = self.influence_distance
        near = range(len(self.pairs)) if every_pair else self._candidates()
        close = []
        dmin = math.inf
        for k in near:
            res = pin.computeDistance(gm, gd, k)
            d = res.min_distance
            dmin = min(dmin, d)
            if every_pair or d < di:
                close.append((k, d, res.getNearestPoint1(), res.getNearestPoint2(), res.normal))
        pairs = self.pairs
        ds = self._security
        out = [PairDistance(pairs[k][0], pairs[k][1], d, p1, p2, n, security_distance=ds[k]) for k, d, p1, p2, n in close]
        if not every_pair:
            if out:
                self._differentiate(out, close, robot)
            self.last_pairs = out
            self.min_distance = dmin
            self.last_compute_us = (time.perf_counter() - t0) * 1e6
        return out

    def _differentiate(self, out: list, close: list, robot) -> None:
        """∂d/∂q, the drift and ḋ of every close pair, from the world-frame joint Jacobians
        (``data.J``, at the world origin, restricted to each body's supporting joints) and their
        time derivative (``data.dJ``, one ``computeJointJacobiansTimeVariation`` pass): a point
        p of body j has J_p = (J_lin − [p]ₓ J_ang) S_j, velocity V_lin + ω × p and classical
        acceleration A_lin + A_ang × p + ω × (V_lin + ω × p) at q̈ = 0, with (V, A) = (J, J̇) S_j q̇.
        The points are the centres of curvature; each body's contribution is signed (−n for
        shape 1, +n for shape 2). Vectorised over the bodies; 3-vectors as Python floats
        (NumPy's per-call overhead is larger than their arithmetic)."""
        model, data = robot.model, robot.data
        v = robot.v
        pin.computeJointJacobiansTimeVariation(model, data, robot.q, v)
        J, dJ = data.J, data.dJ
        rho, joint = self._rho, self._joint
        bodies, starts = [], []
        for k, d, p1, p2, n in close:
            starts.append(len(bodies))
            nx, ny, nz = n.tolist()
            i1, i2 = int(self._first[k]), int(self._second[k])
            x, y, z = p1.tolist()
            r = rho[i1]
            bodies.append((i1, x - r * nx, y - r * ny, z - r * nz, -nx, -ny, -nz))
            if joint[i2]:
                x, y, z = p2.tolist()
                r = rho[i2]
                bodies.append((i2, x + r * nx, y + r * ny, z + r * nz, nx, ny, nz))
        S = self._support_rows[[b[0] for b in bodies]]
        Sv = S * v
        V = (Sv @ J.T).tolist()
        A = (Sv @ dJ.T).tolist()
        W, rates, drifts = [], [], []
        for (_, px, py, pz, nx, ny, nz), (vx, vy, vz, wx, wy, wz), (ax, ay, az, bx, by, bz) in zip(bodies, V, A):
            W.append((nx, ny, nz, py * nz - pz * ny, pz * nx - px * nz, px * ny - py * nx))  # [n; p × n]
            ux, uy, uz = vx + wy * pz - wz * py, vy + wz * px - wx * pz, vz + wx * py - wy * px  # v_p
            rates.append(nx * ux + ny * uy + nz * uz)
            drifts.append(nx * (ax + by * pz - bz * py + wy * uz - wz * uy) + ny * (ay + bz * px - bx * pz + wz * ux - wx * uz)
                          + nz * (az + bx * py - by * px + wx * uy - wy * ux))
        rows = np.add.reduceat((np.array(W) @ J) * S, starts, axis=0)
        ends = starts[1:] + [len(bodies)]
        for i, (pd, a, b) in enumerate(zip(out, starts, ends)):
            pd.jacobian = rows[i]
            pd.rate = sum(rates[a:b])
            pd.drift = sum(drifts[a:b])

    def acceleration_rows(self, robot=None) -> tuple[np.ndarray, np.ndarray]:
        """(J, lower): one row J q̈ ≥ lower per pair within d_i (the damper of the module
        docstring, the drift moved to the right-hand side). Zero rows when no pair is near."""
        t0 = time.perf_counter()
        robot = self.robot if robot is None else robot
        pairs = self.compute(robot)
        if not pairs:
            self.last_compute_us = (time.perf_counter() - t0) * 1e6
            return np.zeros((0, robot.nv)), np.zeros(0)
        J = np.array([p.jacobian for p in pairs])
        kp, kd = self.kp, self.kd
        e_sat = -self.max_push_acceleration / kp
        lower = np.array([-kp * max(p.distance - p.security_distance, e_sat) - kd * p.rate - p.drift for p in pairs])
        self.last_compute_us = (time.perf_counter() - t0) * 1e6
        return J, lower

    #: a step these rows make infeasible is re-solved with them relaxed (QPController)
    relaxable = True

    def rows(self, robot, prob) -> LimitRows:
        """The rows of :meth:`acceleration_rows` on τ: J q̈ ≥ lower with q̈ = M Sᵀ τ + q̈₀, as the
        one-sided −J M Sᵀ τ ≤ J q̈₀ − lower."""
        J, lower = self.acceleration_rows(robot)
        return LimitRows(-(J @ prob.MS), J @ prob.cd.qdd0 - lower)

    def row_names(self, indices) -> list[str]:
        """"first-second" for the pairs of the last step's rows at ``indices``."""
        pairs = self.last_pairs
        return [f"{pairs[i].first}-{pairs[i].second}" for i in indices if i < len(pairs)]

    def distances(self, robot=None) -> dict:
        """{(first, second): signed distance (m)} of every pair at the current state."""
        return {(p.first, p.second): p.distance for p in self.compute(robot, every_pair=True)}


__all__ = [
    "Capsule",
    "CollisionAvoidance",
    "CollisionSetupError",
    "Obstacle",
    "PairDistance",
    "RobotShape",
    "Sphere",
    "fitted_capsules",
    "urdf_shapes",
]
