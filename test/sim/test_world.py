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
