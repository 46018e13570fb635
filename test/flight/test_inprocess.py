"""The in-process flight's pure parts: parameters as the nodes take them, the speed figures."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pmeds_ros.flight.inprocess import node_values, speed_figures
from pmeds_ros.tools.bag_series import BagSeries, Series

CONFIG = Path(__file__).resolve().parents[2] / 'config' / 'prototype.yaml'


def test_an_override_reaches_every_node_that_declares_it_and_a_typo_is_refused():
    values = node_values(CONFIG, {'car.mass_kg': 11.0, 'working_rpm': 3800.0})
    assert {n: v['car.mass_kg'] for n, v in values.items()} == {
        'physics_sim': 11.0, 'gap_estimator': 11.0, 'supervisor': 11.0}
    assert values['supervisor']['working_rpm'] == 3800.0
    assert 'working_rpm' not in values['physics_sim']
    assert node_values(CONFIG)['supervisor']['working_rpm'] == 3500.0   # from the file
    with pytest.raises(ValueError, match='car.mass_kgg'):
        node_values(CONFIG, {'car.mass_kgg': 11.0})


def _series(t_cmd, vx_cmd, t_odom, vx):
    return BagSeries(Path('x'), {
        'cmd_vel': Series('cmd_vel', np.asarray(t_cmd, float),
                          {'linear_x': np.asarray(vx_cmd, float)}),
        'odom': Series('odom', np.asarray(t_odom, float), {'vx': np.asarray(vx, float)})},
        {}, 0.0)


def test_time_to_speed_is_from_the_twist_to_within_5_percent_held_2_s_and_the_overshoot():
    t = np.arange(0.0, 12.0, 0.01)
    # 1 m/s asked at 1 s; the speed rises linearly to 1.08 at 3 s, settles to 1.0 from 4 s
    v = np.interp(t, [0.0, 1.0, 3.0, 4.0, 12.0], [0.0, 0.0, 1.08, 1.0, 1.0])
    f = speed_figures(_series([0.0, 1.0, 9.0], [0.0, 1.0, 0.0], t, v))
    assert f['target_speed_m_s'] == 1.0
    assert f['overshoot_pct'] == pytest.approx(8.0, abs=0.1)
    # within 5 % from 2.76 s, but above 1.05 m/s from 2.94 s to 3.375 s: held for 2 s only
    # from 3.38 s on, 2.38 s after the twist
    assert f['time_to_speed_s'] == pytest.approx(2.38, abs=0.011)
    never = speed_figures(_series([0.0, 1.0], [0.0, 1.0], t, 0.5 * np.ones_like(t)))
    assert never['time_to_speed_s'] is None and never['overshoot_pct'] == pytest.approx(-50.0)
