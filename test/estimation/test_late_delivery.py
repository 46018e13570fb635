"""Readings delivered as DDS does on a loaded machine: late, in bursts, topics out of order.

The car rises fast at lift-off (up to ~30 mm/s) while the node that fuses its sensors runs
tens of milliseconds behind the clock.  None of that is a lost sensor: the estimate must stay
valid and accurate throughout, and two sensors that do fall silent must still make it
invalid within 50 ms.
"""

import numpy as np
import pytest

from pmeds_ros.estimation.config import EstimatorConfig
from pmeds_ros.estimation.estimator import GapEstimator, RangeReading
from pmeds_ros.estimation.synthetic import (as_arrays, corrupt, motion, ranges_of,
                                            SENSOR_RATE_HZ, wheel_gaps)

CFG = EstimatorConfig.from_params()
DT = 1.0 / SENSOR_RATE_HZ
QUEUE_DEPTH = 20            # SENSOR_QOS of the height subscriptions (KEEP_LAST)


def deliver(est, t, z, rng, present=None, stall=(0.005, 0.13), laggard_p=0.3,
            lag=(0.01, 0.045)):
    """Feed readings the way a late rclpy executor takes them from four DDS topics.

    The node wakes at random instants (``stall`` apart) and takes the backlog round by round,
    one reading of each topic with one waiting per round, the topics in a random order (at
    most ``QUEUE_DEPTH`` waiting per topic, the oldest dropped).  Now and then one topic's
    readings of the last ``lag`` s arrive only at the next wake-up.  The node clock at a
    wake-up is the wall time then, behind which every stamp is.

    :returns: every estimate completed, and the polls' (invalid) ones, in order; and how many
        readings were handed over.
    """
    n = len(t)
    sent = [[k for k in range(n) if present is None or present[k, i]] for i in range(4)]
    pos = [0] * 4
    held: dict[int, float] = {}          # topic -> its readings up to this stamp come late
    out = []
    handed = 0
    now = t[0]
    while any(p < len(s) for p, s in zip(pos, sent)):
        now += rng.uniform(*stall)
        backlog = []
        for i in range(4):
            cut = now if i not in held else held.pop(i)
            ready = []
            while pos[i] < len(sent[i]) and t[sent[i][pos[i]]] <= cut:
                ready.append(sent[i][pos[i]])
                pos[i] += 1
            backlog.append(ready[-QUEUE_DEPTH:])
        while any(backlog):
            for i in rng.permutation(4):
                if backlog[i]:
                    k = backlog[i].pop(0)
                    reading = RangeReading(float(z[k, i]), float(t[k]), 0.002, 0.08)
                    out += est.add_reading(i, reading, now)
                    handed += 1
        if rng.random() < laggard_p:
            held[int(rng.integers(4))] = now + rng.uniform(*lag) - lag[1]
        polled = est.poll(now)
        if polled is not None:
            out.append(polled)
    return out, handed


def longest_run(stamps):
    """Return the longest stretch of consecutive estimates (by stamp) among ``stamps``."""
    if len(stamps) == 0:
        return 0.0
    breaks = np.flatnonzero(np.diff(stamps) > 1.5 * DT)
    starts = np.concatenate(([0], breaks + 1))
    ends = np.concatenate((breaks, [len(stamps) - 1]))
    return float(np.max(stamps[ends] - stamps[starts]) + DT)


def liftoff(seconds=2.5, seed=0):
    t = np.arange(int(seconds / DT)) * DT
    plane, _ = motion('liftoff', t)
    z = corrupt(ranges_of(plane, CFG), np.random.default_rng(seed), 1e-4)
    return t, z


@pytest.mark.parametrize('seed', [1, 2, 3])
def test_liftoff_over_late_bursty_out_of_order_delivery_stays_valid_and_accurate(seed):
    t, z = liftoff(seed=seed)
    est = GapEstimator(CFG)
    out, handed = deliver(est, t, z, np.random.default_rng(seed))
    a = as_arrays(out)
    settled = a['stamp'] > 0.1
    # A queue overflowing on every topic at once may cost one update (the first topic's
    # reading finds the others silent); never more than the supervisor's 0.1 s of grace.
    invalid = a['stamp'][settled & ~a['valid']]
    assert len(invalid) <= 0.03 * np.sum(settled)
    assert longest_run(invalid) <= 0.05
    assert est.restarts == 0 and sum(est.rejections['outlier']) <= 2
    valid = settled & a['valid']
    truth = wheel_gaps(motion('liftoff', a['stamp'])[0], CFG)
    rms = np.sqrt(np.mean((a['gaps'][valid] - truth[valid]) ** 2))
    assert rms < 1e-4, f'RMS gap error {rms * 1e3:.3f} mm'
    # Late topics were fused at their own time, not dropped as stale.
    assert sum(a['sensors_used']) > 0.95 * handed


def test_a_late_reading_is_fused_at_its_own_time_and_a_very_old_one_is_stale():
    t, z = liftoff(1.2)
    n = len(t)
    est = GapEstimator(CFG)
    k_late = n - 7                      # right_rear's readings of 30 ms come late
    late = []
    for k in range(n - 1):
        for i in range(4):
            if i == 3 and k >= k_late:
                late.append(RangeReading(float(z[k, 3]), t[k], 0.002, 0.08))
                continue
            est.add_reading(i, RangeReading(float(z[k, i]), t[k], 0.002, 0.08), t[k])
    assert est.cycles.silent(3)         # the others went on without it
    stale_before = est.rejections['stale'][3]      # counted while it was silent
    now = t[-1] + 0.03
    for reading in late:
        assert est.add_reading(3, reading, now) == []
    done = []
    for i in range(4):                  # the next sample: one cycle takes right_rear's backlog
        done += est.add_reading(i, RangeReading(float(z[-1, i]), t[-1], 0.002, 0.08), now)
    assert len(done) == 1
    e = done[0]
    assert e.valid and e.sensors_used == 3 + len(late)      # right_rear now is still queued
    assert est.rejections['stale'][3] == stale_before
    assert sum(est.rejections['outlier']) == 0
    assert est.sensors_lost(now) == [False] * 4
    truth = wheel_gaps(motion('liftoff', np.array([e.stamp_s]))[0], CFG)[0]
    assert np.max(np.abs(np.array(e.gaps) - truth)) < 3e-4
    old = RangeReading(float(z[-1, 0]), t[-1] - CFG.late_window - 0.01, 0.002, 0.08)
    est.add_reading(0, old, now)
    est.update(now)
    assert est.rejections['stale'][0] == 1


def test_two_sensors_lost_during_late_delivery_turn_invalid_within_50_ms():
    t, z = liftoff(2.0, seed=7)
    present = np.ones_like(z, dtype=bool)
    k_lost = int(1.0 / DT)
    present[k_lost:, 0] = present[k_lost:, 3] = False
    est = GapEstimator(CFG)
    a = as_arrays(deliver(est, t, z, np.random.default_rng(7), present)[0])
    before = (a['stamp'] > 0.1) & (a['stamp'] < t[k_lost])
    assert longest_run(a['stamp'][before & ~a['valid']]) <= 0.05
    late = a['stamp'] >= t[k_lost] + 0.050
    assert late.any() and not a['valid'][late].any()


def test_a_restart_from_four_consistent_readings_is_valid_at_once():
    t = np.arange(200) * DT
    plane, _ = motion('hover', t)
    z = corrupt(ranges_of(plane, CFG), np.random.default_rng(5), 1e-4)
    z[120:123] -= 0.004                  # a knock: all four read 4 mm more gap for 15 ms...
    z[123:] -= 0.004                     # ... and the car stays there
    est = GapEstimator(CFG)
    out = []
    for k in range(len(t)):
        for i in range(4):
            out += est.add_reading(i, RangeReading(float(z[k, i]), t[k], 0.002, 0.08), t[k])
    a = as_arrays(out)
    assert est.restarts == 1
    after = a['stamp'] >= t[120]
    assert a['valid'][after].all()
    assert np.max(np.abs(a['heave'][a['stamp'] > t[130]] - (plane[0, 0] - 0.004))) < 1e-3


def test_a_start_from_a_lagging_sensors_backlog_fits_one_reading_per_sensor():
    t, z = liftoff(0.3)
    est = GapEstimator(CFG)
    for k in range(5):                  # left_front's backlog arrives first...
        assert est.add_reading(0, RangeReading(float(z[k, 0]), t[k], 0.002, 0.08), t[5]) == []
    done = []
    for i in (1, 2, 3):                 # ... then one reading of each of the others
        done += est.add_reading(i, RangeReading(float(z[4, i]), t[4], 0.002, 0.08), t[5])
    assert len(done) == 1 and done[0].sensors_used == 4 and est.initialised
    assert est.not_a_plane == 0


def test_two_sensors_backlogs_at_start_wait_instead_of_fitting_a_plane_to_two():
    t, z = liftoff(0.3)
    est = GapEstimator(CFG)
    out = []
    for k in range(12):                 # right side silent from the start
        for i in (0, 2) if k % 3 else (0,):
            out += est.add_reading(i, RangeReading(float(z[k, i]), t[k], 0.002, 0.08), t[k])
    assert out and not any(e.valid for e in out) and not est.initialised
