"""The supervisor's grace for a gap estimate that is invalid for a moment (DDS, a loaded CPU).

A late or bursty estimator may publish a few invalid estimates during lift-off: only an
estimate invalid for ``gap_invalid_time_s`` (0.1 s) is a FAULT, and a moment without a usable
estimate is no evidence that the car failed to rise.
"""

import dataclasses

import numpy as np
import pytest

from pmeds_ros.control.modes import Mode
from pmeds_ros.control.supervisor import Supervisor
from pmeds_ros.flight.harness import level_gap, QuasiStaticCar


def make_car(car_values, edw_model, **overrides):
    return QuasiStaticCar(Supervisor({**car_values, **overrides}, edw_model), edw_model,
                          car_values)


def hover(car):
    car.step(0.0)
    assert car.sup.levitate(True)[0]
    t, _, statuses = car.run(0.0, 12.0)
    assert statuses[-1].mode == Mode.HOVER
    return t


def fault_delay(car, t, dt=0.005):
    """Make the estimate invalid from ``t``; return how long until the FAULT (s)."""
    car.gap_ok = False
    for k in range(1, 400):
        _, status = car.step(t + k * dt)
        if status.mode == Mode.FAULT:
            assert status.faults == ['gap estimate invalid']
            return k * dt
    raise AssertionError('no fault after 2 s of invalid estimates')


@pytest.mark.parametrize('grace', [None, 0.3])
def test_an_invalid_estimate_faults_after_the_grace_time_not_before(car_values, edw_model,
                                                                    grace):
    extra = {} if grace is None else {'gap_invalid_time_s': grace}
    car = make_car(car_values, edw_model, **extra)
    grace = car.sup.values['gap_invalid_time_s']
    assert grace == pytest.approx(0.1 if not extra else 0.3)
    t = hover(car)
    assert grace - 0.005 <= fault_delay(car, t) <= grace + 0.01


def test_repeated_short_invalid_spells_never_add_up_to_a_fault(car_values, edw_model):
    car = make_car(car_values, edw_model)
    t = hover(car)
    for _ in range(20):                 # 80 ms invalid, 10 ms valid, for 1.8 s
        car.gap_ok = False
        t, _, bad = car.run(t, 0.08)
        car.gap_ok = True
        t, _, good = car.run(t, 0.01)
        assert all(s.mode == Mode.HOVER for s in bad + good)


def test_an_invalid_moment_at_the_liftoff_check_is_no_failed_liftoff(car_values, edw_model):
    car = make_car(car_values, edw_model)
    sup = car.sup
    car.step(0.0)
    assert sup.levitate(True)[0]
    check = sup.values['liftoff_check_rpm']
    t, dt, blip_until = 0.0, 0.005, None
    modes = []
    while t < 12.0:
        t += dt
        if blip_until is None and sup.magnitude.value >= check - 20.0:
            blip_until = t + 0.06          # invalid across the check
        car.gap_ok = blip_until is None or t >= blip_until
        modes.append(car.step(t)[1])
    assert blip_until is not None
    assert all(s.mode != Mode.FAULT for s in modes), [s.faults for s in modes][-1]
    assert modes[-1].mode == Mode.HOVER


def test_a_car_that_does_not_rise_still_faults_with_a_valid_estimate(car_values, edw_model):
    car = make_car(car_values, edw_model)
    car.lift_fails = True
    car.step(0.0)
    assert car.sup.levitate(True)[0]
    _, _, statuses = car.run(0.0, 12.0)
    faults = [s.faults for s in statuses if s.mode == Mode.FAULT]
    assert faults and faults[0][0].startswith('lift-off: gap did not rise')


def _roll_split(command) -> float:
    """Left minus right |rpm| (LF, RF, LR, RR): what a roll request does to the wheels."""
    rpm = np.abs(np.asarray(command, dtype=float))
    return float(rpm[0] + rpm[2] - rpm[1] - rpm[3])


def test_an_estimate_that_stops_coming_is_not_damped_on(car_values, edw_model):
    """The gap_estimator dies mid-roll: its last roll rate must not hold a roll request.

    Until the stale-gap FAULT (``gap_timeout_s``) the supervisor flies on the last estimate;
    damping on its rate past ``damping_age_max_s`` would be damping on a rate the chassis may
    no longer have (on the old code the split stayed until the FAULT).
    """
    car = make_car(car_values, edw_model)
    sup = car.sup
    t = hover(car)
    level = _roll_split(sup.command)
    car.feed['gap'] = False
    rolling = dataclasses.replace(level_gap(car.gap()), roll_rate=0.1)
    dt = 0.005
    for _ in range(20):                      # 0.1 s of a rolling estimate: the request acts
        t += dt
        sup.set_gap(t, rolling)
        car.step(t)
    assert abs(_roll_split(sup.command) - level) > 100.0
    last = t
    age_max = sup.values['damping_age_max_s']
    while t < last + sup.values['gap_timeout_s'] - dt:      # the estimator is gone
        t += dt
        command, status = car.step(t)
        assert status.mode == Mode.HOVER
        if t - last > age_max + 0.05:       # the rpm slew limit takes the split back
            assert abs(_roll_split(command) - level) < 20.0, (t - last, _roll_split(command))
