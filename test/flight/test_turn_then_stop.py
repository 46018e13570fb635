"""Issue 17's teleop case flown in process (the graph's cores, estimator included, sim time).

``config/scenarios/turn_then_stop.yaml``: 0.5 m/s, then 0.5 m/s with 1 rad/s, then stop.
``test/e2e/test_turn_then_stop_graph.py`` flies the same scenario through the node graph.
"""

from __future__ import annotations

import numpy as np

from pmeds_ros.flight import fly


def turn_then_stop_figures(series) -> dict[str, float]:
    """Return the turn's and the stop's figures of a turn_then_stop run's series."""
    cmd, odom = series.get('cmd_vel'), series.get('odom')
    turning = np.flatnonzero(cmd['angular_z'] > 0.5)
    t_turn = cmd.t[turning[0]]
    t_stop = cmd.t[turning[-1] + 1]
    turn = (odom.t >= t_stop - 2.0) & (odom.t < t_stop)
    after = (odom.t >= t_stop) & (odom.t < t_stop + 8.0)
    v_after = odom['vx'][after]
    moving = np.flatnonzero(np.abs(v_after) >= 0.02)
    stopped = odom.t[after][moving[-1] + 1] - t_stop if moving.size else 0.0
    return {'turn_s': t_stop - t_turn,
            'turn_speed_min': float(odom['vx'][turn].min()),
            'turn_speed_max': float(odom['vx'][turn].max()),
            'turn_yaw_min': float(odom['wz'][turn].min()),
            'stop_speed': float(abs(v_after[0])),
            'fastest_after_stop': float(np.abs(v_after).max()),
            'stopped_after_s': float(stopped)}


def check(f: dict[str, float]) -> None:
    """Assert the issue's figures: never faster after the stop, stopped within 6.5 s."""
    print(', '.join(f'{k} {v:.3f}' for k, v in f.items()))
    assert f['turn_yaw_min'] > 0.9                   # the turn is met ...
    assert f['turn_speed_min'] > 0.1                 # ... at the speed the thrust holds
    assert f['fastest_after_stop'] <= f['stop_speed'] + 0.02
    assert f['stopped_after_s'] <= 6.5


def test_turn_then_stop_in_process():
    result = fly('turn_then_stop')
    assert result.failure is None and not result.faults_seen
    check(turn_then_stop_figures(result.series))
