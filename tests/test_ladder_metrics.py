"""The ladder's post-run metrics on synthetic logs: unplanned contact forces from raw contact
points, the grasp wrenches from raw constraint states, the contact force peak ratios."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from sims.behaviours.ladder.metrics import force_peak_ratios, hand_wrenches, unplanned_contact_forces


def _pt(body, link, dist, fn):
    """A PyBullet contact tuple: only the fields the analysis reads are meaningful."""
    return (0, 1, body, link, -1, (0, 0, 0), (0, 0, 0), (0, 0, 1), dist, fn, 0.0, (1, 0, 0), 0.0, (0, 1, 0))


def test_unplanned_contacts_count_only_other_links_on_the_ladder():
    ladder, ground = {10, 11}, 0
    snaps = [
        [_pt(10, 3, -0.001, 50.0), _pt(10, 7, -0.002, 400.0), _pt(ground, 4, -0.001, 80.0)],  # 7 = a foot
        [_pt(11, 4, -0.004, 30.0), _pt(10, 4, 0.003, 2.0)],
        [],
    ]
    u = unplanned_contact_forces(snaps, ladder, expected_links={7}, link_names={3: "knee", 4: "shin"}, threshold_n=5.0)
    assert u["force"].tolist() == [50.0, 32.0, 0.0]  # the foot and the ground contact are left out
    assert u["min_distance"][0] == -0.001 and u["min_distance"][1] == -0.004 and np.isinf(u["min_distance"][2])
    assert u["links_max_n"] == {"knee": 50.0, "shin": 32.0}
    assert u["links_first_step"] == {"knee": 0, "shin": 1}


def test_hand_wrenches_rotate_the_raw_constraint_state_into_the_grasp_frame():
    """A fixed grasp's raw state is the world force on the hand then the moment in the
    constraint frame; the logged wrench is the hand's on the rung (opposite sign) in the grasp
    frame's axes: checked against rotating the world wrench by hand."""
    R = pin.rpy.rpyToMatrix(0.3, -0.2, 1.1)
    f_world, m_frame = np.array([10.0, -20.0, 300.0]), np.array([1.0, 2.0, -3.0])
    raw = np.concatenate([f_world, m_frame])[None]
    w = hand_wrenches("fixed", raw, R[None], np.array([True]))[0]
    assert np.allclose(w[:3], -R.T @ f_world)
    assert np.allclose(w[3:], -m_frame)
    # a point grasp: the raw rows are minus the force, no moment; no grasp: zeros
    w = hand_wrenches("point", np.array([[1.0, 2.0, 3.0, 0, 0, 0], [5.0, 5.0, 5.0, 0, 0, 0]]), np.stack([R, R]),
                      np.array([True, False]))
    assert np.allclose(w[0, :3], R.T @ np.array([1.0, 2.0, 3.0])) and np.allclose(w[0, 3:], 0.0)
    assert np.allclose(w[1], 0.0)


def test_force_peak_ratio_is_the_event_peak_over_the_predicted_peak():
    t = np.arange(0.0, 3.0, 0.01)
    pred = np.where(t >= 1.0, 400.0, 0.0)
    meas = pred.copy()
    meas[(t > 1.05) & (t < 1.1)] = 900.0  # an impulse after the touch-down at 1.0 s
    meas[t > 2.5] = 2000.0  # outside the windows: not a contact-making peak
    active = t >= 1.0
    hand_active = t >= 2.0  # not active at 1.0 s: only the event at 2.0 s counts for it
    r = force_peak_ratios(t, [1.0, 2.0], {"foot": (meas, pred, active), "hand": (meas, pred, hand_active),
                                          "idle": (meas, pred, np.zeros_like(active))}, 0.3)
    assert r["foot"]["ratio"] == pytest.approx(900.0 / 400.0)
    assert r["foot"]["at_s"] == 1.0 and r["foot"]["events"] == 2
    assert r["hand"]["ratio"] == pytest.approx(1.0) and r["hand"]["events"] == 1
    assert "idle" not in r  # never active in a window
    assert r["max_ratio"] == pytest.approx(2.25)


def test_force_peak_ratio_mean_counts_a_one_step_spike_by_its_impulse():
    """At 1 kHz, a one-step 2000 N spike on a 400 N plateau: the raw ratio is 2000/400; the
    10 ms mean is the spike's impulse (2 N·s, 1600 N above the plateau for 1 ms) spread over
    10 ms on the plateau, (9·400 + 2000)/10 = 560 N; a force held for 50 ms counts in full.
    The worst event is named."""
    t = np.arange(0.0, 2.0, 0.001)
    pred = np.full_like(t, 400.0)
    meas = pred.copy()
    meas[np.argmin(np.abs(t - 1.05))] = 2000.0
    held = pred.copy()
    held[(t >= 1.05) & (t < 1.1)] = 700.0
    active = np.ones_like(t, dtype=bool)
    r = force_peak_ratios(t, [0.5, 1.0], {"spike": (meas, pred, active), "held": (held, pred, active)}, 0.3,
                          mean_window_s=0.01, labels=["touchdown left_foot rung 1", "grasp right_hand rung 10"])
    assert r["spike"]["ratio"] == pytest.approx(5.0)
    assert r["spike"]["ratio_mean"] == pytest.approx(560.0 / 400.0)
    assert r["spike"]["event"] == "grasp right_hand rung 10" and r["spike"]["peak_s"] == pytest.approx(1.05)
    assert r["held"]["ratio_mean"] == pytest.approx(700.0 / 400.0) == pytest.approx(r["held"]["ratio"])
    assert r["max_ratio_mean"] == pytest.approx(700.0 / 400.0) and r["mean_window_s"] == pytest.approx(0.01)


def test_ladder_grid_writes_its_table_json_and_plot_from_cells(tmp_path):
    """The grid's outputs from synthetic cells: a climb, a fall and a refusal."""
    import argparse
    import json

    from sims.ladder_grid import write_outputs

    def climb(s, a, rungs, fell):
        return {"spacing_m": s, "incline_deg": a, "rungs_climbed": rungs, "rungs_planned": 4, "fell": fell,
                "max_foot_slip_m": 0.012, "unplanned_contact_max_n": 44.0, "unplanned_contact_max_fraction_of_weight": 0.05,
                "min_collision_distance_m": 0.021}

    cells = [climb(0.22, 90.0, 4, False), climb(0.22, 75.0, 2, True),
             {"spacing_m": 0.32, "incline_deg": 90.0, "refused": "talos cannot climb a ladder: reach"}]
    args = argparse.Namespace(robot="talos", rungs=4)
    write_outputs(tmp_path, cells, [0.22, 0.32], [90.0, 75.0], args)
    md = (tmp_path / "grid.md").read_text()
    assert "| 0.22 m | **4/4**; slip 1.2 cm; unplanned 44 N (5 % weight); min dist 2.1 cm | **2/4** (fell)" in md
    assert "| 0.32 m | refused: reach | not run |" in md
    assert json.loads((tmp_path / "grid.json").read_text())["cells"][2]["refused"].endswith("reach")
    assert (tmp_path / "grid.png").stat().st_size > 5_000
