"""Target shaping: rate and jerk limits hold, the goal is reached without overshoot."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from pmeds_ros.control.shaping import ShapedTarget

DT = 0.005


def run(shaper, goals, dt=DT):
    values, rates = [], []
    for g in goals:
        values.append(shaper.step(g, dt))
        rates.append(shaper.rate)
    return np.array(values), np.array(rates)


def test_step_reaches_goal_without_overshoot_within_limits():
    s = ShapedTarget(accel_max=0.4, decel_max=0.6, jerk_max=0.8)
    values, rates = run(s, [1.1] * 2000)
    assert values.max() <= 1.1 + 1e-12
    assert values[-1] == 1.1
    assert np.abs(rates).max() <= 0.4 + 1e-9
    assert np.abs(np.diff(rates[:-1])).max() <= 0.8 * DT + 1e-9
    # Time-optimal-ish: 1.1 m/s at 0.4 m/s^2 with 0.5 s jerk ramps takes about 3.25 s.
    reached = np.argmax(values >= 1.1 * 0.999) * DT
    assert 2.9 < reached < 3.8


def test_braking_uses_decel_limit_and_override():
    s = ShapedTarget(accel_max=0.4, decel_max=0.6, jerk_max=5.0, value=1.0)
    _, rates = run(s, [0.0] * 1000)
    assert np.isclose(rates.min(), -0.6)
    s = ShapedTarget(accel_max=0.4, decel_max=0.6, jerk_max=5.0, value=1.0)
    values = [s.step(0.0, DT, decel_max=0.2) for _ in range(100)]
    assert np.isclose(s.rate, -0.2) and values[-1] < 1.0


def test_sign_change_brakes_first():
    s = ShapedTarget(accel_max=0.4, decel_max=0.8, jerk_max=50.0, value=0.5)
    for _ in range(5):
        s.step(-0.5, DT)
    assert np.isclose(s.rate, -0.8)     # heading toward zero: braking limit


def test_non_finite_goal_and_zero_dt_leave_state():
    s = ShapedTarget(1.0, 1.0, 1.0, value=0.3)
    assert s.step(float('nan'), DT) == 0.3
    assert s.step(1.0, 0.0) == 0.3


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-3, 3), min_size=1, max_size=8), st.floats(0.05, 2.0),
       st.floats(0.05, 2.0), st.floats(0.1, 10.0))
def test_limits_hold_for_any_goal_sequence(goals, accel, decel, jerk):
    s = ShapedTarget(accel, decel, jerk)
    seq = np.repeat(goals, 150)
    _, rates = run(s, seq)
    assert np.abs(rates).max() <= max(accel, decel) + 1e-9
    lo, hi = min(0.0, min(goals)), max(0.0, max(goals))
    assert lo - 1e-9 <= s.value <= hi + 1e-9


def test_braking_has_its_own_jerk_limit():
    s = ShapedTarget(accel_max=1.0, decel_max=1.0, jerk_max=10.0, value=2.0,
                     brake_jerk_max=1.0)
    _, rates = run(s, [0.0] * 100)
    assert np.abs(np.diff(rates[:50])).max() <= 1.0 * DT + 1e-9
    s = ShapedTarget(accel_max=1.0, decel_max=1.0, jerk_max=10.0, brake_jerk_max=1.0)
    _, rates = run(s, [2.0] * 20)
    assert np.isclose(np.diff(rates[:10]).max(), 10.0 * DT)


def test_governor_a_lowered_goal_brakes_from_a_slower_car_and_ends_the_rise():
    ref = ShapedTarget(0.4, 0.4, 0.4, stop_jerk_max=2.4)
    ref.value, ref.rate = 0.5, 0.4            # still speeding up toward 1.1
    ref.step(0.0, 0.005)                      # the stop: the rise ends at the stop jerk
    assert ref.rate == pytest.approx(0.4 - 2.4 * 0.005)
    assert ref.govern(0.4, 0.1, 0.0)          # the car lags at 0.4: braking starts there
    assert ref.value == 0.4 and 0.0 < ref.rate <= 0.4
    ref.rate = -0.2                           # on its way down: the car's ripple is left
    assert not ref.govern(0.35, 0.1, 0.0) and ref.value == 0.4
    assert ref.govern(0.6, 0.1, 0.0) and ref.value == 0.4   # a car running on: braked on,
    assert ref.rate == -0.2                                 # the reference not pulled up


def test_governor_holds_an_unreachable_reference_a_lead_ahead_with_its_rate():
    ref = ShapedTarget(0.4, 0.4, 0.4, bound=2.0)
    ref.value, ref.rate = 0.5, 0.3
    assert ref.govern(0.2, 0.1, 0.5)          # speeding up, the car stuck at 0.2
    assert ref.value == pytest.approx(0.3) and ref.rate == 0.3
    assert not ref.govern(0.25, 0.1, 0.5)


def test_governor_does_not_follow_a_car_past_its_goal():
    ref = ShapedTarget(0.5, 0.5, 1.0, bound=0.5)
    ref.value = 0.15                          # on its goal; the car overshoots to 0.8
    assert ref.govern(0.8, 0.1, 0.15)
    assert ref.value == 0.15                  # not pulled to 0.7 (then the bound, 0.5)
    ref.value = 0.1                           # short of the goal, the car beyond it:
    assert ref.govern(0.8, 0.1, 0.15) and ref.value == 0.15   # up to the goal, no further
    ref.value = 0.0                           # the car ahead but short of the goal: followed
    assert ref.govern(0.12, 0.1, 0.15) and ref.value == pytest.approx(0.02)
    ref.value = 0.15                          # on an unreachable goal, the car lagging at 0:
    assert ref.govern(0.0, 0.1, 0.15) and ref.value == pytest.approx(0.1)   # a lead ahead
