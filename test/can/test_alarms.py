"""The driver core's per-controller alarms: input voltage, temperatures, a wheel off command."""

import math

import numpy as np
import pytest

from pmeds_ros.can import vesc
from pmeds_ros.can.bus import BusStats
from pmeds_ros.can.driver import MotorDriverCore
from pmeds_ros.can.emulator import EmulatedVesc
from pmeds_ros.can.health import controller_health, ERROR, OK

HOVER = [-3500.0, -3500.0, 3500.0, 3500.0]
HOVER_ERPM = (-24500, 24500, 24500, -24500)          # in each motor's own sense


def report(core, t, v_in=(24.0,) * 4, temp_fet=(40.0,) * 4, temp_motor=(45.0,) * 4,
           erpm=HOVER_ERPM):
    for cid, e, v, tf, tm in zip((1, 2, 3, 4), erpm, v_in, temp_fet, temp_motor):
        core.handle_frame(vesc.encode_status(cid, e, 8.0, 0.3), t)
        core.handle_frame(vesc.encode_status_4(cid, tf, tm, 2.0), t)
        core.handle_frame(vesc.encode_status_5(cid, 0, v), t)


@pytest.fixture
def core():
    driver = MotorDriverCore.from_params({})
    driver.start(0.0)
    return driver


@pytest.mark.parametrize('kind, values, reason', [
    ('v_in', (24.0, 10.0, 24.0, 24.0), 'input voltage 10.0 V below 18.0 V'),
    ('v_in', (24.0, 35.0, 24.0, 24.0), 'input voltage 35.0 V above 30.0 V'),
    ('temp_fet', (40.0, 90.0, 40.0, 40.0), 'FET 90.0 C above 85.0 C'),
    ('temp_motor', (45.0, 95.0, 45.0, 45.0), 'motor 95.0 C above 85.0 C'),
])
def test_a_controller_out_of_range_is_named_and_its_wheel_measured_nan(core, kind, values,
                                                                       reason):
    core.command(HOVER, 0.0)
    report(core, 0.0, **{kind: values})
    m = core.measured_rpm(0.01)
    assert math.isnan(m[1]) and np.all(np.isfinite(m[[0, 2, 3]]))
    assert core.alarm_reasons() == [[], [reason], [], []]
    items = controller_health(core, BusStats(state='active'), 0.01)
    assert [h.level for h in items] == [OK, ERROR, OK, OK]
    assert items[1].name == 'right_front (VESC 2)' and reason in items[1].message
    assert items[1].values['alarm'] == reason
    # Back in range, the wheel is measured again (the supervisor's FAULT stays latched).
    report(core, 0.02)
    assert np.all(np.isfinite(core.measured_rpm(0.03))) and core.alarm_reasons()[1] == []


def test_thresholds_are_parameters():
    core = MotorDriverCore.from_params({'alarm.v_in_min_v': 9.0, 'alarm.temp_fet_max_c': 95.0})
    core.start(0.0)
    report(core, 0.0, v_in=(10.0,) * 4, temp_fet=(90.0,) * 4)
    assert np.all(np.isfinite(core.measured_rpm(0.01)))


def test_a_stopped_motor_with_status_coming_is_named_after_the_error_time(core):
    # Left rear stops (its ERPM falls to 0) while STATUS keeps coming at 50 Hz.
    t = 0.0
    while t < 3.0:
        core.command(HOVER, t)
        stopped = t >= 1.0
        report(core, t, erpm=(-24500, 24500, 0 if stopped else 24500, -24500))
        core.tick(t)
        if 1.0 <= t < 1.18:
            assert core.alarm_reasons()[2] == [], t          # within alarm.rpm_error_time_s
        t = round(t + 0.02, 6)
    reasons = core.alarm_reasons()
    assert reasons[0] == reasons[1] == reasons[3] == []
    assert reasons[2] and reasons[2][0].startswith(
        'not following its command while STATUS comes: measured 0 rpm, commanded 3500 rpm')
    # Its speed is still published: the supervisor's landing follows the stuck wheel.
    assert core.measured_rpm(t)[2] == 0.0
    items = controller_health(core, BusStats(state='active'), t)
    assert items[2].level == ERROR and 'commanded 3500 rpm' in items[2].message
    assert core.alarms.raised == 1


@pytest.mark.parametrize('expected_ramp', [25000.0, 0.0])
def test_the_firmware_ramp_and_braked_wheels_raise_no_speed_alarm(expected_ramp):
    # The driver core against four emulated VESCs (firmware model, default ramp 25000
    # ERPM/s): a step to 3500 rpm, hover, land by the driver's own timeout ramp.  Told the
    # VESCs' ramp, the alarm expects the lag; told there is none, the step's lag is an alarm.
    core = MotorDriverCore.from_params({'vesc.s_pid_ramp_erpms_s': expected_ramp})
    core.start(0.0)
    emus = [EmulatedVesc(cid) for cid in (1, 2, 3, 4)]
    t, dt = 0.0, 0.002
    for step in range(int(8.0 / dt)):
        t = round(step * dt, 6)
        for emu in emus:
            for frame in emu.advance(t):
                core.handle_frame(frame, t)
        if step % 5 == 0:                                   # 100 Hz, as the node
            if t < 4.0:
                core.command(HOVER, t)
            for _, frame in core.tick(t):
                for emu in emus:
                    emu.receive(frame, t)
    assert core.mode == 'braked'
    assert max(abs(e.erpm) for e in emus) < 0.5 * 24500      # braking towards rest
    if expected_ramp:
        assert core.alarms.raised == 0
    else:
        assert sorted(core.alarms.raised_wheels) == [0, 1, 2, 3]
