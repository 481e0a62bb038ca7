"""``python -m sims.loop_bench``: its command line and output (a few steps; the timing itself is
measured by running it, never asserted in a test)."""

from __future__ import annotations

import json

import pytest

from sims import loop_bench


def test_loop_bench_times_each_controller_back_to_back_and_after_a_plant_step(tmp_path, capsys):
    out = tmp_path / "new_folder" / "loop.json"  # the folder is created
    assert loop_bench.main(["--steps", "12", "--warmup", "3", "--repeat", "1", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    assert set(result["controllers"]) == {"double_support/qp_proxsuite", "double_support_walking/qp_proxsuite",
                                          "double_support_walking/inlined_floor"}
    for r in result["controllers"].values():
        for mode in ("back_to_back", "plant_between"):
            assert 0 < r[mode]["median_us"] <= r[mode]["p95_us"]
        assert r["ratio_median"] == r["plant_between"]["median_us"] / r["back_to_back"]["median_us"]
    table = capsys.readouterr().out
    assert "inlined_floor" in table and "plant between" in table


def test_the_plant_between_steps_is_stepped_and_put_back(monkeypatch):
    """Every timed step is followed by one plant step, and the plant is reset to the initial
    state every RESET_EVERY steps (so that it keeps standing on its contacts)."""
    import wbc
    from sims.bench.controllers import build_case
    from sims.plant import PyBulletPlant

    robot = wbc.load_robot("talos")
    plant = PyBulletPlant(robot)
    calls = {"step": 0, "reset": 0}
    step, reset = plant.step, plant.reset
    monkeypatch.setattr(plant, "step", lambda tau: (calls.__setitem__("step", calls["step"] + 1), step(tau)))
    monkeypatch.setattr(plant, "reset", lambda q: (calls.__setitem__("reset", calls["reset"] + 1), reset(q)))
    monkeypatch.setattr(loop_bench, "RESET_EVERY", 4)
    ctrl, q0 = build_case(robot, "double_support", "qp")
    t = loop_bench.time_controller(robot, ctrl, q0, steps=6, warmup=2, plant=plant)
    assert len(t) == 6 and calls["step"] == 8 and calls["reset"] == 1 + 2


def test_loop_bench_refuses_too_few_steps_as_the_collision_bench_does(capsys):
    """A median and a p95 of fewer than 10 steps mean nothing: both benchmarks' shared command
    line (sims.bench.timing.bench_main) refuses them, naming the option, before any timing."""
    from sims.bench import collision

    for bench_main in (loop_bench.main, collision.main):
        with pytest.raises(SystemExit) as exc:
            bench_main(["--steps", "9"])
        assert exc.value.code == 2
        assert "--steps must be >= 10" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        loop_bench.main(["--steps", "10", "--repeat", "0"])
    assert "--repeat >= 1" in capsys.readouterr().err
