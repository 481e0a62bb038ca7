"""Metrics that name a joint: the same joint whatever round-off decides between joints tied at
their torque limit (the jump's ``max_torque_ratio`` and ``push_torque_ratio``).

Reference: torque logs built here with joints at their limit exactly and within round-off of it,
in either order in time; the joint named must be the first of the tied ones in model order."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from sims.behaviours.jump.metrics import RATIO_TIE, _torque_metrics

NAMES = ["hip", "knee", "ankle", "arm", "elbow", "wrist", "neck", "torso"]
LIMITS = np.array([100.0, 200.0, 150.0, 50.0, 40.0, 30.0, 20.0, 80.0])


def beh():
    return SimpleNamespace(robot=SimpleNamespace(actuated_joint_names=NAMES, torque_limits=LIMITS),
                           t_push=0.1, t_takeoff=0.3)


def log_with(saturations):
    """Torques at 40 % of the limits, and ``{joint index: (time index, ratio)}`` on top."""
    t = np.arange(0.0, 0.4, 0.01)
    tau = np.tile(0.4 * LIMITS, (len(t), 1))
    for j, (k, r) in saturations.items():
        tau[k, j] = -r * LIMITS[j]  # either sign: |τ| counts
    return {"t": t, "tau": tau}


@pytest.mark.parametrize("saturations", [
    {2: (15, 1.0), 1: (20, 1.0 - 1e-12), 4: (12, 1.0 - 1e-9)},  # the knee at the limit last, by round-off below
    {2: (15, 1.0 - 1e-12), 1: (20, 1.0), 4: (12, 1.0)},  # the same with round-off the other way
    {4: (12, 1.0), 2: (15, 1.0), 1: (20, 1.0)},  # exact ties, the elbow first in time
])
def test_the_joint_at_the_limit_is_the_first_tied_one_in_model_order(saturations):
    m = _torque_metrics(beh(), log_with(saturations))
    top = m["max_torque_ratio"]
    assert top["joint"] == "knee" and top["t"] == pytest.approx(0.20)
    assert top["ratio"] == pytest.approx(1.0, abs=1e-9)
    assert top["joints_at_max"] == ["knee", "ankle", "elbow"]
    # the push-off's six most loaded joints: the tied ones first, in model order, then the rest
    push = list(m["push_torque_ratio"])
    assert push[:3] == ["knee", "ankle", "elbow"] and len(push) == 6


def test_a_ratio_below_the_limit_by_more_than_the_tie_is_not_tied():
    m = _torque_metrics(beh(), log_with({1: (20, 1.0 - 10 * RATIO_TIE), 4: (12, 1.0)}))
    assert m["max_torque_ratio"]["joint"] == "elbow" and m["max_torque_ratio"]["joints_at_max"] == ["elbow"]
    assert list(m["push_torque_ratio"])[:2] == ["elbow", "knee"]
