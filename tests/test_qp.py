"""The QP controller (wbc/qp.py) on ProxSuite, against the closed form and other back-ends.

States are physically consistent: double support is half-sitting with small joint noise and a
velocity in the null space of J_c; single support is half-sitting rolled about the left sole
so that gravity passes through it (the sole stays on the ground, the right foot lifts).
"""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import null_space

sys.path.insert(0, str(Path(__file__).resolve().parent))

from reference import torque_space_maps  # noqa: E402

import wbc  # noqa: E402
import wbc.closed_form  # noqa: E402
from contacts import foot_contact  # noqa: E402
from tasks import ComTask, ContactForceTask, FootMomentTask, FrameOrientationTask, FramePoseTask, PostureTask  # noqa: E402
from wbc.robot import roll_over_contact  # noqa: E402


@pytest.fixture(scope="module")
def robot():
    return wbc.load_robot("talos")


def consistent_velocity(robot, q, contacts, rng, speed=0.1):
    robot.update(q, np.zeros(robot.nv))
    Jc = np.vstack([c.jacobian(robot) for c in contacts])
    v = null_space(Jc) @ rng.standard_normal(robot.nv - Jc.shape[0])
    return v * (speed / np.linalg.norm(v))


def double_support_state(robot, rng, noise=0.02):
    q = robot.q_reference()
    q[7:] += noise * rng.standard_normal(robot.nq - 7)
    return q


def single_support_state(robot, rng, contact, noise=0.02):
    """Roll the robot about the support sole so that the CoM is above it."""
    return roll_over_contact(robot, double_support_state(robot, rng, noise), contact.frame)


def motion_tasks(robot, rng, *, hard, swing=False, com_acc=(0.0, 0.0, 0.0)):
    com = ComTask(robot.com + 0.005 * rng.standard_normal(3), kp=50.0, hard=hard)
    com.set_target(com.target, acceleration=com_acc)
    torso = FrameOrientationTask("torso_2_link", robot.frame_placement("torso_2_link").rotation, name="torso", kp=20.0, hard=hard)
    tasks = [com, torso]
    if swing:
        target = robot.frame_placement("right_sole_link").copy()
        target.translation = target.translation + np.array([0.0, 0.0, 0.02])
        tasks.append(FramePoseTask("right_sole_link", target, name="swing", kp=30.0, hard=hard))
    return tasks


def total_residual(res, names=None):
    items = res.status.task_residuals.items()
    return math.sqrt(sum(v * v for k, v in items if names is None or k in names))


def lateral_com_acceleration(robot, q, v, res):
    robot.update(q, v)
    return float((robot.Jcom @ res.qdd + robot.com_drift)[1])


def assert_contacts_hold(contacts, res, tol=1e-6):
    """Every exact condition of Fig. 2 holds (margins ≥ −tol·(load scale))."""
    for c in contacts:
        f = res.forces[c.name]
        scale = max(1.0, abs(f[2]))
        assert c.satisfied(f, tol=tol * scale), (c.name, c.margins(f))


# ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("support", ["double", "single"])
def test_qp_equals_closed_form_when_no_inequality_is_active(robot, support):
    """Hard tasks, inactive contact conditions and torque limits: the QP's optimum is the closed
    form (J^k)ᵀF + (N^k)ᵀΓ₀ with the same ε (see wbc/qp.py), to 1e-6 relative."""
    rng = np.random.default_rng(1 if support == "double" else 2)
    errors = []
    tries = 0
    while len(errors) < 12:
        tries += 1
        assert tries < 60, "too few random states without an active inequality"
        left, right = foot_contact(robot, "left"), foot_contact(robot, "right")
        contacts = [left, right] if support == "double" else [left]
        q = double_support_state(robot, rng) if support == "double" else single_support_state(robot, rng, left)
        v = consistent_velocity(robot, q, contacts, rng)
        robot.update(q, v)
        tasks = motion_tasks(robot, rng, hard=True, swing=support == "single")
        cf = wbc.ClosedFormController(robot, contacts, tasks).compute(q, v)
        # keep only states that really have no active inequality: every closed-form contact
        # margin > 1 N (or N·m) without clipping, every torque well inside its limit
        if not (cf.status.ok and cf.status.clipped == 0 and cf.status.min_contact_margin() > 1.0
                and np.all(np.abs(cf.tau) < 0.95 * robot.torque_limits)):
            continue
        # as used (the exact inactive-set optimum answers) and ProxSuite itself (shortcut off)
        for shortcut in (True, False):
            qp = wbc.QPController(robot, contacts, tasks, inactive_shortcut=shortcut).compute(q, v)
            assert qp.status.ok and not qp.status.relaxed and not qp.status.fallback, qp.status.message
            assert (qp.status.qp_status == "SOLVED_NO_ACTIVE_INEQUALITY") == shortcut, qp.status.qp_status
            errors.append(np.linalg.norm(qp.tau - cf.tau) / np.linalg.norm(cf.tau))
            for name, val in qp.status.task_residuals.items():
                assert val < 1e-6, (name, val)
    assert max(errors) < 1e-6, errors


def test_qp_keeps_friction_when_the_closed_form_would_slip(robot):
    """Low friction (μ = 0.1) and a lateral CoM acceleration demand of 2 m/s² (0.2 g, twice
    what the feet can push sideways): the closed form's f_c leaves the friction cone.

    The QP enforces the inscribed 4-sided pyramid (|F_x|, |F_y| ≤ μ n/√2, vertices on the
    circle), so every f_c it returns satisfies the exact circular cone of Fig. 2 too
    (``Contact.satisfied``); the difference is only conservatism (up to 1 − 1/√2 of the cone
    unused in diagonal directions). The hard CoM task cannot hold: the QP relaxes it (the
    contacts win), says so in ``status.relaxed`` / ``status.message`` and reports the CoM
    residual that had to grow.

    Closed form with clipping (35)–(40) versus the QP: clipping predicts f_c, sets the violated
    components to their bounds one after the other and compensates the task in the null space
    of that change, keeping each choice (it never revisits a bound once set, and it minimises
    the energy of the correction, not the task error). The QP finds the jointly optimal
    feasible torque: the least task residual the contact conditions allow. Measured here:
    clipping leaves ~80 m/s² of task residual and still a violated condition, the QP 1.3 m/s²
    with all conditions met. What must hold, and is asserted: the QP is feasible, its residual
    is ≤ the clipped closed form's.
    """
    rng = np.random.default_rng(3)
    q = double_support_state(robot, rng)
    v = np.zeros(robot.nv)
    robot.update(q, v)
    contacts = [foot_contact(robot, "left", mu=0.1), foot_contact(robot, "right", mu=0.1)]
    tasks = motion_tasks(robot, rng, hard=True, com_acc=(0.0, 2.0, 0.0))
    free = wbc.ClosedFormController(robot, contacts, tasks, clip=False).compute(q, v)
    assert not all(c.satisfied(free.forces[c.name]) for c in contacts)  # the case is real
    clipped = wbc.ClosedFormController(robot, contacts, tasks, clip=True).compute(q, v)
    qp = wbc.QPController(robot, contacts, tasks).compute(q, v)
    assert_contacts_hold(contacts, qp)
    assert qp.status.relaxed and not qp.status.ok and not qp.status.fallback
    assert "com" in qp.status.message and "contact conditions" in qp.status.message
    assert qp.status.task_residuals["com"] > 0.1  # it had to grow
    assert lateral_com_acceleration(robot, q, v, qp) < 2.0 - 0.1  # the demand is out of reach
    assert total_residual(qp) <= total_residual(clipped) + 1e-9
    if not all(c.satisfied(clipped.forces[c.name]) for c in contacts):
        assert not clipped.status.ok  # the closed form says when clipping failed
    # soft tasks (the default): same contacts kept, residual reported, no relaxation needed
    soft = motion_tasks(robot, rng, hard=False, com_acc=(0.0, 2.0, 0.0))
    qs = wbc.QPController(robot, contacts, soft).compute(q, v)
    assert_contacts_hold(contacts, qs)
    assert qs.status.ok and not qs.status.relaxed
    assert qs.status.task_residuals["com"] > 0.1
    assert lateral_com_acceleration(robot, q, v, qs) < 2.0 - 0.1


def test_qp_keeps_the_cop_in_a_small_foot_where_clipping_fails(robot):
    """4 cm × 4 cm feet and a forward CoM acceleration of 1.5 m/s²: the closed form's CoP
    leaves the foot. Here a torque exists that achieves the hard tasks *and* keeps every
    condition (internal forces redistribute the moments): the QP finds it (tasks met exactly,
    status ok), while sequential clipping ends with residual task error and a violated bound."""
    rng = np.random.default_rng(4)
    q = double_support_state(robot, rng)
    v = np.zeros(robot.nv)
    robot.update(q, v)
    contacts = [foot_contact(robot, s, lx=0.04, ly=0.04) for s in ("left", "right")]
    tasks = motion_tasks(robot, rng, hard=True, com_acc=(1.5, 0.0, 0.0))
    free = wbc.ClosedFormController(robot, contacts, tasks, clip=False).compute(q, v)
    assert any(min(free.status.contact_margins[c.name].get(k, 1.0) for k in ("cop_x", "cop_y")) < 0 for c in contacts)
    clipped = wbc.ClosedFormController(robot, contacts, tasks, clip=True).compute(q, v)
    qp = wbc.QPController(robot, contacts, tasks).compute(q, v)
    assert_contacts_hold(contacts, qp)
    assert qp.status.ok and not qp.status.relaxed
    assert total_residual(qp) < 1e-6
    assert total_residual(qp) <= total_residual(clipped) + 1e-9


@pytest.mark.parametrize("hard", [False, True])
def test_lower_priority_never_changes_the_higher_level(robot, hard):
    """Posture at priority 1 under CoM + torso at priority 0: the level-0 achieved
    accelerations are the same with and without the posture level, and the posture level does
    improve its own task."""
    rng = np.random.default_rng(5)
    contacts = [foot_contact(robot, "left"), foot_contact(robot, "right")]
    q = double_support_state(robot, rng)
    v = consistent_velocity(robot, q, contacts, rng)
    robot.update(q, v)
    top = motion_tasks(robot, rng, hard=hard)
    q_post = robot.q_reference()
    q_post[7:] += 0.1
    posture = PostureTask(robot, q_post, kp=10.0, priority=1, weight=1.0)
    alone = wbc.QPController(robot, contacts, top).compute(q, v)
    both = wbc.QPController(robot, contacts, top + [posture]).compute(q, v)
    assert both.status.ok and alone.status.ok
    robot.update(q, v)
    for task in top:
        J, drift, _ = task.compute(robot)
        a0 = J @ alone.qdd + drift
        a1 = J @ both.qdd + drift
        assert np.allclose(a1, a0, rtol=0, atol=1e-6 * max(1.0, np.abs(a0).max())), (task.name, a1 - a0)
        assert both.status.task_residuals[task.name] == pytest.approx(alone.status.task_residuals[task.name], abs=1e-6)
    # the posture level did something: its residual is below the one it has when ignored
    Jp, dp, fp = posture.compute(robot)
    assert np.linalg.norm(Jp @ both.qdd + dp - fp) < np.linalg.norm(Jp @ alone.qdd + dp - fp) - 1e-3


#: η of the _backend_cases problems, the value they were designed at: with the default 0.1 the
#: energy weighs enough to keep the "friction_active" forces inside their pyramid
CASE_ETA = 1e-3


def _backend_cases(robot):
    rng = np.random.default_rng(6)
    out = []
    for name, mu, acc, hard in [("soft", 0.7, (0, 0, 0), False), ("hard", 0.7, (0, 0, 0), True),
                                ("friction_active", 0.15, (0, 1.2, 0), False), ("relaxed", 0.1, (0, 2.0, 0), True)]:
        q = double_support_state(robot, rng)
        v = np.zeros(robot.nv)
        robot.update(q, v)
        contacts = [foot_contact(robot, "left", mu=mu), foot_contact(robot, "right", mu=mu)]
        tasks = motion_tasks(robot, rng, hard=hard, com_acc=acc) + [PostureTask(robot, kp=10.0, weight=1e-2)]
        out.append((name, q, v, contacts, tasks))
    return out


def test_backends_agree(robot):
    """ProxSuite, DAQP and OSQP on the same problems, with and without active inequalities.

    ProxSuite (eps_abs 1e-13 on the unit-mean-curvature problem) and DAQP (active set, exact up
    to round-off) agree on τ itself (measured: ≤ 1e-5 relative; the internal-force torques,
    whose only curvature is the ε regulariser, ~1e-10 of the largest, are what is left) and on
    q̈ to ≤ 1e-7. OSQP (ADMM, eps 1e-7, polishing) agrees on everything the objective weighs
    well: the accelerations (q̈ does not see the torques of null(W), the 6 internal-force
    directions of double support; measured ≤ 5e-5 relative, 1.5e-3 on the relaxed problem whose
    hard tasks weigh 1e4) and the task residuals (≤ 1.2e-3); its τ differs by up to 10 % in
    null(W) and is not compared."""
    for name, q, v, contacts, tasks in _backend_cases(robot):
        res = {}
        for solver in ("proxsuite", "daqp", "osqp"):
            # the back-ends themselves: no inactive-set shortcut
            res[solver] = wbc.QPController(robot, contacts, tasks, solver=solver, inactive_shortcut=False,
                                           energy_weight=CASE_ETA).compute(q, v)
            assert res[solver].status.qp_status != "SOLVED_NO_ACTIVE_INEQUALITY"
            assert not res[solver].status.fallback, (name, solver, res[solver].status.message)
            assert_contacts_hold(contacts, res[solver], tol=1e-6 if solver != "osqp" else 1e-4)
        px, dq, os_ = res["proxsuite"], res["daqp"], res["osqp"]
        assert px.status.relaxed == dq.status.relaxed == os_.status.relaxed == (name == "relaxed")
        scale = np.linalg.norm(px.tau)
        qscale = max(1.0, np.linalg.norm(px.qdd))
        assert np.linalg.norm(px.tau - dq.tau) < 5e-5 * scale, (name, np.linalg.norm(px.tau - dq.tau) / scale)
        assert np.linalg.norm(px.qdd - dq.qdd) < 1e-6 * qscale, (name, np.linalg.norm(px.qdd - dq.qdd) / qscale)
        assert np.linalg.norm(px.qdd - os_.qdd) < 5e-3 * qscale, (name, np.linalg.norm(px.qdd - os_.qdd) / qscale)
        for task, val in px.status.task_residuals.items():
            assert os_.status.task_residuals[task] == pytest.approx(val, abs=5e-3 * max(1.0, val)), (name, task)
            assert dq.status.task_residuals[task] == pytest.approx(val, abs=1e-6 * max(1.0, val)), (name, task)


def test_friction_active_case_is_really_active(robot):
    """The 'friction_active' problem of test_backends_agree has friction bounds at their limit."""
    name, q, v, contacts, tasks = _backend_cases(robot)[2]
    res = wbc.QPController(robot, contacts, tasks, energy_weight=CASE_ETA).compute(q, v)
    uses = [res.status.contact_margins[c.name]["friction_use"] for c in contacts]
    assert max(uses) > 0.7  # on a pyramid face: ≥ cos(45°) of the cone


# ----------------------------------------------------------------------------------- failures
def _independent_rest_torque(robot, q, v, contacts, eps=wbc.closed_form.DEFAULT_REGULARIZATION):
    """τ_b = W_ε⁻¹ S M (b + g) from the simulated maps of tests/reference.py (W_ε = W + ε tr(W)/k
    I, the documented regularisation; its ε → 0 limit W⁺ S M (b + g) is test_closed_form's), and
    those maps for the callers' own checks."""
    maps = torque_space_maps(robot, q, v, contacts)
    W, SMnle = maps[2], maps[5]
    k = robot.k
    return np.linalg.solve(W + eps * np.trace(W) / k * np.eye(k), SMnle), maps


def test_contact_that_torques_cannot_produce_gives_the_clipped_rest_torque(robot):
    """f_min = 4000 N on each sole (the robot weighs 900 N): pressing that hard needs an upward
    acceleration the torque limits forbid. Status: not ok, fallback, the cause named; with no
    good step before, the command is the documented safe command τ_b = W_ε⁻¹ S M (b + g) clipped
    to the limits, τ_b computed here from the simulated dynamics (no task, contacts and limits
    infeasible together, so the safe command's constrained QP is infeasible too). The limits are
    set to 60 % of |τ_b| on the joints that carry most (≥ 2 N·m) so that the clipping is seen."""
    rng = np.random.default_rng(7)
    q = double_support_state(robot, rng)
    v = np.zeros(robot.nv)
    robot.update(q, v)
    contacts = [foot_contact(robot, s, f_min=4000.0, f_max=9000.0) for s in ("left", "right")]
    tau_b, _ = _independent_rest_torque(robot, q, v, contacts)
    lim = robot.torque_limits.copy()
    big = np.abs(tau_b) >= 2.0
    assert big.sum() >= 3
    lim[big] = 0.6 * np.abs(tau_b[big])
    ctrl = wbc.QPController(robot, contacts, motion_tasks(robot, rng, hard=False), torque_limits=lim)
    res = ctrl.compute(q, v)
    st = res.status
    assert not st.ok and st.fallback and not st.relaxed
    assert st.message.endswith("cause: the contact conditions cannot hold within the torque limits"), st.message
    expected = np.clip(tau_b, -lim, lim)
    assert np.abs(res.tau - expected).max() < 1e-6 * np.abs(tau_b).max()
    assert np.abs(res.tau[big]).max() > 0 and np.allclose(np.abs(res.tau[big]), lim[big])  # clipped
    # without limits the same contacts are feasible (the cause really is the limits)
    free = wbc.QPController(robot, contacts, motion_tasks(robot, rng, hard=False), torque_limits=False,
                            solver="daqp").compute(q, v)
    assert free.status.ok and not free.status.fallback


def test_fallback_blends_over_20_steps_and_recovers(robot):
    """After good steps, each failed step i = 1, 2, … returns (1 − i/20) τ_good + (i/20) τ_safe
    (the default ``fallback_blend_steps`` = 20, τ_good the last good torque, τ_safe the clipped
    rest torque computed independently), τ_safe from step 20 on; the first good step after the
    failure is the QP's own answer (no blend: a fresh controller's), and a new failure blends
    from that new good torque."""
    rng = np.random.default_rng(8)
    q = double_support_state(robot, rng)
    v = np.zeros(robot.nv)
    robot.update(q, v)
    contacts = [foot_contact(robot, "left"), foot_contact(robot, "right")]
    tasks = motion_tasks(robot, rng, hard=False)
    ctrl = wbc.QPController(robot, contacts, tasks)
    assert ctrl.fallback_blend_steps == 20
    tau_b, _ = _independent_rest_torque(robot, q, v, contacts)
    safe = np.clip(tau_b, -robot.torque_limits, robot.torque_limits)
    scale = np.abs(safe).max()
    good = ctrl.compute(q, v)
    assert good.status.ok
    assert np.linalg.norm(good.tau - safe) > 1.0  # the blend is visible

    def break_contacts():
        for c in contacts:  # infeasible within the torque limits
            c.f_min, c.f_max = 4000.0, 9000.0

    def mend_contacts():
        for c in contacts:
            c.f_min, c.f_max = 1.0, foot_contact(robot, "left").f_max

    break_contacts()
    for i in range(1, 24):
        bad = ctrl.compute(q, v)
        assert bad.status.fallback and not bad.status.ok
        a = min(i, 20) / 20
        assert np.abs(bad.tau - ((1 - a) * good.tau + a * safe)).max() < 1e-6 * scale, i
    mend_contacts()
    again = ctrl.compute(q, v)
    assert again.status.ok and not again.status.fallback
    fresh = wbc.QPController(robot, contacts, tasks).compute(q, v)
    assert np.abs(again.tau - fresh.tau).max() < 1e-9 * scale
    break_contacts()
    bad = ctrl.compute(q, v)
    assert np.abs(bad.tau - (0.95 * again.tau + 0.05 * safe)).max() < 1e-6 * scale
    mend_contacts()


class _FailingBackend:
    """A back-end that never solves (a solver failure on a feasible problem)."""

    name = "failing"

    def solve(self, *args, **kwargs):
        from wbc.solvers import QPSolution

        return QPSolution(None, False, "STUB_FAILURE")

    def reset(self):
        pass


def test_safe_command_solves_the_contact_conditions_when_they_are_feasible(robot):
    """The task level's back-end fails on a feasible problem: the fallback's safe command is
    then the torque of least total acceleration energy with no task subject to the contact
    conditions and the torque limits (the constrained branch of ``safe_command``). Here the
    left sole's f_max = 250 N, which the rest torque τ_b (≈ 450 N a sole) breaks: the safe
    command differs from τ_b, keeps every condition (the simulated f_c) and equals the QP
    min ½ τᵀ W_ε τ − τᵀ S M (b + g) s.t. C f_c(τ) ≤ d, |τ| ≤ τ_max written here from the
    simulated maps and solved by qpsolvers' ProxQP; the diagnosis says the failure is the
    solver's, not the problem's."""
    import qpsolvers

    from contacts import stack_inequalities

    rng = np.random.default_rng(17)
    q = double_support_state(robot, rng)
    v = np.zeros(robot.nv)
    robot.update(q, v)
    contacts = [foot_contact(robot, "left", f_max=250.0), foot_contact(robot, "right")]
    tau_b, (_, _, W, f0, F, SMnle) = _independent_rest_torque(robot, q, v, contacts)
    C, d = stack_inequalities(contacts)
    assert (d - C @ (f0 + F @ tau_b)).min() < -10.0  # τ_b breaks f_max: the branch is real
    ctrl = wbc.QPController(robot, contacts, motion_tasks(robot, rng, hard=False), inactive_shortcut=False)
    ctrl._backends[(0, False)] = _FailingBackend()
    res = ctrl.compute(q, v)
    st = res.status
    assert st.fallback and not st.ok
    assert "STUB_FAILURE" in st.message
    assert st.message.endswith("cause: solver failure "
                               "(the contact conditions and torque limits are feasible together)"), st.message
    k = robot.k
    We = W + wbc.closed_form.DEFAULT_REGULARIZATION * np.trace(W) / k * np.eye(k)
    s = k / np.trace(We)  # unit mean curvature, as any well-scaled solve
    lim = robot.torque_limits
    ref = qpsolvers.solve_qp(s * We, -s * SMnle, C @ F, d - C @ f0, lb=-lim, ub=lim, solver="proxqp",
                             eps_abs=1e-12, eps_rel=0.0)
    assert ref is not None
    f = f0 + F @ res.tau
    assert (d - C @ f).min() > -1e-6 * np.abs(d[np.isfinite(d)]).max()
    assert np.linalg.norm(res.tau - tau_b) > 1.0
    assert np.linalg.norm(res.tau - ref) < 1e-5 * np.linalg.norm(ref), np.linalg.norm(res.tau - ref) / np.linalg.norm(ref)


def test_contradictory_hard_tasks_are_relaxed_and_named(robot):
    """Two hard tasks on the same CoM with different targets: relaxed, the message says the
    hard tasks contradict each other, the command still keeps the contacts."""
    rng = np.random.default_rng(9)
    q = double_support_state(robot, rng)
    v = np.zeros(robot.nv)
    robot.update(q, v)
    contacts = [foot_contact(robot, "left"), foot_contact(robot, "right")]
    a = ComTask(robot.com + [0.0, 0.02, 0.0], kp=50.0, hard=True, name="com_a")
    b = ComTask(robot.com - [0.0, 0.02, 0.0], kp=50.0, hard=True, name="com_b")
    res = wbc.QPController(robot, contacts, [a, b]).compute(q, v)
    st = res.status
    assert st.relaxed and not st.ok and not st.fallback
    assert "contradict each other" in st.message and "com_a" in st.message
    assert st.task_residuals["com_a"] > 0.1 and st.task_residuals["com_b"] > 0.1
    assert_contacts_hold(contacts, res)
    # equal weights, symmetric targets: the relaxed CoM acceleration is their mean, the residuals equal
    assert st.task_residuals["com_a"] == pytest.approx(st.task_residuals["com_b"], rel=1e-3)


def test_tiny_torque_limits_relax_the_tasks_and_name_the_limits(robot):
    """|τ| ≤ 1 N·m cannot hold Talos up, but the contact conditions can still hold (the robot
    sags with its soles pressed): the hard tasks are relaxed (not a fallback), the message names
    the torque limits as the cause, the command is inside the limits and keeps the contacts,
    and the cause is the right one: without the limits the same hard tasks are met."""
    rng = np.random.default_rng(10)
    q = double_support_state(robot, rng)
    v = np.zeros(robot.nv)
    robot.update(q, v)
    contacts = [foot_contact(robot, "left"), foot_contact(robot, "right")]
    tasks = motion_tasks(robot, rng, hard=True)
    res = wbc.QPController(robot, contacts, tasks, torque_limits=np.ones(robot.k)).compute(q, v)
    st = res.status
    assert st.relaxed and not st.fallback and not st.ok
    assert st.message == "hard task(s) ['com', 'torso'] at priority 0 relaxed: they conflict with the torque limits", st.message
    assert np.all(np.abs(res.tau) <= 1.0 + 1e-9)
    assert_contacts_hold(contacts, res)
    assert st.task_residuals["com"] > 1.0  # the CoM falls
    free = wbc.QPController(robot, contacts, tasks).compute(q, v)
    assert free.status.ok and max(free.status.task_residuals.values()) < 1e-6


def test_level_regularization_is_the_closed_form_for_hard_tasks(robot):
    """``regularization_scale="level"`` (ε relative to the level's Hessian) is the same
    objective as the default when every task is hard, so it too equals the closed form."""
    rng = np.random.default_rng(14)
    contacts = [foot_contact(robot, "left"), foot_contact(robot, "right")]
    q = double_support_state(robot, rng)
    v = consistent_velocity(robot, q, contacts, rng)
    robot.update(q, v)
    tasks = motion_tasks(robot, rng, hard=True)
    cf = wbc.ClosedFormController(robot, contacts, tasks).compute(q, v)
    lv = wbc.QPController(robot, contacts, tasks, regularization_scale="level").compute(q, v)
    assert cf.status.ok and cf.status.clipped == 0 and lv.status.ok
    assert np.linalg.norm(lv.tau - cf.tau) < 1e-6 * np.linalg.norm(cf.tau)
    with pytest.raises(wbc.WbcError):
        wbc.QPController(robot, contacts, tasks, regularization_scale="trace")


def test_joint_limits_bound_the_acceleration(robot):
    """``JointLimits(horizon=h)``: a joint 0.01 rad below its upper limit, at rest, with a posture task
    pulling it 0.5 rad beyond, may accelerate at most 2 (q_max − q)/h² toward it
    (:func:`wbc.limits.position_limit_accelerations` at q̇ = 0); without the limit
    it is not bounded."""
    contacts = [foot_contact(robot, "left"), foot_contact(robot, "right")]
    j = robot.model.getJointId("arm_left_4_joint")
    iq, iv = robot.model.joints[j].idx_q, robot.model.joints[j].idx_v
    q = robot.q_reference()
    qmax = robot.model.upperPositionLimit[iq]
    q[iq] = qmax - 0.01
    v = np.zeros(robot.nv)
    robot.update(q, v)
    target = q.copy()
    target[iq] = qmax + 0.5
    tasks = [PostureTask(robot, target, joints=["arm_left_4_joint"], kp=100.0, weight=1.0)]
    h = 0.05
    free = wbc.QPController(robot, contacts, tasks).compute(q, v)
    lim = wbc.QPController(robot, contacts, tasks, limits=[wbc.JointLimits(horizon=h)]).compute(q, v)
    bound = 2 * (qmax - q[iq]) / h**2
    assert free.qdd[iv] > bound + 1.0  # the posture wants more than the limit allows
    assert lim.status.ok and lim.qdd[iv] <= bound + 1e-6
    assert lim.qdd[iv] == pytest.approx(bound, rel=1e-3)


def _limit_approach(robot, bound_fn=None, steps=600, d0=0.3):
    """Integrate the controller's own q̈ (the model is the plant: semi-implicit Euler, 1 ms) for a
    joint starting at rest ``d0`` below its upper limit with a stiff posture task pulling it 0.5
    rad beyond; returns the largest q − q_max reached."""
    import pinocchio as pin

    import wbc.limits as wqp

    contacts = [foot_contact(robot, "left"), foot_contact(robot, "right")]
    j = robot.model.getJointId("arm_left_4_joint")
    iq = robot.model.joints[j].idx_q
    q = robot.q_reference()
    qmax = robot.model.upperPositionLimit[iq]
    q[iq] = qmax - d0
    v = np.zeros(robot.nv)
    robot.update(q, v)
    target = q.copy()
    target[iq] = qmax + 0.5
    tasks = [ComTask(robot.com.copy(), kp=50.0), PostureTask(robot, target, joints=["arm_left_4_joint"], kp=100.0, weight=1.0)]
    saved = wqp.position_limit_accelerations
    if bound_fn is not None:
        wqp.position_limit_accelerations = bound_fn
    try:
        ctrl = wbc.QPController(robot, contacts, tasks, limits=[wbc.JointLimits(horizon=0.05)])
        worst = -np.inf
        for _ in range(steps):
            res = ctrl.compute(q, v)
            assert res.status.ok
            v = v + 1e-3 * res.qdd
            q = pin.integrate(robot.model, q, v * 1e-3)
            worst = max(worst, q[iq] - qmax)
    finally:
        wqp.position_limit_accelerations = saved
    return worst


def test_joint_limit_bound_never_lets_the_joint_overshoot(robot):
    """Closed loop on the model itself: the joint pulled 0.5 rad beyond its limit from 0.3 rad
    below comes to rest at the limit without crossing it (the critically damped bound of
    :func:`wbc.limits.position_limit_accelerations`; 1e-6 rad allows for the 1 ms discretisation).
    The end-point bound q(h) ≤ q_max, i.e. the same spring with damping ratio 1/√2, overshoots by
    ~e^{−π} of the 0.3 rad (measured 9 mrad): the check tells the two apart."""
    assert _limit_approach(robot) < 1e-6

    def end_point(q, v, q_min, q_max, h):
        return 2 * (q_min - q - v * h) / h**2, 2 * (q_max - q - v * h) / h**2

    assert _limit_approach(robot, end_point) > 5e-3


@pytest.mark.parametrize("solver", ["proxsuite", "daqp", "osqp"])
def test_joint_limits_two_sided_with_every_backend(robot, solver):
    """Joint-limit bounds are two-sided rows (l ≤ C τ ≤ u) for the back-ends: the upper bound
    binds one joint pushed toward its upper limit, the lower bound another pushed toward its
    lower limit, every back-end gives the same torque, and ProxSuite solves it itself in a few
    iterations (a row and its negation next to the torque box stalled it for 1000+ iterations
    and left every such step to DAQP's second opinion)."""
    contacts = [foot_contact(robot, "left"), foot_contact(robot, "right")]
    q = robot.q_reference()
    v = np.zeros(robot.nv)
    target = q.copy()
    dofs = {}
    for name, side in (("arm_left_4_joint", "upper"), ("arm_right_2_joint", "lower")):
        j = robot.model.getJointId(name)
        iq, iv = robot.model.joints[j].idx_q, robot.model.joints[j].idx_v
        lo, hi = robot.model.lowerPositionLimit[iq], robot.model.upperPositionLimit[iq]
        q[iq] = hi - 0.01 if side == "upper" else lo + 0.01
        target[iq] = hi + 0.5 if side == "upper" else lo - 0.5
        dofs[name] = (iv, side, 2 * ((hi if side == "upper" else lo) - q[iq]) / 0.05**2)
    robot.update(q, v)
    tasks = [ComTask(robot.com.copy(), kp=50.0), PostureTask(robot, target, kp=100.0, weight=1e-2)]
    ctrl = wbc.QPController(robot, contacts, tasks, solver=solver, limits=[wbc.JointLimits(horizon=0.05)])
    res = ctrl.compute(q, v)
    assert res.status.ok, res.status.message
    for name, (iv, side, bound) in dofs.items():
        if side == "upper":
            assert res.qdd[iv] <= bound + 1e-4 * abs(bound) and res.qdd[iv] == pytest.approx(bound, rel=1e-3)
        else:
            assert res.qdd[iv] >= bound - 1e-4 * abs(bound) and res.qdd[iv] == pytest.approx(bound, rel=1e-3)
    ref = wbc.QPController(robot, contacts, tasks, solver="daqp", limits=[wbc.JointLimits(horizon=0.05)]).compute(q, v)
    if solver == "osqp":  # ADMM resolves the motion, not the near-flat internal-force directions
        assert np.linalg.norm(res.qdd - ref.qdd) < 1e-3 * np.linalg.norm(ref.qdd)
    else:
        assert np.linalg.norm(res.tau - ref.tau) < 1e-4 * np.linalg.norm(ref.tau)
    if solver == "proxsuite":
        assert res.status.qp_status == "PROXQP_SOLVED" and res.status.iterations < 50
    # one two-sided row per joint, not a row and its negation
    prob = ctrl._prepare(q, v)[0]
    C, u, l = ctrl._inequalities(prob)
    n_contact = prob.C.shape[0]
    assert C.shape[0] == n_contact + robot.k and l is not None and np.all(l[:n_contact] <= -1e19)


def test_proxsuite_solves_the_window_joint_limit_qp_itself():
    """A QP saved from the window behaviour (scaled, joint-limit rows on, no inequality active at
    the optimum): as two-sided rows ProxSuite solves it on its own in a few iterations and agrees
    with DAQP; written as a row and its negation it ran to its iteration limit (1000+ inner
    iterations) and every such step was left to DAQP's second opinion."""
    import os

    from wbc.solvers import DAQPBackend, ProxSuiteBackend

    z = np.load(os.path.join(os.path.dirname(__file__), "data", "window_joint_limits_qp.npz"))
    H, g, C, l, u, lb, ub = (z[k] for k in ("H", "g", "C", "l", "u", "lb", "ub"))
    A, b = np.zeros((0, H.shape[0])), np.zeros(0)
    prox = ProxSuiteBackend(second_opinion=None)
    sol = prox.solve(H, g, A, b, C, u, lb, ub, l=l)
    # a few iterations: below ProxSuite's inner cap (max_iter_in = 30), where the stall took 1000+
    assert sol.ok and sol.iterations < 20
    ref = DAQPBackend().solve(H, g, A, b, C, u, lb, ub, l=l)
    assert ref.ok and np.abs(sol.x - ref.x).max() < 1e-6 * np.abs(ref.x).max()
    finite = l > -1e19  # the same set as one-sided rows for DAQP: the same optimum
    pair = DAQPBackend().solve(H, g, A, b, np.concatenate([C, -C[finite]]), np.concatenate([u, -l[finite]]), lb, ub)
    assert pair.ok and np.abs(pair.x - ref.x).max() < 1e-9 * np.abs(ref.x).max()


def test_bad_parameters_are_reported(robot):
    contacts = [foot_contact(robot, "left")]
    with pytest.raises(wbc.WbcError):
        wbc.QPController(robot, contacts, [], energy="kinetic")
    with pytest.raises(wbc.WbcError):
        wbc.QPController(robot, contacts, [], solver="no_such_solver")
    with pytest.raises(wbc.WbcError):
        wbc.QPController(robot, contacts, [], regularization=-1.0)


# ---------------------------------------------------------------------------- force tasks
@pytest.mark.parametrize("hard", [True, False])
def test_contact_force_task_is_achieved(robot, hard):
    """ContactForceTask: the left sole pushes F_z = −600 N in double support (the right one
    takes the rest), while CoM and torso are held; exact when hard, to the weight when soft."""
    rng = np.random.default_rng(11)
    q = double_support_state(robot, rng)
    v = np.zeros(robot.nv)
    robot.update(q, v)
    left, right = foot_contact(robot, "left"), foot_contact(robot, "right")
    force = ContactForceTask(left, {"Fz": -600.0}, hard=hard, weight=1.0)
    tasks = motion_tasks(robot, rng, hard=hard) + [force]
    res = wbc.QPController(robot, [left, right], tasks).compute(q, v)
    assert res.status.ok, res.status.message
    fz = res.forces[left.name][2]
    assert fz == pytest.approx(-600.0, abs=1e-6 if hard else 1.0)
    assert res.status.task_residuals[force.name] == pytest.approx(abs(fz + 600.0), abs=1e-9)
    assert_contacts_hold([left, right], res)
    if hard:
        assert res.status.task_residuals["com"] < 1e-6


def test_foot_moment_task_zeroes_the_moments(robot):
    """FootMomentTask (§V-A internal forces): on each foot the two moment components orthogonal
    to the foot-to-foot axis are zero, CoM and torso still achieved (6 internal DoF, 4 used)."""
    rng = np.random.default_rng(12)
    q = double_support_state(robot, rng)
    v = np.zeros(robot.nv)
    robot.update(q, v)
    left, right = foot_contact(robot, "left"), foot_contact(robot, "right")
    moments = FootMomentTask(left, right, hard=True)
    tasks = motion_tasks(robot, rng, hard=True) + [moments]
    res = wbc.QPController(robot, [left, right], tasks).compute(q, v)
    assert res.status.ok, res.status.message
    robot.update(q, v)
    G, target = moments.rows(robot, [left, right])
    assert np.abs(G @ res.f_c - target).max() < 1e-6
    axis = robot.frame_placement(left.frame).translation - robot.frame_placement(right.frame).translation
    axis /= np.linalg.norm(axis)
    for c in (left, right):
        m_world = robot.frame_placement(c.frame).rotation @ res.forces[c.name][3:6]
        assert np.linalg.norm(m_world - axis * (axis @ m_world)) < 1e-6  # only about the axis
    assert res.status.task_residuals["com"] < 1e-6 and res.status.task_residuals["torso"] < 1e-6


# ------------------------------------------------------------------------------- plumbing
def test_status_timings_and_warm_start(robot):
    rng = np.random.default_rng(13)
    contacts = [foot_contact(robot, "left"), foot_contact(robot, "right")]
    q = double_support_state(robot, rng)
    robot.update(q, np.zeros(robot.nv))
    tasks = motion_tasks(robot, rng, hard=False) + [PostureTask(robot, weight=1e-2)]
    # the shortcut off: ProxSuite itself answers every step (with it on, these inactive steps
    # never reach ProxSuite and their iteration count is 0 whatever the warm start does)
    ctrl = wbc.QPController(robot, contacts, tasks, inactive_shortcut=False)
    its, cold = [], []
    for i in range(20):
        qi = q.copy()
        qi[7:] += 1e-3 * math.sin(0.1 * i)
        res = ctrl.compute(qi, np.zeros(robot.nv))
        assert res.status.qp_status == "PROXQP_SOLVED", res.status.qp_status
        its.append(res.status.iterations)
        if i in (1, 10, 19):  # the same step solved cold, by a fresh controller
            cold.append(wbc.QPController(robot, contacts, tasks,
                                         inactive_shortcut=False).compute(qi, np.zeros(robot.nv)).status.iterations)
    t = res.status.timings_us
    for key in ("model_update", "matrices", "qp_setup", "qp_solver", "solve", "report", "total"):
        assert key in t and t[key] >= 0.0
    assert t["total"] >= t["model_update"] + t["matrices"] + t["solve"] - 1.0
    assert ctrl.last_result is res and np.array_equal(ctrl.last_tau, res.tau)
    # warm-started from the previous step, each step of this slowly varying problem takes fewer
    # iterations than the first, cold one, and than the same step solved cold
    assert its[0] >= 2 and max(its[1:]) < its[0], its
    assert all(its[i] < c for i, c in zip((1, 10, 19), cold)), (its, cold)
    for c in contacts:  # the report's fast margins are Contact.margins'
        exact = c.margins(res.forces[c.name])
        fast = res.status.contact_margins[c.name]
        assert list(fast) == list(exact) and all(fast[k] == pytest.approx(exact[k], rel=1e-12, abs=1e-12) for k in exact)


def test_timings_count_a_model_update_made_before_the_step(robot):
    """A behaviour that updates the robot before the controller's step (to read the model)
    does not make the step look cheaper: the update's time is in model_update and total."""
    rng = np.random.default_rng(14)
    contacts = [foot_contact(robot, "left"), foot_contact(robot, "right")]
    q = double_support_state(robot, rng)
    ctrl = wbc.QPController(robot, contacts, motion_tasks(robot, rng, hard=False) + [PostureTask(robot, weight=1e-2)])
    v = np.zeros(robot.nv)
    own = ctrl.compute(q, v).status.timings_us  # the step updates the robot itself
    assert own["model_update_before"] == 0.0
    q2 = q.copy()
    q2[7:] += 1e-3
    robot.update(q2, v)  # the behaviour's update, outside the step
    count, update_us = robot.update_count, robot.update_us
    t = ctrl.compute(q2, v).status.timings_us
    assert robot.update_count == count  # the step found the state computed
    assert update_us > 0.0 and t["model_update_before"] == update_us
    assert t["model_update"] >= update_us and t["total"] >= t["model_update"] + t["matrices"] + t["solve"] - 1.0
    cf = wbc.ClosedFormController(robot, contacts, motion_tasks(robot, rng, hard=True) + [PostureTask(robot, priority=1)])
    robot.update(q, v)
    tc = cf.compute(q, v).status.timings_us
    assert tc["model_update_before"] == robot.update_us and tc["total"] >= tc["model_update"]


def test_fast_inequality_cache_matches_the_contacts(robot):
    """formulation.contact_inequalities (cached) equals contacts.stack_inequalities, through
    parameter and activation changes."""
    from contacts import stack_inequalities
    from wbc.formulation import contact_inequalities

    left, right = foot_contact(robot, "left"), foot_contact(robot, "right")
    for change in (None, ("activation", 0.3), ("mu", 0.2), ("lx", 0.1), ("activation", 0.0), ("f_min", 5.0)):
        if change:
            setattr(right, *change)
        C1, d1 = stack_inequalities([left, right])
        C2, d2 = contact_inequalities([left, right])
        assert np.array_equal(C1, C2) and np.allclose(d1, d2, atol=0), change


def _random_qp(rng, k=12, m_eq=3, m_in=8, cond=1e6):
    Q, _ = np.linalg.qr(rng.standard_normal((k, k)))
    H = Q @ np.diag(np.logspace(0, -np.log10(cond), k)) @ Q.T
    H = 0.5 * (H + H.T)
    g = rng.standard_normal(k)
    A = rng.standard_normal((m_eq, k))
    b = rng.standard_normal(m_eq)
    C = rng.standard_normal((m_in, k))
    return H, g, A, b, C


def test_inactive_set_solution_is_the_exact_optimum():
    """The equality-constrained minimiser is returned exactly when it satisfies every
    inequality: it then equals what DAQP (exact active set, tight tolerances) finds, satisfies
    the KKT conditions (H x + g = Aᵀλ, A x = b); it is refused (None) as soon as one inequality
    (row, lower row bound or box) would be violated, and for dependent equalities."""
    from wbc.solvers import DAQPBackend, QPProblem, inactive_set_solution

    rng = np.random.default_rng(21)
    for trial in range(20):
        H, g, A, b, C = _random_qp(rng, m_eq=trial % 4)
        sol = inactive_set_solution(QPProblem(H, g, A, b, C, np.full(len(C), np.inf), None, None))
        assert sol is not None and sol.ok and sol.iterations == 0
        x = sol.x
        if A.shape[0]:
            assert np.allclose(A @ x, b, atol=1e-9)
            lam = np.linalg.lstsq(A.T, H @ x + g, rcond=None)[0]
            assert np.linalg.norm(A.T @ lam - (H @ x + g)) < 1e-8 * max(1.0, np.linalg.norm(g))
        else:
            assert np.linalg.norm(H @ x + g) < 1e-8 * max(1.0, np.linalg.norm(g))
        Cx = C @ x
        u = Cx + 0.1  # every row inactive, with slack: the QP's optimum is x
        lb, ub = x - 0.1, x + 0.1
        ref = DAQPBackend(primal_tol=1e-12).solve(H, g, A, b, C, u, lb, ub)
        got = inactive_set_solution(QPProblem(H, g, A, b, C, u, lb, ub, l=Cx - 0.1))
        assert got is not None and np.allclose(got.x, ref.x, rtol=1e-6, atol=1e-6 * np.abs(x).max())
        # one violated inequality of each kind: refused, the back-end decides
        j = trial % len(C)
        u_bad = u.copy()
        u_bad[j] = Cx[j] - 1e-7 * (1.0 + abs(Cx[j]))
        assert inactive_set_solution(QPProblem(H, g, A, b, C, u_bad, lb, ub)) is None
        l_bad = Cx - 0.1
        l_bad[j] = Cx[j] + 1e-7 * (1.0 + abs(Cx[j]))
        assert inactive_set_solution(QPProblem(H, g, A, b, C, u, lb, ub, l=l_bad)) is None
        ub_bad = ub.copy()
        ub_bad[j % len(x)] = x[j % len(x)] - 1e-7 * (1.0 + abs(x[j % len(x)]))
        assert inactive_set_solution(QPProblem(H, g, A, b, C, u, lb, ub_bad)) is None
    H, g, A, b, C = _random_qp(rng, m_eq=2)
    A_dep = np.vstack([A, A[0]])  # a repeated equality row
    assert inactive_set_solution(QPProblem(H, g, A_dep, np.append(b, b[0]), C, np.full(len(C), np.inf), None, None)) is None
    H_bad = H.copy()
    H_bad[0, 0] = -1.0  # not positive definite
    assert inactive_set_solution(QPProblem(H_bad, g, A, b, C, np.full(len(C), np.inf), None, None)) is None


def test_inactive_shortcut_hands_active_problems_to_the_backend(robot):
    """As used, the controller answers an inactive step without calling ProxSuite (0
    iterations) and hands a step with an active friction bound to ProxSuite, whose solution
    keeps the pyramid; both agree with the shortcut disabled."""
    for name, q, v, contacts, tasks in _backend_cases(robot):
        if name not in ("soft", "friction_active"):
            continue
        on = wbc.QPController(robot, contacts, tasks, energy_weight=CASE_ETA).compute(q, v)
        off = wbc.QPController(robot, contacts, tasks, inactive_shortcut=False, energy_weight=CASE_ETA).compute(q, v)
        assert on.status.ok and off.status.ok
        if name == "soft":
            assert on.status.qp_status == "SOLVED_NO_ACTIVE_INEQUALITY" and on.status.iterations == 0
        else:
            assert on.status.qp_status == "PROXQP_SOLVED" and on.status.iterations > 0
            assert_contacts_hold(contacts, on)
        assert np.linalg.norm(on.qdd - off.qdd) < 1e-6 * max(1.0, np.linalg.norm(off.qdd)), name
        assert np.linalg.norm(on.tau - off.tau) < 5e-5 * np.linalg.norm(off.tau), name


def test_active_set_solution_is_the_exact_optimum_of_an_active_qp():
    """With the active set of the optimum (DAQP's solution, exact active set), the
    equality-constrained step returns that optimum (to round-off), for active rows C x ≤ u,
    active lower rows l ≤ C x and active box bounds, with and without equalities; it refuses
    (None) a set with one active row missing (the step would violate it), one with an inactive
    row added (its multiplier has the wrong sign), and a set of another problem's shape."""
    from wbc.solvers import ACTIVE_SET_STATUS, DAQPBackend, QPProblem, active_set_of, active_set_solution

    rng = np.random.default_rng(5)
    tried = 0
    for trial in range(40):
        H, g, A, b, C = _random_qp(rng, m_eq=trial % 3)
        x_free = DAQPBackend(primal_tol=1e-12).solve(H, g, A, b, C, np.full(len(C), 1e20), None, None).x
        Cx = C @ x_free
        # cut the free optimum with a few rows and a box component, both sides
        u = Cx + np.where(rng.random(len(C)) < 0.3, -0.05, 0.2)
        l = Cx - np.where(rng.random(len(C)) < 0.2, -0.02, 0.3)
        l = np.minimum(l, u - 0.01)
        lb, ub = x_free - 0.5, x_free + 0.5
        ub[trial % len(ub)] = x_free[trial % len(ub)] - 0.03
        ref = DAQPBackend(primal_tol=1e-12).solve(H, g, A, b, C, u, lb, ub, l=l)
        if not ref.ok:
            continue
        act = active_set_of(ref.x, QPProblem(H, g, A, b, C, u, lb, ub, l))
        if act.empty:
            continue
        tried += 1
        sol = active_set_solution(QPProblem(H, g, A, b, C, u, lb, ub, l), act)
        assert sol is not None and sol.status == ACTIVE_SET_STATUS and sol.iterations == 0, trial
        assert np.allclose(sol.x, ref.x, rtol=1e-7, atol=1e-7 * max(1.0, np.abs(ref.x).max())), trial
        if act.upper:
            missing = dataclasses.replace(act, upper=act.upper[1:])
            assert active_set_solution(QPProblem(H, g, A, b, C, u, lb, ub, l), missing) is None, trial
        inactive = [i for i in range(len(C)) if i not in act.upper and i not in act.lower and u[i] - C[i] @ ref.x > 1e-3]
        if inactive:
            extra = dataclasses.replace(act, upper=tuple(sorted(act.upper + (inactive[0],))))
            assert active_set_solution(QPProblem(H, g, A, b, C, u, lb, ub, l), extra) is None, trial
        other_shape = dataclasses.replace(act, n_rows=act.n_rows + 1)
        assert active_set_solution(QPProblem(H, g, A, b, C, u, lb, ub, l), other_shape) is None
    assert tried >= 20


def test_last_active_set_answers_the_next_active_step(robot):
    """As used: a step with an active friction bound goes to ProxSuite; the next step on the
    same problem is answered with ProxSuite's active set (no back-end call) and agrees with
    the shortcut disabled, keeping the pyramid."""
    from wbc.solvers import ACTIVE_SET_STATUS

    for name, q, v, contacts, tasks in _backend_cases(robot):
        if name != "friction_active":
            continue
        ctrl = wbc.QPController(robot, contacts, tasks, energy_weight=CASE_ETA)
        first = ctrl.compute(q, v)
        assert first.status.qp_status == "PROXQP_SOLVED"
        q2 = q.copy()
        q2[7:] += 1e-5  # the next control step: a slightly different problem
        second = ctrl.compute(q2, v)
        off = wbc.QPController(robot, contacts, tasks, inactive_shortcut=False, energy_weight=CASE_ETA).compute(q2, v)
        assert second.status.qp_status == ACTIVE_SET_STATUS and second.status.iterations == 0
        assert_contacts_hold(contacts, second)
        assert np.linalg.norm(second.tau - off.tau) < 5e-5 * np.linalg.norm(off.tau)
        assert np.linalg.norm(second.qdd - off.qdd) < 1e-6 * max(1.0, np.linalg.norm(off.qdd))


def test_diagnostics_are_evaluated_when_read_with_the_values_of_their_step(robot):
    """``status.task_residuals`` and ``contact_margins`` are left to their first read (the step
    ends at τ, q̈, f_c); read later they are the step's own values (those of the eager
    ``wbc.result.report``), even after the caller changed the result's arrays in place and the
    contacts' activation for the next step."""
    from sims.bench.controllers import build_case, trajectory
    from wbc.formulation import build_problem
    from wbc.result import ControlStatus, report

    ctrl, q0 = build_case(robot, "double_support_walking", "qp")
    for q, v in trajectory(robot, q0, 3):
        res = ctrl.compute(q, v)
    assert res.status._pending is not None  # nothing evaluated by compute itself
    robot.update(q, v)
    eager = report(res.tau.copy(), build_problem(robot, ctrl.contacts, ctrl._active_tasks()), ctrl.contacts, ControlStatus())
    res.tau[:] = 0.0
    res.f_c[:] = 0.0
    ctrl.contacts[0].activation = 0.5
    try:
        lazy = res.status
        assert lazy.task_residuals.keys() == eager.status.task_residuals.keys()
        for name, val in eager.status.task_residuals.items():
            assert lazy.task_residuals[name] == pytest.approx(val, rel=1e-9, abs=1e-12)
        for name, m in eager.status.contact_margins.items():
            assert lazy.contact_margins[name] == pytest.approx(m, rel=1e-9, abs=1e-9)
        assert lazy._pending is None
    finally:
        ctrl.contacts[0].activation = 1.0
    # assigning replaces, after the pending values were evaluated (never overwritten later)
    res2 = ctrl.compute(q, v)
    res2.status.task_residuals = {"mine": 1.0}
    assert res2.status.task_residuals == {"mine": 1.0} and res2.status.contact_margins


def test_a_status_with_pending_diagnostics_equals_its_evaluated_copy(robot):
    """Equality compares the diagnostics' values, evaluated first (not the pending state)."""
    import copy

    from sims.bench.controllers import build_case

    ctrl, q0 = build_case(robot, "double_support_walking", "qp")
    st = ctrl.compute(q0, np.zeros(robot.nv)).status
    other = copy.deepcopy(st)
    other.task_residuals  # evaluated; st is still pending
    assert st._pending is not None and other._pending is None
    assert st == other
    other.task_residuals["com"] += 1.0
    assert st != other


# ------------------------------------------------------------ priorities, options, back-ends
@pytest.mark.parametrize("hard", [False, True])
def test_three_level_cascade_keeps_levels_0_and_1(robot, hard):
    """Three priority levels: CoM + torso (0), the left arm's posture (1), and at level 2 a
    posture of the same arm toward another target and of the legs (conflicting with both
    levels above). Adding level 2 leaves the accelerations achieved by levels 0 and 1 as they
    were (the cascade locks what each level achieved), and level 2 improves its own task."""
    rng = np.random.default_rng(31)
    contacts = [foot_contact(robot, "left"), foot_contact(robot, "right")]
    q = double_support_state(robot, rng)
    v = consistent_velocity(robot, q, contacts, rng)
    robot.update(q, v)
    top = motion_tasks(robot, rng, hard=hard)
    arm = [f"arm_left_{i}_joint" for i in range(1, 5)]
    legs = [f"leg_{s}_{i}_joint" for s in ("left", "right") for i in range(1, 7)]
    t1, t2 = q.copy(), q.copy()
    t1[7:] += 0.2
    t2[7:] -= 0.3
    middle = PostureTask(robot, t1, joints=arm, kp=20.0, priority=1, weight=1.0, name="arm_posture", hard=hard)
    bottom = PostureTask(robot, t2, joints=arm + legs, kp=20.0, priority=2, weight=1.0, name="low_posture")
    two = wbc.QPController(robot, contacts, top + [middle]).compute(q, v)
    three = wbc.QPController(robot, contacts, top + [middle, bottom]).compute(q, v)
    assert two.status.ok and three.status.ok, (two.status.message, three.status.message)
    robot.update(q, v)
    for task in top + [middle]:
        J, drift, _ = task.compute(robot)
        a2, a3 = J @ two.qdd + drift, J @ three.qdd + drift
        assert np.abs(a3 - a2).max() < 1e-6 * max(1.0, np.abs(a2).max()), (task.name, a3 - a2)
    Jb, db, fb = bottom.compute(robot)
    assert np.linalg.norm(Jb @ three.qdd + db - fb) < np.linalg.norm(Jb @ two.qdd + db - fb) - 1e-2
    # the conflict is real: level 2 alone under level 0 would move the arm elsewhere
    without_middle = wbc.QPController(robot, contacts, top + [bottom]).compute(q, v)
    Jm, dm, _ = middle.compute(robot)
    assert np.linalg.norm(Jm @ (without_middle.qdd - three.qdd)) > 1e-2


def test_higher_priority_conflict_is_diagnosed(robot):
    """A hard CoM task at level 1 that asks the opposite of the hard CoM task of level 0: level 0
    is met, level 1 relaxed, and the message says why (the higher levels, not the task alone)."""
    rng = np.random.default_rng(32)
    q = double_support_state(robot, rng)
    v = np.zeros(robot.nv)
    robot.update(q, v)
    contacts = [foot_contact(robot, "left"), foot_contact(robot, "right")]
    a = ComTask(robot.com + [0.0, 0.02, 0.0], kp=50.0, hard=True, name="com_a")
    b = ComTask(robot.com - [0.0, 0.02, 0.0], kp=50.0, hard=True, name="com_b", priority=1)
    res = wbc.QPController(robot, contacts, [a, b]).compute(q, v)
    st = res.status
    assert st.relaxed and not st.ok and not st.fallback
    assert st.message == "hard task(s) ['com_b'] at priority 1 relaxed: they conflict with the higher-priority levels", st.message
    assert st.task_residuals["com_a"] < 1e-6 and st.task_residuals["com_b"] > 1.0
    assert_contacts_hold(contacts, res)


def test_inconsistent_contact_bounds_are_diagnosed(robot):
    """f_min > f_max on a sole (set after construction, which checks it): no torque meets the
    contact conditions; the step falls back to the clipped rest torque and says so."""
    rng = np.random.default_rng(33)
    q = double_support_state(robot, rng)
    v = np.zeros(robot.nv)
    robot.update(q, v)
    contacts = [foot_contact(robot, "left"), foot_contact(robot, "right")]
    contacts[0].f_min, contacts[0].f_max = 10.0, 5.0
    res = wbc.QPController(robot, contacts, motion_tasks(robot, rng, hard=False)).compute(q, v)
    st = res.status
    assert st.fallback and not st.ok
    assert "cause: the contact conditions cannot be met by any torque" in st.message, st.message
    tau_b, _ = _independent_rest_torque(robot, q, v, contacts)
    expected = np.clip(tau_b, -robot.torque_limits, robot.torque_limits)
    assert np.abs(res.tau - expected).max() < 1e-6 * np.abs(expected).max()


def test_velocity_limits_bound_the_acceleration(robot):
    """``VelocityLimits(horizon=h)``: a joint moving 0.05 rad/s below its velocity limit (toward it,
    then away from the other bound) may accelerate at most (q̇_max − q̇)/h toward it; a posture
    task pulling hard meets that bound; without the option the acceleration is larger."""
    contacts = [foot_contact(robot, "left"), foot_contact(robot, "right")]
    h = 0.05
    for name, sign in (("arm_left_4_joint", 1.0), ("arm_right_4_joint", -1.0)):
        j = robot.model.getJointId(name)
        iq, iv = robot.model.joints[j].idx_q, robot.model.joints[j].idx_v
        vmax = robot.model.velocityLimit[iv]
        q = robot.q_reference()
        v = np.zeros(robot.nv)
        v[iv] = sign * (vmax - 0.05)  # an arm joint: the soles' J_c v = 0 still holds
        robot.update(q, v)
        target = q.copy()
        target[iq] += sign * 1.0
        tasks = [ComTask(robot.com.copy(), kp=50.0), PostureTask(robot, target, joints=[name], kp=400.0, kd=0.0, weight=1.0)]
        free = wbc.QPController(robot, contacts, tasks).compute(q, v)
        lim = wbc.QPController(robot, contacts, tasks, limits=[wbc.VelocityLimits(horizon=h)]).compute(q, v)
        bound = 0.05 / h  # (q̇_max − |q̇|)/h toward the bound
        assert sign * free.qdd[iv] > bound + 1.0, (name, free.qdd[iv])
        assert lim.status.ok, lim.status.message
        assert sign * lim.qdd[iv] <= bound + 1e-6 and sign * lim.qdd[iv] == pytest.approx(bound, rel=1e-3), (name, lim.qdd[iv])


def test_torque_energy_is_the_closed_form_with_torque_energy(robot):
    """``energy="torque"`` (the paper's (26), τ_b = 0): with hard tasks and no active inequality
    the QP is the closed form with the same energy. Without any task it holds nothing (τ = 0
    while the default's τ_b holds the robot). With a hard CoM task at rest the two energies give
    the same torque: g(q) = m J_comᵀ g₀, so S M g = (J_com M Sᵀ)ᵀ m g₀ lies in the CoM rows'
    span and τ_b has no part in the tasks' null space."""
    rng = np.random.default_rng(34)
    left, right = foot_contact(robot, "left"), foot_contact(robot, "right")
    contacts = [left, right]
    checked = 0
    for _ in range(10):
        q = double_support_state(robot, rng)
        v = consistent_velocity(robot, q, contacts, rng)
        robot.update(q, v)
        tasks = motion_tasks(robot, rng, hard=True)
        cf = wbc.ClosedFormController(robot, contacts, tasks, energy="torque").compute(q, v)
        if not (cf.status.ok and cf.status.clipped == 0 and cf.status.min_contact_margin() > 1.0
                and np.all(np.abs(cf.tau) < 0.95 * robot.torque_limits)):
            continue
        qp = wbc.QPController(robot, contacts, tasks, energy="torque").compute(q, v)
        assert qp.status.ok, qp.status.message
        assert np.linalg.norm(qp.tau - cf.tau) < 1e-6 * np.linalg.norm(cf.tau)
        checked += 1
        if checked == 2:
            break
    assert checked == 2
    v = np.zeros(robot.nv)
    robot.update(q, v)
    torque = wbc.QPController(robot, contacts, tasks, energy="torque").compute(q, v)
    total = wbc.QPController(robot, contacts, tasks).compute(q, v)
    assert torque.status.ok and total.status.ok
    assert np.linalg.norm(torque.tau - total.tau) < 1e-6 * np.linalg.norm(total.tau)
    ctrl = wbc.QPController(robot, contacts, [], energy="torque")
    prob = wbc.build_problem(robot, contacts, [])
    assert not ctrl.rest_torque(prob).any()
    tau_b, _ = _independent_rest_torque(robot, q, v, contacts)
    assert np.linalg.norm(wbc.QPController(robot, contacts, []).rest_torque(prob) - tau_b) < 1e-6 * np.linalg.norm(tau_b)


def test_qpsolvers_backend_agrees_with_daqp(robot):
    """``solver="proxqp"`` goes through qpsolvers (stateless, :class:`wbc.solvers.QpsolversBackend`):
    on the soft and the friction-active problems it answers, keeps the contacts and gives DAQP's
    q̈. Its own defaults stop far from the optimum on this ill-conditioned Hessian (measured:
    q̈ 150 % off on the soft problem, still "solved"), hence eps_abs = 1e-9 (1e-4 of q̈ then)."""
    from wbc.solvers import QpsolversBackend

    for name, q, v, contacts, tasks in _backend_cases(robot)[:3:2]:
        ctrl = wbc.QPController(robot, contacts, tasks, solver="proxqp", inactive_shortcut=False, energy_weight=CASE_ETA,
                                solver_options={"eps_abs": 1e-9})
        res = ctrl.compute(q, v)
        assert isinstance(ctrl._backends[(0, False)], QpsolversBackend)
        assert res.status.ok and res.status.qp_status == "solved", (name, res.status.message)
        assert_contacts_hold(contacts, res, tol=1e-5)
        ref = wbc.QPController(robot, contacts, tasks, solver="daqp", inactive_shortcut=False,
                               energy_weight=CASE_ETA).compute(q, v)
        assert np.linalg.norm(res.qdd - ref.qdd) < 1e-3 * max(1.0, np.linalg.norm(ref.qdd)), name


def test_proxsuite_failure_is_answered_by_daqp(robot):
    """ProxSuite capped at one iteration fails on the friction-active problem (feasible): DAQP
    re-solves it, the step is ok with DAQP's optimum and its status says so; while the failure
    lasts DAQP answers first (the next step)."""
    _, q, v, contacts, tasks = _backend_cases(robot)[2]
    ctrl = wbc.QPController(robot, contacts, tasks, inactive_shortcut=False, energy_weight=CASE_ETA,
                            solver_options={"max_iter": 1})
    res = ctrl.compute(q, v)
    assert res.status.ok and not res.status.fallback
    assert "after ProxSuite's PROXQP_MAX_ITER_REACHED" in res.status.qp_status, res.status.qp_status
    ref = wbc.QPController(robot, contacts, tasks, solver="daqp", inactive_shortcut=False, energy_weight=CASE_ETA).compute(q, v)
    assert np.linalg.norm(res.tau - ref.tau) < 1e-9 * np.linalg.norm(ref.tau)
    assert_contacts_hold(contacts, res)
    nxt = ctrl.compute(q, v)  # ProxSuite is tried again, cold (no warm start from a failure)
    assert nxt.status.ok and "after ProxSuite's PROXQP_MAX_ITER_REACHED" in nxt.status.qp_status, nxt.status.qp_status
    assert np.linalg.norm(nxt.tau - ref.tau) < 1e-9 * np.linalg.norm(ref.tau)


def test_jacobi_scaled_problem_has_the_optimum_of_its_well_scaled_original():
    """A QP known in well-scaled variables z (cond(H_z) = 1e3, box, equalities, inequalities),
    written in x = S⁻¹ z with S spanning 8 decades (diag(H_x) from 1e-8 to 1e8, as a narrow sole's
    ankle torque against a CoM task): solved through :meth:`QPProblem.jacobi_scaled` its optimum
    is S⁻¹ z* (z* by DAQP on the well-scaled problem) to 1e-8 relative per component (DAQP's
    tolerances, 1e-8 primal), and the scaled Hessian has a unit diagonal."""
    from wbc.backends import make_backend
    from wbc.qp_problem import QPProblem

    rng = np.random.default_rng(3)
    k = 12
    Hz, gz, Az, bz, Cz = _random_qp(rng, k=k, m_eq=2, m_in=10, cond=1e3)
    uz = rng.uniform(0.1, 1.0, 10)
    zb = np.full(k, 0.8)
    z = make_backend("daqp").solve(QPProblem(Hz, gz, Az, bz, Cz, uz, -zb, zb))
    assert z.ok and z.iterations > 0  # active inequalities: not the unconstrained optimum
    s = np.logspace(-4, 4, k)  # x = z / s
    bad = QPProblem(s[:, None] * Hz * s, s * gz, Az * s, bz, Cz * s, uz, -zb / s, zb / s)
    scaled, d = bad.jacobi_scaled()
    assert np.allclose(scaled.H.diagonal(), 1.0, rtol=1e-12, atol=0)
    y = make_backend("daqp").solve(scaled)
    assert y.ok
    x = d * y.x
    np.testing.assert_allclose(x * s, z.x, rtol=0, atol=1e-8 * np.abs(z.x).max())


def test_jacobi_scaling_leaves_the_controllers_answers_at_round_off(robot):
    """The scaling is a change of variables: with and without it, DAQP's τ on the back-end
    cases (active friction and relaxed hard tasks among them) agree to 1e-5 relative: the
    internal-force torques are curved only by ε, ~1e-10 of the largest curvature, so either
    solve's round-off there is ~1e-16 × 1e10 = 1e-6 relative (measured ≤ 1.2e-6, on the relaxed
    case; ProxSuite and DAQP agree to 5e-5, test_backends_agree); q̈, which does not see those
    torques, to 1e-6 (measured 1.8e-7 on the relaxed case, whose hard tasks weigh 1e4: condition
    number 8e12 unscaled; ≤ 3e-12 on the others; there the scaled answer's objective is the lower
    one, by 5e-14 relative, both feasible to 1e-14)."""
    for name, q, v, contacts, tasks in _backend_cases(robot):
        res = {on: wbc.QPController(robot, contacts, tasks, solver="daqp", inactive_shortcut=False, jacobi_scaling=on,
                                    energy_weight=CASE_ETA).compute(q, v) for on in (True, False)}
        a, b = res[True], res[False]
        assert not a.status.fallback and not b.status.fallback, name
        assert a.status.relaxed == b.status.relaxed == (name == "relaxed")
        scale = np.linalg.norm(b.tau)
        assert np.linalg.norm(a.tau - b.tau) < 1e-5 * scale, (name, np.linalg.norm(a.tau - b.tau) / scale)
        assert np.linalg.norm(a.qdd - b.qdd) < 1e-6 * max(1.0, np.linalg.norm(b.qdd)), name
