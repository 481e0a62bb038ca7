"""The jump's phase plan: the phases, the shape keys of a robot's description, and the quintics
of the CoM height (squat, push-off, landing, recovery are each one quintic in time).

See docs/behaviours.md, "Jumping: the design". Units: m, s.
"""

from __future__ import annotations

import numpy as np

#: The jump's shape a robot's description gives in ``[jump]`` [m, s].
JUMP_KEYS = ("squat", "takeoff_extension", "push_s", "land_extension")

PHASES = ("stand", "squat", "push", "flight", "landing", "recover")


def quintic(T: float, p0, v0, a0, p1, v1, a1) -> np.ndarray:
    """Coefficients c₀…c₅ of the quintic with the given position, velocity and acceleration
    at t = 0 and t = T."""
    A = np.array([
        [1, 0, 0, 0, 0, 0], [0, 1, 0, 0, 0, 0], [0, 0, 2, 0, 0, 0],
        [1, T, T**2, T**3, T**4, T**5], [0, 1, 2 * T, 3 * T**2, 4 * T**3, 5 * T**4],
        [0, 0, 2, 6 * T, 12 * T**2, 20 * T**3],
    ], dtype=float)
    return np.linalg.solve(A, np.array([p0, v0, a0, p1, v1, a1], dtype=float))


def eval_quintic(c: np.ndarray, T: float, t: float) -> tuple[float, float, float]:
    """(p, v, a) of the quintic at t, clamped to [0, T] (held at the end state, with its
    velocity and acceleration, beyond T)."""
    t = min(max(t, 0.0), T)
    p = c[0] + t * (c[1] + t * (c[2] + t * (c[3] + t * (c[4] + t * c[5]))))
    v = c[1] + t * (2 * c[2] + t * (3 * c[3] + t * (4 * c[4] + t * 5 * c[5])))
    a = 2 * c[2] + t * (6 * c[3] + t * (12 * c[4] + t * 20 * c[5]))
    return float(p), float(v), float(a)
