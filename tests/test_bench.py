"""The benchmark's command line and output format (a few steps: timing itself is measured by
``python -m sims.bench``, never asserted in a test)."""

from __future__ import annotations

import json

from sims.bench import controllers as bench


def test_bench_writes_the_documented_json_and_markdown(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert bench.main(["--steps", "20", "--warmup", "5", "--cases", "double_support,single_support",
                       "--backends", "proxsuite", "--no-hard", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    assert {"cpu", "cores", "packages"} <= set(result["machine"])
    for case in ("double_support", "single_support"):
        for ctrl in ("closed_form", "qp_proxsuite"):
            r = result["cases"][case][ctrl]
            assert 0 < r["median_us"] <= r["p95_us"] <= r["max_us"]
            assert {"model_update", "matrices", "solve", "report"} <= set(r["parts"])
            assert r["ok_fraction"] == 1.0 and r["fallback_steps"] == 0
        assert "qp_setup" in result["cases"][case]["qp_proxsuite"]["parts"]
        # the standing cases have no active inequality: the shortcut answers every step, and the
        # _backend variant calls ProxSuite at every step
        assert result["cases"][case]["qp_proxsuite"]["direct_fraction"] == 1.0
        assert result["cases"][case]["qp_proxsuite_backend"]["direct_fraction"] == 0.0
    capsys.readouterr()
    assert bench.main(["--markdown", str(out)]) == 0
    table = capsys.readouterr().out.splitlines()
    assert table[0].startswith("| case | controller | median | p95 |") and len(table) == 2 + 6
    assert table[2].startswith("| double_support | closed_form | ")


def test_cop_case_has_active_bounds_that_the_last_active_set_answers():
    """The extra case (d): every step has an active CoP bound (the inactive-set optimum is
    refused), ProxSuite solves the first and the last active set answers the next ones."""
    import wbc
    from sims.bench.controllers import build_case, trajectory
    from wbc.solvers import ACTIVE_SET_STATUS

    robot = wbc.load_robot("talos")
    ctrl, q0 = build_case(robot, "double_support_cop", "qp")
    statuses = [ctrl.compute(q, v).status.qp_status for q, v in trajectory(robot, q0, 20)]
    assert statuses[0] == "PROXQP_SOLVED"
    assert statuses.count(ACTIVE_SET_STATUS) >= 15
    assert "SOLVED_NO_ACTIVE_INEQUALITY" not in statuses


def test_walking_case_is_the_walking_task_set_on_the_qp_only(tmp_path):
    """The extra case ``double_support_walking``: the walking controller's double-support tasks
    (two of them force tasks), QP variants only; asking for the closed form names the case."""
    import pytest

    import wbc
    from sims.bench.controllers import build_case

    out = tmp_path / "walking.json"
    assert bench.main(["--steps", "10", "--warmup", "2", "--cases", "double_support_walking", "--backends", "proxsuite",
                       "--json", str(out)]) == 0
    res = json.loads(out.read_text())["cases"]["double_support_walking"]
    # no closed form, no hard variant; the same step written out by hand beside it
    assert set(res) == {"qp_proxsuite", "inlined_floor", "qp_proxsuite_backend"}
    assert res["qp_proxsuite"]["ok_fraction"] == 1.0 and res["inlined_floor"]["ok_fraction"] == 1.0
    robot = wbc.load_robot("talos")
    ctrl, _ = build_case(robot, "double_support_walking", "qp")
    assert [t.name for t in ctrl.tasks] == ["com", "pelvis", "torso", "head", "posture", "arms", "foot_moments", "foot_shear"]
    assert ctrl.energy_weight == 0.1
    with pytest.raises(wbc.WbcError, match="double_support_walking"):
        build_case(robot, "double_support_walking", "closed_form")


def test_inlined_walking_step_is_the_walking_controller_written_out():
    """``inlined_floor`` (sims.bench.floor) times the same step as the walking case's controller:
    the same τ, q̈ and f_c to round-off at every step of the benchmark's trajectory, where no
    inequality is active (the floor's only case; it says so otherwise)."""
    import numpy as np
    import pytest

    import wbc
    from sims.bench.controllers import build_case, trajectory
    from sims.bench.floor import InlinedWalkingStep

    robot = wbc.load_robot("talos")
    ctrl, q0 = build_case(robot, "double_support_walking", "qp")
    floor = InlinedWalkingStep(ctrl)
    for q, v in trajectory(robot, q0, 60):
        a = floor.compute(q, v)
        b = ctrl.compute(q, v)
        assert a.status.ok and b.status.qp_status == "SOLVED_NO_ACTIVE_INEQUALITY"
        scale = np.abs(b.tau).max()
        np.testing.assert_allclose(a.tau, b.tau, rtol=0, atol=1e-9 * scale)
        np.testing.assert_allclose(a.f_c, b.f_c, rtol=0, atol=1e-9 * np.abs(b.f_c).max())
        np.testing.assert_allclose(a.qdd, b.qdd, rtol=0, atol=1e-9 * np.abs(b.qdd).max())
    # a step with an active inequality is refused, not answered: a torque bound the optimum exceeds
    floor.lim = np.full(robot.k, 1e-3)
    assert not floor.compute(q, v).status.ok
    ctrl_a, _ = build_case(robot, "double_support", "qp")
    with pytest.raises(wbc.WbcError, match="double_support_walking task set"):
        InlinedWalkingStep(ctrl_a)
