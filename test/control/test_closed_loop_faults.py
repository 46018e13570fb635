"""Fault paths, the command timeout and fuzzed Twists with the supervisor flying the car model."""

import collections
import math

import numpy as np
import pytest

from pmeds_ros.control.modes import Mode
from pmeds_ros.control.supervisor import Supervisor
from pmeds_ros.conventions import WHEELS
from pmeds_ros.flight.harness import PHASES, ClosedLoop
from pmeds_ros.physics.car import CarSim

RESTING = 0.005


def hovering(car_values, loop_class=ClosedLoop, **params):
    """Lift off (fast ramp) into HOVER; return the loop (a ``loop_class``)."""
    sim = CarSim(car_values)
    sup = Supervisor({**car_values, 'liftoff_ramp_rpm_per_s': 1500.0, **params}, sim.model)
    loop = loop_class(sup, sim)
    loop.run(0.1)
    assert sup.levitate(True)[0]
    loop.run(5.0)
    assert sup.mode == Mode.HOVER
    return loop


def drive(loop, speed, duration):
    """Send ``speed`` as the Twist every step for ``duration`` seconds."""
    loop.run(duration, lambda lp, s: lp.sup.set_twist(lp.t, speed, 0.0))


def cruising(car_values, speed=1.1, **params):
    """Lift off (fast ramp) and cruise at ``speed``; return the loop."""
    loop = hovering(car_values, **params)
    drive(loop, speed, 6.0)
    assert abs(loop.sim.state.velocity_base[0] - speed) < 0.05 * max(speed, 0.1)
    return loop


def land_after_fault(loop, duration=20.0):
    start = loop.t
    loop.run(duration)
    log = loop.array(start)
    status = loop.sup.status()
    assert status.mode == Mode.FAULT and status.phase == 'landed', status
    cmds = np.column_stack([log[k] for k in ('cmd_lf', 'cmd_rf', 'cmd_lr', 'cmd_rr')])
    assert np.all(np.isfinite(cmds)) and np.all(cmds[-1] == 0.0)
    # Touchdown: the start of the final stretch on the auxiliary wheels.
    airborne = np.flatnonzero(log['airborne'] > 0.5)
    down = airborne[-1] + 1 if airborne.size and airborne[-1] + 1 < len(log['t']) else None
    print(f'lowest gap while airborne {log["min_gap"][airborne].min() * 1e3:.2f} mm')
    return log, status, down


@pytest.mark.parametrize('speed', [1.1, 0.5])
def test_motor_failure_lands_quickly_without_leaning_on_it(car_values, speed):
    loop = cruising(car_values, speed)
    loop.sim.set_motor_fault('left_rear', 'failed')
    log, status, down = land_after_fault(loop)
    assert status.faults == ['left_rear rpm far from command']
    faulted = np.flatnonzero(log['mode'] == Mode.FAULT)[0]
    assert log['t'][faulted] - log['t'][0] < 1.5                 # detected
    assert not np.any(log['phase'] == PHASES.index('braking'))   # no braking on 3 wheels
    print(f'landed {log["t"][down] - log["t"][faulted]:.2f} s after the fault; fastest '
          f'{log["v"].max():.2f} m/s')
    assert down is not None and log['t'][down] - log['t'][faulted] < 4.0
    # The coasting wheel slows on its own; wheels left above it would push the car on.
    assert log['v'].max() < speed + 0.1, 'the car sped up after the fault'
    assert log['heave_rate'].min() > -0.1, 'hard landing'
    assert loop.sup.levitate(False) == (True, 'cleared: IDLE')
    assert not loop.sup.monitor.stuck.any()


class LateRpm(ClosedLoop):
    """The supervisor hears the wheel rpm ``delay`` late, stamped when they were measured."""

    delay = 0.06

    def __init__(self, *args):
        super().__init__(*args)
        self.feed['rpm'] = False
        self.queue = collections.deque()

    def sense(self):
        s = super().sense()
        self.queue.append((self.t, s.wheel_rpm.copy()))
        while self.queue and self.queue[0][0] <= self.t - self.delay + 1e-9:
            measured_at, rpm = self.queue.popleft()
            self.sup.set_measured_rpm(self.t, rpm, measured_at=measured_at)
        return s


def test_a_coasting_wheel_heard_late_is_followed_where_it_is_now(car_values):
    # The stuck wheel decays ~3000 rpm/s near the ground: followed on 60 ms old rpm the
    # others stayed up to ~180 rpm of slip above it and drove the car from 0.5 to 0.70 m/s
    # (0.80 with the gaps and speed late too); carried forward over its age: 0.56 m/s.
    loop = hovering(car_values, LateRpm)
    drive(loop, 0.5, 6.0)
    assert loop.sup.mode == Mode.DRIVE and abs(loop.sim.state.velocity_base[0] - 0.5) < 0.03
    loop.sim.set_motor_fault('left_rear', 'failed')
    log, status, down = land_after_fault(loop)
    assert status.faults == ['left_rear rpm far from command']
    print(f'fastest {log["v"].max():.2f} m/s')
    assert log['v'].max() < 0.5 + 0.15, 'the car sped up after the fault'
    assert log['heave_rate'].min() > -0.1, 'hard landing'


def test_a_capped_motor_while_driving_slowly_lands_without_speeding_up(car_values):
    loop = cruising(car_values, 0.5)
    loop.sim.set_motor_fault('right_front', 'capped', 1750.0)
    log, status, down = land_after_fault(loop)
    assert status.faults[0] == 'right_front rpm far from command'
    assert down is not None and log['v'].max() < 0.5 + 0.1
    assert abs(log['v'][-1]) < 0.01


@pytest.mark.parametrize('fault', [('right_front', 'failed'), ('left_front', 'capped', 1750.0)],
                         ids=['coasting', 'capped_half'])
def test_a_front_motor_failing_while_accelerating_does_not_speed_the_car_up(car_values, fault):
    # The coasting front wheel slows by itself (~1000 rpm/s) slower than the fault ramp
    # (1500 rpm/s): ramped below it, the others let the rear sink while that corner stayed up,
    # and the low rear wheels out-thrust the front: 0.4 became 2.5 m/s (capped: 1.16 m/s).
    loop = hovering(car_values)
    drive(loop, 1.1, 1.0)
    loop.sim.set_motor_fault(*fault)
    log, status, down = land_after_fault(loop)
    assert status.faults[0] == f'{fault[0]} rpm far from command'
    faulted = np.flatnonzero(log['mode'] == Mode.FAULT)[0]
    print(f'{log["v"][faulted]:.2f} m/s at the fault, fastest {log["v"].max():.2f} m/s, landed '
          f'{log["t"][down] - log["t"][faulted]:.2f} s after it')
    assert log['v'].max() < 0.8, 'the car sped up after the fault'
    assert down is not None and log['t'][down] - log['t'][faulted] < 4.0
    assert log['heave_rate'].min() > -0.1, 'hard landing'
    assert abs(log['v'][-1]) < 0.01


#: Motor faults in flight (issue 17): the largest gain of speed after the fault, m/s, by
#: manoeuvre at the fault (0.3 / 1 / 2 s into 0 -> 1.1 m/s, cruising at 0.5 and 1.1 m/s,
#: 0.3 / 1 s into the braking from 1.1 m/s), for every wheel coasting or capped at half
#: speed.  Cruising and braking the issue's +0.05 m/s holds (measured at most +0.012:
#: found falling away in ~0.05 s, ``rpm_fall_max``; the partner at the stuck wheel's end
#: takes its push back, ``stuck_partner_lag_ratio``; all four stopped at touch-down).
#: Accelerating it does not: +0.11 to +0.48 (docs/faults.md, "Accelerating: not
#: held"); taking the accelerating thrust away surges the car through the rotors'
#: momentum (+0.16 m/s at 0.4 m/s^2 for a stop with every motor healthy, docs/control.md),
#: and with the fault found at the instant it happens the gain is as large.
FAULT_GAIN_MAX = {'accelerating_0.3': 0.25, 'accelerating_1': 0.55, 'accelerating_2': 0.35,
                  'cruise_0.5': 0.05, 'cruise_1.1': 0.05, 'braking_0.3': 0.05,
                  'braking_1': 0.05}
MANOEUVRES = {'accelerating_0.3': [(1.1, 0.3)], 'accelerating_1': [(1.1, 1.0)],
              'accelerating_2': [(1.1, 2.0)], 'cruise_0.5': [(0.5, 6.0)],
              'cruise_1.1': [(1.1, 6.0)], 'braking_0.3': [(1.1, 6.0), (0.0, 0.3)],
              'braking_1': [(1.1, 6.0), (0.0, 1.0)]}


@pytest.mark.parametrize('manoeuvre', sorted(FAULT_GAIN_MAX))
@pytest.mark.parametrize('fault', ['failed', 'capped'])
@pytest.mark.parametrize('wheel', WHEELS)
def test_a_motor_fault_in_flight_lands_with_a_bounded_gain(car_values, wheel, fault, manoeuvre):
    loop = hovering(car_values)
    for speed, duration in MANOEUVRES[manoeuvre]:
        drive(loop, speed, duration)
    at_fault = float(loop.sim.state.velocity_base[0])
    loop.sim.set_motor_fault(wheel, *((fault,) if fault == 'failed' else (fault, 1750.0)))
    log, status, down = land_after_fault(loop)
    assert status.faults[0] == f'{wheel} rpm far from command'
    gain = float(np.abs(log['v']).max()) - abs(at_fault)
    print(f'{wheel} {fault} {manoeuvre}: {at_fault:.2f} m/s at the fault, fastest '
          f'{log["v"].max():.2f} m/s ({gain:+.3f})')
    assert gain <= FAULT_GAIN_MAX[manoeuvre]
    assert down is not None and log['heave_rate'].min() > -0.15, 'hard landing'
    assert abs(log['v'][-1]) < 0.01


def test_lost_odometry_lands_without_braking(car_values):
    loop = cruising(car_values)
    loop.feed['odom'] = False
    log, status, down = land_after_fault(loop)
    assert status.faults[0] == 'odometry stale'
    # No speed feedback: straight to a controlled descent, still moving on touchdown.
    assert down is not None and log['t'][down] - log['t'][0] < 12.0


def test_invalid_gap_brakes_on_the_last_gaps_then_lands(car_values):
    loop = cruising(car_values)
    real_sense = loop.sense

    def bad_gap():
        state = real_sense()
        gap = loop.sup.gap.value
        loop.sup.set_gap(loop.t, type(gap)(gap.gaps, gap.heave, valid=False))
        return state
    loop.sense = bad_gap
    log, status, down = land_after_fault(loop)
    assert 'gap estimate invalid' in status.faults
    descent = np.flatnonzero(log['phase'] == PHASES.index('descending'))[0]
    print(f'speed when the descent starts {log["v"][descent]:.3f} m/s, at touchdown '
          f'{log["v"][down]:.3f} m/s')
    # Braked to rest on the last filtered gaps; the open-loop end of the descent (below
    # closed_loop_min_rpm, re-synchronised to the speed) keeps what drift is left.
    assert abs(log['v'][descent]) < 0.05
    assert down is not None


def test_command_timeout_stops_the_car(car_values):
    loop = cruising(car_values, speed=1.0)
    start = loop.t
    loop.run(8.0)                    # no more Twists
    log = loop.array(start)
    status = loop.sup.status()
    assert status.counters['twists_timeouts'] == 1
    assert np.all(log['target_speed'][log['t'] - start > 0.5 + 0.01] < 1.0)
    assert abs(log['v'][-1]) < 0.02 and status.mode == Mode.HOVER


def test_fuzzed_twists_keep_lift_margin_and_limits(car_values):
    loop = cruising(car_values, speed=0.5)
    rng = np.random.default_rng(3)
    specials = [math.nan, math.inf, -math.inf, 1e308]

    def fuzz(lp, state):
        for _ in range(5):
            if rng.random() < 0.3:
                lp.sup.set_twist(lp.t, rng.choice(specials), rng.normal(0.0, 5.0))
            else:
                lp.sup.set_twist(lp.t, rng.choice([-1.0, 1.0]) * rng.uniform(0.0, 3.0),
                                 rng.choice([-1.0, 1.0]) * rng.uniform(0.0, 2.0))
    start = loop.t
    loop.run(12.0, fuzz)
    log = loop.array(start)
    cmds = np.column_stack([log[k] for k in ('cmd_lf', 'cmd_rf', 'cmd_lr', 'cmd_rr')])
    status = loop.sup.status()
    print(f'lowest gap {log["min_gap"].min() * 1e3:.2f} mm, |v| <= {np.abs(log["v"]).max():.2f}'
          f', counters {status.counters}')
    assert np.all(np.isfinite(cmds)) and np.abs(cmds).max() <= 6000.0
    assert log['min_gap'].min() >= RESTING + 0.002
    assert status.mode in (Mode.HOVER, Mode.DRIVE) and status.faults == []
    assert status.counters['twists_ignored_invalid'] > 1000


def test_a_restarted_simulator_clock_back_at_zero_is_not_spun_up(car_values):
    # The supervisor hovers a car for 11 s; then the simulator restarts: a new car at rest
    # and the clock back at 0.  Old inputs look fresh to "now minus then" for 11 s.
    loop = cruising(car_values, 0.0)
    sup = loop.sup
    assert sup.mode == Mode.HOVER
    loop.sim = CarSim(car_values)
    loop.t = 0.0
    loop.log.clear()
    loop.run(8.0)
    log = loop.array()
    rpm = np.column_stack([log[k] for k in ('rpm_lf', 'rpm_rf', 'rpm_lr', 'rpm_rr')])
    print(f'new car spun up to {np.abs(rpm).max():.0f} rpm')
    assert np.abs(rpm).max() < 300.0
    assert not log['airborne'].any()
    status = sup.status()
    assert status.mode == Mode.FAULT and status.phase == 'landed', status
    assert status.faults[0].startswith('clock jumped back 1')
    assert status.counters['clock_jumps_back'] == 1
    assert sup.levitate(False) == (True, 'cleared: IDLE')
    assert sup.levitate(True)[0]          # fresh inputs of the new time line
    loop.run(6.0)
    assert sup.mode == Mode.HOVER


def test_a_clock_jump_in_idle_only_drops_the_inputs(car_values):
    sim = CarSim(car_values)
    sup = Supervisor(car_values, sim.model)
    loop = ClosedLoop(sup, sim)
    loop.run(1.0)
    loop.t = 0.0
    sup.update(0.0)
    assert sup.mode == Mode.IDLE and sup.counters['clock_jumps_back'] == 1
    assert sup.gap.stamp is None and sup.faults == []
    assert not sup.levitate(True, 0.0)[0]   # nothing fresh on the new time line yet
