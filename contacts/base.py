"""Rigid contacts of Fig. 2: point (3 constrained DoF), line (5) and plane (6).

Sign convention (the paper's, eq. (2)): ``f_c`` is the force and moment that the ROBOT
applies TO THE ENVIRONMENT, expressed in the contact frame at its origin, with z the outward
surface normal of the environment (pointing into the robot). Pushing on the ground therefore
gives ``F_z < 0``; the normal force magnitude is ``n = -F_z``. The reaction on the robot, what
a force sensor in the sole or PyBullet reports, is ``-f_c``.

Force orderings: plane ``[Fx Fy Fz Mx My Mz]``, line ``[Fx Fy Fz Mx Mz]`` (the line lies
along the frame's y axis, rotation about it is free), point ``[Fx Fy Fz]``.

Contact conditions of Fig. 2, with n = -F_z:
    n ≥ f_min > 0 (unilateral; the paper's F_z < 0), n ≤ f_max,
    √(Fx² + Fy²) ≤ μ_s n                           (Coulomb cone),
    |Mx| ≤ n l_y / 2,  |My| ≤ n l_x / 2            (plane: CoP inside the sole),
    |Mz| ≤ μ'_s n                                  (plane: torsional friction).
A line is the exact case of its support: the wrenches of Coulomb point forces on the segment,
i.e. of friction cones at its two end points (:class:`LineContact`), which bound the CoP and the
torsion together with the shear.
:meth:`Contact.inequalities` gives them as ``C f ≤ d`` with the cone replaced by an
inscribed pyramid of ``pyramid_sides`` faces with outward normals at angles 2πi/N +
``pyramid_phase`` (4 by default, phase 0: |Fx|, |Fy| ≤ μ n / √2, vertices on the circle; phase
π/4: |Fx| + |Fy| ≤ μ n, the full μ along the frame's axes); :meth:`Contact.margins` checks the exact conditions.

Bilateral contacts (``unilateral=False``, e.g. a hand gripping a ladder rung) drop the
normal-sign and friction conditions and bound every component by ``grip_force`` /
``grip_moment`` instead.

Contact transitions (§IV): ``activation`` in [0, 1] scales f_min and f_max; ramping it to 0
before removing a contact brings its force smoothly to zero.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from wbc.exceptions import ContactConditionError, DimensionError
from wbc.formulation import stack_inequalities  # noqa: F401  (re-exported: generic over contacts)
from wbc.robot import LOCAL

from .plane_corners import corner_rows, plane_corner_margins

_PLANE_ROWS = (0, 1, 2, 3, 4, 5)
_LINE_ROWS = (0, 1, 2, 3, 5)
_POINT_ROWS = (0, 1, 2)


class Contact:
    """A rigid contact on a robot frame; subclasses fix the constrained directions."""

    rows: tuple[int, ...] = ()
    component_names: tuple[str, ...] = ()
    kind = "contact"

    def __init__(
        self,
        frame: str,
        *,
        mu: float = 0.7,
        mu_torsion: float | None = None,
        f_min: float = 1.0,
        f_max: float = 5000.0,
        pyramid_sides: int = 4,
        pyramid_phase: float = 0.0,
        unilateral: bool = True,
        grip_force: float = 800.0,
        grip_moment: float = 80.0,
        damping: float = 0.0,
        name: str | None = None,
    ):
        if not isinstance(frame, str) or not frame:
            raise ContactConditionError(f"contact frame must be a non-empty string, got {frame!r}")
        if not (mu > 0 and math.isfinite(mu)):
            raise ContactConditionError(f"{frame}: friction coefficient mu must be > 0, got {mu}")
        if not (math.isfinite(f_min) and f_min >= 0 and f_max > f_min):  # f_max = inf: no upper bound
            raise ContactConditionError(f"{frame}: need 0 <= f_min < f_max, got f_min={f_min}, f_max={f_max}")
        if mu_torsion is not None and not (math.isfinite(mu_torsion) and mu_torsion >= 0):
            raise ContactConditionError(f"{frame}: torsional friction mu_torsion must be finite and >= 0, got {mu_torsion}")
        if not (math.isfinite(grip_force) and grip_force > 0 and math.isfinite(grip_moment) and grip_moment > 0):
            raise ContactConditionError(f"{frame}: grip_force and grip_moment must be finite and > 0, "
                                        f"got {grip_force}, {grip_moment}")
        if int(pyramid_sides) < 3:
            raise ContactConditionError(f"{frame}: the friction pyramid needs >= 3 sides, got {pyramid_sides}")
        if not (math.isfinite(damping) and damping >= 0):
            raise ContactConditionError(f"{frame}: contact damping must be finite and >= 0 [1/s], got {damping}")
        self.frame = frame
        self.name = name or frame
        self.mu = float(mu)
        self.mu_torsion = float(mu_torsion) if mu_torsion is not None else None
        self.f_min = float(f_min)
        self.f_max = float(f_max)
        if not math.isfinite(pyramid_phase):
            raise ContactConditionError(f"{frame}: pyramid_phase must be a finite angle [rad], got {pyramid_phase}")
        self.pyramid_sides = int(pyramid_sides)
        self.pyramid_phase = float(pyramid_phase)
        self.unilateral = bool(unilateral)
        self.grip_force = float(grip_force)
        self.grip_moment = float(grip_moment)
        self.damping = float(damping)
        self.activation = 1.0
        self._frame_id: int | None = None

    # ------------------------------------------------------------- kinematics
    #: number of constrained directions, len(rows) (a class attribute: read several times a step)
    dim = 0

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        cls.dim = len(cls.rows)
        cls._row_index = list(cls.rows)

    def bind(self, robot) -> "Contact":
        """Resolve the frame on ``robot`` (raises UnknownFrameError)."""
        self._frame_id = robot.frame_id(self.frame)
        return self

    def frame_id(self, robot) -> int:
        if self._frame_id is None:
            self.bind(robot)
        return self._frame_id

    def jacobian(self, robot) -> np.ndarray:
        """J_c of eq. (3) for this contact: rows of the frame's LOCAL 6×n Jacobian."""
        J = robot.frame_jacobian(self._frame_id if self._frame_id is not None else self.frame_id(robot))
        return J[self._row_index] if self.dim < 6 else J

    def drift(self, robot) -> np.ndarray:
        """J̇_c q̇ (the frame's classical acceleration at q̈ = 0, in the contact frame) plus
        ``damping`` · J_c q̇.

        The contact's rows of eq. (3) are then J_c q̈ = −J̇_c q̇ − k_d J_c q̇ (k_d = ``damping``,
        1/s): with k_d = 0 the rigid contact of the paper, which keeps whatever velocity the
        contact point has, so a contact that has started to slip (a sole yawing on a rung)
        keeps slipping at that rate in the controller's model and the joints follow it; with
        k_d > 0 the model brakes the slip at that rate (the velocity form of a Baumgarte
        stabilisation), which leaves a contact at rest unchanged."""
        fid = self._frame_id if self._frame_id is not None else self.frame_id(robot)
        a = robot.frame_drift(fid)
        if self.damping:
            a = a + self.damping * robot.frame_velocity(fid, LOCAL)
        return a[self._row_index] if self.dim < 6 else a

    # ------------------------------------------------------------- conditions
    def _half_sizes(self) -> tuple[float, float]:
        return 0.0, 0.0

    def _torsion(self) -> float:
        if self.mu_torsion is not None:
            return self.mu_torsion
        hx, hy = self._half_sizes()
        # μ' as the torsional friction of a uniformly pressed rectangle, approximated by
        # μ times a third of its half-diagonal, conservative for any pressure distribution.
        return self.mu * math.hypot(hx, hy) / 3.0

    def normal_bounds(self) -> tuple[float, float]:
        """(f_min, f_max) after the transition ramp."""
        a = min(max(self.activation, 0.0), 1.0)
        return a * self.f_min, a * self.f_max

    def inequalities(self) -> tuple[np.ndarray, np.ndarray]:
        """Linear contact conditions ``C f ≤ d`` in this contact's force ordering."""
        idx = {c: i for i, c in enumerate(self.component_names)}
        rows: list[np.ndarray] = []
        rhs: list[float] = []
        fmin, fmax = self.normal_bounds()

        def row(**coef):
            r = np.zeros(self.dim)
            for key, val in coef.items():
                r[idx[key]] = val
            return r

        if not self.unilateral:
            a = min(max(self.activation, 0.0), 1.0)
            for c in self.component_names:
                bound = a * (self.grip_force if c.startswith("F") else self.grip_moment)
                rows += [row(**{c: 1.0}), row(**{c: -1.0})]
                rhs += [bound, bound]
            return np.array(rows), np.array(rhs)
        rows += [row(Fz=1.0), row(Fz=-1.0)]
        rhs += [-fmin, fmax]
        n = self.pyramid_sides
        mu_in = self.mu * math.cos(math.pi / n)
        for i in range(n):
            th = 2 * math.pi * i / n + self.pyramid_phase
            rows.append(row(Fx=math.cos(th), Fy=math.sin(th), Fz=mu_in))
            rhs.append(0.0)
        hx, hy = self._half_sizes()
        if "Mx" in idx:
            rows += [row(Mx=1.0, Fz=hy), row(Mx=-1.0, Fz=hy)]
            rhs += [0.0, 0.0]
        if "My" in idx:
            rows += [row(My=1.0, Fz=hx), row(My=-1.0, Fz=hx)]
            rhs += [0.0, 0.0]
        if "Mz" in idx:
            mt = self._torsion()
            rows += [row(Mz=1.0, Fz=mt), row(Mz=-1.0, Fz=mt)]
            rhs += [0.0, 0.0]
        return np.array(rows), np.array(rhs)

    def margin_constants(self):
        """(half length, half width, torsion coefficient) with which
        :func:`wbc.result.contact_margins` computes :meth:`margins` on plain floats, or None
        when this contact's margins are not the generic unilateral ones (a subclass with its
        own ``margins`` or ``normal_bounds``, or a bilateral contact)."""
        cls = type(self)
        if not self.unilateral or cls.margins is not Contact.margins or cls.normal_bounds is not Contact.normal_bounds:
            return None
        hx, hy = self._half_sizes()
        return hx, hy, self._torsion()

    def margins(self, f) -> dict[str, float]:
        """Exact contact conditions of Fig. 2: how far ``f`` is inside each (≥ 0 = held).

        Keys: ``normal`` (n − f_min), ``friction`` (μ n − ‖F_t‖, the exact circular cone),
        ``cop_x``/``cop_y`` (n l/2 − |M|), ``torsion`` (μ' n − |Mz|); for bilateral contacts
        ``grip`` (grip_force − max |F_i|). ``friction_use`` is ‖F_t‖ / (μ n).
        """
        f = np.asarray(f, dtype=float)
        if f.shape != (self.dim,):
            raise DimensionError(f"{self.name}: force must have {self.dim} components {self.component_names}, "
                                 f"got shape {f.shape}")
        c = dict(zip(self.component_names, f))
        if not self.unilateral:
            forces = [abs(c[k]) for k in ("Fx", "Fy", "Fz")]
            out = {"grip": self.grip_force - max(forces)}
            moments = [abs(v) for k, v in c.items() if k.startswith("M")]
            if moments:
                out["grip_moment"] = self.grip_moment - max(moments)
            return out
        n = -c["Fz"]
        ft = math.hypot(c["Fx"], c["Fy"])
        out = {
            "normal": n - self.normal_bounds()[0],
            "friction": self.mu * n - ft,
            "friction_use": ft / (self.mu * n) if n > 0 else math.inf,
        }
        hx, hy = self._half_sizes()
        if "Mx" in c:
            out["cop_y"] = n * hy - abs(c["Mx"])
        if "My" in c:
            out["cop_x"] = n * hx - abs(c["My"])
        if "Mz" in c:
            out["torsion"] = self._torsion() * n - abs(c["Mz"])
        return out

    def satisfied(self, f, tol: float = 1e-6) -> bool:
        """True when every exact condition holds (margins ≥ −tol)."""
        return all(v >= -tol for k, v in self.margins(f).items() if k != "friction_use")

    def __repr__(self) -> str:
        extra = "" if self.unilateral else ", bilateral"
        return f"{type(self).__name__}({self.frame!r}, mu={self.mu}{extra})"


class PlaneContact(Contact):
    """Plane contact, Fig. 2(c): 6 constrained DoF, an ``lx × ly`` rectangle centred on the
    frame (x along the sole, y across it).

    ``conditions="separate"`` (the default): Fig. 2's conditions taken apart, the friction
    pyramid, the CoP inside the rectangle and |Mz| ≤ μ' n (μ' = ``mu_torsion`` or μ times a
    third of the half-diagonal). ``conditions="corners"``: the rectangle's contact wrench cone,
    4-sided pyramids (``pyramid_sides=4``, phase 0) at its corners
    (:mod:`contacts.plane_corners`): the same rows but the torsion, which is bounded by the
    friction the corners have left beside the shear and the CoP. The separate bound admits
    torsion the sole cannot give with its CoP at an edge (a narrow sole pushing off its toe).
    """

    CONDITIONS = ("separate", "corners")

    rows = _PLANE_ROWS
    component_names = ("Fx", "Fy", "Fz", "Mx", "My", "Mz")
    kind = "plane"

    def __init__(self, frame: str, *, lx: float = 0.2, ly: float = 0.1, conditions: str = "separate", **kwargs):
        if not (0 < lx < math.inf and 0 < ly < math.inf):
            raise ContactConditionError(f"{frame}: plane contact needs finite lx, ly > 0, got {lx}, {ly}")
        if conditions not in self.CONDITIONS:
            raise ContactConditionError(f"{frame}: plane contact conditions must be one of {self.CONDITIONS}, "
                                        f"got {conditions!r}")
        if conditions == "corners":
            if kwargs.get("mu_torsion") is not None:
                raise ContactConditionError(f"{frame}: with conditions='corners' the torsion comes from the corners' "
                                            "friction; it takes no mu_torsion")
            if kwargs.get("pyramid_sides", 4) != 4 or kwargs.get("pyramid_phase", 0.0) != 0.0:
                raise ContactConditionError(f"{frame}: conditions='corners' is the closed form of 4-sided corner "
                                            "pyramids at phase 0; got pyramid_sides="
                                            f"{kwargs.get('pyramid_sides', 4)}, pyramid_phase={kwargs.get('pyramid_phase', 0.0)}")
        self.lx, self.ly = float(lx), float(ly)
        self.conditions = conditions
        super().__init__(frame, **kwargs)

    def _half_sizes(self):
        return self.lx / 2, self.ly / 2

    def inequalities(self) -> tuple[np.ndarray, np.ndarray]:
        """``C f ≤ d``: Fig. 2's rows, with ``conditions="corners"`` the two torsion rows
        replaced by the corner pyramids' eight (:func:`contacts.plane_corners.corner_rows`)."""
        C, d = super().inequalities()
        if not self.unilateral or self.conditions == "separate":
            return C, d
        hx, hy = self._half_sizes()
        T = corner_rows(hx, hy, self.mu * math.cos(math.pi / 4))
        return np.vstack([C[:-2], T]), np.concatenate([d[:-2], np.zeros(len(T))])

    def margin_constants(self):
        """The float formula of :meth:`margins` for :func:`wbc.result.contact_margins`."""
        if self.conditions == "separate" or not self.unilateral or type(self).normal_bounds is not Contact.normal_bounds:
            return super().margin_constants()
        return functools.partial(plane_corner_margins, *self._half_sizes())

    def margins(self, f) -> dict[str, float]:
        """Exact conditions (≥ 0 = held); with ``conditions="corners"`` ``torsion`` is the margin
        of the corner pyramids' torsion rows [N·m] (:func:`contacts.plane_corners.corner_torsion_margin`)."""
        if self.conditions == "separate" or not self.unilateral:
            return super().margins(f)
        f = np.asarray(f, dtype=float)
        if f.shape != (self.dim,):
            raise DimensionError(f"{self.name}: force must have {self.dim} components {self.component_names}, "
                                 f"got shape {f.shape}")
        return plane_corner_margins(*self._half_sizes(), f.tolist(), self.activation, self.f_min, self.mu)

    def __repr__(self):
        extra = "" if self.conditions == "separate" else f", conditions={self.conditions!r}"
        return f"PlaneContact({self.frame!r}, lx={self.lx}, ly={self.ly}, mu={self.mu}{extra})"


class LineContact(Contact):
    """Line contact, Fig. 2(b): 5 constrained DoF. The line of length ``ly`` lies along the
    frame's y axis; rotation about it is free, so ``My`` is not a contact force.

    Its conditions are those of the line's contact wrench cone (Caron, Pham, Nakamura, RSS 2015,
    whose closed form for a rectangle this is the one-dimensional case of): a wrench a line can
    give is a sum of Coulomb point forces on the segment, and a point force at an interior point
    splits exactly into two parallel forces at the end points p_a = (0, −l/2, 0) and
    p_b = (0, +l/2, 0). With p × f = (y f_z, 0, −y f_x) for p = (0, y, 0):

        F = f_a + f_b,   Mx = (l/2)(f_bz − f_az),   Mz = −(l/2)(f_bx − f_ax),

    so the ends' normal forces (n = −F_z, n_e = −f_ez) and x components are fixed by the wrench,

        n_a = n/2 + Mx/l,   n_b = n/2 − Mx/l,   f_ax = Fx/2 + Mz/l,   f_bx = Fx/2 − Mz/l,

    and only the split of Fy = f_ay + f_by is free. The wrench is realisable iff both end forces
    can lie in their friction cones. With the 4-sided pyramid (|f_x|, |f_y| ≤ μ_in n_e,
    μ_in = μ cos(π/4)) the split exists iff |Fy| ≤ μ_in n, which leaves exactly linear rows:

        |Fx + 2Mz/l| ≤ μ_in (n + 2Mx/l),   |Fx − 2Mz/l| ≤ μ_in (n − 2Mx/l),   |Fy| ≤ μ_in n,

    with the normal bounds: 8 rows. The ends' unilateral conditions n_a, n_b ≥ 0 (the CoP on the
    segment, |Mx| ≤ n l/2) follow from the first four and are not repeated (a repeated row
    would make the QP's active set at a loaded end linearly dependent). The torsion is bounded
    by the shear the ends can take, not by a separate μ' n: with the pressure at one end the
    line carries no torsion beyond what that end's friction gives. For other ``pyramid_sides`` N
    or a ``pyramid_phase`` the split is eliminated exactly (Fourier–Motzkin: each upper bound on
    f_ay from one end's pyramid paired with each lower bound), which gives the exact wrench set
    of two N-sided pyramids in O(N²) rows (4 sides at phase π/4, |f_x| + |f_y| ≤ μ n_e: 14 rows
    and the normal bounds; 8 sides: 32).

    :meth:`margins` checks the exact model with circular cones at the ends (see there); the
    pyramid is inscribed in them, so ``C f ≤ d`` implies every margin ≥ 0.

    ``conditions="separate"``: instead, Fig. 2's CoP and torsion bounds taken apart from the
    pyramid, |Mx| ≤ n l/2 and |Mz| ≤ μ' n (μ' = ``mu_torsion`` or μ l/6), the generic
    :class:`Contact` rows and margins (``torsion`` among them). They admit wrenches no line
    gives (torsion with the pressure at one end); kept to compare with.
    """

    CONDITIONS = ("end_points", "separate")

    rows = _LINE_ROWS
    component_names = ("Fx", "Fy", "Fz", "Mx", "Mz")
    kind = "line"

    def __init__(self, frame: str, *, ly: float = 0.1, conditions: str = "end_points", **kwargs):
        if not 0 < ly < math.inf:
            raise ContactConditionError(f"{frame}: line contact needs a finite ly > 0, got {ly}")
        if conditions not in self.CONDITIONS:
            raise ContactConditionError(f"{frame}: line contact conditions must be one of {self.CONDITIONS}, "
                                        f"got {conditions!r}")
        if conditions == "end_points" and kwargs.get("mu_torsion") is not None:
            raise ContactConditionError(f"{frame}: a line contact's torsion comes from the friction at its end points; "
                                        "it takes no mu_torsion (conditions='separate' does)")
        self.ly = float(ly)
        self.conditions = conditions
        super().__init__(frame, **kwargs)

    def _half_sizes(self):
        return 0.0, self.ly / 2

    def _torsion(self):
        """μ': with ``conditions="separate"`` the torsion bound's coefficient (``mu_torsion`` or
        μ l/6); with the end-point cones, |Mz| / n they allow with the pressure centred and no
        shear, μ l/2 (circular cones; the pyramid's μ_in l/2)."""
        if self.conditions == "separate":
            return self.mu_torsion if self.mu_torsion is not None else self.mu * self.ly / 6.0
        return self.mu * self.ly / 2.0

    def inequalities(self) -> tuple[np.ndarray, np.ndarray]:
        """``C f ≤ d`` of the end-point pyramids (the class docstring's rows), in [Fx Fy Fz Mx Mz]."""
        if not self.unilateral or self.conditions == "separate":
            return super().inequalities()
        fmin, fmax = self.normal_bounds()
        l = self.ly
        N = self.pyramid_sides
        mu_in = self.mu * math.cos(math.pi / N)
        # each end's quantities as rows over the wrench: x_e, n_e (and Fy for the split)
        x = {"a": np.array([0.5, 0, 0, 0, 1 / l]), "b": np.array([0.5, 0, 0, 0, -1 / l])}
        nn = {"a": np.array([0, 0, -0.5, 1 / l, 0]), "b": np.array([0, 0, -0.5, -1 / l, 0])}
        Fy = np.array([0.0, 1, 0, 0, 0])
        # face i of end e: cos θ x_e + sin θ s_e − μ_in n_e ≤ 0, s_a = s, s_b = Fy − s; kept as
        # (g over the wrench, coefficient σ of s)
        zero, up, low = [], [], []
        for i in range(N):
            th = 2 * math.pi * i / N + self.pyramid_phase
            c, sn = math.cos(th), math.sin(th)
            if abs(sn) < 1e-12:
                sn = 0.0
            if abs(c) < 1e-12:
                c = 0.0
            for e, g, sig in (("a", c * x["a"] - mu_in * nn["a"], sn), ("b", c * x["b"] + sn * Fy - mu_in * nn["b"], -sn)):
                (zero if sig == 0 else up if sig > 0 else low).append((g, sig))
        rows = [g for g, _ in zero]
        # Fourier–Motzkin: g_u + σ_u s ≤ 0 (σ_u > 0) and g_l + σ_l s ≤ 0 (σ_l < 0) hold for some s
        # iff −σ_l g_u + σ_u g_l ≤ 0
        rows += [-sl * gu + su * gl for gu, su in up for gl, sl in low]
        # N even with faces symmetric about the x axis (phase a multiple of π/N): each end's rows
        # in x alone (from opposite or mirrored faces) already give n_e ≥ 0
        k = self.pyramid_phase * N / math.pi
        even = N % 2 == 0 and abs(k - round(k)) < 1e-9
        kept: list[np.ndarray] = []
        for r in rows:
            scale = np.abs(r[:3]).max()
            if not scale > 1e-12:
                scale = np.abs(r).max()
            r = r / scale
            if even and not r[0] and not r[1] and not r[4]:  # a bare n_e ≥ 0 row: implied
                continue
            if not any(np.allclose(r, k, atol=1e-12) for k in kept):
                kept.append(r)
        C = np.vstack([np.array([0, 0, 1.0, 0, 0]), np.array([0, 0, -1.0, 0, 0])] + kept)
        d = np.concatenate([[-fmin, fmax], np.zeros(len(kept))])
        return C, d

    def margin_constants(self):
        """The float formula of :meth:`margins` (``line_end_margins`` with this line's length),
        for :func:`wbc.result.contact_margins`; None for a bilateral line."""
        if not self.unilateral or type(self).normal_bounds is not Contact.normal_bounds:
            return None
        if self.conditions == "separate":
            return 0.0, self.ly / 2, self._torsion()
        return functools.partial(line_end_margins, self.ly)

    def margins(self, f) -> dict[str, float]:
        """Exact conditions of the line with circular cones at its end points (≥ 0 = held).

        ``normal``: n − f_min. ``cop_y``: n l/2 − |Mx| = l · min(n_a, n_b) (both ends pushing).
        ``friction_a`` / ``friction_b``: μ n_e − |f_ex| at the end y = −l/2 / +l/2. ``friction``:
        r_a + r_b − |Fy| with r_e = √((μ n_e)² − f_ex²), the most of Fy the two ends' cones can
        take beside their fixed f_ex (a split f_ay + f_by = Fy with √(f_ex² + f_ey²) ≤ μ n_e
        exists iff this and the two end margins are ≥ 0). ``friction_use``: the smallest factor
        on μ at which the wrench is realisable (1: on the cones' boundary; inf when an end pulls).
        """
        f = np.asarray(f, dtype=float)
        if f.shape != (self.dim,):
            raise DimensionError(f"{self.name}: force must have {self.dim} components {self.component_names}, "
                                 f"got shape {f.shape}")
        if not self.unilateral or self.conditions == "separate":
            return super().margins(f)
        return line_end_margins(self.ly, f.tolist(), self.activation, self.f_min, self.mu)

    def __repr__(self):
        extra = "" if self.conditions == "end_points" else f", conditions={self.conditions!r}"
        return f"LineContact({self.frame!r}, ly={self.ly}, mu={self.mu}{extra})"


def _line_use(xa: float, xb: float, y: float, na: float, nb: float) -> float:
    """The smallest u ≥ 0 with |x_e| ≤ u n_e and |y| ≤ √(u²n_a² − x_a²) + √(u²n_b² − x_b²)
    (n_a, n_b ≥ 0): the end-point cones' friction coefficient the wrench needs. The right side
    g(u) + |y| is concave and increasing in u from u₀ = max |x_e|/n_e, and ≥ u n − |x_a| − |x_b|
    there, so the root lies in [u₀, (|y| + |x_a| + |x_b|)/n]: Newton's steps from the right end
    (a concave increasing g: each step lands at or left of the root, then climbs to it), kept
    inside the bracket by bisection."""
    n = na + nb
    if not n > 0:
        return math.inf
    xa, xb, y = abs(xa), abs(xb), abs(y)
    # an end unloaded to round-off (a QP's answer on its bound): its normal and x forces are
    # zero, not a ratio of two round-off errors
    eps = 1e-9 * n
    if na < eps and xa < eps:
        na = xa = 0.0
    if nb < eps and xb < eps:
        nb = xb = 0.0
    lo = 0.0
    if xa > 0:
        if not na > 0:
            return math.inf
        lo = xa / na
    if xb > 0:
        if not nb > 0:
            return math.inf
        lo = max(lo, xb / nb)
    na2, nb2, xa2, xb2 = na * na, nb * nb, xa * xa, xb * xb
    A = math.sqrt(max(lo * lo * na2 - xa2, 0.0))
    B = math.sqrt(max(lo * lo * nb2 - xb2, 0.0))
    if A + B >= y:
        return lo
    hi = max(lo, (y + xa + xb) / n)
    u = hi
    tol = 1e-14 * (hi + 1e-300)
    for _ in range(100):
        A = math.sqrt(max(u * u * na2 - xa2, 0.0))
        B = math.sqrt(max(u * u * nb2 - xb2, 0.0))
        g = A + B - y
        if g >= 0:
            hi = u
        else:
            lo = u
        if hi - lo <= tol or g == 0:
            break
        # dA/du = u n_a²/A: infinite where A starts (u = |x_a|/n_a), 0 for an unloaded end
        dg = (u * na2 / A if A > 0 else math.inf if na > 0 else 0.0) + \
            (u * nb2 / B if B > 0 else math.inf if nb > 0 else 0.0)
        step = u - g / dg
        if abs(step - u) <= tol:  # converged from the left (g < 0 by round-off only)
            return step
        u = step if lo < step < hi else 0.5 * (lo + hi)
    return hi


def line_end_margins(ly: float, f, activation: float, f_min: float, mu: float) -> dict[str, float]:
    """:meth:`LineContact.margins` on plain floats: ``f`` = [Fx, Fy, Fz, Mx, Mz] (a list),
    the contact's activation, f_min and μ as read at the step."""
    fx, fy, fz, mx, mz = f
    n = -fz
    na, nb = 0.5 * n + mx / ly, 0.5 * n - mx / ly
    xa, xb = 0.5 * fx + mz / ly, 0.5 * fx - mz / ly
    ca, cb = mu * na, mu * nb
    ra = math.sqrt(max(ca * ca - xa * xa, 0.0)) if ca > 0 else 0.0
    rb = math.sqrt(max(cb * cb - xb * xb, 0.0)) if cb > 0 else 0.0
    if activation != 1.0:
        f_min = min(max(activation, 0.0), 1.0) * f_min  # normal_bounds()[0]
    tol = -1e-9 * abs(n)
    use = _line_use(xa, xb, fy, na, nb) / mu if na >= tol and nb >= tol else math.inf
    return {
        "normal": n - f_min,
        "friction": ra + rb - abs(fy),
        "friction_use": use,
        "cop_y": n * 0.5 * ly - abs(mx),
        "friction_a": ca - abs(xa),
        "friction_b": cb - abs(xb),
    }


class PointContact(Contact):
    """Point contact, Fig. 2(a): 3 constrained DoF, forces only."""

    rows = _POINT_ROWS
    component_names = ("Fx", "Fy", "Fz")
    kind = "point"


def split_forces(contacts, f) -> dict[str, np.ndarray]:
    """Stacked f_c → {contact name: its block}."""
    out, i = {}, 0
    for c in contacts:
        out[c.name] = np.asarray(f[i : i + c.dim])
        i += c.dim
    return out


