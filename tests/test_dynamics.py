"""Contact-consistent dynamics of §II (eq. (4)–(18)) against independent references.

References: ``pin.constraintDynamics`` (rigid 3D/6D constraints), a direct KKT solve written
here (line contacts: Pinocchio has no 5D constraint), ``pin.aba`` with external forces, and
finite differences of the simulated accelerations / of J(q(t)) q̇ along integrated paths.
"""
import os
import sys

import numpy as np
import pinocchio as pin
import pytest

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from contacts import LineContact, PlaneContact, PointContact  # noqa: E402
from tests.reference import (  # noqa: E402
    com_acceleration,
    forward_dynamics_with_contact_forces,
    frame_acceleration,
    kkt_constraint_dynamics,
    pinocchio_constraint_dynamics,
    random_state,
)
from wbc import constrained_dynamics, contact_dynamics, load_robot, operational_space  # noqa: E402
from wbc.robot import LOCAL, WORLD_ALIGNED  # noqa: E402

N_STATES = 10
REL = 1e-8


def rel_err(a, b):
    return np.linalg.norm(np.asarray(a) - np.asarray(b)) / max(np.linalg.norm(b), 1e-12)


@pytest.fixture(scope="module")
def talos():
    return load_robot("talos")


@pytest.fixture(scope="module")
def g1():
    return load_robot("g1")


def _contacts(robot, case):
    left = PlaneContact("left_sole_link", lx=0.21, ly=0.13, name="left")
    right = PlaneContact("right_sole_link", lx=0.21, ly=0.13, name="right")
    if case == "double":
        cs = [left, right]
    elif case == "single":
        cs = [left]
    elif case == "sole+hand":
        cs = [left, PointContact("gripper_left_base_link", name="hand")]
    elif case == "line+plane":
        cs = [LineContact("left_sole_link", ly=0.13, name="left_line"), right]
    elif case == "line":
        cs = [LineContact("left_sole_link", ly=0.13, name="left_line")]
    else:  # pragma: no cover
        raise ValueError(case)
    return [c.bind(robot) for c in cs]


def _random_torque(robot, rng, scale=40.0):
    return scale * rng.standard_normal(robot.k)


# ------------------------------------------------------------------ (9)–(10) vs references
@pytest.mark.parametrize("case", ["double", "single", "sole+hand"])
def test_constrained_dynamics_matches_pinocchio(talos, case):
    """q̈ of (10) and f_c of (9) agree with pin.constraintDynamics to 1e-8 (relative) at
    10 random configurations with contact-consistent velocities (J_c q̇ = 0)."""
    rng = np.random.default_rng(11)
    contacts = _contacts(talos, case)
    for _ in range(N_STATES):
        q, v = random_state(talos, rng, contacts)
        tau = _random_torque(talos, rng)
        qdd, f = constrained_dynamics(talos, q, v, tau, contacts)
        qdd_ref, f_ref = pinocchio_constraint_dynamics(talos, q, v, tau, contacts)
        assert f.shape == (sum(c.dim for c in contacts),)
        assert rel_err(qdd, qdd_ref) < REL
        assert rel_err(f, f_ref) < REL
        # the reference really is constrained: the contacts do not accelerate
        Jc = np.vstack([c.jacobian(talos) for c in contacts])
        assert np.linalg.norm(Jc @ qdd_ref + np.concatenate([c.drift(talos) for c in contacts])) < 1e-8 * np.linalg.norm(qdd_ref)


@pytest.mark.parametrize("case", ["line+plane", "line"])
def test_line_contact_dynamics_matches_kkt(talos, case):
    """A LineContact (5 constrained DoF, rotation about the line free) against the KKT solve
    [A J_cᵀ; J_c 0][q̈; f_c] = [Γ − b − g; −J̇_c q̇] (paper's sign), 10 random states."""
    rng = np.random.default_rng(12)
    contacts = _contacts(talos, case)
    for _ in range(N_STATES):
        q, v = random_state(talos, rng, contacts)
        tau = _random_torque(talos, rng)
        qdd, f = constrained_dynamics(talos, q, v, tau, contacts)
        qdd_ref, f_ref = kkt_constraint_dynamics(talos, q, v, talos.S.T @ tau, contacts)
        assert f.shape == (sum(c.dim for c in contacts),)
        assert rel_err(qdd, qdd_ref) < REL
        assert rel_err(f, f_ref) < REL
    # the line leaves the rotation about its own axis (frame y) free: it does accelerate
    fid = talos.frame_id("left_sole_link")
    talos.update(q, v)
    wdot_y = (talos.frame_jacobian(fid, LOCAL) @ qdd + talos.frame_drift(fid, LOCAL))[4]
    assert abs(wdot_y) > 1e-3


def test_kkt_reference_matches_pinocchio(talos):
    """Sanity of the hand-written KKT reference itself on plane + point contacts."""
    rng = np.random.default_rng(13)
    contacts = _contacts(talos, "sole+hand")
    for _ in range(3):
        q, v = random_state(talos, rng, contacts)
        tau = _random_torque(talos, rng)
        qk, fk = kkt_constraint_dynamics(talos, q, v, talos.S.T @ tau, contacts)
        qp, fp = pinocchio_constraint_dynamics(talos, q, v, tau, contacts)
        assert rel_err(qk, qp) < REL and rel_err(fk, fp) < REL


def test_g1_double_support_matches_pinocchio(g1):
    rng = np.random.default_rng(14)
    contacts = [PlaneContact(g1.feet[s], lx=0.17, ly=0.05, name=s).bind(g1) for s in ("left", "right")]
    for _ in range(N_STATES):
        q, v = random_state(g1, rng, contacts)
        tau = _random_torque(g1, rng, 10.0)
        qdd, f = constrained_dynamics(g1, q, v, tau, contacts)
        qdd_ref, f_ref = pinocchio_constraint_dynamics(g1, q, v, tau, contacts)
        assert rel_err(qdd, qdd_ref) < REL
        assert rel_err(f, f_ref) < REL


def test_no_contact_is_aba(talos):
    """Empty contact set: f_c is empty and q̈ = pin.aba(q, v, Sᵀτ)."""
    rng = np.random.default_rng(15)
    data = talos.model.createData()
    for _ in range(3):
        q, v = random_state(talos, rng)
        tau = _random_torque(talos, rng)
        qdd, f = constrained_dynamics(talos, q, v, tau, ())
        assert f.shape == (0,)
        ref = pin.aba(talos.model, data, q, v, talos.S.T @ tau)
        assert rel_err(qdd, ref) < 1e-10
        cd = contact_dynamics(talos, ())
        assert cd.n_contact == 0 and cd.P_c.shape == (talos.nv, talos.nv) and not cd.P_c.any()
        assert np.allclose(cd.M, cd.Ainv)


# ---------------------------------------------------------- structure of (5)–(12)
def _crba(robot, q):
    d = robot.model.createData()
    A = pin.crba(robot.model, d, q)
    return np.triu(A) + np.triu(A, 1).T


@pytest.mark.parametrize("case", ["double", "single", "sole+hand", "line+plane"])
def test_projected_inertia_and_projector(talos, case):
    """M = A⁻¹(I − P_c): M J_cᵀ = 0, symmetric PSD of rank n − m_c and equal to the top-left
    block of the KKT inverse (own CRBA); P_c² = P_c, P_c J_cᵀ = J_cᵀ, J̄_cᵀ(I − P_c) = 0."""
    rng = np.random.default_rng(16)
    contacts = _contacts(talos, case)
    for _ in range(3):
        q, v = random_state(talos, rng, contacts)
        talos.update(q, v)
        cd = contact_dynamics(talos, contacts)
        M, Jc, P = cd.M, cd.Jc, cd.P_c
        n, mc = talos.nv, Jc.shape[0]
        scale = np.linalg.norm(M)
        assert np.linalg.norm(M @ Jc.T) < 1e-10 * scale * np.linalg.norm(Jc)
        assert np.linalg.norm(M - M.T) < 1e-10 * scale
        w = np.linalg.eigvalsh(0.5 * (M + M.T))
        assert w.min() > -1e-10 * w.max()
        assert np.sum(w > 1e-9 * w.max()) == n - mc
        A = _crba(talos, q)
        K = np.block([[A, Jc.T], [Jc, np.zeros((mc, mc))]])
        assert rel_err(M, np.linalg.inv(K)[:n, :n]) < 1e-8
        assert np.linalg.norm(P @ P - P) < 1e-9 * np.linalg.norm(P)
        assert np.linalg.norm(P @ Jc.T - Jc.T) < 1e-9 * np.linalg.norm(Jc)
        assert np.linalg.norm(cd.Jcbar_T @ (np.eye(n) - P)) < 1e-9 * np.linalg.norm(cd.Jcbar_T)
        # Λ_c of (5) and J̄_cᵀ of (8) from the own inertia
        Lc = np.linalg.inv(Jc @ np.linalg.solve(A, Jc.T))
        assert rel_err(cd.Lambda_c, Lc) < 1e-8
        assert rel_err(cd.Jcbar_T, Lc @ Jc @ np.linalg.inv(A)) < 1e-8


@pytest.mark.parametrize("case", ["double", "sole+hand"])
def test_constrained_equation_of_motion_10(talos, case):
    """(10): A q̈ + b + g + h_c = (I − P_c)Γ with q̈ from pin.constraintDynamics and A, b + g
    from an own CRBA / RNEA; h_c (12) = J_cᵀ f_c(Γ = 0) with the reference's f_c."""
    rng = np.random.default_rng(17)
    contacts = _contacts(talos, case)
    for _ in range(4):
        q, v = random_state(talos, rng, contacts)
        tau = _random_torque(talos, rng)
        Gamma = talos.S.T @ tau
        talos.update(q, v)
        cd = contact_dynamics(talos, contacts)
        hc, P = cd.h_c.copy(), cd.P_c.copy()
        d = talos.model.createData()
        A = _crba(talos, q)
        nle = pin.rnea(talos.model, d, q, v, np.zeros(talos.nv))
        qdd_ref, _ = pinocchio_constraint_dynamics(talos, q, v, tau, contacts)
        lhs = A @ qdd_ref + nle + hc
        assert rel_err(lhs, (np.eye(talos.nv) - P) @ Gamma) < 1e-8
        _, f0 = pinocchio_constraint_dynamics(talos, q, v, np.zeros(talos.k), contacts)
        assert rel_err(hc, cd.Jc.T @ f0) < 1e-8
        # with Γ = 0 the contacts stay still: J_c A⁻¹(b + g + h_c) = J̇_c q̇
        assert rel_err(cd.Jc @ np.linalg.solve(A, nle + hc), cd.Jc_drift) < 1e-7


@pytest.mark.parametrize("case", ["double", "sole+hand", "line"])
def test_contact_space_identity_4(talos, case):
    """(4): Λ_c ẍ_c + μ_c + p_c + f_c = J̄_cᵀ Γ. Checked (a) for the constrained motion
    (ẍ_c = 0, f_c from the reference) and (b) for ANY given f_c: q̈ of (2) through pin.aba
    with the reactions −f_c applied, ẍ_c = J_c q̈ + J̇_c q̇ ≠ 0."""
    rng = np.random.default_rng(18)
    contacts = _contacts(talos, case)
    for _ in range(4):
        q, v = random_state(talos, rng, contacts)
        tau = _random_torque(talos, rng)
        Gamma = talos.S.T @ tau
        talos.update(q, v)
        cd = contact_dynamics(talos, contacts)
        rhs = cd.Jcbar_T @ Gamma
        qdd_ref, f_ref = kkt_constraint_dynamics(talos, q, v, Gamma, contacts)
        xdd_c = cd.Jc @ qdd_ref + cd.Jc_drift
        assert np.linalg.norm(xdd_c) < 1e-9 * np.linalg.norm(qdd_ref)
        assert rel_err(cd.Lambda_c @ xdd_c + cd.mu_c + cd.p_c + f_ref, rhs) < 1e-8
        # (b) arbitrary contact forces, the contacts accelerate
        f_any = f_ref + 50.0 * rng.standard_normal(f_ref.shape)
        qdd_any = forward_dynamics_with_contact_forces(talos, q, v, Gamma, contacts, f_any)
        xdd_any = cd.Jc @ qdd_any + cd.Jc_drift
        assert np.linalg.norm(xdd_any) > 1e-3
        assert rel_err(cd.Lambda_c @ xdd_any + cd.mu_c + cd.p_c + f_any, rhs) < 1e-8


# ------------------------------------------------------------- operational space (14)–(18)
def _task(robot, name):
    """(J, J̇q̇, x-acceleration function) of a task coordinate at the robot's state."""
    if name == "com":
        return robot.Jcom.copy(), robot.com_drift.copy(), lambda q, v, qdd: com_acceleration(robot, q, v, qdd)
    J = robot.frame_jacobian(name, WORLD_ALIGNED).copy()
    a = robot.frame_drift(name, WORLD_ALIGNED).copy()
    return J, a, lambda q, v, qdd: frame_acceleration(robot, q, v, qdd, name)


@pytest.mark.parametrize("case,task", [("double", "com"), ("double", "gripper_left_base_link"), ("single", "com"),
                                       ("single", "right_sole_link"), ("sole+hand", "torso_2_link")])
def test_operational_space_dynamics_14(talos, case, task):
    """(14) Λ ẍ + μ + p = J̄ᵀΓ for random Γ, ẍ from the reference q̈; and Λ⁻¹ = dẍ/dF by
    finite differences: Γ = Γ₀ + ε Jᵀeᵢ gives ΔF = J̄ᵀ ΔΓ = ε eᵢ, so the columns of Δẍ/ε
    are those of Λ⁻¹; random ΔΓ gives Δẍ = Λ⁻¹ J̄ᵀ ΔΓ."""
    rng = np.random.default_rng(19)
    contacts = _contacts(talos, case)
    for _ in range(3):
        q, v = random_state(talos, rng, contacts)
        talos.update(q, v)
        cd = contact_dynamics(talos, contacts)
        J, drift, xdd_of = _task(talos, task)
        os_ = operational_space(cd, J, drift)
        m = J.shape[0]
        # Λ of (15) from its definition with the own inertia and constraint
        A = _crba(talos, q)
        Ai = np.linalg.inv(A)
        Jc = cd.Jc
        P = Jc.T @ np.linalg.inv(Jc @ Ai @ Jc.T) @ Jc @ Ai
        assert rel_err(os_.Lambda, np.linalg.inv(J @ Ai @ (np.eye(talos.nv) - P) @ J.T)) < 1e-7

        def xdd(Gamma):
            qdd, _ = kkt_constraint_dynamics(talos, q, v, Gamma, contacts)
            return xdd_of(q, v, qdd)

        for _ in range(2):
            Gamma = talos.S.T @ _random_torque(talos, rng)
            x2 = xdd(Gamma)
            lhs = os_.Lambda @ x2 + os_.mu + os_.p
            assert rel_err(lhs, os_.Jbar_T @ Gamma) < 1e-8
        G0 = talos.S.T @ _random_torque(talos, rng)
        x0 = xdd(G0)
        eps = 5.0
        D = np.zeros((m, m))
        for i in range(m):
            dG = eps * J[i]
            assert np.allclose(os_.Jbar_T @ dG, eps * np.eye(m)[i], atol=1e-9 * eps)
            D[:, i] = (xdd(G0 + dG) - x0) / eps
        assert rel_err(D, np.linalg.inv(os_.Lambda)) < 1e-7
        dG = talos.S.T @ _random_torque(talos, rng)
        assert rel_err(xdd(G0 + dG) - x0, np.linalg.solve(os_.Lambda, os_.Jbar_T @ dG)) < 1e-7


# ------------------------------------------------------------------------- drifts J̇q̇
def _fd_drift(robot, q, v, jac, h=1e-5):
    """d/dt [J(q(t)) q̇] at t = 0 along q(t) = q ⊕ t q̇ (q̈ = 0), central differences."""
    qp = pin.integrate(robot.model, q, h * v)
    qm = pin.integrate(robot.model, q, -h * v)
    return (jac(qp) @ v - jac(qm) @ v) / (2 * h)


def test_drifts_match_finite_differences(talos):
    """robot.frame_drift (LOCAL_WORLD_ALIGNED: classical acceleration at q̈ = 0), com_drift,
    and the contacts' LOCAL drift against finite differences of J(q(t)) q̇ along
    pin.integrate paths, at generic (not contact-consistent) velocities."""
    rng = np.random.default_rng(20)
    model = talos.model
    d = model.createData()

    def frame_jac(name, ref):
        fid = talos.frame_id(name)
        return lambda qq: pin.computeFrameJacobian(model, d, qq, fid, ref)

    def com_jac(qq):
        return pin.jacobianCenterOfMass(model, d, qq)

    frames = ["gripper_left_base_link", "torso_2_link", "right_sole_link", "left_sole_link"]
    for _ in range(3):
        q, v = random_state(talos, rng, speed=2.0)
        talos.update(q, v)
        for name in frames:
            fd = _fd_drift(talos, q, v, frame_jac(name, WORLD_ALIGNED))
            assert rel_err(talos.frame_drift(name, WORLD_ALIGNED), fd) < 1e-6
            # LOCAL: the derivative of J_local q̇ is the spatial acceleration; the classical one
            # (what the contacts use) adds ω × v on the linear part
            fd_local = _fd_drift(talos, q, v, frame_jac(name, LOCAL))
            vel = talos.frame_jacobian(name, LOCAL) @ v
            classical = fd_local + np.concatenate([np.cross(vel[3:], vel[:3]), np.zeros(3)])
            assert rel_err(talos.frame_drift(name, LOCAL), classical) < 1e-6
        assert rel_err(talos.com_drift, _fd_drift(talos, q, v, com_jac)) < 1e-6
        c = LineContact("left_sole_link", ly=0.1).bind(talos)
        fd_line = _fd_drift(talos, q, v, frame_jac("left_sole_link", LOCAL))
        vel = talos.frame_jacobian("left_sole_link", LOCAL) @ v
        fd_line[:3] += np.cross(vel[3:], vel[:3])
        assert rel_err(c.drift(talos), fd_line[[0, 1, 2, 3, 5]]) < 1e-6


@pytest.mark.parametrize("joints", ["all", "subset"])
def test_task_rows_are_J_M_St_in_task_order(talos, joints):
    """build_problem's stacked rows Y = J M Sᵀ and r = f* − J̇q̇ − J q̈₀ for every motion task, in
    task order, whatever mix of frame and joint-space tasks: joint-space tasks (J = rows of I)
    take rows of M Sᵀ directly, which must equal the product with their Jacobian; a posture
    task placed between frame tasks and on non-contiguous joints included."""
    from tasks import ComTask, FrameOrientationTask, PostureTask
    from wbc.formulation import build_problem

    rng = np.random.default_rng(7)
    q, v = random_state(talos, rng, speed=0.5)
    talos.update(q, v)
    names = list(talos.actuated_joint_names)
    sub = names if joints == "all" else names[::3]
    posture = PostureTask(talos, talos.q_reference(), joints=sub, kp=5.0)
    tasks = [ComTask(talos.com + 0.01, kp=30.0), posture,
             FrameOrientationTask("torso_2_link", np.eye(3), kp=10.0)]
    contacts = [c.bind(talos) for c in _contacts(talos, "double")]
    prob = build_problem(talos, contacts, tasks)
    S = talos.S
    MS = prob.cd.M @ S.T
    for rows, task in zip(prob.tasks, tasks):
        J, drift, f_star = task.compute(talos)
        assert rel_err(rows.Y, J @ MS) < 1e-12
        assert rel_err(rows.r, f_star - drift - J @ prob.cd.qdd0) < 1e-12
    assert rel_err(prob.Y_motion, np.vstack([r.Y for r in prob.tasks])) == 0.0
    assert rel_err(prob.Y_all, prob.Y_motion) == 0.0 and prob.stacked_rows == prob.tasks
    assert prob.task_offsets == [0, 3, 3 + len(sub)]
