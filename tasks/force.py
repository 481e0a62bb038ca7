"""Contact-force tasks: desired values of chosen contact-force components (§III-C, §V-A, §V-E).

Forces follow the contacts' convention: f_c is the force of the robot on the environment.
"""

from __future__ import annotations

import math

import numpy as np

from wbc.exceptions import WbcError

from .base import ForceTask, _vec, contact_offset


class ContactForceTask(ForceTask):
    """Desired values for selected components of one contact's force.

    ``ContactForceTask(hand_contact, {"Fz": -20.0})`` asks the hand to push 20 N along the
    contact normal (f_c is robot-on-environment, so pushing is F_z < 0).

    **Force feedback** (optional; off by default: the desired force is the target, a pure
    feed-forward that trusts the rigid-contact model of eq. (2)). With ``kp_force`` or
    ``ki_force`` > 0 and the measured force given at every control step
    (:meth:`set_measured`, the same components and convention), the rows ask instead for

        f_d = f* + k_p e + k_i ∫ e dt,     e = f* − f̂,

    per component: f* the target, f̂ the measured force low-passed with time constant
    ``filter_tau`` [s] (f̂ ← f̂ + dt/(τ + dt) (f_m − f̂); 0: unfiltered). The integral term is
    clamped to ±``integral_limit`` [N] (anti-windup; default 0.5 |f*| at each step), and f_d
    keeps the target's sign (a push is never turned into a pull). When the plant's contact is
    softer or rubs differently from the controller's model, the measured force drifts from the
    feed-forward one: the proportional term reacts to the error within a control step, the
    integral one removes its mean. Before the first measurement, and after :meth:`reset_feedback`,
    f_d = f*."""

    def __init__(self, contact, targets: dict[str, float], *, name=None, kp_force: float = 0.0, ki_force: float = 0.0,
                 filter_tau: float = 0.0, integral_limit: float | None = None, **kwargs):
        names = getattr(contact, "component_names", None)
        if names is None:
            raise WbcError("ContactForceTask needs a Contact object")
        for comp in targets:
            if comp not in names:
                raise WbcError(f"{contact.name} has no force component {comp!r}; components: {names}")
        for label, value in (("kp_force", kp_force), ("ki_force", ki_force), ("filter_tau", filter_tau)):
            if not (math.isfinite(value) and value >= 0):
                raise WbcError(f"ContactForceTask: {label} must be finite and >= 0, got {value}")
        if integral_limit is not None and not (math.isfinite(integral_limit) and integral_limit >= 0):
            raise WbcError(f"ContactForceTask: integral_limit must be finite and >= 0, got {integral_limit}")
        super().__init__(name or f"{contact.name}_force", len(targets), **kwargs)
        self.contact = contact
        self.components = list(targets)
        self.target = _vec(f"{self.name} target", [targets[c] for c in self.components], len(self.components))
        self.kp_force, self.ki_force = float(kp_force), float(ki_force)
        self.filter_tau = float(filter_tau)
        self.integral_limit = None if integral_limit is None else float(integral_limit)
        self.reset_feedback()

    @property
    def feedback(self) -> bool:
        """Whether the force-feedback law is on (a gain > 0)."""
        return self.kp_force > 0 or self.ki_force > 0

    def reset_feedback(self) -> None:
        """Forget the measurements and the integral (e.g. when the contact is made again)."""
        self.measured = None  # f̂, the filtered measurement
        self.integral = np.zeros(len(self.components))  # k_i ∫ e dt [N]

    def set_target(self, targets: dict[str, float]) -> None:
        self.target = np.array([float(targets.get(c, t)) for c, t in zip(self.components, self.target)])

    def set_measured(self, measured: dict[str, float], dt: float) -> None:
        """The contact's measured force components (robot on environment, as the target), the
        control period ``dt`` [s]: updates f̂ and the integral of the feedback law."""
        f = np.array([float(measured[c]) for c in self.components])
        if not np.all(np.isfinite(f)) or not (math.isfinite(dt) and dt > 0):
            raise WbcError(f"{self.name}: measured force {f} and dt {dt} must be finite (dt > 0)")
        if self.measured is None or self.filter_tau == 0:
            self.measured = f
        else:
            self.measured = self.measured + dt / (self.filter_tau + dt) * (f - self.measured)
        if self.ki_force:
            e = self.target - self.measured
            lim = 0.5 * np.abs(self.target) if self.integral_limit is None else self.integral_limit
            self.integral = np.clip(self.integral + self.ki_force * e * dt, -lim, lim)

    def desired(self) -> np.ndarray:
        """f_d of the feedback law (the target itself without feedback or measurement)."""
        if not self.feedback or self.measured is None:
            return self.target
        fd = self.target + self.kp_force * (self.target - self.measured) + self.integral
        # never the opposite sign of the target (a unilateral contact's push stays a push)
        return np.where(self.target * fd < 0, 0.0, fd)

    def contacts_needed(self) -> tuple:
        return (self.contact,)

    def rows(self, robot, contacts):
        off = contact_offset(contacts, self.contact)
        G = np.zeros((self.dim, sum(c.dim for c in contacts)))
        for i, comp in enumerate(self.components):
            G[i, off + self.contact.component_names.index(comp)] = 1.0
        return G, self.desired()


def _orthonormal_complement(a) -> tuple:
    """Two unit vectors orthogonal to the unit vector ``a`` and to each other (as two
    3-tuples), in plain floats: NumPy's per-call cost dominates on 3-vectors."""
    ax, ay, az = float(a[0]), float(a[1]), float(a[2])
    hx, hy = (1.0, 0.0) if abs(ax) < 0.9 else (0.0, 1.0)
    d = ax * hx + ay * hy
    e1x, e1y, e1z = hx - ax * d, hy - ay * d, -az * d
    n = math.sqrt(e1x * e1x + e1y * e1y + e1z * e1z)
    e1x, e1y, e1z = e1x / n, e1y / n, e1z / n
    return (e1x, e1y, e1z), (ay * e1z - az * e1y, az * e1x - ax * e1z, ax * e1y - ay * e1x)


class FootMomentTask(ForceTask):
    """Internal-force control of §V-A for two plane foot contacts.

    In double support 12 − 6 = 6 contact-force DoF do not affect motion. This task sets the
    moments on both feet to zero except about the axis joining the two foot centres: for each
    foot, the two moment components orthogonal to that axis are zero, a 4-DoF condition
    (the moments are then used only for forward/backward balance)."""

    def __init__(self, left_contact, right_contact, *, name: str = "foot_moments", **kwargs):
        for c in (left_contact, right_contact):
            if getattr(c, "kind", None) != "plane":
                raise WbcError(f"FootMomentTask needs plane contacts, got {c!r}")
        super().__init__(name, 4, **kwargs)
        self.left, self.right = left_contact, right_contact

    def rows(self, robot, contacts):
        # plain floats on 3-vectors and 3×3 rotations (the soles' placements as the robot's
        # per-state lists, shared with FootShearTask), G filled entry by entry: NumPy's
        # per-call cost dominates at this size
        (lx, ly, lz), Rl = robot.frame_pose_lists(self.left.frame_id(robot))
        (rx, ry, rz), Rr = robot.frame_pose_lists(self.right.frame_id(robot))
        dx, dy, dz = lx - rx, ly - ry, lz - rz
        n = math.sqrt(dx * dx + dy * dy + dz * dz)
        dx, dy, dz = dx / n, dy / n, dz / n
        G = np.zeros((4, sum(c.dim for c in contacts)))
        r = 0
        for contact, R in ((self.left, Rl), (self.right, Rr)):
            (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R
            # the foot-to-foot axis in this foot's frame, Rᵀ a
            a = (r00 * dx + r10 * dy + r20 * dz, r01 * dx + r11 * dy + r21 * dz, r02 * dx + r12 * dy + r22 * dz)
            off = contact_offset(contacts, contact) + 3
            e1, e2 = _orthonormal_complement(a)  # two unit vectors ⟂ a
            row1, row2 = G[r], G[r + 1]
            row1[off], row1[off + 1], row1[off + 2] = e1
            row2[off], row2[off + 1], row2[off + 2] = e2
            r += 2
        return G, np.zeros(4)

    def contacts_needed(self) -> tuple:
        return (self.left, self.right)

    def __repr__(self):
        return f"FootMomentTask({self.left.name!r}, {self.right.name!r})"


class FootShearTask(ForceTask):
    """Internal-force control of double support (§V-A), the tangential part: the soles share
    the horizontal tangential force in proportion to their normal loads (the same friction
    use): for e = a (the foot-to-foot axis) and e = a⊥ (horizontal, across it),
    n_R eᵀF_L − n_L eᵀF_R = 0 (2 rows, divided by n_L + n_R).

    Along a, the feet can squeeze (or pull apart) the ground without any effect on the motion,
    and nothing else in the QP fixes that internal force; across a, opposite forces make a yaw
    couple that the soles' torsion moments can replace. Left to itself the QP asks a lightly
    loaded sole, just landed, for a large shear (with the hand's push and friction on the
    glass, up to its whole friction pyramid) and the sole slides. The loads (n_L, n_R) are those
    of the previous control step (``loads``, set by the behaviour from the controller's last
    result): the condition is bilinear in the forces, this makes it linear. A soft, low-weight
    task: the motion tasks keep the net force and moment they need."""

    def __init__(self, left_contact, right_contact, *, name: str = "foot_shear", **kwargs):
        super().__init__(name, 2, **kwargs)
        self.left, self.right = left_contact, right_contact
        self.loads = (1.0, 1.0)

    def rows(self, robot, contacts):
        G = np.zeros((2, sum(c.dim for c in contacts)))
        (lx, ly, _), Rl = robot.frame_pose_lists(self.left.frame_id(robot))
        (rx, ry, _), Rr = robot.frame_pose_lists(self.right.frame_id(robot))
        ax, ay = lx - rx, ly - ry
        n = max(math.sqrt(ax * ax + ay * ay), 1e-9)
        ax, ay = ax / n, ay / n  # e₁ = (ax, ay, 0) along the axis, e₂ = (−ay, ax, 0) across it
        n_l, n_r = (max(float(x), 0.0) for x in self.loads)
        total = max(n_l + n_r, 1e-9)
        row1, row2 = G[0], G[1]
        for contact, R, coef in ((self.left, Rl, n_r / total), (self.right, Rr, -n_l / total)):
            (r00, r01, r02), (r10, r11, r12), _ = R
            off = contact_offset(contacts, contact)
            # coef · eᵀ R [Fx Fy Fz] for e = e₁, e₂
            row1[off], row1[off + 1], row1[off + 2] = (coef * (ax * r00 + ay * r10), coef * (ax * r01 + ay * r11),
                                                       coef * (ax * r02 + ay * r12))
            row2[off], row2[off + 1], row2[off + 2] = (coef * (ax * r10 - ay * r00), coef * (ax * r11 - ay * r01),
                                                       coef * (ax * r12 - ay * r02))
        return G, np.zeros(2)

    def contacts_needed(self) -> tuple:
        return (self.left, self.right)

    def __repr__(self):
        return f"FootShearTask({self.left.name!r}, {self.right.name!r})"
