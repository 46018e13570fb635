"""Fault detection of the supervisor: stale or invalid inputs, stuck wheels, controller alarms."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from pmeds_ros.conventions import WHEELS
from pmeds_ros.wheel_commands import value_reason

from .inputs import GapInput, Stamped


@dataclass
class FaultMonitor:
    """Collect the reasons to leave closed-loop flight; each fault is named once.

    :param gap_timeout: stale gap estimate, s.
    :param odom_timeout: stale odometry, s.
    :param rpm_timeout: stale measured rpm, s.
    :param rpm_error_max: largest tolerated |measured - command|, rpm.
    :param rpm_error_time: how long the error may last, s.
    :param gap_invalid_time: how long the gap estimate may stay invalid, s.
    """

    gap_timeout: float
    odom_timeout: float
    rpm_timeout: float
    rpm_error_max: float
    rpm_error_time: float
    gap_invalid_time: float = 0.0
    invalid_since: float = math.nan
    error_since: np.ndarray = field(default_factory=lambda: np.full(4, np.nan))
    #: Wheels found not following their commands (latched until :meth:`clear`).
    stuck: np.ndarray = field(default_factory=lambda: np.zeros(4, dtype=bool))
    #: Per wheel, the fault text of its controller's alarm as first named ('' none): one
    #: text per wheel however the reported figures move (latched until :meth:`clear`).
    alarm_named: list[str] = field(default_factory=lambda: [''] * 4)

    def clear(self) -> None:
        """Forget the timers, the stuck wheels and the named alarms (fault cleared)."""
        self.reset()
        self.stuck[:] = False
        self.alarm_named[:] = [''] * 4

    def reset(self) -> None:
        """Forget running timers."""
        self.error_since[:] = np.nan
        self.invalid_since = math.nan

    def check(self, t: float, gap: Stamped, odom: Stamped, measured: Stamped,
              command: np.ndarray, need_odom: bool,
              motor_alarms: Sequence[str] = ()) -> list[str]:
        """Return the faults present at time ``t`` (empty list: healthy).

        :param t: now, s.
        :param gap: latest :class:`GapInput`.
        :param odom: latest (v_x, yaw_rate).
        :param measured: latest measured rpm (4,).
        :param command: the rpm commanded last step (4,).
        :param need_odom: whether odometry is required in the current mode.
        :param motor_alarms: per wheel (wheel order), why the motor driver has its controller
            in alarm ('' none; empty sequence: no driver reports them).
        """
        faults = self.alarm_faults(motor_alarms)
        if not gap.fresh(t, self.gap_timeout):
            faults.append('gap estimate stale')
        elif not isinstance(gap.value, GapInput) or not gap.value.usable():
            # The estimator may flag a single update invalid (a late sensor): only a lasting
            # invalid estimate is a fault.
            if math.isnan(self.invalid_since):
                self.invalid_since = t
            if t - self.invalid_since >= self.gap_invalid_time:
                faults.append('gap estimate invalid')
        else:
            self.invalid_since = math.nan
        if need_odom and not odom.fresh(t, self.odom_timeout):
            faults.append('odometry stale')
        if not measured.fresh(t, self.rpm_timeout):
            faults.append('measured rpm stale')
            self.reset()
            return faults
        # Per wheel in plain floats: numpy on four values costs more than the arithmetic.
        limit, since, late = self.rpm_error_max, self.error_since, []
        for i, (m, c) in enumerate(zip(np.asarray(measured.value, dtype=float).tolist(),
                                       command.tolist())):
            if abs(m - c) <= limit:               # NaN counts as bad
                since[i] = math.nan
                continue
            if math.isnan(since[i]):
                since[i] = t
            if t - since[i] >= self.rpm_error_time:
                self.stuck[i] = True
                late.append(i)
        faults += [f'{WHEELS[i]} rpm far from command' for i in late]
        return faults

    def alarm_faults(self, motor_alarms: Sequence[str]) -> list[str]:
        """Return a fault naming the wheel and the reason for each controller in alarm.

        The driver's own words (``can/alarms.py``: input voltage, temperatures, a speed off
        its set-point while STATUS comes) follow the wheel, so the FAULT says why, not only
        that the wheel's rpm went astray (which the rpm check then also says).
        """
        out = []
        for i, reason in enumerate(motor_alarms):
            if not reason:
                continue
            if not self.alarm_named[i]:
                self.alarm_named[i] = f'{WHEELS[i]} motor controller alarm: {reason}'
            out.append(self.alarm_named[i])
        return out


def final_clamp(command: np.ndarray, previous: np.ndarray, rpm_max: float,
                step: float) -> tuple[np.ndarray, frozenset[str]]:
    """Return the command made safe, and what was wrong with it (wheel_commands reasons).

    A NaN or infinite entry becomes 0 rpm; the change from ``previous`` is bounded by
    ``step`` (rpm, ``inf`` for none); no entry leaves +-rpm_max (asserted).  What was wrong
    is judged on the wanted values, whether or not the slew limit alone would have caught it.

    :param command: (4,) wanted rpm.
    :param previous: (4,) last command sent.
    :param rpm_max: rpm limit.
    :param step: largest change per wheel this step, rpm.
    """
    wanted = np.asarray(command, dtype=float).reshape(4).tolist()
    limited = math.isfinite(step)
    safe, wrong = [], set()
    for x, last in zip(wanted, np.asarray(previous, dtype=float).tolist()):
        if not abs(x) <= rpm_max:                       # NaN, infinite or too large
            wrong.add(value_reason(x, rpm_max))
            if not math.isfinite(x):
                x = 0.0
        if limited:
            x = min(max(x, last - step), last + step)
        safe.append(min(max(x, -rpm_max), rpm_max))
    assert all(math.isfinite(y) and abs(y) <= rpm_max for y in safe), safe
    return np.array(safe), frozenset(wrong)
