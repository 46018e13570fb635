"""Motor speed loop: rotor inertia and torque limit make a commanded rpm take time."""

from pathlib import Path

import math

import numpy as np
import pytest

from pmeds_ros.conventions import hover_rpm
from pmeds_ros.params import load_params_file
from pmeds_ros.physics.car import CarSim
from pmeds_ros.physics.motor import (FOLLOW_TIME_S, follow_torque, MOTOR_CAPPED,
                                     MOTOR_FAILED, MOTOR_FOLLOWED, MOTOR_OK, speed_loop,
                                     target_speed)

CONFIG = Path(__file__).resolve().parents[2] / 'config' / 'prototype.yaml'


def test_commanded_rpm_is_reached_over_time_within_the_torque_limit():
    values = load_params_file(CONFIG)
    sim = CarSim(values)
    limit = values['motor.torque_limit_nm']
    rpm, torque = [], []
    for _ in range(3000):
        sim.step(0.001, hover_rpm(3500.0))
        rpm.append(sim.state.wheel_rpm.copy())
        torque.append(sim.state.motor_torque_nm.copy())
    rpm, torque = np.abs(np.array(rpm)), np.abs(np.array(torque))
    assert np.all(rpm[50] < 0.5 * 3500.0)          # inertia: not there after 50 ms
    assert np.max(torque) <= limit + 1e-12
    assert np.max(torque[:50]) == pytest.approx(limit)   # spin-up saturates
    np.testing.assert_allclose(rpm[-1], 3500.0, rtol=0.002)
    assert np.max(rpm) < 3500.0 * 1.05                   # anti-windup: little overshoot


def test_target_speed_clamps_caps_and_coasts():
    assert target_speed(9000.0, MOTOR_OK, 0.0, 6000.0, 0.0) == pytest.approx(6000 * math.pi / 30)
    assert target_speed(-5000.0, MOTOR_CAPPED, 2000.0, 6000.0, 0.0) == pytest.approx(
        -2000 * math.pi / 30)
    assert math.isnan(target_speed(3000.0, MOTOR_FAILED, 0.0, 6000.0, 0.0))
    assert math.isnan(target_speed(50.0, MOTOR_OK, 0.0, 6000.0, 100.0))


def test_speed_loop_saturates_and_stops_integrating_in_saturation():
    torque, rate = speed_loop(100.0, 0.0, 0.0, 0.3, 8.0, 1.0)
    assert torque == 1.0 and rate == 0.0
    torque, rate = speed_loop(100.0, 99.0, 0.2, 0.3, 8.0, 1.0)
    assert torque == pytest.approx(0.5) and rate == pytest.approx(8.0)
    torque, rate = speed_loop(math.nan, 10.0, 0.4, 0.3, 8.0, 1.0)
    assert torque == 0.0 and rate < 0.0


def test_a_followed_motor_takes_the_measured_speed_whatever_torque_it_needs():
    # CAN in the loop: a slow measured speed is still the wheel's (no release), clamped
    assert target_speed(50.0, MOTOR_FOLLOWED, 0.0, 6000.0, 100.0) == pytest.approx(
        50.0 * math.pi / 30.0)
    assert target_speed(-7000.0, MOTOR_FOLLOWED, 0.0, 6000.0, 0.0) == pytest.approx(
        -6000.0 * math.pi / 30.0)
    # the load and the inertia's share for closing the gap in FOLLOW_TIME_S, unlimited
    assert follow_torque(10.0, 10.0, 0.2, 2.5e-3) == pytest.approx(0.2)
    assert follow_torque(110.0, 10.0, 0.2, 2.5e-3) == pytest.approx(
        0.2 + 2.5e-3 * 100.0 / FOLLOW_TIME_S)
