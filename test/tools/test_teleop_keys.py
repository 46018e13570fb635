"""Key -> Twist mapping of the keyboard teleop (pure)."""

from __future__ import annotations

import pytest

from pmeds_ros.tools.teleop_keys import handle_key, MOVE_KEYS, TeleopState


@pytest.mark.parametrize('key, twist', [
    ('i', (0.5, 0.0)), (',', (-0.5, 0.0)), ('j', (0.0, 1.0)), ('l', (0.0, -1.0)),
    ('u', (0.5, 1.0)), ('o', (0.5, -1.0)), ('m', (-0.5, -1.0)), ('.', (-0.5, 1.0)),
    ('k', (0.0, 0.0)),
])
def test_moving_keys_are_teleop_twist_keyboards(key, twist):
    result = handle_key(TeleopState(x=1, th=1), key)
    assert result.action == 'twist' and result.state.twist == twist


def test_speed_keys_scale_and_are_capped():
    s = TeleopState()
    s = handle_key(s, 'i').state
    s = handle_key(s, 'q').state                       # both x1.1
    assert s.twist == pytest.approx((0.55, 0.0)) and s.turn == pytest.approx(1.1)
    s = handle_key(s, 'x').state                       # linear only x0.9
    assert s.speed == pytest.approx(0.495) and s.turn == pytest.approx(1.1)
    s = handle_key(s, 'c').state                       # angular only x0.9
    assert s.turn == pytest.approx(0.99) and s.x == 1  # speed keys keep the direction
    for _ in range(50):
        s = handle_key(s, 'w', max_speed=2.0).state
    assert s.speed == 2.0


@pytest.mark.parametrize('key, action', [('L', 'levitate'), ('D', 'land'), (' ', 'estop'),
                                         ('\x03', 'quit')])
def test_supervisor_keys_zero_the_target(key, action):
    result = handle_key(TeleopState(x=1, th=-1), key)
    assert result.action == action and result.state.twist == (0.0, 0.0)


def test_unknown_keys_stop_like_teleop_twist_keyboard():
    result = handle_key(TeleopState(x=1), 'p')
    assert result.action == 'twist' and result.state.twist == (0.0, 0.0)
    assert 'p' not in MOVE_KEYS
