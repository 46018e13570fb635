"""The car's motors are VESCs in speed mode: the firmware's model, cycle for cycle.

The kernel's controllers run :mod:`pmeds_ros.vesc_cycle`, as the emulated controllers'
:class:`~pmeds_ros.vesc_firmware.VescFirmware` does; fed the same commands and the same EDW load,
the two give the same rotor.  The firmware's values quoted are vedderb/bldc b9d287b3's.
"""

from pathlib import Path

import numpy as np
import pytest

from pmeds_ros.conventions import hover_rpm
from pmeds_ros.params import load_params_file
from pmeds_ros.physics import car_kernel as k
from pmeds_ros.physics.car import CarSim
from pmeds_ros.physics.car_params import motor_controller, motor_torque_max
from pmeds_ros.physics.motor import FOLLOW_TIME_S, follow_torque
from pmeds_ros.vesc_firmware import Rotor, VescFirmware

CONFIG = Path(__file__).resolve().parents[2] / 'config' / 'prototype.yaml'
DT = 0.001          # the physics step: the speed PID's cycle (sp_pid_loop_rate 1 kHz)


def _fly_wheels(values, commands):
    """Step a car resting on its wheels one step per command; return (omega, load) per step,
    the load being the EDW's torque on each rotor at the step's start (N m)."""
    sim = CarSim(values)
    omega, load = [], []
    for rpm in commands:
        omega.append(sim.x[0, k.S_WHEEL:k.S_WHEEL + 4].copy())
        sim.step(DT, rpm)
        load.append(sim.params[k.P_SLIP_RADIUS] * sim.out[0, k.O_THRUST:k.O_THRUST + 4])
    omega.append(sim.x[0, k.S_WHEEL:k.S_WHEEL + 4].copy())
    return np.array(omega), np.array(load)


def _firmware_rotor(values, commands, load, wheel):
    """The same wheel through VescFirmware: SET_RPM each cycle against the recorded load."""
    config = motor_controller(values)
    vesc = VescFirmware(config, Rotor(values['motor.rotor_inertia_kg_m2'],
                                      values['motor.friction_nm_s']), v_in=values['motor.v_in_v'])
    vesc.advance(0.0)
    omega = [vesc.omega]
    for n, rpm in enumerate(commands):
        vesc.set_rpm(rpm[wheel] * config.pole_pairs, n * DT)
        vesc.advance((n + 1) * DT, load[n, wheel])
        omega.append(vesc.omega)
    return np.array(omega)


def _schedule():
    """Spin up to hover, step down, then a command below s_pid_min_erpm (a stop)."""
    up, down, stop = hover_rpm(3500.0), hover_rpm(2000.0), hover_rpm(50.0)
    return [up] * 1500 + [down] * 700 + [stop] * 1300


def test_the_car_motors_and_the_emulated_vesc_are_one_model():
    values = load_params_file(CONFIG)
    commands = _schedule()
    omega, load = _fly_wheels(values, commands)
    for wheel in range(4):
        firmware = _firmware_rotor(values, commands, load, wheel)
        np.testing.assert_allclose(omega[:, wheel], firmware, rtol=1e-9, atol=1e-9)


def test_spin_up_from_rest_is_held_to_the_current_limit():
    values = load_params_file(CONFIG)
    sim = CarSim(values)
    rpm, torque = [], []
    for _ in range(3000):
        sim.step(DT, hover_rpm(3500.0))
        rpm.append(np.abs(sim.state.wheel_rpm))
        torque.append(np.abs(sim.state.motor_torque_nm))
    rpm, torque = np.array(rpm), np.array(torque)
    limit = motor_torque_max(values)
    assert limit == pytest.approx(60.0 * 1.5 * 7 * 0.00245)   # l_current_max x Kt
    assert np.max(torque) <= limit * (1.0 + 1e-12)
    assert np.max(torque[:500]) == pytest.approx(limit)       # the EDW's drag at rest
    np.testing.assert_allclose(rpm[-1], 3500.0, rtol=0.002)
    assert np.max(rpm) < 3500.0 * 1.03                         # little overshoot


def test_a_speed_change_follows_the_set_point_ramp():
    values = load_params_file(CONFIG)
    ramp_rpm_s = values['vesc.s_pid_ramp_erpms_s'] / (values['vesc.si_motor_poles'] / 2)
    assert ramp_rpm_s == pytest.approx(4000.0)          # the prototype's 28000 ERPM/s
    sim = CarSim(values)
    sim.reset(wheel_rpm=hover_rpm(2000.0))
    rpm = []
    for _ in range(1000):
        sim.step(DT, hover_rpm(3500.0))
        rpm.append(np.abs(sim.state.wheel_rpm))
    rpm = np.array(rpm)
    # the set-point takes 1500 / 4000 s; the rotor is with it half-way and not ahead of it
    np.testing.assert_allclose(rpm[186], 2000.0 + ramp_rpm_s * 0.1875, atol=60.0)
    assert np.all(rpm[299] < 2000.0 + ramp_rpm_s * 0.3 + 10.0)
    np.testing.assert_allclose(rpm[-1], 3500.0, rtol=0.002)
    assert np.max(rpm) < 3500.0 * 1.02


def test_below_the_minimum_erpm_a_running_motor_is_braked_and_a_stopped_one_stays_off():
    values = load_params_file(CONFIG)
    # mcpwm_foc.c "Brake when set ERPM is below min ERPM": duty 0 shorts the phases
    commands = [hover_rpm(3500.0)] * 1500 + [hover_rpm(0.0)] * 2500
    omega, _ = _fly_wheels(values, commands)
    rpm = np.abs(omega) * 30.0 / np.pi
    # the set-point ramps 3500 -> 128.6 rpm (900 ERPM at 7 pole pairs) in 0.84 s; then the
    # shorted phases stop the rotor within a few tenths of a second, no coasting for seconds
    assert np.all(rpm[1500 + 700] > 300.0)
    assert np.all(rpm[1500 + 1400] < 20.0)
    # a motor that is off and commanded below s_pid_min_erpm does not start
    omega, _ = _fly_wheels(values, [hover_rpm(100.0)] * 500)
    assert np.all(omega == 0.0)


def test_a_motor_whose_current_is_cut_coasts_and_a_capped_one_holds_its_cap():
    values = load_params_file(CONFIG)
    sim = CarSim(values)
    sim.reset(wheel_rpm=hover_rpm(3500.0))
    sim.set_motor_fault('left_front', 'failed')
    sim.set_motor_fault('right_rear', 'capped', cap_rpm=2000.0)
    for _ in range(2000):
        sim.step(DT, hover_rpm(3500.0))
    rpm = np.abs(sim.state.wheel_rpm)
    assert sim.state.motor_torque_nm[0] == 0.0 and rpm[0] < 3000.0
    assert rpm[3] == pytest.approx(2000.0, rel=0.01)
    np.testing.assert_allclose(rpm[1:3], 3500.0, rtol=0.01)


def test_a_motor_started_in_hover_holds_its_speed_from_the_first_step():
    values = load_params_file(CONFIG)
    sim = CarSim(values)
    sim.reset(wheel_rpm=hover_rpm(3500.0))
    for _ in range(200):
        sim.step(DT, hover_rpm(3500.0))
    np.testing.assert_allclose(np.abs(sim.state.wheel_rpm), 3500.0, rtol=1e-3)


def test_a_followed_motor_takes_the_measured_speed_whatever_torque_it_needs():
    # CAN in the loop: the load and the inertia's share for closing the gap in FOLLOW_TIME_S
    assert follow_torque(10.0, 10.0, 0.2, 2.5e-3) == pytest.approx(0.2)
    assert follow_torque(110.0, 10.0, 0.2, 2.5e-3) == pytest.approx(
        0.2 + 2.5e-3 * 100.0 / FOLLOW_TIME_S)
