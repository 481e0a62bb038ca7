"""Jumping in PyBullet (§V-C): one Talos jump through the CLI, checked from what the plant
measured (contact forces, sole and CoM positions), not from what the controller believed.

One simulation (~3.7 s simulated, ~10 s wall) is shared by every test of the module.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import wbc
from sims.behaviours.common import MIN_ACTIVATION
from sims.cli import main

G = 9.81
#: A sole is airborne in the plant when its measured normal force is below this (N).
AIRBORNE_N = 1.0


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("jump")
    code = main(["jump", "--robot", "talos", "--height", "0.05", "--out", str(out), "--quiet"])
    assert code == 0
    metrics = json.loads((out / "metrics.json").read_text())
    with np.load(out / "log.npz") as z:
        log = {k: z[k] for k in z.files}
    return out, metrics, log


def _normal(log, side):
    """Measured normal force of a sole in the plant (N, ≥ 0 when pressing)."""
    return -log[f"{side}_foot/f_meas"][:, 2]


def _segments(mask):
    segs, start = [], None
    for i, m in enumerate(mask):
        if m and start is None:
            start = i
        elif not m and start is not None:
            segs.append((start, i))
            start = None
    if start is not None:
        segs.append((start, len(mask)))
    return segs


def _flight(log):
    """The longest interval [a, b) with both soles unloaded in the plant."""
    air = (_normal(log, "left") < AIRBORNE_N) & (_normal(log, "right") < AIRBORNE_N)
    return max(_segments(air), key=lambda ab: ab[1] - ab[0])


def _touchdown_index(log, side, after):
    """First step at or after ``after`` where the controller has the sole's contact again."""
    active = log[f"{side}_foot/active"]
    return after + int(np.argmax(active[after:]))


def test_both_feet_leave_the_ground_for_at_least_0_1_s(run):
    _, m, log = run
    t = log["t"]
    a, b = _flight(log)
    flight = t[b - 1] - t[a] + (t[1] - t[0])
    assert flight >= 0.1, f"flight of {flight:.3f} s measured in the plant"
    assert m["flight_time_s"] == pytest.approx(flight, abs=1.5e-3)
    # the README's figure for this command: 0.147 s (to two 1 ms plant steps)
    assert flight == pytest.approx(0.147, abs=2e-3)
    # the soles really left the ground: both rose above their standing height
    for side in ("left", "right"):
        z = log[f"{side}_foot/pos"][:, 2]
        assert z[a:b].max() - z[0] > 0.01, f"{side} sole hardly lifted"
    # the controller had no contact while the plant measured none
    for side in ("left", "right"):
        assert not log[f"{side}_foot/active"][a + 5 : b - 5].any()


def test_the_com_is_ballistic_in_flight_and_reaches_its_apex(run):
    _, m, log = run
    t, z = log["t"], log["com"][:, 2]
    a, b = _flight(log)
    a, b = a + 10, b - 10  # away from the make and break of the contacts
    acc = 2.0 * np.polyfit(t[a:b], z[a:b], 2)[0]
    assert acc == pytest.approx(-G, abs=0.3), "the CoM is not in free fall while both soles are unloaded"
    z_stand = z[: int(0.25 / (t[1] - t[0]))].mean()
    apex = z.max() - z_stand
    assert m["apex_height_m"] == pytest.approx(apex, abs=2e-3)
    assert 0.03 < apex < 0.07, f"CoM apex {apex:.3f} m above standing, planned 0.05 m"
    assert apex == pytest.approx(0.045, abs=1e-3)  # the README's 4.5 cm for this command


def test_lands_and_stands_again_without_falling(run):
    out, m, log = run
    assert not m["fell"]
    assert m["landed"]
    t, z = log["t"], log["com"][:, 2]
    end = t > t[-1] - 0.3
    for side in ("left", "right"):
        assert (_normal(log, side)[end] > 0.3 * 9.81 * 90 / 2).all(), f"{side} sole not loaded at the end"
        assert (log[f"{side}_foot/activation"][end] == 1.0).all()
    z_stand = z[:200].mean()
    assert abs(z[-1] - z_stand) < 0.01, "the CoM did not return to its standing height"
    assert np.abs(np.gradient(z[end], t[end])).max() < 0.02, "the CoM is still moving at the end"
    assert (out / "jump.png").stat().st_size > 20_000
    assert m["fallbacks"] == 0


def test_feet_do_not_slip_after_landing(run):
    _, m, log = run
    a, b = _flight(log)
    settle = int(0.02 / (log["t"][1] - log["t"][0]))
    worst = 0.0
    for side in ("left", "right"):
        k = _touchdown_index(log, side, b - 5) + settle
        p = log[f"{side}_foot/pos"][k:, :2]
        worst = max(worst, float(np.linalg.norm(p - p[0], axis=1).max()))
        # and it landed where it took off (the expected landing position of §V-C)
        assert np.linalg.norm(p[0] - log[f"{side}_foot/pos"][0, :2]) < 0.02
    # the README's "slip 0.1 mm" for this command (measured 0.13 mm): below 0.15 mm
    assert worst < 0.15e-3, f"a sole slipped {worst * 1000:.2f} mm after landing"
    assert m["max_foot_slip_m"] == pytest.approx(worst, abs=1e-3)


def test_torques_are_finite_and_within_the_limits(run):
    _, _, log = run
    tau = log["tau"]
    assert np.isfinite(tau).all()
    lim = wbc.load_robot("talos").torque_limits
    assert (np.abs(tau) <= lim * (1 + 1e-6) + 1e-6).all()


def test_contacts_are_ramped_out_before_take_off_and_in_after_touch_down(run):
    _, _, log = run
    a, b = _flight(log)
    for side in ("left", "right"):
        act = log[f"{side}_foot/activation"]
        active = log[f"{side}_foot/active"]
        # ramp-out: the activation decreases smoothly to the minimum before the contact goes
        k_off = int(np.argmax(~active))
        out = act[k_off - 60 : k_off]
        assert out[0] == 1.0 and out[-1] <= 2 * MIN_ACTIVATION
        assert (np.diff(out) <= 1e-12).all()
        # ramp-in: from a small activation after the touch-down, non-decreasing, smooth, to 1
        k_on = _touchdown_index(log, side, b - 5)
        ramp = act[k_on:]
        assert ramp[0] <= 2 * MIN_ACTIVATION, "the contact came back at full force bounds"
        full = int(np.argmax(ramp >= 1.0))
        assert 40 <= full <= 150, f"ramp-in over {full} ms, expected ~80 ms"
        steps = np.diff(ramp[: full + 1])
        assert (steps >= -1e-12).all(), "activation decreased during the ramp-in"
        assert steps.max() < 0.03, "activation jumped during the ramp-in"
        assert active[k_on:].all(), "the contact was dropped again after the touch-down"


def test_the_landing_does_not_bounce(run):
    _, m, log = run
    _, b = _flight(log)
    for side in ("left", "right"):
        k_on = _touchdown_index(log, side, b - 5)
        unloaded = _normal(log, side)[k_on + 5 :] < AIRBORNE_N
        assert unloaded.sum() <= 5, f"{side} sole left the ground again after landing"
    assert m["landing_rebounds"] <= 1


def test_a_jump_read_through_sensor_noise_counts_as_landed(tmp_path):
    """With ``--state-noise real`` the log keeps the noisy state the controller read: a 1 ms
    difference of its CoM height exceeds 5 cm/s at rest, so ``landed`` judges stillness by the
    least-squares speed and the spread over the last 0.1 s, and the run's soles, loaded at full
    activation, count as landed."""
    # a run of the jump campaign (docs/robustness.md) that the 1 ms difference judged not landed
    code = main(["jump", "--robot", "talos", "--height", "0.05", "--state-noise", "real", "--seed", "432399589",
                 "--mass-scale=1.0124531325560857", "--friction=0.5750311316526681",
                 "--torque-noise=0.8652615816095743", "--latency=1.3385945971490405",
                 "--no-baseline", "--no-replay-timing", "--out", str(tmp_path), "--quiet"])
    assert code == 0
    m = json.loads((tmp_path / "metrics.json").read_text())
    with np.load(tmp_path / "log.npz") as z:
        t, zc = z["t"], z["com"][:, 2]
    end = slice(len(t) - 100, len(t))
    assert np.abs(np.gradient(zc[end], t[end])).max() > 0.05, "the noise no longer fools a 1 ms difference"
    assert abs(np.polyfit(t[end] - t[end][0], zc[end], 1)[0]) < 0.05
    assert not m["fell"] and m["flight_time_s"] >= 0.1
    assert m["landed"]
