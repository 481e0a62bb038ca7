"""The benchmark's command line and output format (a few steps: timing itself is measured by
``python -m wbc.bench``, never asserted in a test)."""

from __future__ import annotations

import json

from wbc import bench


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
    from wbc.bench import build_case, trajectory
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
    from wbc.bench import build_case

    out = tmp_path / "walking.json"
    assert bench.main(["--steps", "10", "--warmup", "2", "--cases", "double_support_walking", "--backends", "proxsuite",
                       "--json", str(out)]) == 0
    res = json.loads(out.read_text())["cases"]["double_support_walking"]
    assert set(res) == {"qp_proxsuite", "qp_proxsuite_backend"}  # no closed form, no hard variant
    assert res["qp_proxsuite"]["ok_fraction"] == 1.0
    robot = wbc.load_robot("talos")
    ctrl, _ = build_case(robot, "double_support_walking", "qp")
    assert [t.name for t in ctrl.tasks] == ["com", "pelvis", "torso", "head", "posture", "arms", "foot_moments", "foot_shear"]
    assert ctrl.energy_weight == 0.1
    with pytest.raises(wbc.WbcError, match="double_support_walking"):
        build_case(robot, "double_support_walking", "closed_form")
