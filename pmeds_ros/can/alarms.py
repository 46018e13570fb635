"""Per-controller alarms from what the VESCs report: input voltage, temperatures, speed error.

STATUS carries no fault code (``comm_can.c``): an under-voltage, an overheated FET or motor, or
a failed motor stops the wheel while STATUS keeps coming.  So the driver watches STATUS_5's
input voltage, STATUS_4's temperatures and each wheel's measured speed against its set-point.

- A controller whose input voltage or a temperature is out of range is *in alarm*: its wheel
  is published as NaN on ``wheel_rpm/measured`` (as a silent controller's is), so the
  supervisor finds that wheel not following its command (FAULT naming the wheel, a controlled
  landing) and will not clear the fault or lift off until the controller reports in range again.
- A wheel whose measured speed stays more than ``alarm.rpm_error_max`` from the set-point its
  controller follows for ``alarm.rpm_error_time_s`` while its STATUS keeps coming is named too,
  but its speed is still published: the supervisor's own check of the same numbers faults, and
  its landing follows the stuck wheel's real speed (``control/supervisor.py``
  ``_follow_stuck``).  The set-point followed is the firmware's: the command reached by
  ``vesc.s_pid_ramp_erpms_s`` from the speed the motor had when SET_RPM began, so a step that
  the ramp takes a second over is no alarm.  The defaults are the supervisor's
  (``rpm_error_max`` 400 rpm, ``rpm_error_time_s`` 0.2 s): the driver names what it faults on.

Each alarm names the wheel and its reason on ``diagnostics`` (:mod:`pmeds_ros.can.health`:
the wheel's entry carries the values ``wheel`` and ``alarm``), published at once when an alarm
starts or ends.  The supervisor reads them there and faults with the wheel and the reason
(``control/safety.py``), besides finding the NaN or stopped wheel by its own rpm check.
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

from pmeds_ros.params import ParamSpec
from pmeds_ros.vesc_firmware import FIRMWARE_DEFAULTS

ALARM_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec('alarm.v_in_min_v', 18.0,
              'controller input voltage (STATUS_5) below which its wheel is in alarm and '
              'published as NaN (the supervisor faults and lands), V; the firmware itself only '
              'stops at l_min_vin (8 V) and cuts current from l_battery_cut_start (10 V)',
              min=0.0, max=200.0),
    ParamSpec('alarm.v_in_max_v', 30.0,
              'controller input voltage above which its wheel is in alarm (NaN), V',
              min=0.0, max=200.0),
    ParamSpec('alarm.temp_fet_max_c', 85.0,
              'FET temperature (STATUS_4) above which its wheel is in alarm (NaN), deg C; the '
              'firmware derates the current from l_temp_fet_start (85) to 0 at l_temp_fet_end '
              '(100)', min=-50.0, max=200.0),
    ParamSpec('alarm.temp_motor_max_c', 85.0,
              'motor temperature (STATUS_4) above which its wheel is in alarm (NaN), deg C; '
              'the firmware derates from l_temp_motor_start (85)', min=-50.0, max=200.0),
    ParamSpec('alarm.rpm_error_max', 400.0,
              '|measured - set-point| (rpm) a wheel commanded by SET_RPM may keep for '
              'alarm.rpm_error_time_s while its STATUS comes (the set-point as the firmware '
              'ramps it); named on diagnostics', min=1.0, max=10000.0),
    ParamSpec('alarm.rpm_error_time_s', 0.2,
              's a wheel may stay alarm.rpm_error_max from its set-point', min=0.01, max=60.0),
)


#: How a wheel off its set-point while its STATUS keeps coming is named (a stopped motor).
OFF_COMMAND = 'not following its command while STATUS comes'


class AlarmMonitor:
    """The four controllers' alarms: the reasons each is in alarm now, as text."""

    def __init__(self, v_in_min: float = 18.0, v_in_max: float = 30.0,
                 temp_fet_max: float = 85.0, temp_motor_max: float = 85.0,
                 rpm_error_max: float = 400.0, rpm_error_time: float = 0.2,
                 ramp_erpm_s: float = 25000.0) -> None:
        """Thresholds as ALARM_PARAMS describes them; ``ramp_erpm_s`` the VESCs' ramp."""
        self.v_in_min, self.v_in_max = v_in_min, v_in_max
        self.temp_fet_max, self.temp_motor_max = temp_fet_max, temp_motor_max
        self.rpm_error_max, self.rpm_error_time = rpm_error_max, rpm_error_time
        self.ramp_erpm_s = ramp_erpm_s
        self.error_since = [math.nan] * 4
        #: per wheel: the set-point its controller follows now (rpm; NaN while not on SET_RPM)
        self.following = [math.nan] * 4
        self._time = math.nan
        #: per wheel: the reasons it is off its command (speed error), updated by :meth:`track`
        self.off_command: list[list[str]] = [[] for _ in range(4)]
        self.raised = 0
        #: wheel indices named off their command, in order (a record for diagnostics and tests)
        self.raised_wheels: list[int] = []

    @classmethod
    def from_params(cls, values: Mapping[str, Any]) -> 'AlarmMonitor':
        """Build from flat parameter values (ALARM_PARAMS names; defaults for the rest)."""
        v = {s.name: values.get(s.name, s.default) for s in ALARM_PARAMS}
        ramp = values.get('vesc.s_pid_ramp_erpms_s', FIRMWARE_DEFAULTS['s_pid_ramp_erpms_s'])
        return cls(v['alarm.v_in_min_v'], v['alarm.v_in_max_v'], v['alarm.temp_fet_max_c'],
                   v['alarm.temp_motor_max_c'], v['alarm.rpm_error_max'],
                   v['alarm.rpm_error_time_s'], ramp)

    def controller(self, status_4: Any, status_5: Any) -> list[str]:
        """Return why a controller is in alarm from its last STATUS_4 and STATUS_5 (or [])."""
        out = []
        if status_5 is not None:
            if status_5.v_in < self.v_in_min:
                out.append(f'input voltage {status_5.v_in:.1f} V below {self.v_in_min:.1f} V')
            elif status_5.v_in > self.v_in_max:
                out.append(f'input voltage {status_5.v_in:.1f} V above {self.v_in_max:.1f} V')
        if status_4 is not None:
            if status_4.temp_fet > self.temp_fet_max:
                out.append(f'FET {status_4.temp_fet:.1f} C above {self.temp_fet_max:.1f} C')
            if status_4.temp_motor > self.temp_motor_max:
                out.append(f'motor {status_4.temp_motor:.1f} C above '
                           f'{self.temp_motor_max:.1f} C')
        return out

    def track(self, now: float, setpoint_rpm: Sequence[float], measured_rpm: Sequence[float],
              on_rpm: Sequence[bool], pole_pairs: Sequence[int]) -> None:
        """Update the speed-error timers: ``on_rpm`` marks wheels sent SET_RPM this tick.

        A NaN measurement (silent controller, or one in alarm) is reported as such elsewhere
        and stops the timer here.
        """
        dt = 0.0 if math.isnan(self._time) else max(0.0, now - self._time)
        self._time = now
        for i, (c, m, active) in enumerate(zip(setpoint_rpm, measured_rpm, on_rpm)):
            if not active or math.isnan(m):
                self.following[i] = math.nan
                self.error_since[i] = math.nan
                self.off_command[i] = []
                continue
            # mcpwm_foc_set_pid_speed starts the ramp at the motor's speed; each cycle it
            # steps towards the command by s_pid_ramp_erpms_s * dt.
            follow = self.following[i]
            if math.isnan(follow) or self.ramp_erpm_s <= 0.0:
                follow = m if self.ramp_erpm_s > 0.0 else c
            step = self.ramp_erpm_s / pole_pairs[i] * dt
            follow += min(max(c - follow, -step), step)
            self.following[i] = follow
            if abs(m - follow) <= self.rpm_error_max:
                self.error_since[i] = math.nan
                self.off_command[i] = []
                continue
            if math.isnan(self.error_since[i]):
                self.error_since[i] = now
            if now - self.error_since[i] >= self.rpm_error_time:
                if not self.off_command[i]:
                    self.raised += 1
                    self.raised_wheels.append(i)
                self.off_command[i] = [f'{OFF_COMMAND}: measured {m:.0f} rpm, commanded '
                                       f'{c:.0f} rpm for {now - self.error_since[i]:.1f} s']
