"""Per-wheel motor table: defaults, conversions, refused configurations."""

import pytest

from pmeds_ros.can.wheels import WHEEL_PARAMS, wheel_table
from pmeds_ros.conventions import WHEELS
from pmeds_ros.params import defaults


def test_defaults_give_four_motors_in_wheel_order():
    motors = wheel_table({})
    assert [m.wheel for m in motors] == list(WHEELS)
    assert [m.controller_id for m in motors] == [1, 2, 3, 4]
    assert all(m.pole_pairs == 7 and m.rpm_limit == 6000.0 for m in motors)
    assert len(defaults(WHEEL_PARAMS)) == 6 * 4


def test_rpm_and_erpm_through_direction_and_pole_pairs():
    lf, rf, _, rr = (wheel_table({'wheels.right_rear.motor_pole_pairs': 10})[i] for i in range(4))
    assert lf.erpm(-3500.0) == -24500.0
    assert rf.erpm(-3500.0) == 24500.0          # mirror-mounted: direction -1
    assert rr.erpm(3500.0) == -35000.0
    for motor in (lf, rf, rr):
        assert motor.wheel_rpm(motor.erpm(1234.5)) == pytest.approx(1234.5)


@pytest.mark.parametrize('values, match', [
    ({'wheels.left_front.direction': 0}, 'must be \\+1 or -1'),
    ({'wheels.left_front.controller_id': 255}, 'above its maximum'),
    ({'wheels.right_rear.controller_id': 1}, 'shared with another wheel'),
    ({'wheels.left_rear.motor_pole_pairs': 7.5}, 'must be an integer'),
    ({'wheels.left_rear.brake_current': 70.0}, 'exceeds its current_limit'),
    ({'wheels.left_rear.rpm_limit': float('nan')}, 'must be finite'),
])
def test_bad_tables_are_refused_with_the_reason(values, match):
    with pytest.raises(ValueError, match=match):
        wheel_table(values)


def test_every_problem_is_reported_at_once():
    with pytest.raises(ValueError) as info:
        wheel_table({'wheels.left_front.direction': 2, 'wheels.right_front.motor_pole_pairs': 0})
    assert 'left_front.direction' in str(info.value)
    assert 'right_front.motor_pole_pairs' in str(info.value)
