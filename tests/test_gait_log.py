"""The run log's contact margins, evaluated after the run, equal the controller's own."""

import numpy as np

import wbc
from sims.behaviours.stand import Stand
from sims.runner import RunConfig, Runner


def test_logged_min_margin_and_residuals_equal_the_status_values():
    beh = Stand(wbc.load_robot("talos"))
    statuses = []
    compute = beh.controller.compute

    def recording(q, v):
        res = compute(q, v)
        statuses.append(res.status)
        return res

    beh.controller.compute = recording
    runner = Runner(beh, RunConfig(duration=0.05, quiet=True, pushes=[]))
    runner.run()
    log = runner.log
    assert len(statuses) == len(log["t"]) >= 40
    # read after the run: each status kept its pending diagnostics, evaluated now from its own step
    expect = np.array([st.min_contact_margin() for st in statuses])
    assert np.all(np.isfinite(expect))
    np.testing.assert_array_equal(log["min_margin"], expect)
    for name in log.task_names:
        residuals = np.array([st.task_residuals.get(name, np.nan) for st in statuses])
        np.testing.assert_array_equal(log[f"res/{name}"], residuals)  # the same operations on the same rows
