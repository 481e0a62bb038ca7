"""The runner's per-part loop times (``loop_time_us`` in metrics.json): the model update the
behaviour does for the controller is its own part, the one the controller's step counts."""

from __future__ import annotations

import numpy as np
import pytest

import wbc
from sims.behaviours.walk import Walk
from sims.runner import RunConfig, Runner


def test_the_model_update_is_split_from_the_behaviours_time():
    """The walk updates the robot at the step's state before its controller's call; the
    controller reports that update's time as ``model_update_before``. The loop's
    ``model_update`` is its mean over the steps (read back from each step's status), and the
    behaviour's part no longer contains it."""
    beh = Walk(wbc.load_robot("talos"), steps=1)
    seen = []
    compute = beh.controller.compute

    def spy(q, v):
        res = compute(q, v)
        seen.append(res.status.timings_us["model_update_before"])
        return res

    beh.controller.compute = spy
    m = Runner(beh, RunConfig(duration=0.03, quiet=True, baseline=False)).run()
    loop = m["loop_time_us"]
    assert set(loop) == {"state", "behaviour", "controller", "logging", "plant_step", "model_update"}
    assert len(seen) == 30 and min(seen) > 0  # the walk's own update before each call
    assert loop["model_update"] == pytest.approx(np.mean(seen), rel=1e-9)
    assert all(x >= 0 for x in loop.values())
