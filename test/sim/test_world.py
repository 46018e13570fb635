"""SimWorld: the car as physics_sim (and the in-process flight) steps it."""

import math

import pytest

from pmeds_ros.params import defaults
from pmeds_ros.physics.car import ALL_CAR_PARAMS
from pmeds_ros.sim.faults import FAULT_PARAMS
from pmeds_ros.sim.runtime import SIM_PARAMS
from pmeds_ros.sim.world import SimWorld


@pytest.fixture
def world():
    return SimWorld(defaults(ALL_CAR_PARAMS + SIM_PARAMS + FAULT_PARAMS))


def test_runs_end_at_each_message_and_at_the_command_timeout(world):
    assert world.clock_period == 5 and world.periods['height'] == 5   # 1 kHz physics
    assert world.advance(world.steps_to_event()) == ['height']        # 200 Hz; the rest 100
    assert world.steps == 5
    assert world.gate.offer([100.0, -100.0, 100.0, -100.0], world.now_ns * 1e-9) is None
    world.gate.configure(timeout_s=0.0072)
    assert world.advance(world.steps_to_event()) == ['measured', 'odom', 'gap_truth',
                                                     'joint_states', 'height']
    assert world.steps_to_event() == 3          # the step past the timeout at 12.2 ms
    world.advance(3)
    assert world.gate.mode(world.now_ns * 1e-9) == 'timed_out'


def test_a_push_acts_once_and_is_set_back_to_zero(world):
    world.set_faults({'fault.push_impulse_ns': [1.0, 0.0]})
    assert world.push_pending
    assert world.push() == (1.0, 0.0)
    assert not world.push_pending and world.faults.push_impulse_ns == (0.0, 0.0)
    assert world.fault_values['fault.push_impulse_ns'] == [0.0, 0.0]


def test_a_bad_fault_changes_nothing(world):
    with pytest.raises(ValueError):
        world.set_faults({'fault.sensor_dead': ['nowhere']})
    assert world.fault_values['fault.sensor_dead'] == ()


def test_a_non_finite_state_is_reset_and_counted(world):
    world.sim.x[0, 0] = math.nan
    assert world.advance(5) == [] and world.diverged == 1
    assert math.isfinite(float(world.sim.x.sum()))


def _can_world(**values):
    return SimWorld({**defaults(ALL_CAR_PARAMS + SIM_PARAMS + FAULT_PARAMS),
                     'can_in_the_loop': True, **values})


def test_can_in_the_loop_the_wheels_take_the_measured_speed():
    world = _can_world()
    ramp = 3571.0                                  # rpm/s: 25000 ERPM/s at 7 pole pairs
    for i in range(1, 201):                        # a 50 Hz STATUS of a ramping motor, 4 s
        t = world.now_ns * 1e-9
        rpm = min(ramp * t, 3500.0)
        assert world.offer_measured([-rpm, -rpm, rpm, rpm], t) is None
        world.advance(20)
        wheel = world.sim.state.wheel_rpm
        # within 20 ms x ramp x (FOLLOW_TIME_S / 20 ms) of the sample, never past it
        assert abs(abs(wheel[2]) - rpm) <= ramp * 0.005 + 1.0, (i, wheel, rpm)
        assert abs(wheel[2]) <= rpm + 1e-6
    assert world.sim.state.wheel_rpm == pytest.approx([-3500.0, -3500.0, 3500.0, 3500.0],
                                                      abs=0.1)
    assert world.sim.state.heave > 0.008            # it flies on the measured speeds


def test_can_in_the_loop_an_unknown_or_stale_wheel_coasts():
    world = _can_world()
    t = world.now_ns * 1e-9
    assert world.offer_measured([2000.0, math.nan, 2000.0, 2000.0], t) is None
    world.advance(100)
    rpm = world.sim.state.wheel_rpm
    # the never-driven wheel only turns as the plate drags it (the car creeps)
    assert rpm[0] == pytest.approx(2000.0, abs=1.0) and abs(rpm[1]) < 50.0
    assert world.offer_measured([2000.0, 2000.0, math.inf, 2000.0], t) is not None
    # no measurement for command_timeout_s: every wheel coasts down from where it was
    while world.now_ns < 0.7e9:
        world.advance(world.steps_to_event())    # runs end at the timeout, as the node's
    rpm = world.sim.state.wheel_rpm
    assert 0.0 < rpm[0] < 2000.0 - 1.0


def test_can_in_the_loop_refuses_motor_faults_of_the_model_it_does_not_run():
    with pytest.raises(ValueError, match='emulate.motor_open'):
        _can_world(**{'fault.motor_failed': ['left_front']})
    world = _can_world()
    with pytest.raises(ValueError, match='can_in_the_loop'):
        world.set_faults({'fault.motor_cap_rpm': [0.0, 100.0, 0.0, 0.0]})
    with pytest.raises(ValueError, match='physics_rate_hz'):
        _can_world(**{'car.physics_rate_hz': 250.0})
