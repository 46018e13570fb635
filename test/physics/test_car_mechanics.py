"""Rigid-body mechanics and bookkeeping: momentum, energy, power, parallel = serial."""

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pmeds_ros.conventions import hover_rpm
from pmeds_ros.params import load_params_file
from pmeds_ros.physics import car_kernel as k
from pmeds_ros.physics.car import PARALLEL_FROM_CARS, CarBatch, CarSim

CONFIG = Path(__file__).resolve().parents[2] / 'config' / 'prototype.yaml'


@pytest.fixture(scope='module')
def values():
    return load_params_file(CONFIG)


def test_tumbling_car_in_free_fall_keeps_its_angular_momentum_and_energy(values):
    sim = CarSim({**values, 'car.gravity_m_s2': 0.0, 'car.heave_damping_ns_m': 0.0,
                  'motor.friction_nm_s': 0.0})
    rpm = np.array([-3000.0, -3500.0, 4000.0, 2000.0])   # net rotor momentum about y
    sim.reset(wheel_rpm=rpm, heave=1.0)
    sim.x[0, k.S_RATE:k.S_RATE + 3] = (0.8, 0.3, 1.5)
    inertia = np.array([values[f'car.inertia_{a}_kg_m2'] for a in ('xx', 'yy', 'zz')])
    j = values['motor.rotor_inertia_kg_m2']

    def momentum():
        x = sim.x[0]
        body = inertia * x[k.S_RATE:k.S_RATE + 3]
        body[1] += j * np.sum(x[k.S_WHEEL:k.S_WHEEL + 4])
        sim._state = None
        rot = Rotation.from_quat(sim.state.quaternion_xyzw).as_matrix()
        return rot @ body, 0.5 * np.sum(inertia * x[k.S_RATE:k.S_RATE + 3] ** 2)

    l0, e0 = momentum()
    sim.step(0.001, rpm, n_steps=3000)
    l1, e1 = momentum()
    assert abs(sim.state.roll) + abs(sim.state.pitch) > 0.5       # it really tumbled
    np.testing.assert_allclose(l1, l0, atol=2e-3 * np.linalg.norm(l0))
    assert e1 == pytest.approx(e0, rel=0.02)


def test_hover_power_books_balance(values):
    sim = CarSim(values)
    sim.reset(wheel_rpm=hover_rpm(3500.0))
    sim.step(0.001, hover_rpm(3500.0), n_steps=2000)
    s = sim.state
    friction = values['motor.friction_nm_s'] * (s.wheel_rpm * np.pi / 30.0) ** 2
    np.testing.assert_allclose(s.motor_power_w, s.edw_power_w + friction, rtol=0.02)
    np.testing.assert_allclose(s.eddy_loss_w, s.edw_power_w - s.thrust_power_w, rtol=1e-9)
    assert np.all(s.eddy_loss_w > 0.0)
    assert np.all(np.abs(s.thrust_power_w) < 1e-3 * s.edw_power_w)   # not moving


def test_parallel_batch_equals_serial_stepping(values):
    n = PARALLEL_FROM_CARS
    cars = CarBatch(values, n_cars=n)
    commands = np.tile(hover_rpm(3500.0), (n, 1))
    commands[:, 2] += np.linspace(-500.0, 500.0, n)
    x, inputs, out = cars.x.copy(), cars.inputs.copy(), cars.out.copy()
    inputs[:, k.I_CMD:k.I_CMD + 4] = commands
    cars.step(0.001, commands, n_steps=300)
    k.step(x, inputs, cars.params, cars.force_map.table, out, 0.001, 300)
    np.testing.assert_array_equal(cars.x, x)


def test_height_sensors_of_the_car_read_its_gaps(values):
    sim = CarSim({**values, 'sensor.outlier_probability': 0.0}, seed=7)
    sim.reset(wheel_rpm=hover_rpm(3500.0))
    readings = np.array([sim.read_sensors().range_m for _ in range(400)])
    offset = np.asarray(values['sensor.mount_offset_m'])
    np.testing.assert_allclose(readings.mean(axis=0) - offset, sim.state.gap_m, atol=2e-5)
    assert readings.std(axis=0) == pytest.approx(np.full(4, 1e-4), rel=0.15)
    sim.sensors.set_fault('right_rear', 'dead')
    r = sim.read_sensors(stamp_s=1.5)
    assert r.stamp_s == 1.5 and not r.valid[3] and np.all(r.valid[:3])
