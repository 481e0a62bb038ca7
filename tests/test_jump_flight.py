"""The jump's flight references (sims/behaviours/jump/flight.py) against their closed forms,
and the lift-off blend's limit ``liftoff_s = 0`` (no blend). No simulation: tests/test_jump.py
runs the jump."""

from __future__ import annotations

import math

import pytest

import wbc
from sims.behaviours import Jump
from sims.behaviours.jump import approach_height, liftoff_blend, time_to_touchdown

G = 9.81


def test_liftoff_blend_is_the_smoothstep_and_its_derivatives():
    """w = 3x² − 2x³, x = t / T: ẇ = 6x(1 − x) / T, ẅ = (6 − 12x) / T², and central differences
    of w agree (an independent check of the derivatives); w = 1, ẇ = ẅ = 0 from t = T."""
    T = 0.03
    for t in (0.0, 0.004, 0.015, 0.029):
        x = t / T
        w, wd, wdd = liftoff_blend(t, T)
        assert w == pytest.approx(x * x * (3 - 2 * x), abs=1e-15)
        assert wd == pytest.approx(6 * x * (1 - x) / T, rel=1e-12, abs=1e-12)
        assert wdd == pytest.approx((6 - 12 * x) / T**2, rel=1e-12)
        if t > 0:
            h = 1e-6
            assert wd == pytest.approx((liftoff_blend(t + h, T)[0] - liftoff_blend(t - h, T)[0]) / (2 * h), rel=1e-5)
    assert liftoff_blend(T, T) == (1.0, 0.0, 0.0) and liftoff_blend(0.5, T) == (1.0, 0.0, 0.0)


def test_liftoff_s_zero_is_a_step_not_a_division_by_zero():
    """liftoff_s = 0: the sole follows the body-relative reference from the take-off (w = 1,
    no blend terms), the limit of the blend as T → 0 for t > 0."""
    assert liftoff_blend(0.0, 0.0) == (1.0, 0.0, 0.0)
    assert liftoff_blend(0.01, 0.0) == (1.0, 0.0, 0.0)
    assert liftoff_blend(0.01, 1e-9) == (1.0, 0.0, 0.0)


def test_time_to_touchdown_is_ballistic():
    """τ solves z + ż τ − g τ² / 2 = z_td; the speed there is |ż − g τ|; 0 at or below z_td."""
    for z, vz in ((1.0, 0.5), (0.95, -0.3), (0.9, 0.0)):
        tau, v_td = time_to_touchdown(z, vz, 0.85)
        assert z + vz * tau - 0.5 * G * tau**2 == pytest.approx(0.85, abs=1e-12)
        assert v_td == pytest.approx(math.sqrt(vz**2 + 2 * G * (z - 0.85)), rel=1e-12)
    assert time_to_touchdown(0.8, 0.5, 0.85)[0] == 0.0


def test_approach_height_retracts_the_extension_by_landing_speed():
    """h = h_s + e until T_a before the touch-down, h_s at it; the sole's speed relative to the
    CoM at the touch-down (ḣ at s = 1: −2e / T_a) is v_td − landing_speed when T_a is not clamped."""
    h_s, e, v_td, vl = 0.8, 0.03, 1.0, 0.2
    T_a = 2 * e / (v_td - vl)
    assert approach_height(h_s, e, 1.0, v_td, vl) == (pytest.approx(h_s + e), 0.0, 0.0, pytest.approx(T_a))
    h, hd, hdd, Ta = approach_height(h_s, e, 0.0, v_td, vl)
    assert h == pytest.approx(h_s) and hd == pytest.approx(-(v_td - vl)) and hdd == pytest.approx(-2 * e / T_a**2)
    h, _, _, _ = approach_height(h_s, e, 0.5 * T_a, v_td, vl)
    assert h == pytest.approx(h_s + e * (1 - 0.25))


@pytest.fixture(scope="module")
def robot():
    return wbc.load_robot("talos")


def test_jump_with_liftoff_s_zero_gives_the_body_relative_reference_at_take_off(robot):
    """A Jump with liftoff_s = 0 builds, and a sole's flight reference right at the take-off is
    the body-relative one (CoM height minus h, its speed the CoM's) instead of raising."""
    jump = Jump(robot, liftoff_s=0.0)
    com = jump._com0.copy()
    com[2] = jump.z_stand + 0.02
    vcom = [0.0, 0.0, 0.5]
    z, vz, _, tau, T_a = jump._sole_height("left", com, vcom, 0.0, False)
    h, hd, _, _ = approach_height(jump.h_stand["left"], jump.land_extension, tau,
                                  time_to_touchdown(com[2], 0.5, jump._feet0["left"].translation[2]
                                                    + jump.h_stand["left"])[1], jump.landing_speed)
    assert tau > 0 and z == pytest.approx(com[2] - h) and vz == pytest.approx(0.5 - hd)


@pytest.mark.parametrize("bad", [-0.01, float("nan")])
def test_a_negative_or_nan_liftoff_s_is_refused(robot, bad):
    with pytest.raises(wbc.WbcError, match="liftoff_s"):
        Jump(robot, liftoff_s=bad)
