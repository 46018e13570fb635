"""Car dynamics: rest, symmetry, signs, determinism, batch = single (DESIGN §2, §5)."""

from pathlib import Path

import numpy as np
import pytest

from pmeds_ros.conventions import LF, LR, RF, RR, hover_rpm
from pmeds_ros.params import load_params_file
from pmeds_ros.physics.car import CarBatch, CarSim

CONFIG = Path(__file__).resolve().parents[2] / 'config' / 'prototype.yaml'
HOVER = hover_rpm(3500.0)


@pytest.fixture(scope='module')
def values():
    return load_params_file(CONFIG)


def test_rests_on_aux_wheels_at_the_resting_gap_without_sinking(values):
    sim = CarSim(values)
    lowest = np.inf
    for _ in range(100):
        sim.step(0.001, np.zeros(4), n_steps=10)
        lowest = min(lowest, sim.state.gap_m.min())
    s = sim.state
    weight = values['car.mass_kg'] * 9.80665
    assert lowest >= values['car.resting_gap_m'] - 1e-6
    np.testing.assert_allclose(s.gap_m, values['car.resting_gap_m'], atol=1e-6)
    assert s.aux_normal_n.sum() == pytest.approx(weight, rel=1e-4)
    assert np.all(np.abs(s.velocity_odom) < 1e-6) and not s.airborne


def test_equal_and_opposite_rpm_from_rest_lifts_without_surge_or_yaw(values):
    sim = CarSim(values)
    for t in np.arange(0.0, 4.0, 0.01):
        sim.step(0.001, HOVER * min(1.0, t / 2.0), n_steps=10)
    s = sim.state
    assert s.airborne and s.heave > values['car.resting_gap_m'] + 1e-3
    assert abs(s.position[0]) < 1e-9 and abs(s.position[1]) < 1e-9
    assert abs(s.yaw) < 1e-9 and abs(s.roll) < 1e-9
    np.testing.assert_allclose(s.thrust_n.sum(), 0.0, atol=1e-9)


def test_rear_lowered_accelerates_forward_and_rear_raised_brakes(values):
    for rear, sign in ((3000.0, 1.0), (4000.0, -1.0)):
        sim = CarSim(values)
        sim.reset(wheel_rpm=HOVER)
        net = []
        for i in range(150):      # ramp the rear over 0.5 s (a step rings the pitch mode)
            cmd = HOVER.copy()
            cmd[[LR, RR]] = 3500.0 + (rear - 3500.0) * min(1.0, i / 50.0)
            sim.step(0.001, cmd, n_steps=10)
            net.append(sim.state.thrust_n.sum())
        s = sim.state
        assert sign * s.velocity_base[0] > 0.05
        assert sign * np.mean(net) > 0.0
        assert abs(s.velocity_base[1]) < 1e-9 and abs(s.yaw) < 1e-9


def test_more_thrust_on_the_right_yaws_left(values):
    sim = CarSim(values)
    sim.reset(wheel_rpm=HOVER)
    cmd = HOVER.copy()
    cmd[RR] = 3000.0          # right rear pushes forward harder than the left rear
    sim.step(0.001, cmd, n_steps=500)
    s = sim.state
    assert s.thrust_n[RR] + s.thrust_n[RF] > s.thrust_n[LR] + s.thrust_n[LF]
    assert s.angular_velocity_base[2] > 0.0 and s.yaw > 0.0


def test_same_seed_same_trajectory_and_readings(values):
    def run(seed):
        sim = CarSim(values, seed=seed)
        rows = []
        for i in range(300):
            sim.step(0.001, HOVER * min(1.0, i / 100.0), n_steps=5)
            rows.append(np.concatenate((sim.x.ravel(), sim.read_sensors().range_m)))
        return np.array(rows)
    a, b, c = run(3), run(3), run(4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)   # only the sensor noise differs


def test_batch_steps_each_car_as_a_single_car_would(values):
    commands = np.array([HOVER, HOVER * 0.5, [-3500.0, -3500.0, 3000.0, 3600.0]])
    batch = CarBatch(values, n_cars=3)
    batch.step(0.001, commands, n_steps=800)
    for i, cmd in enumerate(commands):
        single = CarSim(values)
        single.step(0.001, cmd, n_steps=800)
        np.testing.assert_allclose(batch.x[i], single.x[0], rtol=0, atol=1e-12)
    assert batch.state.select(2).wheel_rpm[LR] == pytest.approx(
        single.state.wheel_rpm[LR])


def test_state_reports_consistent_frames(values):
    sim = CarSim(values)
    sim.reset(x=1.0, y=2.0, yaw=np.pi / 2, v_x=0.5, wheel_rpm=HOVER)
    s = sim.state
    np.testing.assert_allclose(s.position[:2], [1.0, 2.0])
    np.testing.assert_allclose(s.velocity_odom[:2], [0.0, 0.5], atol=1e-12)
    np.testing.assert_allclose(s.velocity_base[:2], [0.5, 0.0], atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(s.quaternion_xyzw), 1.0)
    assert s.yaw == pytest.approx(np.pi / 2)
    np.testing.assert_allclose(s.wheel_v_x, 0.5, atol=1e-12)
    # relative rpm per DESIGN §2: n - v_x 60 / (2 pi R_o)
    plate = 0.5 * 60.0 / (2 * np.pi * values['edw.outer_radius_m'])
    np.testing.assert_allclose(s.relative_rpm, HOVER - plate)
    assert s.heave == pytest.approx(np.mean(s.gap_m))
    assert s.gap_m[LF] == pytest.approx(s.gap_m[RF])


def test_play_steps_exactly_as_step_does_and_records_on_the_way(values):
    commands = np.array([HOVER * min(1.0, i / 300.0) for i in range(1000)])
    played, stepped = CarSim(values), CarSim(values)
    times, rec = played.play(0.001, commands, record_every=100)
    for row in commands:
        stepped.step(0.001, row)
    np.testing.assert_array_equal(played.x, stepped.x)
    np.testing.assert_allclose(times, np.arange(11) * 0.1)
    assert rec.gap_m.shape == (11, 4) and rec.heave.shape == (11,)
    assert rec.heave[-1] == pytest.approx(stepped.state.heave)
    np.testing.assert_allclose(rec.lift_n[-1], stepped.state.lift_n)
    batch = CarBatch(values, n_cars=2)
    _, rec2 = batch.play(0.001, commands[:200], record_every=50)
    assert rec2.lift_n.shape == (5, 2, 4)
    with pytest.raises(ValueError, match='commands'):
        batch.play(0.001, np.zeros((10, 3, 4)))
