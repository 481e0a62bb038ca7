"""The campaign report's push map over the pushes each run drew itself (``--random-pushes``)."""

from __future__ import annotations

from sims.campaign_report import SECTORS, plot_push_map, push_map


def _run(i, direction, impulse, success):
    pushes = {"count": 1, "impulse_max": 25.0, "duration": 0.1}
    drawn = [{"direction_deg": direction, "impulse_ns": impulse, "start_s": 1.0, "duration_s": 0.1}]
    return {"index": i, "status": "done", "success": success, "params": {"mass-scale": 1.0 + 0.01 * i},
            "metrics": {"fell": not success, "perturbations": {"random_pushes": pushes, "random_pushes_drawn": drawn}}}


def _campaign(runs):
    return {"spec": {"behaviour": "walk", "sample": {"mass-scale": [0.9, 1.1]}}, "runs": runs}


def test_the_push_map_uses_the_drawn_pushes_when_none_is_sampled(tmp_path):
    width = 360.0 / SECTORS
    runs = [_run(0, 5.0, 10.0, True), _run(1, 10.0, 22.0, False), _run(2, 20.0, 4.0, True),
            _run(3, 90.0 + 1.0, 24.0, False), _run(4, 359.0, 12.0, True)]
    pm = push_map(_campaign(runs))
    first = pm["sectors"][0]
    assert first["direction_deg"] == [0.0, width]
    assert (first["runs"], first["largest_survived_ns"], first["smallest_failed_ns"]) == (3, 10.0, 22.0)
    at_90 = pm["sectors"][int(91.0 // width)]
    assert (at_90["runs"], at_90["largest_survived_ns"], at_90["smallest_failed_ns"]) == (1, None, 24.0)
    assert pm["sectors"][-1]["largest_survived_ns"] == 12.0
    assert sum(s["runs"] for s in pm["sectors"]) == len(runs)
    assert plot_push_map(_campaign(runs), tmp_path / "push_map.png")
    assert (tmp_path / "push_map.png").stat().st_size > 10_000


def test_no_push_map_without_pushes_or_with_several_per_run(tmp_path):
    plain = [_run(i, 0.0, 1.0, True) for i in range(3)]
    for r in plain:
        del r["metrics"]["perturbations"]["random_pushes_drawn"]
    assert push_map(_campaign(plain)) is None
    assert not plot_push_map(_campaign(plain), tmp_path / "none.png")
    two = [_run(i, 0.0, 1.0, True) for i in range(3)]
    for r in two:
        r["metrics"]["perturbations"]["random_pushes_drawn"] *= 2
    assert push_map(_campaign(two)) is None
