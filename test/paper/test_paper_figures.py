"""Issue 3, "Done when": every paper figure from the committed configs and the full car model.

The prototype's figures come from the 6-DOF car flying the paper's open-loop schedules
(:func:`pmeds_ros.paper.offline.paper_figures`, ~0.5 s), the full-size claims from its EDW
model; the prototype's once from config/prototype.yaml and once from the parameter defaults
alone (what a physics_sim started bare flies).  The tolerances are the issue's, written out
here rather than read from paper_check, so that loosening a check there cannot loosen this
list.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pmeds_ros.edw.model import make_edw_model
from pmeds_ros.paper.calibration import thrust_peak_rpm
from pmeds_ros.paper.calibration_dynamics import fly_schedule
from pmeds_ros.paper.offline import paper_figures
from pmeds_ros.params import defaults, load_params_file
from pmeds_ros.physics.car_params import ALL_CAR_PARAMS

CONFIG = Path(__file__).resolve().parents[2] / 'config'
STOP_M_S = 0.05


@pytest.fixture(scope='module', params=['prototype.yaml', 'bare'])
def values(request):
    """The prototype from its params file, and bare: the specs' defaults alone."""
    if request.param == 'bare':
        return defaults(ALL_CAR_PARAMS)
    return load_params_file(CONFIG / request.param)


@pytest.fixture(scope='module')
def figures(values):
    return paper_figures(values)


@pytest.fixture(scope='module')
def flight_43(values):
    """Schedule 4.3 held to 30 s: times and states."""
    return fly_schedule(values, '4.3', end_s=30.0)


def test_lift_off_at_600_rpm(figures):
    assert figures['lift-off rpm'] == pytest.approx(600.0, rel=0.15)


def test_rise_of_7_3_mm_at_3500_rpm(figures):
    assert figures['rise at 3500 rpm'] == pytest.approx(7.3, rel=0.15)


def test_each_wheel_carries_a_quarter_of_the_weight_in_hover(figures, values):
    quarter = values['car.mass_kg'] * 9.80665 / 4.0
    assert figures['hover lift per wheel'] == pytest.approx(quarter, rel=0.05)   # worst wheel


def test_hover_thrust_about_4_n(figures):
    assert figures['hover thrust per wheel'] == pytest.approx(4.0, rel=0.5)


def test_open_loop_heave_is_lightly_damped_near_6_hz(figures):
    assert figures['heave frequency (open loop)'] == pytest.approx(6.0, rel=0.25)
    assert 0.0 < figures['heave damping ratio'] < 0.05


def test_42_accelerates_at_0_22_to_a_steady_1_1_m_s(figures, flight_43):
    assert figures['4.2 average acceleration 9-14 s'] == pytest.approx(0.22, rel=0.25)
    assert figures['4.2 steady speed'] == pytest.approx(1.1, rel=0.15)
    times, state = flight_43
    cruise = state.velocity_base[(times >= 14.5) & (times <= 17.0), 0]
    assert np.ptp(cruise) < 0.05          # steady, not running away


def test_43_stops_at_0_17_and_ends_in_static_hover(figures):
    assert figures['4.3 stop time'] == pytest.approx(22.5, abs=1.0)   # first |v| < 0.05
    assert figures['4.3 average deceleration 17-23.5 s'] == pytest.approx(0.17, rel=0.25)
    assert figures['4.3 ends in static hover'] == 1.0


def test_43_stays_at_rest_and_airborne_to_30_s(flight_43):
    times, state = flight_43
    after = times >= 23.5
    assert np.all(np.abs(state.velocity_base[after, 0]) < STOP_M_S)
    assert np.all(state.aux_normal_n[after] <= 0.0)


def test_43_is_not_an_artefact_of_the_1_khz_step(values):
    times, state = fly_schedule({**values, 'car.physics_rate_hz': 2000.0}, '4.3', end_s=30.0)
    assert np.all(np.abs(state.velocity_base[times >= 23.5, 0]) < STOP_M_S)


@pytest.fixture(scope='module')
def full_size():
    return make_edw_model(load_params_file(CONFIG / 'full_size.yaml'))


def test_full_size_lifts_over_10_kn_below_40_mm_above_500_rpm(full_size):
    rpm, gap = np.meshgrid(np.linspace(500.0, 6000.0, 56), np.linspace(0.0, 0.040, 41))
    lift = full_size.forces(rpm, 0.0, 0.0, gap).lift_n
    assert np.all(lift > 10e3)
    assert 4.0 * float(np.min(lift)) > 40e3         # the manned car is suspended


def test_full_size_max_thrust_at_40_mm_is_3_7_kn(full_size):
    _, peak = thrust_peak_rpm(full_size, 0.040)
    assert peak == pytest.approx(3.7e3, rel=0.20)
