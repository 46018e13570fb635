"""The motor-controller model against the VESC firmware's own arithmetic (vedderb/bldc).

Each test quotes the firmware lines it checks; the values are the firmware's defaults
(``motor/mcconf_default.h``, ``applications/appconf_default.h``).
"""

import math

import numpy as np
import pytest

from pmeds_ros.vesc_firmware import (FIRMWARE_DEFAULTS, VescConfig, VescFirmware,
                                     vesc_param_specs)

PP = 7                      # MCCONF_SI_MOTOR_POLES 14
HOVER_ERPM = 3500 * PP      # the prototype's working speed, 24500 ERPM


def run(m, erpm, t0, t1, period=0.01, command='rpm'):
    """Send ``command`` every ``period`` (as the driver does) from t0 to t1; log each period."""
    rows, t = [], t0
    send = {'rpm': m.set_rpm, 'brake': m.set_brake_current, 'current': m.set_current}[command]
    while t < t1 - 1e-9:
        if erpm is not None:
            send(erpm, t)
        t += period
        m.advance(t)
        s = m.status()
        rows.append((t, m.speed_set, s.erpm, s.current, s.duty, m.running))
    return np.array(rows, dtype=float)


def spinning(erpm=HOVER_ERPM, **config):
    m = VescFirmware(VescConfig(**config))
    m.advance(0.0)
    run(m, erpm, 0.0, 3.0)
    assert abs(m.erpm - erpm) < 0.05 * erpm
    return m


def test_defaults_are_the_firmwares():
    # #define MCCONF_S_PID_RAMP_ERPMS_S 25000.0 // Speed input ramping, in ERPM/s
    # #define MCCONF_S_PID_MIN_RPM 900.0 // Minimum allowed RPM
    # #define APPCONF_TIMEOUT_MSEC 1000, #define APPCONF_TIMEOUT_BRAKE_CURRENT 0.0
    # #define MCCONF_L_CURRENT_MAX 60.0, MCCONF_L_CURRENT_MIN -60.0, MCCONF_L_MAX_DUTY 0.95
    c = VescConfig()
    assert (c.s_pid_ramp_erpms_s, c.s_pid_min_erpm) == (25000.0, 900.0)
    assert (c.timeout_msec, c.timeout_brake_current) == (1000.0, 0.0)
    assert (c.l_current_max, c.l_current_min, c.l_max_duty) == (60.0, -60.0, 0.95)
    specs = {s.name: s for s in vesc_param_specs('emulate.vesc.')}
    assert specs['emulate.vesc.s_pid_ramp_erpms_s'].default == 25000.0
    assert len(specs) == len(FIRMWARE_DEFAULTS)
    given = VescConfig.from_values({'vesc.s_pid_ramp_erpms_s': 8000.0,
                                    'vesc.si_motor_poles': 14.0})
    assert given.s_pid_ramp_erpms_s == 8000.0 and given.pole_pairs == 7


def test_set_point_ramps_at_s_pid_ramp_erpms_s():
    # foc_math.c foc_run_pid_control_speed:
    #   utils_step_towards(&m_speed_pid_set_rpm, m_speed_command_rpm, s_pid_ramp_erpms_s * dt);
    # at sp_pid_loop_rate 1 kHz: 25 ERPM per cycle, 0 -> 24500 ERPM (3500 rpm) in 0.98 s.
    m = VescFirmware()
    m.advance(0.0)
    log = run(m, HOVER_ERPM, 0.0, 2.0)
    t, set_rpm, erpm = log[:, 0], log[:, 1], log[:, 2]
    np.testing.assert_allclose(set_rpm[t <= 0.97], 25000.0 * t[t <= 0.97], atol=1e-6)
    assert set_rpm[np.searchsorted(t, 0.98)] == HOVER_ERPM
    # The motor follows behind the set-point, never ahead of it, so it takes the ramp's
    # time: 90 % of 3500 rpm after ~0.9-1.1 s (the old emulator's 0.15 s lag took 0.35 s).
    ramping = t < 0.97
    assert np.all(erpm[ramping] <= set_rpm[ramping] + 1.0)
    reached = t[np.flatnonzero(erpm >= 0.9 * HOVER_ERPM)[0]]
    slope = np.polyfit(t[(t > 0.5) & ramping], erpm[(t > 0.5) & ramping], 1)[0]
    print(f'90 % after {reached:.2f} s; motor slope {slope:.0f} ERPM/s behind 25000 ERPM/s')
    assert 0.88 <= reached <= 1.1
    # A slower configured ramp is followed as slowly: the supervisor plans within it.
    slow = VescFirmware(VescConfig(s_pid_ramp_erpms_s=8000.0))
    slow.advance(0.0)
    log = run(slow, HOVER_ERPM, 0.0, 1.0)
    assert log[-1, 1] == pytest.approx(8000.0, abs=1e-6) and log[-1, 2] < 8000.0


def test_ramp_starts_at_the_motors_speed():
    # mcpwm_foc_set_pid_speed: if (m_control_mode != CONTROL_MODE_SPEED || m_state !=
    #   MC_STATE_RUNNING) { m_speed_pid_set_rpm = mcpwm_foc_get_rpm(); }
    m = spinning()
    m.set_current(0.0, 3.0)                   # released: it coasts on
    m.advance(3.01)
    assert not m.running
    coasting = m.erpm
    m.set_rpm(HOVER_ERPM, 3.01)
    assert m.speed_set == pytest.approx(coasting)


def test_below_min_erpm_a_running_motor_is_braked_by_duty_zero():
    # mcpwm_foc.c: "Brake when set ERPM is below min ERPM":
    #   if (m_control_mode == CONTROL_MODE_SPEED && fabsf(m_speed_pid_set_rpm) <
    #       conf_now->s_pid_min_erpm) { control_duty = true; duty_set = 0.0; }
    m = spinning()
    log = run(m, 500.0, 3.0, 5.0)            # 500 ERPM < s_pid_min_erpm 900
    t, set_rpm, erpm, current, duty, running = log.T
    below = set_rpm < 900.0
    # The set-point ramps down at 25000 ERPM/s: (24500 - 900) / 25000 = 0.944 s.
    assert t[below][0] - 3.0 == pytest.approx(0.95, abs=0.02)
    assert np.all(running == 1.0), 'released: it would coast'
    assert np.all(np.abs(duty[below]) < 1e-9)
    assert np.all(current[below & (np.abs(erpm) > 50.0)] < 0.0), 'braking current'
    assert abs(erpm[-1]) < 5.0                  # held at rest by the shorted phases
    # Coasting from the same speed (SET_CURRENT 0: released) it would still be turning.
    free = spinning()
    run(free, 0.0, 3.0, 5.0, command='current')
    assert not free.running and free.erpm > 0.5 * HOVER_ERPM


def test_min_erpm_does_not_start_a_motor_that_is_off():
    # mcpwm_foc_set_pid_speed: if (m_state != MC_STATE_RUNNING && fabsf(rpm) >=
    #   s_pid_min_erpm) { m_state = MC_STATE_RUNNING; }
    m = VescFirmware()
    m.advance(0.0)
    log = run(m, 800.0, 0.0, 0.5)
    assert not np.any(log[:, 5]) and np.all(log[:, 2] == 0.0)
    log = run(m, 1000.0, 0.5, 1.0)
    assert m.running and log[-1, 2] > 500.0


@pytest.mark.parametrize('brake, coasts', [(0.0, True), (5.0, False)])
def test_command_timeout_applies_timeout_brake_current(brake, coasts):
    # timeout.c: if (timeout_msec != 0 && chVTTimeElapsedSinceX(last_update_time) >
    #   MS2ST(timeout_msec)) { mc_interface_set_brake_current(timeout_brake_current); }
    # mcpwm_foc_set_brake_current: below cc_min_current (0.05 A) the modulation is not
    # started, and the timer stops it: the motor coasts.
    m = spinning(timeout_brake_current=brake)
    log = run(m, None, 3.0, 4.5)                # no commands from t = 3 - 0.01
    t, _, erpm, current, _, running = log.T
    before = t < 2.99 + 1.0
    assert np.all(running[before] == 1.0) and m.timeouts == 1
    after = t > 2.99 + 1.0 + 0.002
    if coasts:
        assert not np.any(running[after]) and np.all(current[after] == 0.0)
        assert erpm[-1] > 0.8 * HOVER_ERPM
    else:
        # SET_CURRENT_BRAKE 5 A: iq = -SIGN(speed) * 5, reported SIGN(vq * iq) * |I| = -5 A.
        np.testing.assert_allclose(current[after], -5.0, atol=1e-9)
        assert erpm[-1] < erpm[np.flatnonzero(after)[0]] - 1000.0
    # A command ends the timeout.
    m.set_rpm(HOVER_ERPM, 4.5)
    assert m.running and not m._has_timeout


@pytest.mark.parametrize('direction', [1.0, -1.0])
def test_status_current_is_signed_as_the_firmware_signs_it(direction):
    # mcpwm_foc_get_tot_current_filtered: SIGN(vq * iq_filter) * i_abs_filter:
    # positive while driving, negative while braking, in either direction.
    m = VescFirmware()
    m.advance(0.0)
    log = run(m, direction * HOVER_ERPM, 0.0, 0.5)
    assert np.all(log[5:, 3] > 0.0) and np.sign(log[-1, 2]) == direction      # driving
    assert np.sign(log[-1, 4]) == direction                                     # duty follows vq
    log = run(m, 4.0, 0.5, 0.7, command='brake')
    np.testing.assert_allclose(log[:, 3], -4.0, atol=1e-9)                      # braking
    assert abs(log[-1, 2]) < abs(log[0, 2])


def test_current_and_duty_limits():
    # l_current_max bounds the PID's current; the modulation bounds |vq| to
    # l_max_duty * v_in / sqrt(3), so a command beyond it is never reached.
    m = VescFirmware(VescConfig(l_current_max=20.0), v_in=10.0)
    m.advance(0.0)
    log = run(m, HOVER_ERPM, 0.0, 4.0)
    assert log[:, 3].max() <= 20.0 + 1e-9
    full = 0.95 * 10.0 / math.sqrt(3.0) / (PP * 0.00245) * PP * 30.0 / math.pi
    assert log[-1, 2] < full < HOVER_ERPM and log[:, 4].max() <= 0.95 + 1e-9
    print(f'at 10 V the motor tops out at {log[-1, 2]:.0f} ERPM (duty-limited {full:.0f})')


def test_fet_temperature_derates_then_stops():
    # update_override_limits: maxc = utils_map(temp_fet, l_temp_fet_start 85, l_temp_fet_end
    # 100, 60, 0): at 90 deg C 40 A; above 100 - 0.1 FAULT_CODE_OVER_TEMP_FET stops the motor.
    m = VescFirmware(temperature=90.0)
    assert m.current_limits()[:2] == pytest.approx((-40.0, 40.0))
    m.advance(0.0)
    log = run(m, 100.0, 0.0, 0.2, command='current')      # SET_CURRENT 100 A
    np.testing.assert_allclose(log[:, 3], 40.0, atol=1e-9)
    m.temp_fet = 100.0
    run(m, HOVER_ERPM, 0.5, 0.6)
    assert m.status().fault == 'FAULT_CODE_OVER_TEMP_FET' and not m.running


def test_under_voltage_stops_the_motor():
    # mc_interface.c: input_voltage < l_min_vin (8 V) -> FAULT_CODE_UNDER_VOLTAGE.
    m = spinning()
    m.v_in = 7.0
    log = run(m, HOVER_ERPM, 3.0, 3.5)
    assert m.status().fault == 'FAULT_CODE_UNDER_VOLTAGE'
    assert not np.any(log[:, 5]) and np.all(log[:, 3] == 0.0)
    assert log[-1, 2] > 0.5 * HOVER_ERPM       # coasting, STATUS still coming
