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


def test_table_has_the_replayed_time_and_the_ratio_to_the_benchmark(tmp_path):
    (tmp_path / "walk").mkdir()
    (tmp_path / "stand").mkdir()
    (tmp_path / "walk" / "metrics.json").write_text(json.dumps(_metrics(
        controller_time_replayed_us={"median": 250.0, "p95": 400.0}, controller_time_ratio_to_case_a=1.25,
        controller_time_replayed_ratio_to_case_a=1.04)))
    (tmp_path / "stand" / "metrics.json").write_text(json.dumps(_metrics(behaviour="stand")))
    bench = tmp_path / "bench.json"
    bench.write_text(json.dumps({"cases": {"double_support": {"qp_proxsuite": {"median_us": 200.0}}}}))
    text = table([tmp_path / "walk", tmp_path / "stand", tmp_path / "missing"], bench)
    lines = text.splitlines()
    assert "ctrl ÷ bench (a)" in lines[0] and "replayed median/p95" in lines[0]
    walk, stand = lines[2], lines[3]
    assert "250 / 400" in walk and walk.endswith("| 1.25 | 1.04 | 1.50 |")
    assert "| stand |" in stand and "|  |" in stand  # no replay for standing
    assert "200 µs median" in lines[-1]
    assert "ctrl ÷ bench" not in table([tmp_path / "walk"])  # no benchmark file: no ratio column
