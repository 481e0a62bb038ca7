"""The walking controller's double-support step written out by hand: the floor of pure Python.

:class:`InlinedWalkingStep` computes the same torque as the ``double_support_walking``
benchmark case's :class:`~wbc.qp.QPController` (the tests compare: 1e-9 relative) with every
abstraction removed: no task or row objects, no priority levels, no status, no exact contact
margins, the task set and its gains fixed when it is built, every Pinocchio call and NumPy
product made inline. What is left is the arithmetic of §II–§III and the Python and NumPy
calls it needs:

    Pinocchio: A, b + g, the Jacobians and CoM (one ``computeAllTerms``), A⁻¹, the frames;
    contacts (4)–(12): Λ_c⁻¹ = UᵀU, X = U⁻ᵀJ_cA⁻¹, M = A⁻¹ − XᵀX, q̈₀, J̄_cᵀ, μ_c + p_c;
    tasks: Y = J M Sᵀ, r = f* − J̇q̇ − J q̈₀ (CoM, three orientations), the postures' rows of
    M Sᵀ, the two force tasks' G F_τ (their own ``rows``, already written in plain floats);
    the objective divided by η, W + Σ (w/η) YᵀY + ε tr(W)/k I, scaled; one Cholesky solve;
    the check that no contact condition and no torque bound is active.

It answers only the steps where no inequality is active (``status.ok`` False otherwise: the
controller would then try its last active set or call ProxSuite). ``python -m sims.bench
--cases double_support_walking`` times it as ``inlined_floor`` beside the controller: what
any Python implementation of this step costs at least on the machine, and so how much of
the controller's time is its generality.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from scipy.linalg.lapack import dpotrf as _dpotrf
from scipy.linalg.lapack import dpotrs as _dpotrs
from scipy.linalg.lapack import dtrtri as _dtrtri

from wbc.exceptions import WbcError
from wbc.formulation import contact_inequalities
from wbc.result import ControlResult, ControlStatus
from wbc.robot import _symmetrize_from_upper

#: the task names of the benchmark's ``double_support_walking`` case, in order
WALKING_TASKS = ("com", "pelvis", "torso", "head", "posture", "arms", "foot_moments", "foot_shear")


class InlinedWalkingStep:
    """``compute(q, v)`` → :class:`~wbc.result.ControlResult` (τ, q̈, f_c; no residuals or
    margins) for the task set of ``ctrl`` (the ``double_support_walking`` case's controller;
    its targets, gains and weights are read once, here)."""

    def __init__(self, ctrl):
        names = tuple(t.name for t in ctrl.tasks)
        if names != WALKING_TASKS or len(ctrl.contacts) != 2:
            raise WbcError(f"InlinedWalkingStep needs the double_support_walking task set {WALKING_TASKS}, got {names}")
        if ctrl.limits or ctrl.energy != "total" or ctrl.regularization_scale != "energy":
            raise WbcError("InlinedWalkingStep covers the QP's defaults only (no limits, total energy, 'energy' scaling)")
        robot = self.robot = ctrl.robot
        self.model, self.data = robot.model, robot.data
        self.contacts = list(ctrl.contacts)
        self.fl, self.fr = (c.frame_id(robot) for c in self.contacts)
        com, *orient = ctrl.tasks[:4]
        legs, arms = ctrl.tasks[4:6]
        self.moments, self.shear = ctrl.tasks[6:8]
        self.com_target = com.target.copy()
        self.frames = [t._frame(robot) for t in orient]
        self.rotations = [t.target.rotation.copy() for t in orient]
        eta = ctrl.energy_weight
        self.kp = np.concatenate([com.kp] + [t.kp for t in orient])
        self.kd = np.concatenate([com.kd] + [t.kd for t in orient])
        self.w_motion = np.concatenate([np.full(t.dim, t.weight / eta) for t in (com, *orient)])
        k = robot.k
        iq = np.empty(k, dtype=int)
        self.q_ref, self.kp_post, self.kd_post, self.w_post = np.empty(k), np.empty(k), np.empty(k), np.empty(k)
        for t in (legs, arms):
            i = t.idx_v - 6
            self.q_ref[i], self.kp_post[i], self.kd_post[i] = t.target, t.kp, t.kd
            self.w_post[i] = t.weight / eta
            iq[i] = t.idx_q
        if sorted(iq) != list(range(7, 7 + k)):
            raise WbcError("InlinedWalkingStep needs the two postures to cover every actuated joint once")
        self.w_force = np.concatenate([np.full(t.dim, t.weight / eta) for t in (self.moments, self.shear)])
        C, self.d = contact_inequalities(self.contacts)
        self.C = np.array(C)
        self.lim = ctrl.torque_limits
        self.eps = ctrl.regularization
        self.k = k

    def compute(self, q, v) -> ControlResult:
        model, data, k = self.model, self.data, self.k
        robot = self.robot
        pin.computeAllTerms(model, data, q, v)
        pin.updateFramePlacements(model, data)
        com = pin.centerOfMass(model, data, pin.KinematicLevel.ACCELERATION, False)
        # the force tasks read robot.data through the robot's per-state cache: a new state
        robot.q, robot._state_key, robot._pose_lists = q, None, {}
        Ai = _symmetrize_from_upper(pin.computeMinverse(model, data, q))
        nle = data.nle
        LOCAL, LWA = pin.LOCAL, pin.LOCAL_WORLD_ALIGNED
        fl, fr = self.fl, self.fr
        # contact dynamics (4)–(12), as wbc.dynamics.contact_dynamics
        Jc = np.concatenate([pin.getFrameJacobian(model, data, fl, LOCAL), pin.getFrameJacobian(model, data, fr, LOCAL)])
        drift = np.concatenate([pin.getFrameClassicalAcceleration(model, data, fl, LOCAL).vector,
                                pin.getFrameClassicalAcceleration(model, data, fr, LOCAL).vector])
        JA = Jc @ Ai
        U, info = _dpotrf(JA @ Jc.T, lower=0, clean=1, overwrite_a=1)
        if info:
            raise WbcError("InlinedWalkingStep: the two soles' Λ_c does not exist")
        Ui = _dtrtri(U, lower=0)[0]
        X = Ui.T @ JA
        z = Ui.T @ drift
        F_tau = (Ui @ X)[:, 6:]
        f0 = -(Ui @ (X @ nle - z))
        M = Ai - X.T @ X
        Mnle = M @ nle
        qdd0 = -(X.T @ z) - Mnle
        MS = M[:, 6:]
        W = MS[6:]
        # motion tasks: f* = K_d(0 − J q̇) + K_p e (21), Y = J M Sᵀ, r = f* − J̇q̇ − J q̈₀
        oMf = data.oMf
        J = np.concatenate([data.Jcom] + [pin.getFrameJacobian(model, data, f, LWA)[3:] for f in self.frames])
        dJ = np.concatenate([data.acom[0]] + [pin.getFrameClassicalAcceleration(model, data, f, LWA).vector[3:]
                                              for f in self.frames])
        e = np.concatenate([self.com_target - com] + [pin.log3(R @ oMf[f].rotation.T)
                                                      for R, f in zip(self.rotations, self.frames)])
        Y = J @ MS
        r = self.kp * e - self.kd * (J @ v) - dJ - J @ qdd0
        # postures: J = S, so Y = W's rows
        rp = self.kp_post * (self.q_ref - q[7:]) - self.kd_post * v[6:] - qdd0[6:]
        # force tasks on f_c = F_τ τ + f0
        G = np.concatenate([self.moments.rows(robot, self.contacts)[0], self.shear.rows(robot, self.contacts)[0]])
        Yf = G @ F_tau
        rf = -(G @ f0)
        # the objective divided by η (as QPController._objective)
        Ym, Yfw, Wp = Y.T * self.w_motion, Yf.T * self.w_force, W.T * self.w_post
        H = Ym @ Y
        H += Yfw @ Yf
        H += Wp @ W
        H += W
        g = -Mnle[6:] - Ym @ r - Yfw @ rf - Wp @ rp
        tr = H.trace()
        rho = self.eps * W.trace() / k
        H.reshape(-1)[:: k + 1] += rho
        s = k / (tr + k * rho)
        H *= s
        g *= s
        c, info = _dpotrf(H, lower=0)
        tau = _dpotrs(c, g)[0]
        np.negative(tau, out=tau)
        lim = self.lim
        ok = not info and bool((self.C @ (F_tau @ tau + f0) <= self.d).all() and (tau <= lim).all() and (tau >= -lim).all())
        f = F_tau @ tau + f0
        status = ControlStatus(ok=ok, solver="inlined", qp_status="SOLVED_NO_ACTIVE_INEQUALITY" if ok else "ACTIVE_INEQUALITY")
        forces = {c.name: f[6 * i : 6 * i + 6] for i, c in enumerate(self.contacts)}
        return ControlResult(tau, MS @ tau + qdd0, f, forces, status)


__all__ = ["InlinedWalkingStep", "WALKING_TASKS"]
