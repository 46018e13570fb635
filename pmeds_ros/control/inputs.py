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

    def usable(self) -> bool:
        """Return True when the estimate is flagged valid and every number is finite."""
        numbers = (self.heave, self.heave_rate, self.pitch, self.pitch_rate, self.roll,
                   self.roll_rate)
        return bool(self.valid and np.all(np.isfinite(self.gaps)) and
                    all(math.isfinite(x) for x in numbers))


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
        """Return True when a value arrived no longer than ``timeout`` before ``t``."""
        return self.stamp is not None and t - self.stamp <= timeout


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
        return {f'twists_{k}': v for k, v in self.__dict__.items()}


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
