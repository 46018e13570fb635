"""The one screening of wheel commands, used by physics_sim, motor_driver and the supervisor."""

import math

from hypothesis import given, strategies as st
import numpy as np
import pytest

from pmeds_ros.wheel_commands import REASONS, screen, value_reason


@pytest.mark.parametrize('rpm, reason, wheel', [
    ([0.0, math.nan, math.inf, 0.0], 'nan', 'right_front'),     # NaN named before infinity
    ([0.0, 0.0, -math.inf, 0.0], 'inf', 'left_rear'),
    ([0.0, 0.0, 0.0, 6000.5], 'out_of_range', 'right_rear'),
    ([0.0, 0.0, 0.0], 'malformed', None),
    (['a', 0.0, 0.0, 0.0], 'malformed', None),
    (None, 'malformed', None),
])
def test_a_bad_command_is_refused_with_its_reason_and_wheel(rpm, reason, wheel):
    screened = screen(rpm, 6000.0)
    assert screened.rpm is None and screened.reason == reason
    assert wheel is None or wheel in screened.detail


def test_limits_may_differ_per_wheel():
    assert screen([100.0, 100.0, 100.0, 100.0], [200.0, 200.0, 50.0, 200.0]).reason == \
        'out_of_range'
    np.testing.assert_array_equal(screen([-6000.0, 0, 0, 6000.0], 6000.0).rpm,
                                  [-6000.0, 0, 0, 6000.0])


@given(st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=4, max_size=4),
       st.floats(1.0, 1e4))
def test_screened_commands_are_finite_and_within_the_limit(rpm, limit):
    screened = screen(rpm, limit)
    if screened.rpm is not None:
        assert np.all(np.isfinite(screened.rpm)) and np.abs(screened.rpm).max() <= limit
    else:
        assert screened.reason in REASONS
        assert any(value_reason(x, limit) == screened.reason for x in rpm)
