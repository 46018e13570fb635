"""Fault injection and absurd inputs: motor failed / capped, pushes, NaN and huge commands."""

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pmeds_ros.conventions import LF, LR, RR, hover_rpm
from pmeds_ros.params import load_params_file
from pmeds_ros.physics.car import CarSim

CONFIG = Path(__file__).resolve().parents[2] / 'config' / 'prototype.yaml'
HOVER = hover_rpm(3500.0)


@pytest.fixture(scope='module')
def values():
    return load_params_file(CONFIG)


@pytest.fixture
def hovering(values):
    sim = CarSim(values)
    sim.reset(wheel_rpm=HOVER)
    return sim


def test_failed_motor_coasts_down_and_the_car_sinks_on_that_corner(hovering):
    hovering.set_motor_fault('left_rear', 'failed')
    hovering.step(0.001, HOVER, n_steps=1500)
    s = hovering.state
    assert s.motor_torque_nm[LR] == 0.0
    assert abs(s.wheel_rpm[LR]) < 0.8 * 3500.0
    assert s.wheel_rpm[RR] == pytest.approx(3500.0, rel=0.01)
    hovering.set_motor_fault('left_rear', None)
    hovering.step(0.001, HOVER, n_steps=3000)
    assert hovering.state.wheel_rpm[LR] == pytest.approx(3500.0, rel=0.01)


def test_capped_motor_stays_at_its_cap(hovering):
    hovering.set_motor_fault(LF, 'capped', cap_rpm=2000.0)
    hovering.step(0.001, HOVER, n_steps=2000)
    s = hovering.state
    assert abs(s.wheel_rpm[LF]) == pytest.approx(2000.0, rel=0.01)
    assert s.wheel_rpm[LF] < 0.0


def test_push_gives_the_car_its_impulse(hovering, values):
    hovering.push([2.0, 0.0], duration_s=0.2)
    hovering.step(0.001, HOVER, n_steps=200)
    v = hovering.state.velocity_odom[0]
    assert v == pytest.approx(2.0 * 0.2 / values['car.mass_kg'], rel=0.2)
    hovering.step(0.001, HOVER, n_steps=10)
    assert hovering.inputs[0, 15] <= 0.0   # the push is over


def test_nan_and_inf_commands_are_refused_and_huge_ones_clamped(hovering, values):
    hovering.step(0.001, [np.nan, np.inf, 1e12, -np.inf], n_steps=100)
    s = hovering.state
    limit = values['motor.rpm_limit']
    np.testing.assert_allclose(s.rpm_command, [-3500.0, -3500.0, limit, 3500.0])
    hovering.step(0.001, [np.nan] * 4, n_steps=3000)
    s = hovering.state
    assert np.all(np.abs(s.wheel_rpm) <= limit * 1.01)
    assert np.all(np.isfinite(hovering.x))


def test_absurd_push_and_commands_keep_every_number_finite(values):
    sim = CarSim(values)
    sim.push([1e30, -1e30], duration_s=5.0)
    rng = np.random.default_rng(0)
    for _ in range(50):
        sim.step(0.001, rng.uniform(-1e9, 1e9, 4), n_steps=100)
    s = sim.state
    assert np.all(np.isfinite(sim.x))
    for name in ('gap_m', 'lift_n', 'thrust_n', 'motor_power_w', 'edw_power_w', 'eddy_loss_w',
                 'roll_rate'):
        assert np.all(np.isfinite(getattr(s, name))), name
    assert np.all(np.isfinite(sim.read_sensors().range_m) | ~sim.read_sensors().valid)


def test_bad_fault_requests_and_parameters_are_refused(values):
    sim = CarSim(values)
    with pytest.raises(ValueError, match='known'):
        sim.set_motor_fault(0, 'melted')
    with pytest.raises(ValueError):
        sim.set_motor_fault(7, 'failed')
    with pytest.raises(ValueError, match='finite'):
        sim.push([np.nan, 0.0], 0.1)
    with pytest.raises(ValueError, match='car.mass_kg'):
        CarSim({**values, 'car.mass_kg': -1.0})
    with pytest.raises(ValueError, match='too stiff'):
        CarSim({**values, 'car.aux_stiffness_n_m': 1e9})
    with pytest.raises(ValueError, match='s_pid_kp'):
        CarSim({**values, 'vesc.s_pid_kp': 5.0})     # 26 N m s at the rotor: kp dt / J 10
    with pytest.raises(ValueError, match='dt'):
        sim.step(0.0, HOVER)
    with pytest.raises(ValueError, match='rpm_command'):
        sim.step(0.001, [1.0, 2.0, 3.0])


def test_push_in_base_link_follows_the_heading(values):
    sim = CarSim(values)
    sim.reset(yaw=np.pi / 2, wheel_rpm=HOVER)
    sim.push([1.0, 0.0], duration_s=0.1, frame='base_link')
    sim.step(0.001, HOVER, n_steps=100)
    v = sim.state.velocity_odom
    assert v[1] > 0.009 and abs(v[0]) < 1e-6
    with pytest.raises(ValueError, match='frame'):
        sim.push([1.0, 0.0], 0.1, frame='map')


@settings(max_examples=15, deadline=None)
@given(st.lists(st.lists(st.floats(-6000.0, 6000.0), min_size=4, max_size=4),
                min_size=1, max_size=6),
       st.floats(-20.0, 20.0), st.floats(-20.0, 20.0))
def test_any_command_sequence_keeps_the_car_finite_and_off_the_plate(commands, fx, fy):
    sim = CarSim(load_params_file(CONFIG))
    sim.push([fx, fy], duration_s=0.05)
    lowest_gap, deepest = np.inf, 0.0
    for cmd in commands:
        for _ in range(10):
            sim.step(0.001, cmd, n_steps=20)
            s = sim.state
            lowest_gap = min(lowest_gap, float(s.gap_m.min()))
            deepest = max(deepest, float(s.aux_normal_n.max()))
    assert np.all(np.isfinite(sim.x))
    assert lowest_gap > 0.0                          # the magnets never touch the plate
    k_aux = sim.values['car.aux_stiffness_n_m']
    assert deepest / k_aux < 2e-3                    # tyres never squashed by 2 mm
