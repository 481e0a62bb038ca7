"""The README's results table (sims.report) from metrics.json files."""

from __future__ import annotations

import json

from sims.report import table


def _metrics(**extra):
    m = {"robot": "talos", "behaviour": "walk", "duration_s": 2.0, "fell": False, "max_foot_slip_m": 0.001,
         "max_friction_use": 0.1, "min_normal_force_n": 20.0, "com_error_rms_m": 0.001,
         "controller_time_us": {"median": 300.0, "p95": 450.0}, "qp_failures": 0, "real_time_factor": 1.1}
    m.update(extra)
    return m


def test_table_has_the_replayed_time_and_the_ratios_to_case_a(tmp_path):
    (tmp_path / "walk").mkdir()
    (tmp_path / "stand").mkdir()
    (tmp_path / "walk" / "metrics.json").write_text(json.dumps(_metrics(
        controller_time_replayed_us={"median": 250.0, "p95": 400.0}, controller_time_ratio_to_case_a=1.25,
        controller_time_replayed_ratio_to_case_a=1.04,
        joint_limits={"fraction_at_limit": 0.125, "joints_at_limit": {"head_1_joint": 0.125}, "max_beyond_rad": 0.0127})))
    (tmp_path / "stand" / "metrics.json").write_text(json.dumps(_metrics(behaviour="stand", controller_time_ratio_to_case_a=1.5)))
    lines = table([tmp_path / "walk", tmp_path / "stand", tmp_path / "missing"]).splitlines()
    assert len(lines) == 4  # header, separator, the two runs with a metrics.json
    assert "ctrl ÷ case (a), same run" in lines[0] and "replayed median/p95" in lines[0]
    walk, stand = lines[2], lines[3]
    assert "250 / 400" in walk and walk.endswith("| 1.25 | 1.04 |")
    assert "| 12.5 / 12.7 |" in walk  # the share of steps at a joint limit, the largest excursion past one
    assert "| stand |" in stand and stand.endswith("| 1.50 |  |")  # no replay for standing
