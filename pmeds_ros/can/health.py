"""Health of the CAN path as plain data: one entry per controller and one for the bus.

The node turns each :class:`Health` into a ``diagnostic_msgs/DiagnosticStatus``; keeping it
here lets the levels and messages be tested without ROS.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping

from pmeds_ros.can.bus import BusStats
from pmeds_ros.can.driver import MotorDriverCore
from pmeds_ros.conventions import N_WHEELS, WHEELS

OK, WARN, ERROR = 'ok', 'warn', 'error'

_BUS_LEVELS = {'active': OK, 'backoff': WARN, 'error_warning': WARN, 'error_passive': WARN,
               'not_transmitting': WARN, 'bus_off': ERROR, 'closed': ERROR}


@dataclass
class Health:
    """One item's level (ok / warn / error), a one-line message and key values."""

    name: str
    level: str
    message: str
    values: dict[str, Any] = field(default_factory=dict)


#: The ``alarm`` value of a controller's entry that is in no alarm.
NO_ALARM = 'none'


def alarm_text(reasons: list[str]) -> str:
    """Return the ``alarm`` value of a controller's diagnostics entry for its reasons."""
    return '; '.join(reasons) if reasons else NO_ALARM


def _fmt(x: float | None, digits: int = 2) -> str:
    return 'n/a' if x is None or (isinstance(x, float) and math.isnan(x)) else f'{x:.{digits}f}'


def controller_health(core: MotorDriverCore, stats: BusStats, now: float) -> list[Health]:
    """Return one Health per wheel controller, in wheel order."""
    out = []
    ages = core.status_age(now)
    measured = core.measured_rpm(now)
    alarms = core.alarm_reasons()
    for motor, ws, age, rpm, setpoint, alarm in zip(core.motors, core.wheel_status, ages,
                                                    measured, core.setpoint, alarms):
        s, s4, s5 = ws.status, ws.status_4, ws.status_5
        problems, level = [], OK
        if age > core.status_timeout:
            level = ERROR
            problems.append('no STATUS ever' if math.isinf(age) else f'silent for {age:.2f} s')
        if alarm:
            # In alarm, the wheel is measured NaN: the supervisor faults on it (can/alarms.py).
            level = ERROR
            problems += alarm
        if s is not None and abs(s.current) > motor.current_limit:
            level = ERROR if level == ERROR else WARN
            problems.append(f'current {s.current:.1f} A over {motor.current_limit:.1f} A')
        if ws.malformed or stats.send_errors.get(motor.wheel, 0):
            level = ERROR if level == ERROR else WARN
            problems.append('frame errors')
        values = {
            'wheel': motor.wheel,                   # with 'alarm': read by the supervisor
            'controller_id': motor.controller_id,
            'direction': motor.direction,
            'motor_pole_pairs': motor.pole_pairs,
            'setpoint_rpm': _fmt(float(setpoint), 1),
            'measured_rpm': _fmt(float(rpm), 1),
            'erpm': s.erpm if s else 'n/a',
            'current_a': _fmt(s.current if s else None, 1),
            'duty': _fmt(s.duty if s else None, 3),
            'temp_fet_c': _fmt(s4.temp_fet if s4 else None, 1),
            'temp_motor_c': _fmt(s4.temp_motor if s4 else None, 1),
            'current_in_a': _fmt(s4.current_in if s4 else None, 1),
            'v_in_v': _fmt(s5.v_in if s5 else None, 1),
            'tachometer': s5.tachometer if s5 else 'n/a',
            'status_age_s': 'never' if math.isinf(age) else _fmt(age, 3),
            'status_count': ws.status_count,
            'malformed_frames': ws.malformed,
            'send_errors': stats.send_errors.get(motor.wheel, 0),
            'answered_ping': ws.ponged,
            'alarm': alarm_text(alarm),
        }
        message = '; '.join(problems) if problems else f'{_fmt(float(rpm), 0)} rpm'
        out.append(Health(f'{motor.wheel} (VESC {motor.controller_id})', level, message, values))
    return out


def bus_health(core: MotorDriverCore, stats: BusStats, interface: str, channel: str,
               reported: BusStats | None = None) -> Health:
    """Return the Health of the bus and of the command path.

    :param reported: the stats of the last report: a bus-off since then is an ERROR even
        when the controller is back (``restart-ms`` restarts it in 100 ms, diagnostics come
        at 1 Hz), so that every bus-off shows.
    """
    level = _BUS_LEVELS.get(stats.state, WARN)
    if core.refusals and level == OK:
        level = WARN
    message = f'{stats.state}, driver {core.mode}'
    bus_offs = stats.error_classes['bus_off'] - \
        (reported.error_classes['bus_off'] if reported is not None else 0)
    if bus_offs > 0 and stats.state != 'bus_off':
        level = ERROR
        message += f'; went bus-off {bus_offs} time{"s" if bus_offs > 1 else ""} since the ' \
                   'last report'
    if core.mode == 'ramp_down':
        message += ' (command timeout: landing)'
    if stats.last_error:
        message += f'; last error: {stats.last_error}'
    values = {
        'interface': interface, 'channel': channel, 'state': stats.state,
        'driver_mode': core.mode, 'frames_sent': stats.sent, 'frames_received': stats.received,
        'send_errors': sum(stats.send_errors.values()), 'sends_skipped': stats.sends_skipped,
        'error_frames': stats.error_frames, 'receive_errors': stats.receive_errors,
        'rx_dropped': stats.rx_dropped, 'bus_reopened': stats.reopened,
        'frames_in_flight': stats.in_flight, 'frames_held': stats.held_in_flight,
        'echoes_lost': stats.echoes_lost,
        'unknown_frames': core.unknown_frames, 'ignored_frames': core.ignored_frames,
        'commands_accepted': core.commands_accepted,
        'commands_refused': sum(core.refusals.values()), 'command_timeouts': core.timeouts,
        'last_refusal': core.last_refusal or 'none',
        'speed_alarms_raised': core.alarms.raised,
    }
    values.update({f'error_class.{k}': v for k, v in sorted(stats.error_classes.items())})
    values.update({f'refused.{k}': v for k, v in sorted(core.refusals.items())})
    return Health('CAN bus', level, message, values)


def alarms_by_wheel(entries: Iterable[Mapping[str, str]]) -> list[str] | None:
    """Return per wheel (wheel order) the ``alarm`` of controller entries, '' for none.

    :param entries: the key/values of each ``diagnostics`` entry of one message; a controller's
        entry is the one with both ``wheel`` and ``alarm`` (:func:`controller_health`).
    :returns: None when the message holds no controller entry (another node's diagnostics).
    """
    out, seen = [''] * N_WHEELS, False
    for values in entries:
        wheel, alarm = values.get('wheel'), values.get('alarm')
        if wheel in WHEELS and alarm is not None:
            seen = True
            out[WHEELS.index(wheel)] = '' if alarm == NO_ALARM else alarm
    return out if seen else None
