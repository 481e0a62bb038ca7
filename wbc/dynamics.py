"""Contact-consistent dynamics, §II of Park & Khatib (2006), eq. (4)–(18).

Notation (paper's): A joint-space inertia, b Coriolis/centrifugal, g gravity, Γ = Sᵀ Γ^k the
generalized torque, J_c the stacked contact Jacobian (each block in its contact frame), f_c
the force of the robot on the environment (eq. (2): A q̈ + b + g + J_cᵀ f_c = Γ).

With a rigid, stationary environment (ẍ_c = 0), eq. (9)–(12) give

    f_c = J̄_cᵀ Γ − μ_c − p_c,            q̈ = A⁻¹ ((I − P_c) Γ − b − g − h_c),

which this module writes as  q̈ = M Γ + q̈₀  with  M = A⁻¹ (I − P_c)  (symmetric, positive
semi-definite, M J_cᵀ = 0) and the bias  q̈₀ = −A⁻¹(b + g) + (J_c A⁻¹)ᵀ (μ_c + p_c).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from scipy.linalg.lapack import dpotrf as _dpotrf
from scipy.linalg.lapack import dtrtri as _dtrtri

from .exceptions import SingularContactError, SingularTaskError, check_vector

#: Relative threshold on the Cholesky pivots of J_c A⁻¹ J_cᵀ below which Λ_c is declared
#: not to exist (a rank-deficient contact set).
CONTACT_RANK_TOL = 1e-9


class ContactDynamics:
    """Quantities of eq. (4)–(12) at one state, for one ordered set of contacts.

    Attributes: ``Jc`` (m_c×n), ``Jc_drift`` (J̇_c q̇), ``Ainv``, ``Jcbar_T`` (8, J̄_cᵀ = Λ_c J_c
    A⁻¹, m_c×n), ``f_bias`` = μ_c + p_c (6)–(7), ``M`` = A⁻¹(I − P_c), ``qdd0`` the bias
    acceleration, ``Mnle`` = M (b + g), ``Ui`` = U⁻¹ for the Cholesky factor Λ_c⁻¹ = UᵀU, and
    ``contacts`` (their order fixes the stacking of f_c). ``Lambda_c`` (5), ``mu_c`` (6),
    ``p_c`` (7), ``P_c`` (11) and ``h_c`` (12) are computed from these when read.
    """

    __slots__ = ("Jc", "Jc_drift", "Ainv", "Ui", "Jcbar_T", "f_bias", "M", "qdd0", "Mnle", "contacts", "nle", "g", "_Lc")

    def __init__(self, Jc, Jc_drift, Ainv, Ui, Jcbar_T, f_bias, M, qdd0, Mnle, contacts, nle, g):
        self.Jc, self.Jc_drift, self.Ainv, self.Ui = Jc, Jc_drift, Ainv, Ui
        self.Jcbar_T, self.f_bias, self.M, self.qdd0, self.Mnle = Jcbar_T, f_bias, M, qdd0, Mnle
        self.contacts, self.nle, self.g = contacts, nle, g
        self._Lc = None

    @property
    def Lambda_c(self) -> np.ndarray:
        """Λ_c = (J_c A⁻¹ J_cᵀ)⁻¹ = U⁻¹U⁻ᵀ, eq. (5)."""
        if self._Lc is None:
            self._Lc = self.Ui @ self.Ui.T
        return self._Lc

    @property
    def b(self) -> np.ndarray:
        return self.nle - self.g

    @property
    def p_c(self) -> np.ndarray:
        """p_c = J̄_cᵀ g, eq. (7)."""
        return self.Jcbar_T @ self.g

    @property
    def mu_c(self) -> np.ndarray:
        """μ_c = J̄_cᵀ b − Λ_c J̇_c q̇, eq. (6)."""
        return self.f_bias - self.p_c

    @property
    def P_c(self) -> np.ndarray:
        """P_c = J_cᵀ J̄_cᵀ, eq. (11)."""
        return self.Jc.T @ self.Jcbar_T

    @property
    def h_c(self) -> np.ndarray:
        """h_c = −J_cᵀ (μ_c + p_c), eq. (12)."""
        return -self.Jc.T @ self.f_bias

    @property
    def n_contact(self) -> int:
        return self.Jc.shape[0]

    def contact_force(self, Gamma: np.ndarray) -> np.ndarray:
        """f_c = J̄_cᵀ Γ − μ_c − p_c, eq. (9) (Γ the full n-vector)."""
        return self.Jcbar_T @ Gamma - self.f_bias

    def acceleration(self, Gamma: np.ndarray) -> np.ndarray:
        """q̈ from the constrained equation of motion (10)."""
        return self.M @ Gamma + self.qdd0


def contact_dynamics(robot, contacts=()) -> ContactDynamics:
    """Eq. (4)–(12) at the robot's current state (call ``robot.update(q, v)`` first).

    With Λ_c⁻¹ = J_c A⁻¹ J_cᵀ = UᵀU (Cholesky) and X = U⁻ᵀ J_c A⁻¹, z = U⁻ᵀ J̇_c q̇:

        J̄_cᵀ = Λ_c J_c A⁻¹ = U⁻¹ X,    M = A⁻¹ − A⁻¹J_cᵀΛ_cJ_cA⁻¹ = A⁻¹ − XᵀX,
        μ_c + p_c = J̄_cᵀ(b + g) − Λ_c J̇_c q̇ = U⁻¹ (X (b + g) − z),
        q̈₀ = −A⁻¹(b + g) + (J_cA⁻¹)ᵀ(μ_c + p_c) = −M (b + g) − Xᵀ z,

    (Λ_c itself is formed only when read).

    Raises :class:`SingularContactError` when J_c A⁻¹ J_cᵀ is singular (Λ_c of (5) does not
    exist), naming the contacts.
    """
    contacts = tuple(contacts)
    Ainv = robot.Ainv
    nle = robot.nle
    n = robot.nv
    if not contacts:
        empty = np.zeros((0, n))
        Mnle = Ainv @ nle
        return ContactDynamics(empty, np.zeros(0), Ainv, np.zeros((0, 0)), empty, np.zeros(0), Ainv.copy(), -Mnle,
                               Mnle, contacts, nle, robot.g)
    if len(contacts) == 1:
        Jc = contacts[0].jacobian(robot)
        drift = contacts[0].drift(robot)
    else:
        Jc = np.concatenate([c.jacobian(robot) for c in contacts])
        drift = np.concatenate([c.drift(robot) for c in contacts])
    m = Jc.shape[0]
    JcAinv = Jc @ Ainv
    Lc_inv = JcAinv @ Jc.T
    # Cholesky Λ_c⁻¹ = UᵀU by LAPACK directly: scipy's cho_factor adds checks and copies that
    # cost more than the factorisation of so small a matrix
    U, info = _dpotrf(Lc_inv, lower=0, clean=1, overwrite_a=1)
    piv = U.diagonal().tolist()  # a Cholesky factor's diagonal is positive
    if info != 0 or min(piv) ** 2 < CONTACT_RANK_TOL * max(piv) ** 2:
        rank = np.linalg.matrix_rank(Jc)
        names = ", ".join(f"{c.name} ({c.kind})" for c in contacts)
        raise SingularContactError(
            f"contact Jacobian is rank-deficient (rank {rank} < {m} rows): Λ_c does not exist for [{names}]"
        ) from None
    # U⁻¹ (m × m) and products, not LAPACK's triangular solves: OpenBLAS may thread dtrsm
    # even at this size, which costs milliseconds on a loaded machine
    Ui = _dtrtri(U, lower=0)[0]
    UiT = Ui.T
    X = UiT @ JcAinv
    z = UiT @ drift
    w = X @ nle
    w -= z
    Jcbar_T = Ui @ X  # eq. (8)
    f_bias = Ui @ w  # μ_c + p_c, eq. (6)–(7)
    M = X.T @ X
    np.subtract(Ainv, M, out=M)
    Mnle = M @ nle
    qdd0 = X.T @ z
    np.negative(qdd0, out=qdd0)
    qdd0 -= Mnle
    return ContactDynamics(Jc, drift, Ainv, Ui, Jcbar_T, f_bias, M, qdd0, Mnle, contacts, nle, robot.g)


def constrained_dynamics(robot, q, v, tau_k, contacts=()) -> tuple[np.ndarray, np.ndarray]:
    """(q̈, f_c) of eq. (9)–(10) for actuated torques τ^k, f_c stacked in ``contacts`` order,
    each block in its contact frame (robot-on-environment convention). With no contacts this
    is plain forward dynamics, q̈ = A⁻¹(Sᵀτ^k − b − g)."""
    robot.update(q, v)
    Gamma = robot.tau_full(tau_k)
    cd = contact_dynamics(robot, contacts)
    return cd.acceleration(Gamma), cd.contact_force(Gamma)


@dataclass
class OperationalSpace:
    """Constrained operational-space dynamics of eq. (14)–(18): Λ ẍ + μ + p = F."""

    Lambda: np.ndarray
    Jbar_T: np.ndarray
    mu: np.ndarray
    p: np.ndarray


def operational_space(cd: ContactDynamics, J: np.ndarray, J_drift: np.ndarray) -> OperationalSpace:
    """Λ = [J A⁻¹(I − P_c) Jᵀ]⁻¹ (15), J̄ᵀ = Λ J A⁻¹(I − P_c) (16),
    μ = J̄ᵀ b − Λ J̇q̇ + Λ J A⁻¹ J_cᵀ Λ_c J̇_c q̇ (17), p = J̄ᵀ g (18)."""
    JM = J @ cd.M
    Linv = JM @ J.T
    try:
        chol = sla.cho_factor(Linv, check_finite=False)
    except np.linalg.LinAlgError:
        raise SingularTaskError(
            f"task Jacobian is singular in the constrained space: rank {np.linalg.matrix_rank(Linv)} < {J.shape[0]}"
        ) from None
    Lam = sla.cho_solve(chol, np.eye(J.shape[0]), check_finite=False)
    Jbar_T = Lam @ JM
    mu = Jbar_T @ cd.b - Lam @ J_drift
    if cd.n_contact:
        mu = mu + Lam @ (J @ cd.Ainv @ cd.Jc.T @ (cd.Lambda_c @ cd.Jc_drift))
    p = Jbar_T @ cd.g
    return OperationalSpace(Lam, Jbar_T, mu, p)


__all__ = ["ContactDynamics", "contact_dynamics", "constrained_dynamics", "OperationalSpace", "operational_space", "check_vector"]
