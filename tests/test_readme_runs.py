"""The README's figures that need its full-length runs, from the README's own commands.

Marked ``slow`` (minutes each): ``make test`` runs them after the rest of the suite, ``make
test-slow`` alone (``python -m pytest -m slow tests``). Each test runs the command the README
names, with ``--no-baseline`` / ``--no-replay-timing`` where given (they only time the
controller; the physics is the same). A figure that the command reproduces in every process
(steps, distances, the turn's yaw, the force band) is checked at the precision the README
states it with; one that moves between processes (ProxSuite's answers, and the active sets read
from them, differ at round-off; a contact run amplifies that) is checked by the behaviour it
stands for, with the bound's reason beside it, and is named in docs/testing.md as the figure
of its command.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from test_walk import check_qp_shortcuts

from sims.cli import main

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]


def run(tmp_path, *argv) -> tuple[dict, Path]:
    out = tmp_path / "run"
    assert main([*argv, "--out", str(out), "--quiet", "--no-baseline"]) == 0
    return json.loads((out / "metrics.json").read_text()), out


def planned_distance(steps: int, step_length: float, turn_deg: float = 0.0) -> float:
    """Where the feet stand after the plan of ``sims.gait.plan_footsteps``, written from its
    geometry: the feet's mid-line advances ``step_length`` along a heading turned by
    Δθ = turn / (steps − 1) per step (each chord at the mid heading), the last step squares the
    feet, so steps − 1 chords of an arc: |Σ ℓ e^{i(k+½)Δθ}| = ℓ sin(nΔθ/2) / sin(Δθ/2), n = steps − 1."""
    n = steps - 1
    dth = np.radians(turn_deg) / n
    return step_length * n if dth == 0 else step_length * np.sin(n * dth / 2) / np.sin(dth / 2)


def test_make_demo_walks_10_steps_and_1_80_m(tmp_path):
    """``make demo``: 10 steps of 0.2 m, the feet advance 1.80 m (README, results table). The
    QP's shortcuts by what makes them exact (``check_qp_shortcuts``), not by the fraction of
    direct answers (98.5–99.2 % between processes: a figure of the command)."""
    m, out = run(tmp_path, "walk", "--robot", "talos", "--steps", "10", "--step-length", "0.2", "--no-replay-timing")
    assert not m["fell"] and m["steps"] == 10 and m["qp_failures"] == 0 and m["fallbacks"] == 0
    assert round(planned_distance(10, 0.2), 2) == 1.80
    assert m["distance_m"] == pytest.approx(1.80, abs=0.005)  # the README's figure to its 2 decimals
    # the soles stick (friction use well below 1: the static-friction regime), so what a
    # stance foot moves is the soft contact's creep, not a slide: below a millimetre
    assert m["max_friction_use"] < 1.0 and m["max_foot_slip_m"] < 1e-3
    with np.load(out / "log.npz") as z:
        check_qp_shortcuts(z["qp_direct"], z["min_margin"])


def test_talos_turns_90_degrees(tmp_path):
    """``walk --steps 8 --step-length 0.1 --turn 90``: 8 steps, yaw 90.0°, 0.63 m (table)."""
    m, out = run(tmp_path, "walk", "--robot", "talos", "--steps", "8", "--step-length", "0.1", "--turn", "90",
                 "--no-replay-timing")
    assert not m["fell"] and m["steps"] == 8 and m["qp_failures"] == 0
    assert m["yaw_change_deg"] == pytest.approx(90.0, abs=0.05)  # the README's 90.0° to its decimal
    assert round(planned_distance(8, 0.1, 90.0), 2) == 0.63  # 0.6315 m: seven 0.1 m chords of the arc
    assert m["distance_m"] == pytest.approx(0.63, abs=0.005)
    with np.load(out / "log.npz") as z:
        check_qp_shortcuts(z["qp_direct"], z["min_margin"])


def test_g1_walks_10_steps(tmp_path):
    """``walk --robot g1 --steps 10``: 10 steps of 0.15 m, 1.35 m (table)."""
    m, out = run(tmp_path, "walk", "--robot", "g1", "--steps", "10", "--no-replay-timing")
    assert not m["fell"] and m["steps"] == 10 and m["qp_failures"] == 0
    assert round(planned_distance(10, m["gait"]["step_length"]), 2) == 1.35
    assert m["distance_m"] == pytest.approx(1.35, abs=0.005)
    # the table's 5.3 mm is the command's figure; G1's soles (friction use ~0.2) stick, and a
    # stance foot sliding by a centimetre, a fifteenth of its 0.15 m step, is a walk that does
    # not hold its footholds (the bound tests/test_walk.py holds Talos's walk to)
    assert m["max_friction_use"] < 1.0 and m["max_foot_slip_m"] < 0.01
    with np.load(out / "log.npz") as z:
        check_qp_shortcuts(z["qp_direct"], z["min_margin"])


def test_window_path_and_force(tmp_path):
    """``window --robot talos --force 20``: the normal force within ±25 % of 20 N at every step
    after the force ramp, 6 steps, no lost contact, no fall (README, docs/behaviours.md); the
    hand follows its circle. The path error's 1.2 mm RMS (max 2.7 mm) is the command's figure
    (it varies at the 0.1 mm level with ProxSuite's answers between processes); the test holds
    the path to what the wiping needs, the bound tests/test_window.py holds its shortened run to."""
    m, _ = run(tmp_path, "window", "--robot", "talos", "--force", "20")
    assert not m["fell"] and m["steps"] == 6 and not m["lost_contact"]
    assert m["normal_force_within_25pct"] == 1.0
    # 2 mm RMS / 3 mm max: under 5 % of the sponge's 4.5 cm ball and of the circle's 7 cm
    # radius, so the wiped band is the commanded one; a lost feed-forward would lag by
    # 2 (Ω/ω) r = 15 mm on the 3 s circle with the task's ω = √400 = 20 rad/s
    assert m["window"]["radius_m"] == 0.07 and m["sponge"]["radius_m"] == 0.045
    assert m["path_error_rms_m"] < 2e-3 and m["path_error_max_m"] < 3e-3


#: the README's push figures [N] and the bisection's resolution [N] it states them at
README_PUSH_N = {"front": 281.0, "side": 366.0}
BISECT_TOL_N = 10.0


def check_bisection(trials: list[dict], result: float, lo: float = 0.0, hi: float = 1200.0, tol: float = BISECT_TOL_N):
    """The trials are a bisection of [lo, hi] to ``tol``: each force is the midpoint of the
    bracket the earlier outcomes leave, it stops at the first bracket no wider than ``tol``,
    the outcome of each trial is the survival criterion applied to its own measurements
    (not fallen, both soles above 5 N, no tilt above 1°), and the result is the bracket's lower
    end. Returns the final bracket."""
    a, b = lo, hi
    for tr in trials:
        assert b - a > tol
        assert tr["force_n"] == pytest.approx(0.5 * (a + b))
        ok = (not tr["fell"]) and (tr["min_normal_force_n"] or 0.0) > 5.0 and tr["max_foot_tilt_deg"] < 1.0
        assert tr["survived"] == ok
        a, b = (tr["force_n"], b) if ok else (a, tr["force_n"])
    assert tol / 2 < b - a <= tol and result == a
    return a, b


def test_push_sweep_brackets_281_and_366_N(tmp_path):
    """``python -m sims push-sweep --mode bisect``: the largest 0.1 s torso push standing
    survives, bisected to 10 N: 281 N from the front, 366 N from the side (README). Checked as a
    bisection (midpoints, outcomes, a bracket of the stated width, the pushes that survived all
    below those that did not) and the README's figures at the resolution they are stated with:
    a trial within 10 N of the boundary may go either way between processes (ProxSuite's answers
    differ at round-off) and moves the result by one bracket, 9.4 N."""
    out = tmp_path / "sweep"
    assert main(["push-sweep", "--mode", "bisect", "--robot", "talos", "--out", str(out), "--quiet"]) == 0
    res = json.loads((out / "push_sweep.json").read_text())
    assert res["push_duration_s"] == 0.1 and res["link"] == "torso_2_link"
    for name, figure in README_PUSH_N.items():
        d = res["directions"][name]
        a, b = check_bisection(d["trials"], d["max_force_n"])
        held = [t["force_n"] for t in d["trials"] if t["survived"]]
        failed = [t["force_n"] for t in d["trials"] if not t["survived"]]
        assert held and failed and max(held) < min(failed), f"{name}: survival is not monotone in the force"
        assert abs(a - figure) <= BISECT_TOL_N, (name, a, b)
        assert d["max_impulse_ns"] == pytest.approx(0.1 * a)


def test_ladder_is_bit_identical_across_hash_seeds(tmp_path):
    """The one-rung climb (DAQP, the ladder's default) gives the same τ at every control step
    for PYTHONHASHSEED 0 and 7 (README, ladder), in two separate processes."""
    taus = []
    for seed in ("0", "7"):
        out = tmp_path / f"ladder_{seed}"
        env = {**os.environ, "PYTHONHASHSEED": seed}
        subprocess.run([sys.executable, "-m", "sims", "ladder", "--robot", "talos", "--rungs", "1", "--out", str(out),
                        "--quiet", "--no-baseline"], cwd=ROOT, env=env, check=True, capture_output=True)
        with np.load(out / "log.npz") as z:
            taus.append(z["tau"].copy())
        m = json.loads((out / "metrics.json").read_text())
        assert not m["fell"] and taus[-1].shape[0] == round(1000 * m["duration_s"])  # every 1 kHz step logged
    assert taus[0].shape == taus[1].shape and taus[0].shape[0] > 10_000  # the climb, not a stub (17.2 s)
    assert np.array_equal(taus[0], taus[1])
