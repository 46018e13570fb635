"""Estimator parameters: defaults, shared names, refusals with clear messages."""

import numpy as np
import pytest

from pmeds_ros.estimation.config import EstimatorConfig, SPECS
from pmeds_ros.params import defaults, load_params_file
from pmeds_ros.physics.sensors import SENSOR_PARAMS


def test_defaults_build_a_config_with_sensors_and_wheels_in_wheel_order():
    cfg = EstimatorConfig.from_params()
    assert cfg.sensor_xy.shape == (4, 2) and cfg.wheel_xy.shape == (4, 2)
    # left_front is forward and left, right_rear behind and right (REP-103).
    assert cfg.wheel_xy[0, 0] > 0 and cfg.wheel_xy[0, 1] > 0
    assert cfg.wheel_xy[3, 0] < 0 and cfg.wheel_xy[3, 1] < 0


def test_sensor_parameters_are_the_simulators_own():
    shared = {s.name: s for s in SENSOR_PARAMS}
    for spec in SPECS:
        if spec.name.startswith('sensor.'):
            assert shared[spec.name] is spec


def test_prototype_config_file_is_accepted():
    values = load_params_file('config/prototype.yaml', 'gap_estimator')
    cfg = EstimatorConfig.from_params(values)
    assert cfg.wheel_xy[0, 0] == pytest.approx(values['car.wheelbase_m'] / 2)


@pytest.mark.parametrize('name, value, words', [
    ('sensor.x_m', [0.2, 0.2, -0.2], 'sensor.x_m'),
    ('sensor.mount_offset_m', [0.02, float('nan'), 0.02, 0.02], 'finite'),
    ('sensor.noise_std_m', -1.0, 'below its minimum'),
    ('estimator.process_model', 'magic', 'not one of'),
    ('estimator.gate_sigma', 1.0, 'below its minimum'),
])
def test_bad_values_are_refused_by_name(name, value, words):
    with pytest.raises(ValueError, match=words):
        EstimatorConfig.from_params({name: value})


def test_three_collinear_sensors_are_refused():
    with pytest.raises(ValueError, match='collinear'):
        EstimatorConfig.from_params({'sensor.x_m': [0.2, 0.2, 0.2, -0.2]})


def test_a_noiseless_sensor_still_gives_the_filter_a_finite_trust():
    cfg = EstimatorConfig.from_params({'sensor.noise_std_m': 0.0})
    assert cfg.noise_std > 0.0


def test_every_spec_has_a_description_and_its_default_passes_its_own_check():
    for spec in SPECS:
        assert spec.description
        assert spec.check(spec.default) is None
    assert set(defaults(SPECS)) == {s.name for s in SPECS}


def test_noise_densities_are_shared_by_the_axes_at_the_wheels():
    cfg = EstimatorConfig.from_params({'estimator.process_model': 'constant_acceleration'})
    _, qc = cfg.process()
    jerk = np.diag(qc)[6:]
    arms = cfg.lever_arms()
    assert np.allclose(jerk * arms ** 2, cfg.jerk_psd)


def test_mode_frequencies_come_from_the_force_model_and_inertia_unless_given():
    cfg = EstimatorConfig.from_params(load_params_file('config/prototype.yaml'))
    heave, pitch, roll = cfg.mode_frequency_hz
    assert 4.0 < heave < 9.0                    # the paper's car: about 6 Hz
    # Four equal springs: w_pitch / w_heave = sqrt(m x_w^2 / I_yy).
    assert pitch / heave == pytest.approx(np.sqrt(9.2 * 0.2 ** 2 / 0.28))
    assert roll / heave == pytest.approx(np.sqrt(9.2 * 0.13 ** 2 / 0.12))
    given = EstimatorConfig.from_params({'estimator.heave_frequency_hz': 5.0,
                                         'estimator.roll_frequency_hz': 9.0})
    assert given.mode_frequency_hz[0] == 5.0 and given.mode_frequency_hz[2] == 9.0
