"""Gap estimator behaviour: planes recovered, bad readings rejected and counted, sensor loss."""

import math

import numpy as np
import pytest

from pmeds_ros.conventions import plane_gap
from pmeds_ros.estimation.config import EstimatorConfig
from pmeds_ros.estimation.estimator import (GapEstimator, MESSAGE_FIELDS, RangeReading,
                                            REASONS, warm_up)
from pmeds_ros.estimation.synthetic import (as_arrays, corrupt, motion, ranges_of, replay,
                                            SENSOR_RATE_HZ, wheel_gaps)

CFG = EstimatorConfig.from_params()
#: For noiseless readings, which repeat exactly and would otherwise count as a stuck sensor.
EXACT = EstimatorConfig.from_params({'estimator.stuck_after_repeats': 0})
DT = 1.0 / SENSOR_RATE_HZ


def still(n, heave=0.0073, pitch=0.0, roll=0.0):
    """Return times and the plane of a car holding still for n samples."""
    return np.arange(n) * DT, np.tile([heave, pitch, roll], (n, 1))


def test_a_tilted_plane_is_recovered_exactly_at_the_wheels_not_the_sensors():
    cfg = EstimatorConfig.from_params({'sensor.x_m': [0.25, 0.25, -0.22, -0.22],
                                       'sensor.y_m': [0.15, -0.15, 0.1, -0.1],
                                       'estimator.stuck_after_repeats': 0})
    t, plane = still(40, 0.008, 0.01, -0.02)     # big angles: the tilt correction matters
    out = replay(GapEstimator(cfg), t, ranges_of(plane, cfg))
    e = out[-1]
    assert e.valid and e.sensors_used == 4
    assert np.allclose(e.gaps, wheel_gaps(plane, cfg)[-1], atol=1e-9)
    assert (e.heave, e.pitch, e.roll) == pytest.approx((0.008, 0.01, -0.02), abs=1e-9)
    assert e.heave_rate == pytest.approx(0.0, abs=1e-7)
    # The wheels are not under the sensors: their gaps differ from the sensors' own.
    at_sensors = plane_gap(0.008, 0.01, -0.02, cfg.sensor_xy[:, 0], cfg.sensor_xy[:, 1])
    assert np.max(np.abs(np.array(e.gaps) - at_sensors)) > 1e-4


def test_estimate_carries_every_gapstate_field_and_is_invalid_before_it_starts():
    est = GapEstimator(CFG)
    e = est.update(0.0)
    assert not e.valid and e.sensors_used == 0
    assert all(math.isfinite(getattr(e, f)) for f in MESSAGE_FIELDS)
    assert set(MESSAGE_FIELDS) == {'left_front', 'right_front', 'left_rear', 'right_rear',
                                   'heave', 'heave_rate', 'pitch', 'pitch_rate', 'roll',
                                   'roll_rate', 'valid', 'sensors_used'}


def test_valid_only_after_settling():
    t, plane = still(30)
    a = as_arrays(replay(GapEstimator(EXACT), t, ranges_of(plane, EXACT)))
    first = int(np.argmax(a['valid']))
    assert first == EXACT.settle_updates
    assert a['valid'][first:].all()


def test_nan_inf_and_out_of_range_readings_are_rejected_and_counted_by_reason():
    t, plane = still(60)
    z = corrupt(ranges_of(plane, CFG), np.random.default_rng(0), 1e-4)
    z[20, 0] = math.nan
    z[21, 1] = math.inf
    z[22, 2] = -math.inf
    z[23, 3] = 0.09          # above max_range 0.08
    z[24, 3] = 0.001         # below min_range 0.002
    est = GapEstimator(CFG)
    a = as_arrays(replay(est, t, z))
    assert est.rejections['no_reading'] == [1, 0, 0, 0]
    assert est.rejections['out_of_range'] == [0, 1, 1, 2]
    assert est.rejections['outlier'] == [0, 0, 0, 0]
    assert list(a['sensors_used'][20:25]) == [3, 3, 3, 3, 3]
    assert a['valid'][15:].all()
    assert np.max(np.abs(a['gaps'][15:] - 0.0073)) < 3e-4


def test_a_range_without_limits_is_checked_for_infinities_only():
    t, plane = still(30)
    z = corrupt(ranges_of(plane, CFG), np.random.default_rng(0), 1e-4)
    z[25, 2] = math.inf
    est = GapEstimator(CFG)
    a = as_arrays(replay(est, t, z, min_range_m=0.0, max_range_m=0.0))
    assert est.rejections['out_of_range'] == [0, 0, 1, 0]
    assert a['valid'][20:].all()


def test_outliers_fail_the_gate_and_do_not_move_the_estimate():
    t, plane = still(400)
    clean = corrupt(ranges_of(plane, CFG), np.random.default_rng(1), 1e-4)
    spiky = clean.copy()
    hits = [(50, 0, 3e-3), (120, 1, -2e-3), (121, 2, 1e-3), (300, 3, 5e-3)]
    for k, i, size in hits:
        spiky[k, i] += size
    missing = clean.copy()
    for k, i, _ in hits:
        missing[k, i] = math.nan
    est = GapEstimator(CFG)
    a = as_arrays(replay(est, t, spiky))
    b = as_arrays(replay(GapEstimator(CFG), t, missing))
    assert est.rejections['outlier'] == [1, 1, 1, 1]
    assert a['valid'][20:].all()
    # A gated outlier weighs exactly nothing: as if that reading had never come.
    assert np.array_equal(a['gaps'], b['gaps'])
    assert np.max(np.abs(a['gaps'][20:] - 0.0073)) < 2e-4


def test_stale_readings_are_rejected_and_counted():
    t, plane = still(40)
    z = ranges_of(plane, CFG)
    est = GapEstimator(EXACT)
    replay(est, t, z)
    now = t[-1] + DT
    old = RangeReading(float(z[0, 0]), now - 0.1, 0.002, 0.08)      # 100 ms old
    est.add_reading(0, old, now)
    est.update(now)
    assert est.rejections['stale'][0] == 1


def test_one_sensor_lost_carries_on_from_three():
    t, plane = still(200)
    z = corrupt(ranges_of(plane, CFG), np.random.default_rng(2), 1e-4)
    present = np.ones_like(z, dtype=bool)
    present[100:, 2] = False
    est = GapEstimator(CFG)
    a = as_arrays(replay(est, t, z, present))
    assert a['valid'][20:].all()
    assert (a['sensors_used'][110:] == 3).all()
    assert est.sensors_lost(t[-1]) == [False, False, True, False]
    assert est.rejections['stale'][2] > 80
    assert np.max(np.abs(a['gaps'][20:] - 0.0073)) < 3e-4


@pytest.mark.parametrize('how', ['silent', 'nan'])
def test_two_sensors_lost_make_the_estimate_invalid_within_50_ms_and_it_recovers(how):
    t, plane = still(300)
    z = corrupt(ranges_of(plane, CFG), np.random.default_rng(3), 1e-4)
    present = np.ones_like(z, dtype=bool)
    lost = slice(100, 200)
    if how == 'silent':
        present[lost, 1] = present[lost, 3] = False
    else:
        z[lost, 1] = z[lost, 3] = math.nan
    a = as_arrays(replay(GapEstimator(CFG), t, z, present))
    assert a['valid'][99]
    invalid_from = 100 + int(np.argmin(a['valid'][100:]))
    assert (invalid_from - 100) * DT <= 0.050
    assert not a['valid'][invalid_from:200].any()
    assert a['valid'][230:].all()
    assert all(np.isfinite(a[k]).all() for k in a)


def test_four_sensors_reading_nan_on_time_make_the_estimate_invalid_and_it_recovers():
    # Readings keep coming, every one refused: the estimate must move on with them and turn
    # invalid, not stay at the last accepted reading's time (valid for ever).
    t, plane = still(300)
    z = corrupt(ranges_of(plane, CFG), np.random.default_rng(5), 1e-4)
    z[100:200] = math.nan
    a = as_arrays(replay(GapEstimator(CFG), t, z))
    assert a['valid'][99]
    invalid_from = 100 + int(np.argmin(a['valid'][100:]))
    assert (invalid_from - 100) * DT <= 0.050
    assert not a['valid'][invalid_from:200].any()
    assert np.all(np.diff(a['stamp'][100:200]) > 0), 'the estimate stopped at the last reading'
    assert a['valid'][230:].all()
    assert all(np.isfinite(a[k]).all() for k in a)


def test_a_reading_stamped_in_the_future_is_refused_and_disturbs_nothing():
    t, plane = still(80)
    z = ranges_of(plane, CFG) + np.random.default_rng(6).normal(0.0, 1e-4, (80, 4))
    est = GapEstimator(CFG)
    replay(est, t[:40], z[:40])
    assert est.add_reading(0, RangeReading(float(z[40, 0]), 1e6, 0.002, 0.08), t[40]) == []
    assert est.rejections['future'] == [1, 0, 0, 0]
    a = as_arrays(replay(est, t[40:], z[40:]))
    assert a['valid'].all() and (a['sensors_used'] == 4).all()
    assert a['stamp'] == pytest.approx(t[40:])
    assert est.sensors_lost(t[-1]) == [False] * 4


def test_a_clock_not_started_yet_leaves_the_readings_to_their_own_stamps():
    # Sim time before the first /clock message reads 0: no reading can be judged "future".
    t, plane = still(60)
    z = ranges_of(plane, CFG) + np.random.default_rng(9).normal(0.0, 1e-4, (60, 4))
    est = GapEstimator(CFG)
    done = [e for k in range(60) for i in range(4)
            for e in est.add_reading(i, RangeReading(float(z[k, i]), 40.0 + t[k], 0.002,
                                                     0.08), 0.0)]
    assert done[-1].valid and done[-1].stamp_s == pytest.approx(40.0 + t[-1])
    assert est.rejections['future'] == [0, 0, 0, 0]


def test_a_clock_that_jumps_back_starts_the_estimator_afresh():
    # A restarted simulator: its clock and stamps begin again at 0, its car at another gap.
    t, plane = still(200)
    z = ranges_of(plane, CFG) + np.random.default_rng(7).normal(0.0, 1e-4, (200, 4))
    est = GapEstimator(CFG)
    replay(est, t + 50.0, z)
    assert est.update(t[-1] + 50.0).valid
    _, resting = still(200, heave=0.005)
    z2 = ranges_of(resting, CFG) + np.random.default_rng(8).normal(0.0, 1e-4, (200, 4))
    a = as_arrays(replay(est, t, z2))
    assert est.clock.count == 1
    assert a['stamp'].max() < 2.0, 'an estimate from the old time line'
    assert a['valid'][20:].all()
    assert np.max(np.abs(a['heave'][20:] - 0.005)) < 3e-4
    assert est.rejections['stale'] == [0, 0, 0, 0]


def test_all_sensors_silent_still_gives_finite_invalid_estimates_on_poll():
    t, plane = still(40)
    est = GapEstimator(CFG)
    replay(est, t, ranges_of(plane, CFG))
    assert est.poll(t[-1] + 0.01) is None           # recent: updates come from readings
    e = est.poll(t[-1] + 0.2)
    assert e is not None and not e.valid
    assert all(math.isfinite(getattr(e, f)) for f in MESSAGE_FIELDS)


def test_garbage_never_makes_numbers_non_finite():
    rng = np.random.default_rng(4)
    t, plane = still(600)
    z = corrupt(ranges_of(plane, CFG), rng, 1e-4, outlier_rate=0.2, outlier_size=(1e-4, 5e-2),
                nan_rate=0.2)
    z[rng.random(z.shape) < 0.05] = math.inf
    z[rng.random(z.shape) < 0.02] = 1e300
    present = rng.random(z.shape) > 0.1
    est = GapEstimator(CFG)
    a = as_arrays(replay(est, t, z, present))
    assert all(np.isfinite(a[k]).all() for k in a)
    assert sum(map(sum, est.rejections.values())) > 0.3 * z.size
    assert set(est.rejections) == set(REASONS)


def test_a_stuck_sensor_is_rejected_until_it_reads_again():
    t, plane = still(200)
    z = corrupt(ranges_of(plane, CFG), np.random.default_rng(8), 1e-4)
    z[50:150, 2] = z[50, 2]                   # frozen for half a second, then alive again
    est = GapEstimator(CFG)
    a = as_arrays(replay(est, t, z))
    repeats = CFG.stuck_after_repeats
    assert est.rejections['stuck'][2] == 100 - repeats
    assert est.rejections['stuck'][:2] == [0, 0]
    assert (a['sensors_used'][50 + repeats:150] == 3).all()
    assert (a['sensors_used'][155:] == 4).all()
    assert a['valid'][20:].all()


def test_a_sensor_biased_from_the_start_cannot_be_told_so_the_estimate_stays_invalid():
    # Any three of four readings fix a plane: a constant bias on one cannot be pinned on it.
    t, plane = still(100)
    z = corrupt(ranges_of(plane, CFG), np.random.default_rng(9), 1e-4)
    z[:, 1] += 2e-3
    est = GapEstimator(CFG)
    a = as_arrays(replay(est, t, z))
    assert not a['valid'].any()
    assert est.not_a_plane == 100


def test_a_sensor_going_off_later_is_found_out_and_left_out():
    t, plane = still(300)
    z = corrupt(ranges_of(plane, CFG), np.random.default_rng(9), 1e-4)
    z[100:, 1] += 2e-3                       # 2 mm off from 0.5 s on
    est = GapEstimator(CFG)
    a = as_arrays(replay(est, t, z))
    assert est.rejections['outlier'][1] == 200
    assert (a['sensors_used'][100:] == 3).all()
    assert a['valid'][20:].all()
    assert np.max(np.abs(a['gaps'][20:] - 0.0073)) < 2e-4


def test_a_sudden_jump_restarts_the_filter_from_the_readings():
    t, plane = still(200)
    plane[100:, 0] -= 0.002          # touchdown: 2 mm lower in one sample
    z = corrupt(ranges_of(plane, CFG), np.random.default_rng(5), 1e-4)
    est = GapEstimator(CFG)
    a = as_arrays(replay(est, t, z))
    assert est.restarts == 1
    settled = 100 + CFG.reset_after_updates + CFG.settle_updates
    assert np.max(np.abs(a['gaps'][settled:] - 0.0053)) < 3e-4
    assert a['valid'][settled:].all()


def test_sensors_sampled_at_different_instants_are_each_applied_at_their_own_time():
    t = np.arange(0.0, 2.0, DT)
    plane, _ = motion('hover', t)
    skew = np.array([0.0, 1.2e-3, 2.5e-3, 3.7e-3])           # each sensor's own sample time
    est = GapEstimator(CFG)
    rng = np.random.default_rng(6)
    truth, got = [], []
    for k in range(1, len(t)):
        stamps = t[k] + skew
        planes, _ = motion('hover', stamps)
        z = corrupt(ranges_of(planes, CFG), rng, 1e-4)
        for i in range(4):
            for e in est.add_reading(i, RangeReading(z[i, i], stamps[i], 0.002, 0.08),
                                     stamps[i]):
                got.append(e.gaps)
                truth.append(wheel_gaps(motion('hover', np.array([e.stamp_s]))[0], CFG)[0])
    err = np.array(got[50:]) - np.array(truth[50:])
    assert np.sqrt(np.mean(err ** 2)) < 5e-5


def test_a_burst_handed_over_one_topic_at_a_time_still_pairs_up_in_stamp_order():
    # A late executor drains height/left_front's queue first, then the next topic's.
    t, plane = still(60)
    z = ranges_of(plane, CFG)
    est = GapEstimator(EXACT)
    replay(est, t[:20], z[:20])
    burst = range(20, 24)
    done = []
    for i in range(4):
        for k in burst:
            done += est.add_reading(i, RangeReading(float(z[k, i]), t[k], 0.002, 0.08), t[k])
    assert [e.stamp_s for e in done] == pytest.approx(list(t[20:24]))
    assert all(e.sensors_used == 4 and e.valid for e in done)
    assert sum(map(sum, est.rejections.values())) == 0


def test_a_sensor_that_stops_is_waited_for_one_timeout_only():
    t, plane = still(40)
    z = ranges_of(plane, CFG)
    present = np.ones_like(z, dtype=bool)
    present[20:, 1] = False
    est = GapEstimator(EXACT)
    stamps = [e.stamp_s for e in replay(est, t, z, present)]
    # Each sample's estimate is at most a timeout old, and current again once it is silent.
    lag = np.array(t) - np.array(stamps)
    assert lag.max() <= CFG.sensor_timeout + DT
    assert (lag[20 + int(CFG.sensor_timeout / DT) + 2:] == 0.0).all()
    assert stamps[-1] == pytest.approx(t[-1])


@pytest.mark.parametrize('model', ['oscillator', 'constant_acceleration'])
def test_warm_up_runs_the_update_path_of_every_process_model(model):
    # gap_estimator runs it before READY: it must work for any config the node accepts
    config = EstimatorConfig.from_params({'estimator.process_model': model})
    assert warm_up(config) == 3                  # the start and two fused updates
