"""Height sensors: geometry, noise statistics, outliers, REP 117 limits and faults."""

import numpy as np
import pytest

from pmeds_ros.params import defaults
from pmeds_ros.physics.sensors import SENSOR_PARAMS, HeightSensors

CLEAN = {'sensor.noise_std_m': 0.0, 'sensor.outlier_probability': 0.0}


def sensors(seed=0, n_cars=1, **overrides):
    values = {**defaults(SENSOR_PARAMS), **overrides}
    return HeightSensors(values, np.random.default_rng(seed), n_cars)


def test_level_car_reads_gap_plus_mount_offset():
    s = sensors(**CLEAN)
    r = s.true_range(0.010, 0.0, 0.0)
    np.testing.assert_allclose(r, [[0.030] * 4])


def test_pitched_car_reads_along_its_own_axis():
    s = sensors(**CLEAN, **{'sensor.mount_offset_m': [0.0] * 4})
    pitch = 0.02   # nose down: front sensors nearer the plate
    r = s.true_range(0.010, pitch, 0.0)[0]
    gap_front = 0.010 - 0.2 * np.sin(pitch)
    assert r[0] == pytest.approx(gap_front / np.cos(pitch))
    assert r[0] < 0.010 < r[2]
    roll = 0.02    # left side up
    r = s.true_range(0.010, 0.0, roll)[0]
    assert r[0] > 0.010 > r[1]


def test_noise_is_white_with_the_configured_spread():
    s = sensors(seed=1, **{'sensor.outlier_probability': 0.0})
    x = np.array([s.sample(i * 0.005, np.full((1, 4), 0.02)).range_m[0] for i in range(4000)])
    err = x - 0.02
    assert np.std(err) == pytest.approx(1e-4, rel=0.05)
    assert abs(np.mean(err)) < 1e-5
    lag1 = np.corrcoef(err[:-1, 0], err[1:, 0])[0, 1]
    assert abs(lag1) < 0.06


def test_outliers_come_at_their_rate_and_size():
    s = sensors(seed=2, **{'sensor.outlier_probability': 0.05, 'sensor.noise_std_m': 0.0})
    x = np.array([s.sample(0.0, np.full((1, 4), 0.02)).range_m[0] for i in range(5000)])
    err = np.abs(x - 0.02)
    out = err > 1e-6
    assert out.mean() == pytest.approx(0.05, rel=0.15)
    assert np.all(err[out] >= 0.0015 - 1e-12) and np.all(err[out] <= 0.0045 + 1e-12)


def test_same_seed_same_readings_other_seed_others():
    sa, sb, sc = sensors(seed=5), sensors(seed=5), sensors(seed=6)
    truth = np.full((1, 4), 0.02)
    a = np.array([sa.sample(0.0, truth).range_m for _ in range(100)])
    b = np.array([sb.sample(0.0, truth).range_m for _ in range(100)])
    c = np.array([sc.sample(0.0, truth).range_m for _ in range(100)])
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_faults_dead_stuck_biased_noisy_and_the_others_unchanged():
    healthy, faulty = sensors(seed=3), sensors(seed=3)
    faulty.set_fault('left_front', 'dead')
    faulty.set_fault(3, 'biased', 0.004)
    faulty.set_fault(2, 'noisy', 10.0)
    first = faulty.sample(0.0, np.full((1, 4), 0.02))
    healthy.sample(0.0, np.full((1, 4), 0.02))   # keep both noise streams in step
    faulty.set_fault(1, 'stuck')
    h_rows, f_rows = [], []
    for i in range(2000):
        truth = np.full((1, 4), 0.02 + 0.001 * np.sin(i / 50.0))
        h_rows.append(healthy.sample(0.0, truth).range_m[0])
        r = faulty.sample(0.0, truth)
        f_rows.append(r.range_m[0])
        assert not r.valid[0, 0]
    h, f = np.array(h_rows), np.array(f_rows)
    assert np.all(np.isnan(f[:, 0]))
    assert np.all(f[:, 1] == first.range_m[0, 1])
    assert np.median(f[:, 3] - h[:, 3]) == pytest.approx(0.004, abs=1e-12)
    noise = h[:, 2] - (0.02 + 0.001 * np.sin(np.arange(2000) / 50.0))
    assert np.median(np.abs(f[:, 2] - h[:, 2])) == pytest.approx(
        9.0 * np.median(np.abs(noise)), rel=0.01)   # outliers aside: exactly 9x
    faulty.set_fault(0, None)
    assert faulty.sample(0.0, np.full((1, 4), 0.02)).valid[0, 0]


def test_out_of_range_follows_rep_117_and_dropouts_are_nan():
    s = sensors(**CLEAN, **{'sensor.dropout_probability': 0.0})
    r = s.sample(0.0, np.array([[0.001, 0.5, 0.02, np.nan]])).range_m[0]
    assert r[0] == -np.inf and r[1] == np.inf and r[2] == pytest.approx(0.02)
    assert np.isnan(r[3])
    s = sensors(seed=4, **CLEAN, **{'sensor.dropout_probability': 0.3})
    x = np.array([s.sample(0.0, np.full((1, 4), 0.02)).range_m[0] for _ in range(2000)])
    assert np.isnan(x).mean() == pytest.approx(0.3, rel=0.1)


def test_bad_parameters_and_fault_names_are_refused():
    with pytest.raises(ValueError, match='noise_std'):
        sensors(**{'sensor.noise_std_m': -1.0})
    with pytest.raises(ValueError, match='min_range'):
        sensors(**{'sensor.min_range_m': 0.1, 'sensor.max_range_m': 0.05})
    with pytest.raises(ValueError, match='sensor.x_m'):
        sensors(**{'sensor.x_m': [0.1, 0.2]})
    with pytest.raises(ValueError, match='known'):
        sensors().set_fault(0, 'exploded')


def test_a_sample_draws_one_normal_then_four_uniforms_per_sensor():
    """The draw order is part of a seeded flight: normal noise, then outlier draw, size and
    sign, then dropout draw (changing it changes every simulated run of a seed)."""
    values = {'sensor.outlier_probability': 0.3, 'sensor.dropout_probability': 0.2,
              'sensor.noise_std_m': 1e-4, 'sensor.bias_m': 0.0}
    sensors = HeightSensors(values, np.random.default_rng(11))
    rng = np.random.default_rng(11)
    truth = np.full((1, 4), 0.01)
    for k in range(50):
        got = sensors.sample(k, truth).range_m
        noise = rng.standard_normal((1, 4))
        draw, size, sign, dropout = (rng.random((1, 4)) for _ in range(4))
        want = truth + 1e-4 * noise
        jump = sensors.outlier_magnitude * (0.5 + size)
        want = np.where(draw < 0.3, want + np.where(sign < 0.5, -jump, jump), want)
        want = np.where(want < sensors.min_range, -np.inf, want)
        want = np.where(dropout < 0.2, np.nan, want)
        assert np.array_equal(got, want, equal_nan=True), k


def test_sample_one_is_the_array_path_to_the_bit():
    """The scalar single-car sample (physics_sim, the in-process flight) gives what the array
    path gives, draws the same numbers and keeps the same last readings, through every fault."""
    values = {'sensor.outlier_probability': 0.2, 'sensor.dropout_probability': 0.1,
              'sensor.noise_std_m': 0.002, 'sensor.bias_m': 0.001}
    array, scalar = (HeightSensors(values, np.random.default_rng(3)) for _ in range(2))
    poses = np.random.default_rng(9).normal((0.015, 0.0, 0.0), (0.03, 0.05, 0.05), (3000, 3))
    poses[::97, 0] = np.nan                          # no plate under the car
    readings = []
    for k, (heave, pitch, roll) in enumerate(poses):
        if k == 600:
            for s in (array, scalar):
                s.set_fault(1, 'stuck')
                s.set_fault(2, 'noisy', 3.0)
                s.set_fault(3, 'biased', 0.01)
        if k == 1200:
            for s in (array, scalar):
                s.set_fault(0, 'dead')
                s.set_fault(1, None)
        expected = array.sample(0.0, array.true_range(heave, pitch, roll)).range_m[0]
        got = np.array(scalar.sample_one(heave, pitch, roll))
        assert np.array_equal(expected, got, equal_nan=True), (k, expected, got)
        readings.append(got)
    assert np.array_equal(array._last, scalar._last, equal_nan=True)
    readings = np.array(readings)
    # every branch was taken: readings, below and above the range, none
    assert np.isfinite(readings).mean() > 0.5
    assert (readings == -np.inf).any() and (readings == np.inf).any()
    assert np.isnan(readings[:1200, 0]).any() and np.isnan(readings[1200:, 0]).all()
