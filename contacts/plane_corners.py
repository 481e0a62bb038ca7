"""The contact wrench cone of a rectangle: a plane contact as friction pyramids at its corners.

Caron, Pham, Nakamura, "Stability of surface contacts for humanoid robots: closed-form
formulae of the contact wrench cone for rectangular support areas", ICRA 2015. A wrench a
rectangular sole can give is a sum of Coulomb point forces on the rectangle, and any such sum is
one of forces at the four corners p = (±X, ±Y, 0) (X, Y the half length and half width). With
4-sided pyramids |f_x|, |f_y| ≤ μ n_i at the corners, the wrench set is, in this package's
convention (``f_c`` = [Fx Fy Fz Mx My Mz] the robot applies to the environment, n = −Fz):

    |Fx| ≤ μ n,   |Fy| ≤ μ n,   |Mx| ≤ Y n,   |My| ≤ X n,
    Mz ≤ μ(X + Y) n − |Y Fx − μ Mx| − |X Fy − μ My|,
    −Mz ≤ μ(X + Y) n − |Y Fx + μ Mx| − |X Fy + μ My|,

16 rows besides the normal bounds. The two torsion rows are where it differs from Fig. 2's
separate |Mz| ≤ μ' n: with the CoP at an edge (|My| = X n) the torsion the sole can take falls
to what the friction at that edge's two corners gives, and shear used for Fx or Fy is not
available for Mz. μ here is the pyramid's, μ cos(π/4) for a cone of coefficient μ (inscribed).
"""

from __future__ import annotations

import math

import numpy as np


def corner_rows(hx: float, hy: float, mu_in: float) -> np.ndarray:
    """The 8 torsion rows ``r · f ≤ 0`` of the rectangle's wrench cone (module docstring), over
    [Fx Fy Fz Mx My Mz]; ``mu_in`` the corners' pyramid coefficient."""
    rows = []
    for sz in (1.0, -1.0):  # Mz ≤ ... then −Mz ≤ ...
        for s1 in (1.0, -1.0):
            for s2 in (1.0, -1.0):
                # sz Mz + s1 (Y Fx − sz μ Mx) + s2 (X Fy − sz μ My) − μ(X+Y) n ≤ 0, n = −Fz
                rows.append([s1 * hy, s2 * hx, mu_in * (hx + hy), -sz * s1 * mu_in, -sz * s2 * mu_in, sz])
    return np.array(rows)


def corner_torsion_margin(hx: float, hy: float, mu_in: float, f) -> float:
    """How far [Fx Fy Fz Mx My Mz] (a sequence of floats) is inside the two torsion bounds of
    the corner pyramids [N·m] (≥ 0: held): min(τ_max − Mz, Mz − τ_min)."""
    fx, fy, fz, mx, my, mz = f
    n = -fz
    reach = mu_in * (hx + hy) * n
    upper = reach - abs(hy * fx - mu_in * mx) - abs(hx * fy - mu_in * my) - mz
    lower = reach - abs(hy * fx + mu_in * mx) - abs(hx * fy + mu_in * my) + mz
    return min(upper, lower)


def plane_corner_margins(hx: float, hy: float, f, activation: float, f_min: float, mu: float) -> dict[str, float]:
    """:meth:`PlaneContact.margins` with ``conditions="corners"`` on plain floats: the generic
    margins (normal, circular friction cone, CoP) with ``torsion`` the corner pyramids' bound."""
    fx, fy, fz, mx, my, mz = f
    n = -fz
    ft = math.hypot(fx, fy)
    if activation != 1.0:
        f_min = min(max(activation, 0.0), 1.0) * f_min  # normal_bounds()[0]
    return {
        "normal": n - f_min,
        "friction": mu * n - ft,
        "friction_use": ft / (mu * n) if n > 0 else math.inf,
        "cop_y": n * hy - abs(mx),
        "cop_x": n * hx - abs(my),
        "torsion": corner_torsion_margin(hx, hy, mu * math.cos(math.pi / 4), f),
    }
