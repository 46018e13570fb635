"""Twist screening, input freshness, parameter specs and their joint validation."""

import math

import numpy as np
import pytest

from pmeds_ros.control.inputs import GapInput, RpmTrend, Stamped, TwistScreen
from pmeds_ros.control.modes import Mode, mode_name
from pmeds_ros.control.supervisor import Supervisor
from pmeds_ros.control.supervisor_params import SUPERVISOR_PARAMS, validate
from pmeds_ros.params import check_values, defaults


def test_mode_constants_mirror_the_message():
    names = ['IDLE', 'LIFTOFF', 'HOVER', 'DRIVE', 'LANDING', 'FAULT', 'ESTOP']
    assert [m.name for m in Mode] == names and [int(m) for m in Mode] == list(range(7))
    assert mode_name(3) == 'DRIVE' and mode_name(42) == 'UNKNOWN'


def test_twist_screen_ignores_bad_and_clips_large():
    s = TwistScreen(max_speed=2.0, max_yaw_rate=1.0, absurd_speed=20.0, absurd_yaw_rate=20.0)
    assert s.screen(1.0, -0.5) == (1.0, -0.5)
    assert s.screen(5.0, 3.0) == (2.0, 1.0)
    for bad in ((math.nan, 0.0), (0.0, math.inf), (1e9, 0.0), (0.0, -21.0), ('x', 0.0)):
        assert s.screen(*bad) is None
    c = s.counters
    assert (c.accepted, c.clipped, c.ignored_invalid) == (2, 1, 5)


def test_stamped_freshness_and_gap_usability():
    s = Stamped()
    assert not s.fresh(1.0, 10.0)
    s.set(1.0, 'x')
    assert s.fresh(1.4, 0.5) and not s.fresh(1.6, 0.5)
    assert GapInput(np.full(4, 0.009), 0.009).usable()
    assert not GapInput(np.full(4, 0.009), 0.009, valid=False).usable()
    assert not GapInput(np.array([0.009, np.nan, 0.009, 0.009]), 0.009).usable()
    assert not GapInput(np.full(4, 0.009), 0.009, heave_rate=math.inf).usable()


def test_rpm_trend_carries_a_slowing_wheel_forward_and_no_other():
    trend = RpmTrend()
    with pytest.raises(ValueError):
        trend.ahead(0.0, 0.1)
    trend.add(1.00, [-3000.0, -3000.0, 3000.0, 3000.0])
    assert np.array_equal(trend.ahead(1.05, 0.1), [-3000.0, -3000.0, 3000.0, 3000.0])  # no rate
    trend.add(1.01, [0.0, 0.0, 0.0, 0.0])           # closer than the baseline: no rate from it
    assert np.all(trend.rate == 0.0)
    # LF and LR slow at 3000 rpm/s (either sign), RF speeds up, RR holds.
    trend.add(1.00 + 0.05, [-2850.0, -3150.0, 2850.0, 3000.0])
    assert np.allclose(trend.rate, [3000.0, -3000.0, -3000.0, 0.0])
    assert np.allclose(trend.ahead(1.10, 0.1), [-2700.0, -3150.0, 2700.0, 3000.0])
    assert np.allclose(trend.ahead(1.50, 0.1), [-2550.0, -3150.0, 2550.0, 3000.0])  # age clipped
    assert np.allclose(trend.ahead(1.00, 0.1), [-2850.0, -3150.0, 2850.0, 3000.0])  # not back
    trend.add(1.10, [-100.0, -3150.0, 100.0, 3000.0])
    assert np.allclose(trend.ahead(1.20, 0.1), [0.0, -3150.0, 0.0, 3000.0])  # not past rest
    trend.add(0.0, [-50.0, 0.0, 0.0, 0.0])          # a clock gone back: starts afresh
    assert np.all(trend.rate == 0.0)


def test_specs_have_descriptions_and_defaults_in_range():
    assert len({s.name for s in SUPERVISOR_PARAMS}) == len(SUPERVISOR_PARAMS)
    for spec in SUPERVISOR_PARAMS:
        assert spec.description and spec.min is not None and spec.max is not None
    assert check_values(SUPERVISOR_PARAMS, defaults(SUPERVISOR_PARAMS)) == []


def test_validate_spans_parameters(car_values, edw_model):
    values = {**defaults(SUPERVISOR_PARAMS), **car_values}

    def lift_at(rpm, gap):
        return float(edw_model.forces(rpm, 0.0, 0.0, gap).lift_n)
    assert validate(values, lift_at) == []
    bad = {**values, 'working_rpm': 6500.0}
    assert any('below rpm_max' in p for p in validate(bad, lift_at))
    weak = {**values, 'working_rpm': 700.0}
    assert any('lift_margin' in p for p in validate(weak, lift_at))
    assert any('absurd' in p for p in validate({**values, 'max_speed_m_s': 30.0}))


def test_supervisor_refuses_bad_values_and_run_time_changes(car_values, edw_model):
    with pytest.raises(ValueError, match='rpm_max'):
        Supervisor({**car_values, 'working_rpm': 7000.0}, edw_model)
    with pytest.raises(ValueError, match='missing car parameters'):
        Supervisor({'working_rpm': 3500.0}, edw_model)
    with pytest.raises(ValueError, match='speed_kp'):
        Supervisor({**car_values, 'speed_kp': -1.0}, edw_model)
    sup = Supervisor(car_values, edw_model)
    assert sup.set_params({'speed_kp': 3.0, 'accel_max_m_s2': 0.3}) == []
    assert sup.values['speed_kp'] == 3.0 and sup.flight.speed_loop.kp == 3.0
    assert sup.flight.speed_ref.accel_max == 0.3
    problems = sup.set_params({'speed_kp': 4.0, 'working_rpm': 6500.0})
    assert problems and sup.values['speed_kp'] == 3.0    # all or nothing


def test_new_fault_limits_keep_what_the_monitor_found(car_values, edw_model):
    sup = Supervisor(car_values, edw_model)
    monitor = sup.monitor
    monitor.stuck[2] = True
    monitor.alarm_named[1] = 'right_front motor controller alarm: FET 90.0 C above 85.0 C'
    monitor.lag_since[3], monitor.invalid_since = 1.5, 2.0
    monitor.fall_peak.peak[0] = 12.0
    assert sup.set_params({'rpm_lag_max': 150.0, 'rpm_fall_time_s': 0.03}) == []
    new = sup.monitor
    assert new.rpm_lag_max == 150.0 and new.fall_peak.duration == 0.03
    assert new.stuck.tolist() == [False, False, True, False] and new.lag_since[3] == 1.5
    assert new.alarm_named[1].startswith('right_front') and new.fall_peak.peak[0] == 12.0
    assert math.isnan(new.invalid_since)               # that timer starts again


def test_supervisor_and_gap_estimator_do_not_import_the_car_model():
    # Compiling and loading the car's kernels takes seconds: only the nodes that run the car
    # model pay for it (the supervisor's own flight kernel is small).
    import subprocess
    import sys
    code = ('import sys, pmeds_ros.nodes.supervisor, pmeds_ros.nodes.gap_estimator; '
            'print(sorted({"pmeds_ros.physics.car", "pmeds_ros.physics.car_kernel"} '
            '& set(sys.modules)))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == '[]'


def test_car_specs_mirror_the_car_models():
    from pmeds_ros.control.supervisor_params import CAR_SPECS
    from pmeds_ros.physics.car_params import CAR_PARAMS
    owners = {s.name: s for s in CAR_PARAMS}
    for spec in CAR_SPECS:
        assert owners[spec.name] == spec


def test_twist_counters_report_every_counter_under_its_diagnostic_name():
    import dataclasses
    from pmeds_ros.control.inputs import TwistCounters
    counters = TwistCounters(*range(1, 6))
    reported = counters.as_dict()
    assert reported == {f'twists_{f.name}': getattr(counters, f.name)
                        for f in dataclasses.fields(TwistCounters)}
