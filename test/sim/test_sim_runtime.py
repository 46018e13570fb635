"""physics_sim's pure helpers: pacing, command gate, fault parsing, fast snapshot (no rclpy)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from pmeds_ros.params import load_params_file
from pmeds_ros.physics.car import CarSim
from pmeds_ros.sim.faults import Faults, parse_faults
from pmeds_ros.sim.report import SimReporter
from pmeds_ros.sim.runtime import CommandGate, period_steps, SimPacer, tick_period
from pmeds_ros.sim.snapshot import SnapshotReader

CONFIG = Path(__file__).resolve().parents[2] / 'config' / 'prototype.yaml'
HOVER = [-3500.0, -3500.0, 3500.0, 3500.0]


# --- pacing ---------------------------------------------------------------------------------
def test_pacer_runs_factor_times_wall_time_in_whole_steps():
    pacer = SimPacer(0.001, 10.0, max_lag_s=0.1, wall_now=100.0)
    assert pacer.due(100.0) == 0
    assert pacer.behind(100.0105) == 105   # 10.5 ms wall x 10 = 105 ms of sim
    assert pacer.due(100.0105) == 105
    pacer.advanced(105)
    assert pacer.due(100.0105) == 0
    assert pacer.due(100.02) == 95
    assert pacer.overruns == 0


def test_pacer_factor_change_keeps_sim_time_continuous():
    pacer = SimPacer(0.001, 1.0, max_lag_s=0.1, wall_now=0.0)
    pacer.advanced(pacer.due(0.05))
    assert pacer.steps == 50
    pacer.set_factor(4.0, 0.05)
    assert pacer.due(0.06) == 40   # no jump: 10 ms more at x4
    with pytest.raises(ValueError):
        pacer.set_factor(-1.0, 0.06)


def test_pacer_drops_a_backlog_beyond_max_lag_and_counts_it():
    pacer = SimPacer(0.001, 2.0, max_lag_s=0.1, wall_now=0.0)
    assert pacer.due(0.09) == 180   # 90 ms behind: still caught up
    assert pacer.due(0.5) == 0      # 500 ms behind: dropped
    assert pacer.overruns == 1 and pacer.lost_sim_s == pytest.approx(1.0)
    assert pacer.due(0.51) == 20    # carries on from now at x2


@pytest.mark.parametrize('uptime_s', [0.0, 1.5e4, 1e6])
@pytest.mark.parametrize('factor', [0.5, 1.0, 2.0, 5.0, 10.0])
def test_a_step_is_due_at_its_instant_on_a_clock_of_any_uptime(uptime_s, factor):
    # physics_sim's lockstep start anchors its pace one clock period back and needs those
    # steps due at once: at 4 h of uptime and factor 2 they came out one step short (float
    # rounding of the monotonic clock) and the world never started
    for k in range(200):
        wall = uptime_s + 0.01 * k
        pacer = SimPacer(0.001, factor, max_lag_s=0.1, wall_now=wall - 5 * 0.001 / factor)
        assert pacer.allows(5, wall) and pacer.due(wall) == 5, wall


def test_pacer_max_speed_mode_offers_bursts():
    pacer = SimPacer(0.001, 0.0, max_lag_s=0.1, wall_now=0.0, burst_steps=30)
    assert pacer.due(0.0) == pacer.due(123.0) == 30


def test_tick_period_follows_the_factor_within_bounds():
    assert tick_period(0.005, 1.0) == pytest.approx(0.005)
    assert tick_period(0.005, 2.5) == pytest.approx(0.002)
    assert tick_period(0.005, 20.0) == pytest.approx(0.001)   # not below 1 ms
    assert tick_period(0.005, 0.1) == pytest.approx(0.020)    # not above 20 ms
    assert tick_period(0.005, 0.0) == pytest.approx(0.001)    # as fast as possible


def test_period_steps():
    assert period_steps(200.0, 1000.0) == 5
    assert period_steps(100.0, 1000.0) == 10
    assert period_steps(5000.0, 1000.0) == 1   # never faster than the physics
    with pytest.raises(ValueError):
        period_steps(0.0, 1000.0)


# --- command gate ---------------------------------------------------------------------------
def test_gate_idle_then_active_then_timeout_brakes():
    gate = CommandGate(6000.0, timeout_s=0.5, action='brake')
    rpm, coast = gate.output(0.0)
    assert gate.mode(0.0) == 'idle' and coast and not rpm.any()
    assert gate.offer(HOVER, 1.0) is None
    rpm, coast = gate.output(1.4)
    assert list(rpm) == HOVER and not coast
    rpm, coast = gate.output(1.5)
    assert gate.mode(1.5) == 'timed_out' and not coast and not rpm.any()
    gate.offer(HOVER, 2.0)
    assert gate.mode(2.1) == 'active'


def test_gate_timeout_can_coast():
    gate = CommandGate(6000.0, timeout_s=0.2, action='brake')
    gate.configure(action='coast')
    gate.offer(HOVER, 0.0)
    rpm, coast = gate.output(0.3)
    assert coast and not rpm.any()
    with pytest.raises(ValueError):
        gate.configure(action='explode')
    with pytest.raises(ValueError):
        gate.configure(timeout_s=0.0)
    assert (gate.timeout_s, gate.action) == (0.2, 'coast'), 'a refused change changes nothing'


@pytest.mark.parametrize('bad,kind', [
    ([math.nan, 0, 0, 0], 'nan'), ([0, math.inf, 0, 0], 'inf'), ([0, 0, -math.inf, 0], 'inf'),
    ([0, 0, 0, 6000.5], 'out_of_range'), ([0, 0, 0], 'malformed')])
def test_gate_refuses_bad_commands_and_keeps_the_last_valid(bad, kind):
    gate = CommandGate(6000.0, timeout_s=0.5)
    gate.offer(HOVER, 1.0)
    reason = gate.offer(bad, 1.2)
    assert reason
    assert gate.refused[kind] == 1 and gate.refused_total == 1 and gate.accepted == 1
    assert list(gate.output(1.3)[0]) == HOVER
    assert gate.mode(1.55) == 'timed_out', 'a refused command does not feed the timeout'


def test_gate_accepts_the_limit_itself():
    gate = CommandGate(6000.0)
    assert gate.offer([-6000.0, -6000.0, 6000.0, 6000.0], 0.0) is None


# --- faults ---------------------------------------------------------------------------------
def test_no_faults_by_default():
    faults = parse_faults({})
    assert faults == Faults() and faults.active() == []


def test_faults_parse_per_wheel():
    faults = parse_faults({
        'fault.sensor_dead': ['left_front'], 'fault.sensor_stuck': 'right_front',
        'fault.sensor_bias_m': [0.0, 0.0, 0.004, 0.0],
        'fault.sensor_noise_factor': [1.0, 1.0, 1.0, 5.0],
        'fault.motor_failed': ['right_rear'], 'fault.motor_cap_rpm': [0.0, 1500.0, 0.0, 0.0],
        'fault.push_impulse_ns': [1.0, -2.0]}, rpm_limit=6000.0)
    assert faults.sensor == (('dead', 0.0), ('stuck', 0.0), ('biased', 0.004), ('noisy', 5.0))
    assert faults.motor == ((None, 0.0), ('capped', 1500.0), (None, 0.0), ('failed', 0.0))
    assert faults.push_impulse_ns == (1.0, -2.0)
    names = [name for name, _ in faults.active()]
    assert names == [
        'fault height sensor left_front dead', 'fault height sensor right_front stuck',
        'fault height sensor left_rear biased', 'fault height sensor right_rear noisy',
        'fault motor right_front capped', 'fault motor right_rear failed']


@pytest.mark.parametrize('values,words', [
    ({'fault.sensor_dead': ['front_left']}, 'unknown wheel'),
    ({'fault.motor_failed': [3]}, 'unknown wheel'),
    ({'fault.sensor_bias_m': [0.0, 0.0, 0.0]}, '4 numbers'),
    ({'fault.sensor_bias_m': [0.0, 0.0, 0.0, 0.2]}, 'outside'),
    ({'fault.sensor_noise_factor': [1.0, 1.0, -1.0, 1.0]}, 'outside'),
    ({'fault.motor_cap_rpm': [0.0, 0.0, 0.0, 7000.0]}, 'outside'),
    ({'fault.push_impulse_ns': [math.inf, 0.0]}, 'outside'),
    ({'fault.sensor_dead': ['left_rear'], 'fault.sensor_bias_m': [0.0, 0.0, 0.01, 0.0]},
     'more than one fault'),
    ({'fault.motor_failed': ['left_front'], 'fault.motor_cap_rpm': [100.0, 0.0, 0.0, 0.0]},
     'both failed and capped'),
])
def test_bad_faults_are_refused_with_a_reason(values, words):
    with pytest.raises(ValueError, match=words):
        parse_faults(values, rpm_limit=6000.0)


# --- snapshot -------------------------------------------------------------------------------
@pytest.fixture(scope='module')
def sim():
    return CarSim(load_params_file(CONFIG), seed=4)


def _assert_snapshot_matches_state(sim):
    snap, state = SnapshotReader(sim).read(), sim.state
    for name in ('position', 'quaternion_xyzw', 'angular_velocity_base', 'heave', 'pitch',
                 'pitch_rate', 'roll', 'roll_rate', 'yaw', 'wheel_rpm', 'wheel_angle_rad',
                 'gap_m', 'motor_torque_nm'):
        np.testing.assert_allclose(getattr(snap, name), getattr(state, name), rtol=1e-12,
                                   atol=1e-12, err_msg=name)


def _assert_velocity_is_the_rate_of_the_pose(sim):
    """Odometry's twist: base_link origin velocity in base_link, from the pose's motion."""
    reader, dt = SnapshotReader(sim), 1e-7
    before = reader.read()
    sim.step(dt, None, 1)
    after = reader.read()
    quat = np.array(before.quaternion_xyzw)
    x, y, z, w = quat / np.linalg.norm(quat)
    rot = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                    [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                    [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    v_odom = (np.array(after.position) - np.array(before.position)) / dt
    np.testing.assert_allclose(before.velocity_base, rot.T @ v_odom, atol=1e-4)
    assert before.heave_rate == pytest.approx(v_odom[2], abs=1e-4)


def test_snapshot_equals_car_state_at_rest(sim):
    sim.reset()
    _assert_snapshot_matches_state(sim)


def test_snapshot_equals_car_state_moving_tilted_and_turning(sim):
    sim.reset(x=1.0, y=-2.0, yaw=0.7, v_x=0.8, wheel_rpm=[-3500, -3400, 4100, 3900])
    sim.x[0, 10:13] = (0.3, -0.2, 0.5)   # body rates: roll, pitch, yaw
    sim.push((30.0, -20.0), 0.05)
    sim.step(None, [-3500, -3300, 4200, 3800], 300)
    assert abs(sim.state.pitch) > 1e-4 and abs(sim.state.roll) > 1e-4
    _assert_snapshot_matches_state(sim)
    _assert_velocity_is_the_rate_of_the_pose(sim)


def test_snapshot_sensor_sample_is_what_read_sensors_gives(sim):
    sim.reset(wheel_rpm=HOVER)
    twin = CarSim(sim.values, seed=4)
    twin.reset(wheel_rpm=HOVER)
    reader = SnapshotReader(sim)
    for _ in range(5):
        got = reader.sample_sensors(reader.read(), 0.0)
        want = twin.read_sensors(0.0).range_m
        np.testing.assert_allclose(got, want, rtol=1e-12)


# --- diagnostics report ---------------------------------------------------------------------
def test_report_warns_once_per_new_overrun_or_refusal_and_names_faults():
    pacer = SimPacer(0.001, 10.0, max_lag_s=0.2, wall_now=0.0)
    gate = CommandGate(6000.0, timeout_s=0.5)
    reporter = SimReporter(0.0)
    pacer.advanced(pacer.due(0.1))   # 1 s of sim in 0.1 s of wall
    entries = {e[0]: e for e in reporter.report(0.1, pacer, gate, Faults(), diverged=0)}
    assert set(entries) == {'simulation', 'commands'}
    assert entries['simulation'][1] == 'OK' and entries['simulation'][3]['achieved_factor'] \
        == '10.00'
    assert entries['commands'][1:3] == ('OK', 'no command yet: motors idle')

    gate.offer(HOVER, pacer.steps * 0.001)
    gate.offer([math.nan] * 4, pacer.steps * 0.001)
    pacer.due(5.0)   # far behind: an overrun
    faults = parse_faults({'fault.motor_failed': ['left_rear']})
    report = reporter.report(5.0, pacer, gate, faults, diverged=0, last_refusal='NaN')
    entries = {e[0]: e for e in report}
    assert entries['simulation'][1:3] == ('WARN', 'cannot sustain real_time_factor')
    assert entries['commands'][1] == 'WARN' and 'refused 1' in entries['commands'][2]
    assert entries['commands'][3]['refused_nan'] == 1
    assert entries['fault motor left_rear failed'][1] == 'WARN'

    entries = {e[0]: e for e in reporter.report(5.1, pacer, gate, faults, diverged=1)}
    assert entries['simulation'][1] == 'ERROR'
    assert entries['commands'][1] == 'OK', 'an old refusal does not warn forever'
