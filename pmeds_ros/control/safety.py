"""Fault detection of the supervisor: stale or invalid inputs, stuck wheels, controller alarms."""

from __future__ import annotations

import math
from collections import deque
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
    :param rpm_lag_max: in flight, largest tolerated distance of a measured rpm from the
        commands the motor may still be following (:class:`CommandHistory`), rpm.
    :param rpm_lag_time: how long that distance may last, s.
    :param rpm_fall_max: in flight, largest tolerated distance from those commands of a
        wheel whose rpm moves further away from them, rpm.
    :param rpm_fall_rate: how fast (rpm/s) a wheel must move away to count as falling.
    :param rpm_fall_time: how long a wheel may fall away, s.
    """

    gap_timeout: float
    odom_timeout: float
    rpm_timeout: float
    rpm_error_max: float
    rpm_error_time: float
    gap_invalid_time: float = 0.0
    rpm_lag_max: float = math.inf
    rpm_lag_time: float = 0.0
    rpm_fall_max: float = math.inf
    rpm_fall_rate: float = math.inf
    rpm_fall_time: float = 0.0
    invalid_since: float = math.nan
    error_since: np.ndarray = field(default_factory=lambda: np.full(4, np.nan))
    lag_since: np.ndarray = field(default_factory=lambda: np.full(4, np.nan))
    fall_since: np.ndarray = field(default_factory=lambda: np.full(4, np.nan))
    #: Wheels found not following their commands (latched until :meth:`clear`).
    stuck: np.ndarray = field(default_factory=lambda: np.zeros(4, dtype=bool))
    #: Per wheel, the largest distance of a measured rpm from the commands it may be
    #: following (``rpm_lag_max``'s measure) held for ``rpm_lag_time``, and of one moving
    #: away from them (``rpm_fall_max``'s) held for ``rpm_fall_time``, in flight since
    #: :meth:`reset_peaks`: how close a flight came to those limits (diagnostics), rpm.
    lag_peak: SustainedPeak | None = None
    fall_peak: SustainedPeak | None = None
    #: Per wheel, the fault text of its controller's alarm as first named ('' none): one
    #: text per wheel however the reported figures move (latched until :meth:`clear`).
    alarm_named: list[str] = field(default_factory=lambda: [''] * 4)

    def __post_init__(self) -> None:
        # New, or carried over by ``dataclasses.replace`` with new limits (the peaks kept).
        if self.lag_peak is None:
            self.lag_peak = SustainedPeak(self.rpm_lag_time)
            self.fall_peak = SustainedPeak(self.rpm_fall_time)
        self.lag_peak.duration, self.fall_peak.duration = self.rpm_lag_time, self.rpm_fall_time

    def clear(self) -> None:
        """Forget the timers, the stuck wheels and the named alarms (fault cleared)."""
        self.reset()
        self.reset_peaks()
        self.stuck[:] = False
        self.alarm_named[:] = [''] * 4

    def reset_peaks(self) -> None:
        """Start the lag and fall peaks afresh (a new flight)."""
        self.lag_peak.reset()
        self.fall_peak.reset()

    def reset(self) -> None:
        """Forget running timers."""
        self.error_since[:] = np.nan
        self.lag_since[:] = np.nan
        self.fall_since[:] = np.nan
        self.invalid_since = math.nan

    def check(self, t: float, gap: Stamped, odom: Stamped, measured: Stamped,
              command: np.ndarray, need_odom: bool,
              motor_alarms: Sequence[str] = (),
              followed: tuple[Sequence[float], Sequence[float]] | None = None,
              rates: Sequence[float] = (0.0,) * 4) -> list[str]:
        """Return the faults present at time ``t`` (empty list: healthy).

        :param t: now, s.
        :param gap: latest :class:`GapInput`.
        :param odom: latest (v_x, yaw_rate).
        :param measured: latest measured rpm (4,).
        :param command: the rpm commanded last step (4,).
        :param need_odom: whether odometry is required in the current mode.
        :param motor_alarms: per wheel (wheel order), why the motor driver has its controller
            in alarm ('' none; empty sequence: no driver reports them).
        :param followed: in flight, the lowest and highest command (4 each) of the window before
            the measurement was made (:meth:`CommandHistory.band`): a motor that follows
            stays within ``rpm_lag_max`` of it; None: no such check (lift-off, where a motor
            at its current limit falls behind its ramp, and the landing).
        :param rates: the measured rpm's rate of change (4,), rpm/s.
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
        rpm = np.asarray(measured.value, dtype=float).tolist()
        late = set(self._lasting(t, [abs(m - c) for m, c in zip(rpm, command.tolist())],
                                 self.rpm_error_max, self.rpm_error_time, self.error_since))
        if followed is None:
            self.lag_since[:] = np.nan
            self.fall_since[:] = np.nan
            if self.lag_peak.running:           # out of flight: a new series next time
                self.lag_peak.restart()
                self.fall_peak.restart()
        else:
            # A wheel falling behind (coasting, capped) is found within ~0.1 s, before the
            # others spent 0.2 s more pushing the car on against it (docs/faults.md).
            outside = [max(a - m, m - b, 0.0) if m == m else math.inf
                       for m, a, b in zip(rpm, *followed)]
            late.update(self._lasting(t, outside, self.rpm_lag_max, self.rpm_lag_time,
                                      self.lag_since))
            # One that moves further away from every command it may follow is found sooner:
            # a motor merely late moves toward them (docs/faults.md).
            falling = [d if (m < a and r <= -self.rpm_fall_rate)
                       or (m > b and r >= self.rpm_fall_rate) else 0.0
                       for d, m, a, b, r in zip(outside, rpm, *followed, rates)]
            late.update(self._lasting(t, falling, self.rpm_fall_max, self.rpm_fall_time,
                                      self.fall_since))
            self.lag_peak.add(t, outside)
            self.fall_peak.add(t, falling)
        for i in late:
            self.stuck[i] = True
        faults += [f'{WHEELS[i]} rpm far from command' for i in sorted(late)]
        return faults

    @staticmethod
    def _lasting(t: float, errors: list[float], limit: float, duration: float,
                 since: np.ndarray) -> list[int]:
        """Return the wheels whose error has been beyond ``limit`` for ``duration``."""
        out = []
        for i, error in enumerate(errors):
            if error <= limit:                    # NaN counts as bad
                since[i] = math.nan
                continue
            if math.isnan(since[i]):
                since[i] = t
            if t - since[i] >= duration:
                out.append(i)
        return out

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


class SustainedPeak:
    """Per wheel, the largest value a series held for ``duration`` seconds.

    The largest over time of each window's minimum: what a rule "beyond a limit for
    ``duration``" compares with its limit, so its margin.  A sliding-window minimum (a deque
    of increasing values) keeps it O(1) per sample.
    """

    def __init__(self, duration: float) -> None:
        self.duration = duration
        self.reset()

    def reset(self) -> None:
        """Forget every sample and the peaks."""
        self.peak = [0.0] * 4
        self.restart()

    def restart(self) -> None:
        """Forget the samples, keep the peaks: the next one starts a new series."""
        self._windows: list[deque[tuple[float, float]]] = [deque() for _ in range(4)]
        self._start: float | None = None

    @property
    def running(self) -> bool:
        """Whether a series has samples (since the last :meth:`restart`)."""
        return self._start is not None

    def add(self, t: float, values: Sequence[float]) -> None:
        """Take the four values of time ``t``."""
        if self._start is None or t < self._start:
            self.restart()
            self._start = t
        spans = t - self._start >= self.duration
        for i, value in enumerate(values):
            window = self._windows[i]
            while window and window[-1][1] >= value:
                window.pop()
            window.append((t, value))
            # The sample in force at the window's start counts (as in CommandHistory.band).
            while len(window) > 1 and window[1][0] <= t - self.duration:
                window.popleft()
            low = window[0][1]
            if spans and self.peak[i] < low < math.inf:
                self.peak[i] = low

    def largest(self) -> tuple[float, int]:
        """Return the largest peak and its wheel index."""
        i = max(range(4), key=self.peak.__getitem__)
        return self.peak[i], i


class CommandHistory:
    """The commands sent over the last ``keep_s`` seconds, for what a motor may still follow.

    A measurement made at time tau shows a motor that followed one of the commands of a
    window before tau (the command's way over DDS and CAN, a graph that lags): within the
    lowest and highest of them, whichever it is following.  Plain floats, newest first:
    the supervisor asks every step, and numpy on four values costs more than the scan.
    """

    def __init__(self, keep_s: float) -> None:
        self.keep_s = keep_s
        self._entries: deque[tuple[float, list[float]]] = deque()

    def clear(self) -> None:
        """Forget every command (a clock that jumped back)."""
        self._entries.clear()

    def add(self, t: float, command: np.ndarray) -> None:
        """Take the command (4,) sent at ``t``."""
        self._entries.append((t, np.asarray(command, dtype=float).tolist()))
        # keep one entry at or before t - keep_s: the command in force at the window's start
        while len(self._entries) > 1 and self._entries[1][0] <= t - self.keep_s:
            self._entries.popleft()

    def band(self, start: float, end: float) -> tuple[list[float], list[float]] | None:
        """Return the lowest and highest command (4 each) in force during [start, end].

        None when no command was in force then.
        """
        lo: list[float] | None = None
        hi: list[float] = []
        for t, command in reversed(self._entries):
            if t > end:
                continue
            if lo is None:
                lo, hi = list(command), list(command)
            else:
                for i, x in enumerate(command):
                    if x < lo[i]:
                        lo[i] = x
                    elif x > hi[i]:
                        hi[i] = x
            if t <= start:                     # the one in force at the window's start
                break
        return None if lo is None else (lo, hi)


def out_of_dead_band(wanted: float, last: float, step: float, band: float) -> float:
    """Return the command for ``wanted`` rpm that keeps out of (-band, band).

    Inside that band a VESC's speed loop does not regulate (below ``s_pid_min_erpm`` it
    shorts the phases), so a wheel commanded there drifts under the EDW's drag.  A wanted
    value inside the band is sent as the edge on ``last``'s side until it lies past the
    band's middle by a quarter of the band (the hysteresis keeps a wheel whose wanted rpm
    hovers near 0 from switching sides each step); then the command jumps to the far edge
    (the band costs no time).  Outside the band the slew-limited step from ``last``; from a
    ``last`` inside the band (a flight entered there), the plain slew-limited step.

    :param wanted: wanted rpm (it moves at most ``step`` a step, through the band too).
    :param last: the last command sent, rpm.
    :param step: largest change this step, rpm (``inf`` for none).
    :param band: the band's half width, rpm (0: no band).
    """
    near = min(max(wanted, last - step), last + step)
    if abs(last) < band:
        return near
    side = 1.0 if last > 0.0 else -1.0
    if side * near >= band:
        return near                                    # on last's side, outside the band
    if side * wanted > -0.25 * band:
        return side * band                             # inside: wait at the edge
    return -side * max(band, min(-side * wanted, band + step))      # across it


def final_clamp(command: np.ndarray, previous: np.ndarray, rpm_max: float,
                step: float, dead_band: float = 0.0) -> tuple[np.ndarray, frozenset[str]]:
    """Return the command made safe, and what was wrong with it (wheel_commands reasons).

    A NaN or infinite entry becomes 0 rpm; the change from ``previous`` is bounded by
    ``step`` (rpm, ``inf`` for none) and kept out of ``dead_band``
    (:func:`out_of_dead_band`); no entry leaves +-rpm_max (asserted).  What was wrong is
    judged on the wanted values, whether or not the slew limit alone would have caught it.

    :param command: (4,) wanted rpm.
    :param previous: (4,) last command sent.
    :param rpm_max: rpm limit.
    :param step: largest change per wheel this step, rpm.
    :param dead_band: half width of the controllers' unregulated band, rpm (0: none).
    """
    wanted = np.asarray(command, dtype=float).reshape(4).tolist()
    limited = math.isfinite(step)
    safe, wrong = [], set()
    for x, last in zip(wanted, np.asarray(previous, dtype=float).tolist()):
        if not abs(x) <= rpm_max:                       # NaN, infinite or too large
            wrong.add(value_reason(x, rpm_max))
            if not math.isfinite(x):
                x = 0.0
        if dead_band > 0.0:
            x = out_of_dead_band(x, last, step, dead_band)
        elif limited:
            x = min(max(x, last - step), last + step)
        safe.append(min(max(x, -rpm_max), rpm_max))
    assert all(math.isfinite(y) and abs(y) <= rpm_max for y in safe), safe
    return np.array(safe), frozenset(wrong)
