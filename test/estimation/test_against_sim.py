"""The estimator on the car simulator's own height sensors (open loop, no ROS).

The simulated car hovers at 3500 rpm with its nearly undamped modes ringing after a kick; its
sensors have 0.1 mm noise, 0.2 % outliers of about 3 mm and REP 117 NaN/inf readings.
"""

import pytest

from pmeds_ros.estimation.evaluate import on_simulator
from pmeds_ros.params import load_params_file

VALUES = load_params_file('config/prototype.yaml', 'gap_estimator')


def test_hover_on_the_simulator_within_0_05_mm():
    e = on_simulator(VALUES)
    assert e.truth_heave_rate_rms > 5e-3          # the car really rings
    assert e.worst_gap_rms <= 0.05e-3
    assert e.heave_rate_rms <= 0.3 * e.truth_heave_rate_rms
    assert e.valid_share == 1.0


def test_rear_slowing_on_the_simulator_within_0_1_mm():
    e = on_simulator(VALUES, rear_drop_rpm=500.0)
    assert e.worst_gap_rms <= 0.1e-3
    assert e.valid_share == 1.0


@pytest.mark.parametrize('failed, fault', [('right_front', 'dead'), ('left_rear', 'dead'),
                                           ('left_front', 'stuck')])
def test_one_failed_sensor_on_the_simulator_within_0_15_mm(failed, fault):
    e = on_simulator(VALUES, failed=failed, fault=fault)
    assert e.worst_gap_rms <= 0.15e-3
    assert e.valid_share == 1.0
