"""The supervisor plans within the motor controllers' set-point ramp (VESC s_pid_ramp_erpms_s).

The firmware's speed PID follows a SET_RPM through a set-point that moves at most
``s_pid_ramp_erpms_s`` (vedderb/bldc ``foc_math.c``, default 25000 ERPM/s in
``mcconf_default.h``): 3571 rpm/s at 7 pole pairs.  The supervisor's slew was 4000 rpm/s; the
prototype's controllers are set to 28000 ERPM/s (4000 rpm/s), and at any other ramp every rpm
rate the supervisor plans with (slew, lift-off, landing, fault landing) is at most the ramp.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pmeds_ros.control.supervisor_params import (motor_ramp_rpm_per_s, RAMPED_RATES,
                                                 SUPERVISOR_PARAMS, within_motor_ramp)
from pmeds_ros.flight.inprocess import fly
from pmeds_ros.conventions import WHEELS
from pmeds_ros.params import defaults
from pmeds_ros.params_files import load_sections

CONFIGS = Path(__file__).resolve().parents[2] / 'config'

FIRMWARE_DEFAULT_RAMP = 25000.0     # ERPM/s, MCCONF_S_PID_RAMP_ERPMS_S


def _fastest_change(result) -> float:
    """Largest |change| of any wheel's command between two instants, rpm/s."""
    stamps = sorted(result.commands)
    rpm = np.array([result.commands[s] for s in stamps])
    return float(np.max(np.abs(np.diff(rpm, axis=0)) / (np.diff(stamps)[:, None] * 1e-9)))


def test_every_planned_rate_is_within_the_ramp_and_the_parameters_keep_their_values():
    values = defaults(SUPERVISOR_PARAMS)
    assert motor_ramp_rpm_per_s(values) == pytest.approx(4000.0)      # the prototype's
    slow = {**values, 'vesc.s_pid_ramp_erpms_s': 4200.0}              # 600 rpm/s
    planned = within_motor_ramp(slow)
    assert [planned[n] for n in RAMPED_RATES] == [600.0, 600.0, 600.0, 600.0]
    assert slow['slew_rpm_per_s'] == 4000.0
    assert motor_ramp_rpm_per_s({**values, 'vesc.s_pid_ramp_erpms_s': 0.0}) == np.inf
    free = {**values, 'vesc.s_pid_ramp_erpms_s': 0.0}
    assert within_motor_ramp(free) == free


@pytest.mark.parametrize('ramp', [FIRMWARE_DEFAULT_RAMP, 28000.0])
def test_the_paper_drive_within_the_ramp_meets_the_supervisor_figures(ramp):
    """At the firmware's default ramp and at the prototype's: 1.1 m/s within 5 s, overshoot
    at most 5 %, a gentle touch-down, no command faster than the ramp."""
    result = fly('paper_closed_loop', overrides={'vesc.s_pid_ramp_erpms_s': ramp})
    f = result.figures
    assert result.failure is None and not result.faults_seen
    assert _fastest_change(result) <= ramp / 7.0 * (1.0 + 1e-9)
    assert _fastest_change(result) > 0.95 * ramp / 7.0       # the damping does use it
    assert f['time_to_speed_s'] <= 5.0 and f['overshoot_pct'] <= 5.0
    assert abs(f['touchdown_speed_m_s']) < 0.05


def test_below_the_landing_ramp_the_descent_speeds_the_car_up():
    """What the docs' measured floor says: the landing needs its 800 rpm/s through the band
    above the thrust peak; held to 643 rpm/s (4500 ERPM/s) the car touches down at speed."""
    result = fly('paper_closed_loop', overrides={'vesc.s_pid_ramp_erpms_s': 4500.0})
    assert _fastest_change(result) <= 4500.0 / 7.0 * (1.0 + 1e-9)
    assert abs(result.figures['touchdown_speed_m_s']) > 1.0


@pytest.mark.parametrize('config', ['prototype.yaml', 'full_size.yaml'])
def test_the_supervisor_plans_with_the_ramp_and_pole_pairs_its_controllers_are_set_to(config):
    sections = load_sections(CONFIGS / config)
    supervisor, driver = sections['/**/supervisor'], sections['/**/motor_driver']
    car = sections['/**']
    # one ramp for the supervisor, physics_sim's motors and motor_driver's controllers
    assert 'vesc.s_pid_ramp_erpms_s' in car
    assert 'vesc.s_pid_ramp_erpms_s' not in supervisor and 'vesc.s_pid_ramp_erpms_s' not in driver
    assert {driver[f'wheels.{w}.motor_pole_pairs'] for w in WHEELS} == {
        supervisor['motor_pole_pairs']} == {car['vesc.si_motor_poles'] // 2}


@pytest.mark.parametrize('config', ['prototype.yaml', 'full_size.yaml'])
def test_one_lowest_regulated_speed_for_the_supervisor_the_motors_and_the_driver(config):
    """The supervisor keeps flight commands above vesc.s_pid_min_erpm (physics_sim's motors
    regulate from there), and motor_driver brakes below its speed_loop_min_erpm: one value."""
    sections = load_sections(CONFIGS / config)
    supervisor, driver = sections['/**/supervisor'], sections['/**/motor_driver']
    assert 'vesc.s_pid_min_erpm' not in supervisor
    assert driver['speed_loop_min_erpm'] == sections['/**']['vesc.s_pid_min_erpm']
