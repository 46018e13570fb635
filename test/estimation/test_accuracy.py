"""Accuracy of the estimate against known motions (synthetic data, no simulator).

Goals (0.1 mm sensor noise at 200 Hz with occasional outliers): RMS air-gap error per wheel
<= 0.05 mm in hover, <= 0.1 mm while accelerating or braking, <= 0.15 mm with one sensor dead;
a 6 Hz heave followed with little lag in position and rate.
"""

import pytest

from pmeds_ros.estimation.evaluate import heave_sine_response, on_synthetic


@pytest.mark.parametrize('seed', [1, 2])
def test_hover_gap_error_is_within_0_05_mm(seed):
    e = on_synthetic('hover', seed)
    assert e.worst_gap_rms <= 0.05e-3
    assert e.heave_rate_rms <= 2e-3               # m/s, against ~5 mm/s of heave motion
    assert e.valid_share == 1.0


@pytest.mark.parametrize('seed', [1, 2])
def test_accelerating_gap_error_is_within_0_1_mm(seed):
    e = on_synthetic('accelerate', seed)
    assert e.worst_gap_rms <= 0.1e-3
    assert e.heave_rate_rms <= 4e-3


@pytest.mark.parametrize('dead', [0, 3])
@pytest.mark.parametrize('kind', ['hover', 'accelerate'])
def test_one_sensor_dead_gap_error_is_within_0_15_mm(kind, dead):
    e = on_synthetic(kind, 3, dead=dead)
    assert e.worst_gap_rms <= 0.15e-3
    assert e.valid_share == 1.0


def test_generic_constant_acceleration_model_meets_the_driving_goals_too():
    params = {'estimator.process_model': 'constant_acceleration'}
    assert on_synthetic('hover', 1, params).worst_gap_rms <= 0.08e-3
    assert on_synthetic('accelerate', 1, params).worst_gap_rms <= 0.1e-3


@pytest.mark.parametrize('scale', [0.8, 1.25])
def test_mode_frequencies_off_by_a_quarter_cost_little(scale):
    # The synthetic car's modes: heave 6 Hz, pitch 4.5 Hz, roll 7 Hz.
    params = {'estimator.heave_frequency_hz': 6.0 * scale,
              'estimator.pitch_frequency_hz': 4.5 * scale,
              'estimator.roll_frequency_hz': 7.0 * scale}
    assert on_synthetic('accelerate', 1, params).worst_gap_rms <= 0.1e-3


def test_a_6_hz_heave_is_tracked_with_small_lag_in_gap_and_rate():
    gain, lag, rate_gain, rate_lag = heave_sine_response(model_hz=6.0)
    assert gain == pytest.approx(1.0, abs=0.05)
    assert abs(lag) <= 1e-3
    assert rate_gain == pytest.approx(1.0, abs=0.1)
    assert abs(rate_lag) <= 2e-3


@pytest.mark.parametrize('model_hz', [5.5, 6.6])
def test_a_heave_mode_10_percent_off_the_model_still_gives_a_usable_rate(model_hz):
    # The rate's phase is what heave damping needs: 5 ms at 6 Hz is 11 degrees.
    gain, lag, rate_gain, rate_lag = heave_sine_response(model_hz)
    assert gain == pytest.approx(1.0, abs=0.1)
    assert abs(lag) <= 1.5e-3
    assert rate_gain == pytest.approx(1.0, abs=0.15)
    assert abs(rate_lag) <= 5e-3
