"""The envelope tool solves a car's steady turn with the supervisor's own parameters."""

from pathlib import Path

import pytest

from pmeds_ros.control.supervisor import Supervisor
from pmeds_ros.params import load_params_file
from pmeds_ros.tools.envelope import max_yaw_rate, steady_turn

CONFIG = Path(__file__).resolve().parents[2] / 'config'


@pytest.fixture(scope='module')
def full_size():
    # the supervisor's section too: /** alone solved the full-size car at 3500 rpm, 2 m/s
    values = load_params_file(CONFIG / 'full_size.yaml', 'supervisor')
    assert values['working_rpm'] == 150.0
    return Supervisor(values)


def test_a_full_size_turn_inside_the_envelope_is_held_and_one_outside_is_not(full_size):
    inside = steady_turn(full_size, 2.0, 0.15)          # flown: held, sliding at 0.56 m/s
    assert inside['held'] and -0.7 < inside['v_y'] < -0.4
    assert not steady_turn(full_size, 6.0, 0.15)['held']   # the tool's limit: 3.9 m/s


def test_the_full_size_car_turns_on_the_spot_up_to_about_0_4_rad_s(full_size):
    assert 0.35 < max_yaw_rate(full_size, 0.5) < 0.45
