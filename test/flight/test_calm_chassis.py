"""The calm-chassis figure of issue 17: after a speed change every wheel's gap is back near
hover within 1.5 s (:func:`pmeds_ros.tools.run_summary.gaps_calm`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pmeds_ros.flight import fly
from pmeds_ros.tools.bag_series import BagSeries, Series
from pmeds_ros.tools.run_summary import gaps_calm

WHEELS = ('left_front', 'right_front', 'left_rear', 'right_rear')


def _series(t_cmd, vx_cmd, t_status, target, t_gap, gaps):
    return BagSeries(Path('x'), {
        'cmd_vel': Series('cmd_vel', np.asarray(t_cmd, float),
                          {'linear_x': np.asarray(vx_cmd, float)}),
        'status': Series('status', np.asarray(t_status, float),
                         {'mode': np.full(len(t_status), 3.0),
                          'target_speed': np.asarray(target, float)}),
        'gap_truth': Series('gap_truth', np.asarray(t_gap, float),
                            {**{w: gaps[:, i] for i, w in enumerate(WHEELS)},
                             'heave': gaps.mean(axis=1)})}, {}, 0.0)


def test_calm_is_counted_from_the_end_of_the_speed_change_to_the_last_excursion():
    t = np.arange(0.0, 12.0, 0.01)
    # 1 m/s asked at 2 s, the target there at 4 s; the gaps ring +-1 mm from 4 s, decaying
    # so that the last excursion beyond 0.3 mm is at 5.2 s on the left rear.
    ring = np.where(t >= 4.0, 1e-3 * np.exp(-(t - 4.0) / 1.0) * np.cos(2 * np.pi * 5 * t), 0.0)
    gaps = np.full((len(t), 4), 0.012)
    gaps[:, 2] += ring
    target = np.clip((t - 2.0) / 2.0, 0.0, 1.0)
    (calm,) = gaps_calm(_series([0.0, 2.0], [0.0, 1.0], t, target, t, gaps))
    last = t[np.flatnonzero(np.abs(ring) > 3e-4)[-1] + 1]
    assert calm['change_s'] == 2.0 and calm['end_s'] == 4.0
    assert abs(calm['calm_s'] - (last - 4.0)) < 1e-9 and 1.0 < calm['calm_s'] < 1.3
    assert abs(calm['worst_mm'] - 1.0) < 0.01
    # Never calm within the window: None, not a number.
    gaps[:, 2] = 0.012 + np.where(t >= 4.0, 1e-3 * np.cos(2 * np.pi * 5 * t), 0.0)
    (ringing,) = gaps_calm(_series([0.0, 2.0], [0.0, 1.0], t, target, t, gaps))
    assert ringing['calm_s'] is None


def test_the_paper_drive_calms_within_1_5_s_of_each_speed_change():
    """In process, estimator in the loop, sim time: 0 -> 1.1 m/s and the stop (issue 17's
    calm-chassis figure; measured 0.41 s and 0.39 s, 0.52 and 0.41 mm at most after them)."""
    result = fly('paper_closed_loop')
    assert result.failure is None
    calm = gaps_calm(result.series)
    print(calm)
    assert [c['goal_m_s'] for c in calm] == [1.1, 0.0]
    assert all(c['calm_s'] is not None and c['calm_s'] <= 1.5 for c in calm)
