"""ContactForceTask's force-feedback law (tasks/force.py):

    f_d = f* + k_p e + k_i ∫ e dt,   e = f* − f̂,

f̂ the measured force low-passed with time constant τ, the integral clamped, f_d never of the
opposite sign of f*. Checked against the law's closed forms and, in closed loop with a plant
that delivers only a fraction of the commanded force, against the integral's defining property
(no steady-state error); the controller's contact force equals f_d.
"""

from __future__ import annotations

import numpy as np
import pytest

import wbc
from contacts import PointContact, foot_contact
from tasks import ComTask, ContactForceTask
from tests.reference import pinocchio_constraint_dynamics

DT = 1e-3


@pytest.fixture(scope="module")
def talos():
    return wbc.load_robot("talos")


def hand(**kw):
    return PointContact("gripper_left_base_link", name="hand", f_min=0.0, **kw)


def target_of(task, talos=None):
    return task.rows(talos, [task.contact])[1]


def test_without_gains_the_target_is_feed_forward():
    task = ContactForceTask(hand(), {"Fz": -20.0})
    assert not task.feedback
    task.set_measured({"Fz": -5.0}, DT)
    np.testing.assert_array_equal(target_of(task), [-20.0])


def test_proportional_term_pushes_against_the_error():
    """Measured push too weak (−10 N of −20 N): f_d = −20 + k_p (−20 + 10) pushes harder; too
    strong: pushes less."""
    task = ContactForceTask(hand(), {"Fz": -20.0}, kp_force=0.5)
    np.testing.assert_array_equal(target_of(task), [-20.0])  # no measurement yet
    task.set_measured({"Fz": -10.0}, DT)
    assert target_of(task)[0] == pytest.approx(-25.0)
    task.set_measured({"Fz": -30.0}, DT)
    assert target_of(task)[0] == pytest.approx(-15.0)
    # a far too strong push never turns the desired push into a pull
    task.set_measured({"Fz": -100.0}, DT)
    assert target_of(task)[0] == 0.0


def test_integral_accumulates_the_error_and_is_clamped():
    task = ContactForceTask(hand(), {"Fz": -20.0}, ki_force=50.0)
    for k in range(1, 11):
        task.set_measured({"Fz": -10.0}, DT)  # e = −10 N
        assert target_of(task)[0] == pytest.approx(-20.0 - 50.0 * 10.0 * DT * k)
    for _ in range(1000):
        task.set_measured({"Fz": -10.0}, DT)
    assert target_of(task)[0] == pytest.approx(-30.0)  # clamped at 0.5 |f*| = 10 N
    task.reset_feedback()
    np.testing.assert_array_equal(target_of(task), [-20.0])
    limited = ContactForceTask(hand(), {"Fz": -20.0}, ki_force=50.0, integral_limit=2.0)
    for _ in range(100):
        limited.set_measured({"Fz": -10.0}, DT)
    assert target_of(limited)[0] == pytest.approx(-22.0)


def test_measurement_filter_is_first_order():
    tau = 0.01
    task = ContactForceTask(hand(), {"Fz": -20.0}, kp_force=1.0, filter_tau=tau)
    task.set_measured({"Fz": -20.0}, DT)  # the first measurement initialises the filter
    for k in range(1, 30):
        task.set_measured({"Fz": -10.0}, DT)  # a step of +10 N
        fhat = -20.0 + 10.0 * (1.0 - (tau / (tau + DT)) ** k)
        assert task.measured[0] == pytest.approx(fhat)
        assert target_of(task)[0] == pytest.approx(-20.0 + (-20.0 - fhat))


def test_integral_removes_a_plant_that_delivers_less_force():
    """Closed loop with a plant whose contact delivers 80 % of the commanded force: the
    feed-forward settles at 16 N, the integral law at the 20 N target (within 0.1 %); the
    proportional law alone leaves e = (1 − g) f* / (1 + g k_p)."""
    def settle(**gains):
        task = ContactForceTask(hand(), {"Fz": -20.0}, **gains)
        for _ in range(3000):
            task.set_measured({"Fz": 0.8 * target_of(task)[0]}, DT)
        return 0.8 * target_of(task)[0]

    assert settle() == pytest.approx(-16.0)
    assert settle(ki_force=20.0) == pytest.approx(-20.0, rel=1e-3)
    assert settle(kp_force=0.5) == pytest.approx(-20.0 + 0.2 * 20.0 / 1.4, rel=1e-6)


def test_the_controller_applies_the_desired_force(talos):
    """With feedback the controller's (and the rigid dynamics') hand force is f_d, not f*."""
    q, v = talos.q_reference(), np.zeros(talos.nv)
    talos.update(q, v)
    h = hand().bind(talos)
    contacts = [foot_contact(talos, "left"), foot_contact(talos, "right"), h]
    task = ContactForceTask(h, {"Fz": -20.0}, kp_force=1.0)
    task.set_measured({"Fz": -15.0}, DT)
    res = wbc.ClosedFormController(talos, contacts, [ComTask(talos.com.copy()), task], clip=False).compute(q, v)
    _, f = pinocchio_constraint_dynamics(talos, q, v, res.tau, contacts)
    assert res.forces["hand"][2] == pytest.approx(-25.0, rel=1e-8)
    assert f[12 + 2] == pytest.approx(-25.0, rel=1e-8)


@pytest.mark.parametrize("kw", [{"kp_force": -1.0}, {"ki_force": float("nan")}, {"filter_tau": -0.1},
                                {"integral_limit": -1.0}])
def test_bad_gains_are_refused(kw):
    with pytest.raises(wbc.WbcError, match="ContactForceTask"):
        ContactForceTask(hand(), {"Fz": -20.0}, **kw)


def test_bad_measurement_is_refused():
    task = ContactForceTask(hand(), {"Fz": -20.0}, ki_force=1.0)
    with pytest.raises(wbc.WbcError, match="finite"):
        task.set_measured({"Fz": float("nan")}, DT)
    with pytest.raises(wbc.WbcError, match="finite"):
        task.set_measured({"Fz": -20.0}, 0.0)


# ------------------------------------------------------------------ MuJoCo's sliding contact
def _sliding_ball(speed: float, mu: float = 0.2, push: float = 20.0) -> np.ndarray:
    """A 2 kg ball (radius 4.5 cm, the window's sponge) on a vertical glass with the MuJoCo
    plant's contact options, pushed on it with a constant force and dragged along it at
    ``speed`` by a stiff velocity servo (no whole-body controller): the normal contact force
    of each step after the start [N]."""
    import mujoco

    from sims.mujoco_plant import CONTACT

    sr, si = CONTACT["solref"], CONTACT["solimp"]
    xml = f"""<mujoco><option timestep="0.001" gravity="0 0 0" cone="{CONTACT['cone']}" impratio="{CONTACT['impratio']}"
      solver="Newton" iterations="{CONTACT['iterations']}" tolerance="{CONTACT['tolerance']}"
      noslip_iterations="{CONTACT['noslip_iterations']}" integrator="implicitfast"/>
      <worldbody><geom type="box" size="1 0.005 1" pos="0 -0.005 0" friction="{mu} 0 0" priority="1"
        solref="{sr[0]} {sr[1]}" solimp="{' '.join(map(str, si))}"/>
      <body pos="0 0.045 0"><joint type="slide" axis="1 0 0"/><joint type="slide" axis="0 1 0"/>
        <joint type="slide" axis="0 0 1"/><geom type="sphere" size="0.045" mass="2" friction="1 0 0"
        solref="{sr[0]} {sr[1]}" solimp="{' '.join(map(str, si))}"/></body></worldbody></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    f6, out = np.zeros(6), []
    for i in range(2000):
        v_ref = speed if i >= 300 else 0.0
        d.qfrc_applied[:] = [400.0 * (v_ref - d.qvel[0]) + mu * push * (v_ref > 0), -push, -200.0 * d.qvel[2]]
        mujoco.mj_step(m, d)
        fn = 0.0
        for k in range(d.ncon):
            mujoco.mj_contactForce(m, d, k, f6)
            fn += f6[0]
        out.append(fn)
    return np.array(out[1000:])


def test_mujoco_sliding_contact_chatters_under_a_constant_push():
    """docs/mujoco.md's explanation of the window's hand-force chatter: with no controller, a
    constant 20 N push on a ball sliding at the wiping speed (0.147 m/s) on μ = 0.2 gives a
    contact force that drops to 0 N on some steps (the ball leaves the glass) with the right
    mean, while at 0.03 m/s it is the push at every step, and on frictionless glass too."""
    fast = _sliding_ball(0.147)
    assert fast.min() == 0.0 and fast.max() > 22.0
    assert abs(fast.mean() - 20.0) < 0.2  # the impulse is right, only its timing chatters
    for f in (_sliding_ball(0.03), _sliding_ball(0.147, mu=0.0)):
        np.testing.assert_allclose(f, 20.0, rtol=1e-3)


def test_window_feeds_the_measured_hand_force_to_its_force_task():
    """Window(force_feedback=...) builds the hand's force task with those gains and gives it
    the plant's measured normal force (robot on the glass: Fz = −f_meas) at each contact step."""
    from sims.behaviours.window import Window

    beh = Window(wbc.load_robot("talos"), steps=0, force_feedback={"kp_force": 0.5, "ki_force": 10.0})
    task = beh.force_task
    assert (task.kp_force, task.ki_force) == (0.5, 10.0)
    beh.controller_dt = DT
    beh.t_touch, beh.phase, beh.touch_point = 0.0, "press", beh.start_point.copy()
    beh._update_contact(beh.t_press, 15.0)  # the force ramp is over: f* = −20 N
    np.testing.assert_allclose(task.measured, [-15.0])
    np.testing.assert_allclose(task.desired(), [-20.0 + 0.5 * (-5.0) + 10.0 * (-5.0) * DT])
