"""Mode machine, requests, Twist handling and every FAULT path (quasi-static stand-in plant)."""

import math

import numpy as np
import pytest

from pmeds_ros.control.modes import Mode
from pmeds_ros.control.supervisor import Supervisor
from pmeds_ros.flight.harness import QuasiStaticCar


@pytest.fixture
def car(car_values, edw_model):
    sup = Supervisor(car_values, edw_model)
    return QuasiStaticCar(sup, edw_model, car_values)


def hovering(car):
    """Bring the stand-in car to HOVER; return the time reached."""
    car.step(0.0)
    assert car.sup.levitate(True)[0]
    t, _, statuses = car.run(0.0, 12.0)
    assert statuses[-1].mode == Mode.HOVER, statuses[-1]
    return t


def test_idle_commands_zero_and_refuses_liftoff_without_inputs(car):
    cmd, status = car.sup.update(0.0)
    assert np.all(cmd == 0.0) and status.mode == Mode.IDLE and status.mode_name == 'IDLE'
    ok, message = car.sup.levitate(True)
    assert not ok and 'gap estimate' in message and 'odometry' in message
    car.gap_ok = False
    car.step(0.01)
    ok, message = car.sup.levitate(True)
    assert not ok and 'invalid' in message


def test_liftoff_ramps_smoothly_to_working_rpm_then_hovers(car):
    car.step(0.0)
    assert car.sup.levitate(True) == (True, 'lifting off')
    _, cmds, statuses = car.run(0.0, 12.0)
    modes = [s.mode for s in statuses]
    assert modes[0] == Mode.LIFTOFF and modes[-1] == Mode.HOVER
    assert np.allclose(cmds[-1], [-3500.0, -3500.0, 3500.0, 3500.0], atol=1.0)
    lift_phase = cmds[np.array(modes) == Mode.LIFTOFF]
    assert np.all(np.diff(np.abs(lift_phase), axis=0) >= -1e-6)   # never backs off
    assert np.abs(np.diff(cmds, axis=0)).max() <= 6000.0 * 0.005 + 1e-9
    assert car.sup.levitate(True) == (True, 'already HOVER')


def test_twists_only_acted_on_while_levitating(car):
    car.step(0.0)
    assert not car.sup.set_twist(0.0, 1.0, 0.0)
    car.sup.levitate(True)
    car.step(0.005)
    assert not car.sup.set_twist(0.005, 1.0, 0.0)
    t = hovering(car)
    assert car.sup.set_twist(t, 0.5, 0.0)
    _, _, statuses = car.run(t, 0.1)
    assert statuses[-1].mode == Mode.DRIVE and statuses[-1].goal_speed == 0.5
    assert statuses[-1].counters['twists_ignored_not_levitating'] == 2
    assert statuses[-1].target_speed > 0.0


def test_command_timeout_returns_targets_to_zero(car):
    t = hovering(car)
    car.sup.set_twist(t, 1.0, 0.3)
    t, _, statuses = car.run(t, 0.45)
    assert statuses[-1].goal_speed == 1.0 and statuses[-1].goal_yaw_rate == 0.3
    t, _, statuses = car.run(t, 0.1)
    assert statuses[-1].goal_speed == 0.0 and statuses[-1].goal_yaw_rate == 0.0
    assert statuses[-1].counters['twists_timeouts'] == 1
    car.sup.set_twist(t, 1.0, 0.0)             # a fresh Twist is taken again
    _, _, statuses = car.run(t, 0.05)
    assert statuses[-1].goal_speed == 1.0


def test_estop_zeroes_at_once_and_clears_when_wheels_stop(car):
    t = hovering(car)
    ok, _ = car.sup.estop()
    assert ok
    cmd, status = car.step(t + 0.005)
    assert np.all(cmd == 0.0) and status.mode == Mode.ESTOP and status.brake
    assert not car.sup.levitate(True)[0]
    car.feed['rpm'] = False
    car.sup.set_measured_rpm(t + 0.01, [-3000.0, -3000.0, 3000.0, 3000.0])
    car.sup.update(t + 0.01)
    assert car.sup.levitate(False)[0] is False            # still spinning
    car.sup.set_measured_rpm(t + 0.5, np.zeros(4))
    car.sup.update(t + 0.5)
    assert car.sup.levitate(False) == (True, 'cleared: IDLE')
    assert car.sup.update(t + 0.51)[1].mode == Mode.IDLE


def test_landing_from_hover_ramps_down_to_idle(car):
    t = hovering(car)
    assert car.sup.levitate(False) == (True, 'landing')
    _, cmds, statuses = car.run(t, 15.0)
    assert statuses[0].mode == Mode.LANDING and statuses[-1].mode == Mode.IDLE
    assert np.all(cmds[-1] == 0.0)
    assert np.all(np.diff(np.abs(cmds[:-1]), axis=0) <= 1e-6)   # never speeds up again


def fault_after(car, t, duration=0.5):
    t, cmds, statuses = car.run(t, duration)
    faulted = [s for s in statuses if s.mode == Mode.FAULT]
    assert faulted, statuses[-1]
    return t, faulted[0]


@pytest.mark.parametrize('cause, expected', [
    ('gap_stale', 'gap estimate stale'),
    ('gap_invalid', 'gap estimate invalid'),
    ('odom_stale', 'odometry stale'),
    ('rpm_stale', 'measured rpm stale'),
    ('rpm_error', 'left_rear rpm far from command'),
])
def test_fault_paths_end_landed_and_clear(car, cause, expected):
    t = hovering(car)
    if cause == 'gap_stale':
        car.feed['gap'] = False
    elif cause == 'gap_invalid':
        car.gap_ok = False
    elif cause == 'odom_stale':
        car.feed['odom'] = False
    elif cause == 'rpm_stale':
        car.feed['rpm'] = False
    else:
        car.rpm_offset[2] = -1500.0
    t, first = fault_after(car, t)
    assert expected in first.faults
    assert not car.sup.levitate(True)[0]
    assert car.sup.levitate(False) == (False, 'fault landing still in progress')
    t, cmds, statuses = car.run(t, 15.0)
    assert statuses[-1].mode == Mode.FAULT and statuses[-1].phase == 'landed'
    assert np.all(cmds[-1] == 0.0) and np.all(np.isfinite(cmds))
    assert car.sup.levitate(False) == (True, 'cleared: IDLE')
    assert car.sup.update(t + 0.005)[1].faults == []


def test_a_wheel_read_high_does_not_hold_the_landing_up(car):
    # It follows its command 1000 rpm high: the others wait for a stuck wheel above them
    # (stuck_follow_band_rpm), but that must never raise the magnitude, nor last for good.
    t = hovering(car)
    car.rpm_offset[3] = 1000.0
    t, first = fault_after(car, t)
    assert 'right_rear rpm far from command' in first.faults
    at_fault = np.abs(car.sup.command).max()
    t, cmds, statuses = car.run(t, 15.0)
    assert np.abs(cmds).max() <= at_fault + 1e-9
    assert statuses[-1].mode == Mode.FAULT and statuses[-1].phase == 'landed'


def test_rpm_error_must_last_before_fault(car):
    t = hovering(car)
    car.rpm_offset[1] = 1000.0        # shorter than rpm_lag_time_s (in flight: 0.05 s)
    t, _, statuses = car.run(t, 0.04)
    assert all(s.mode == Mode.HOVER for s in statuses)
    car.rpm_offset[1] = 0.0
    t, _, statuses = car.run(t, 0.5)
    assert all(s.mode == Mode.HOVER for s in statuses)


def test_a_wheel_falling_behind_in_flight_is_found_within_0_1_s(car):
    # 300 rpm behind: inside rpm_error_max (400), outside rpm_lag_max (200) of every command
    t = hovering(car)
    car.rpm_offset[2] = -300.0
    t, cmds, statuses = car.run(t, 0.1)
    faulted = [s for s in statuses if s.mode == Mode.FAULT]
    assert faulted and faulted[0].faults == ['left_rear rpm far from command']
    assert car.sup.monitor.stuck.tolist() == [False, False, True, False]


def test_a_motor_lagging_its_ramp_in_the_lift_off_is_not_a_fault(car):
    # At its current limit a motor spinning up falls behind the lift-off ramp: only
    # rpm_error_max (for rpm_error_time_s) counts there.
    car.step(0.0)
    assert car.sup.levitate(True)[0]
    car.rpm_offset[:] = -300.0
    t, _, statuses = car.run(0.0, 1.0)
    assert all(s.mode == Mode.LIFTOFF for s in statuses[1:]), statuses[-1]


def test_liftoff_fault_when_gap_does_not_rise(car):
    car.lift_fails = True
    car.step(0.0)
    car.sup.levitate(True)
    t, cmds, statuses = car.run(0.0, 20.0)
    faulted = [s for s in statuses if s.mode == Mode.FAULT]
    assert faulted and 'gap did not rise' in faulted[0].faults[0]
    peak = np.abs(cmds).max()
    assert peak < 1500.0 + 200.0            # stopped near the check rpm, then wheels down
    assert statuses[-1].phase == 'landed' and np.all(cmds[-1] == 0.0)


def test_fuzzed_twists_never_give_bad_commands(car):
    t = hovering(car)
    rng = np.random.default_rng(7)
    specials = [math.nan, math.inf, -math.inf, 1e300, -1e300, 0.0, -0.0, 5e-324]
    rpm_max = car.sup.values['rpm_max']
    worst = 0.0
    for i in range(10_000):
        kind = i % 4
        if kind == 0:
            lx, az = rng.choice(specials), rng.choice(specials)
        elif kind == 1:
            lx, az = rng.normal(0.0, 30.0), rng.normal(0.0, 30.0)
        else:       # rapid sign changes inside the limits
            lx, az = (-1) ** i * rng.uniform(0, 3.0), (-1) ** (i // 2) * rng.uniform(0, 2.0)
        car.sup.set_twist(t, lx, az)
        if i % 5 == 0:
            car.v_x = car.sup.status().target_speed
            t += 0.005
            cmd, status = car.step(t)
            assert np.all(np.isfinite(cmd)) and np.abs(cmd).max() <= rpm_max
            assert abs(status.target_speed) <= car.sup.values['max_speed_m_s'] + 1e-9
            assert abs(status.target_yaw_rate) <= car.sup.values['max_yaw_rate_rad_s'] + 1e-9
            worst = max(worst, np.abs(cmd).max())
    counters = car.sup.status().counters
    assert counters['twists_ignored_invalid'] > 2000 and counters['twists_clipped'] > 1000
    assert counters['clamped_nan'] == counters['clamped_inf'] == 0
    assert worst <= rpm_max


def test_a_brief_invalid_gap_estimate_is_ridden_out(car):
    t = hovering(car)
    car.gap_ok = False
    t, _, statuses = car.run(t, 0.05)
    car.gap_ok = True
    t, cmds, statuses2 = car.run(t, 0.5)
    assert all(s.mode == Mode.HOVER for s in statuses + statuses2)
    assert np.all(np.isfinite(cmds))


def test_liftoff_timeout_faults(car_values, edw_model):
    sup = Supervisor({**car_values, 'liftoff_timeout_s': 2.0, 'liftoff_ramp_rpm_per_s': 100.0},
                     edw_model)
    car = QuasiStaticCar(sup, edw_model, car_values)
    car.step(0.0)
    sup.levitate(True)
    _, _, statuses = car.run(0.0, 2.5)
    assert statuses[-1].mode == Mode.FAULT and statuses[-1].faults == ['lift-off: timeout']


def test_final_clamp_catches_nan_and_out_of_range(car):
    from pmeds_ros.control.safety import final_clamp
    clamped, wrong = final_clamp(
        np.array([np.nan, 7000.0, -np.inf, 10.0]), np.zeros(4), 6000.0, np.inf)
    assert wrong == {'nan', 'inf', 'out_of_range'} and list(clamped) == [0.0, 6000.0, 0.0, 10.0]
    clamped, wrong = final_clamp(np.full(4, 500.0), np.zeros(4), 6000.0, 20.0)
    assert not wrong and np.all(clamped == 20.0)      # slew-limited is not wrong
    # A broken allocation cannot get a bad number out of the supervisor.
    t = hovering(car)
    car.sup.flight.step = lambda *a, **k: np.array([np.nan, 1e9, -1e9, np.inf])
    cmd, status = car.step(t + 0.005)
    assert np.all(np.isfinite(cmd)) and np.abs(cmd).max() <= 6000.0
    assert status.counters['clamped_commands'] == 1
    assert status.counters['clamped_nan'] == status.counters['clamped_inf'] == 1
    assert status.counters['clamped_out_of_range'] == 1
