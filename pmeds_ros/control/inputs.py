"""Timestamped supervisor inputs and the screening of incoming Twists."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class GapInput:
    """A gap estimate (the fields of ``pmeds_msgs/GapState``), SI units, REP-103 angles."""

    gaps: np.ndarray
    heave: float
    heave_rate: float = 0.0
    pitch: float = 0.0
    pitch_rate: float = 0.0
    roll: float = 0.0
    roll_rate: float = 0.0
    valid: bool = True

    def __init__(self, gaps: np.ndarray, heave: float, heave_rate: float = 0.0,
                 pitch: float = 0.0, pitch_rate: float = 0.0, roll: float = 0.0,
                 roll_rate: float = 0.0, valid: bool = True) -> None:
        # One per estimate, 200 Hz: filling __dict__ at once costs a fifth of the generated
        # frozen __init__ (eq, repr and frozenness stay as generated).
        self.__dict__.update(gaps=gaps, heave=heave, heave_rate=heave_rate, pitch=pitch,
                             pitch_rate=pitch_rate, roll=roll, roll_rate=roll_rate,
                             valid=valid)

    def usable(self) -> bool:
        """Return True when the estimate is flagged valid and every number is finite."""
        # Asked several times per supervisor step of one estimate (which is frozen, its gaps
        # never written): worked out once.
        known = self.__dict__.get('_usable')
        if known is None:
            numbers = (self.heave, self.heave_rate, self.pitch, self.pitch_rate, self.roll,
                       self.roll_rate, *np.asarray(self.gaps, dtype=float).tolist())
            known = self.__dict__['_usable'] = bool(self.valid) and \
                all(map(math.isfinite, numbers))
        return known


@dataclass
class Stamped:
    """The latest value of one input and the time it arrived (None: never)."""

    value: object = None
    stamp: float | None = None

    def set(self, t: float, value: object) -> None:
        """Store ``value`` received at time ``t``."""
        self.value = value
        self.stamp = t

    def fresh(self, t: float, timeout: float) -> bool:
        """Return True when a value arrived no longer than ``timeout`` before ``t``.

        A value from after ``t`` (a clock that went back) is not fresh: its age is unknown.
        """
        return self.stamp is not None and -1e-6 <= t - self.stamp <= timeout


class RpmTrend:
    """The measured wheel rpm with the time each was measured, and their rate of change.

    A measurement reaches the supervisor some time after it was made (CAN, DDS, a busy
    executor).  :meth:`ahead` carries a slowing wheel forward over that age; a wheel that
    speeds up, or has no trend yet, is taken as measured.
    """

    #: Shortest time between the two samples a rate is taken from (noise of close samples).
    BASELINE_S = 0.02

    def __init__(self) -> None:
        self.rpm: np.ndarray | None = None
        self.measured_at: float | None = None
        self.rate = np.zeros(4)               # rpm/s
        self._base: tuple[float, np.ndarray] | None = None

    def add(self, measured_at: float, rpm: np.ndarray) -> None:
        """Take one measurement of the four signed rpm, made at ``measured_at``."""
        rpm = np.asarray(rpm, dtype=float).reshape(4)
        if self._base is None or measured_at < self._base[0]:     # first, or a clock reset
            self._base, self.rate = (measured_at, rpm), np.zeros(4)
        elif measured_at - self._base[0] >= self.BASELINE_S:
            self.rate = (rpm - self._base[1]) / (measured_at - self._base[0])
            self._base = (measured_at, rpm)
        self.rpm, self.measured_at = rpm, measured_at

    def ahead(self, t: float, max_age: float) -> np.ndarray:
        """Return the rpm at ``t``: a slowing wheel moved on by its rate, not past 0 rpm.

        The age is clipped to ``[0, max_age]`` (a stamp from another clock cannot carry a
        wheel far).
        """
        if self.rpm is None or self.measured_at is None:
            raise ValueError('no measurement yet')
        age = min(max(t - self.measured_at, 0.0), max_age)
        sign = np.sign(self.rpm)
        decay = np.maximum(-sign * self.rate, 0.0)                # |rpm| per s, slowing only
        return sign * np.maximum(np.abs(self.rpm) - decay * age, 0.0)


@dataclass
class TwistCounters:
    """How many Twists were taken, clipped or ignored (for diagnostics)."""

    accepted: int = 0
    clipped: int = 0
    ignored_invalid: int = 0
    ignored_not_levitating: int = 0
    timeouts: int = 0

    def as_dict(self) -> dict[str, int]:
        """Return the counters under their diagnostic names."""
        return {'twists_accepted': self.accepted, 'twists_clipped': self.clipped,
                'twists_ignored_invalid': self.ignored_invalid,
                'twists_ignored_not_levitating': self.ignored_not_levitating,
                'twists_timeouts': self.timeouts}


@dataclass
class TwistScreen:
    """Screen Twists: refuse non-finite or absurd ones, clip the rest to the limits."""

    max_speed: float
    max_yaw_rate: float
    absurd_speed: float
    absurd_yaw_rate: float
    counters: TwistCounters = field(default_factory=TwistCounters)

    def screen(self, linear_x: float, angular_z: float) -> tuple[float, float] | None:
        """Return the (speed, yaw rate) goal for a Twist, or None when it must be ignored."""
        try:
            vx, wz = float(linear_x), float(angular_z)
        except (TypeError, ValueError):
            self.counters.ignored_invalid += 1
            return None
        if not (math.isfinite(vx) and math.isfinite(wz)) or abs(vx) > self.absurd_speed \
                or abs(wz) > self.absurd_yaw_rate:
            self.counters.ignored_invalid += 1
            return None
        goal = (min(max(vx, -self.max_speed), self.max_speed),
                min(max(wz, -self.max_yaw_rate), self.max_yaw_rate))
        if goal != (vx, wz):
            self.counters.clipped += 1
        self.counters.accepted += 1
        return goal
