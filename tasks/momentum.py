"""Centroidal angular momentum task (see docs/extending.md)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .base import MotionTask


class AngularMomentumTask(MotionTask):
    """Centroidal angular momentum damping: k̇ = −K_d k, with k = L / m the angular momentum
    about the CoM per unit mass (m²/s), so the weights compare with those of accelerations.

    Coordinate k = A_g[3:6] q̇ / m (A_g the centroidal momentum matrix, Orin & Goswami), so
    J = A_g[3:6] / m and J̇q̇ = Ȧ_g[3:6] q̇ / m; the error is zero (no stiffness, ``kp`` = 0),
    f* = −K_d k. With contacts the QP realises it with the contact moments about the CoM and
    with counter-motions of the limbs; in flight k is conserved and a behaviour removes the task.
    """

    def __init__(self, robot, *, kd=10.0, name: str = "angular_momentum", **kwargs):
        super().__init__(name, 3, kp=0.0, kd=kd, **kwargs)
        self._model = robot.model
        self._data = robot.model.createData()  # its own buffers: robot.data holds the step's drifts
        self._mass = float(pin.computeTotalMass(robot.model))
        self._state = None

    def _update(self, robot):
        if self._state is None or not (np.array_equal(self._state[0], robot.q) and np.array_equal(self._state[1], robot.v)):
            pin.computeCentroidalMapTimeVariation(self._model, self._data, robot.q, robot.v)
            m = self._mass  # (computeCentroidalMapTimeVariation leaves data.mass unset)
            self._J = self._data.Ag[3:] / m
            self._drift = (self._data.dAg[3:] @ robot.v) / m
            self._state = (robot.q.copy(), robot.v.copy())

    def error(self, robot):
        return np.zeros(3)

    def velocity(self, robot):
        self._update(robot)
        return self._J @ robot.v

    def jacobian(self, robot):
        self._update(robot)
        return self._J

    def drift(self, robot):
        self._update(robot)
        return self._drift
