"""The static contact-force distribution of a key posture, the climb's internal-force targets
(§III end, §V-A; docs/ladder.md: references)."""

from __future__ import annotations

import numpy as np

from contacts import stack_inequalities
from wbc.qp_problem import QPProblem
from wbc.solvers import make_backend


def static_distribution(robot, q, contacts) -> dict:
    """{contact name: force} holding the robot still at ``q`` on ``contacts`` (each at full
    activation) with the least torque relative to each joint's limit: the QP

        min Σ (τ_i / τ_max,i)² + 10⁻⁶ ‖f‖²  over f,  τ = g + J_cᵀ f at rest,
        the base's rows of g + J_cᵀ f = 0, the contacts' conditions, |τ_i| ≤ τ_max,i.

    Empty if the QP has no solution. Leaves ``robot`` updated at (q, 0)."""
    saved = [c.activation for c in contacts]
    for c in contacts:
        c.activation = 1.0
    robot.update(q, np.zeros(robot.nv))
    Jc = np.vstack([c.jacobian(robot) for c in contacts])
    C, d = stack_inequalities(contacts)
    for c, a in zip(contacts, saved):
        c.activation = a
    JTa, ga = Jc.T[6:], robot.g[6:]
    lim = np.where(np.isfinite(robot.torque_limits), robot.torque_limits, 1e6)
    D2 = 1.0 / lim**2
    H = JTa.T @ (D2[:, None] * JTa) + 1e-6 * np.eye(Jc.shape[0])
    gv = JTa.T @ (D2 * ga)
    Cb = np.vstack([C, JTa, -JTa])
    ub = np.concatenate([d, lim - ga, lim + ga])
    scale = H.shape[0] / np.trace(H)
    # DAQP (exact active set): ProxSuite's answer to this ill-conditioned QP changes in the
    # last digits from one process to the next (its SIMD reductions depend on where the heap
    # puts its arrays), and the closed loop amplifies a 1e-13 N difference in these force
    # targets into a different climb
    problem = QPProblem(H=H * scale, g=gv * scale, A=Jc.T[:6], b=-robot.g[:6], C=Cb, u=ub)
    sol = make_backend("daqp").solve(problem)
    out = {}
    if sol.ok:
        i = 0
        for c in contacts:
            out[c.name] = sol.x[i:i + c.dim].copy()
            i += c.dim
    return out
