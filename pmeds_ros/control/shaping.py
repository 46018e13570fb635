"""Jerk-limited shaping of a target (speed or yaw rate) toward a goal.

The shaped reference moves toward the goal with its rate (acceleration) bounded by one limit
while speeding up and another while braking, and the rate's own change bounded by the jerk
limit.  The rate is tapered as the goal nears (``a <= sqrt(2 j |e|)``) so the reference arrives
without overshoot; that taper is the classic time-optimal jerk-limited approach.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: Share of the jerk limit the arrival taper plans with (the rest absorbs discretisation).
TAPER_JERK_SHARE = 0.8


@dataclass
class ShapedTarget:
    """A reference value and its rate, shaped toward a goal under rate and jerk limits.

    :param accel_max: rate limit while |value| grows (speeding up), units/s.
    :param decel_max: rate limit while |value| shrinks or changes sign (braking), units/s.
    :param jerk_max: limit on the change of the rate while speeding up, units/s^2.
    :param brake_jerk_max: the same while braking (None: ``jerk_max``).
    :param bound: the value never leaves [-bound, bound] (a jerk-limited reversal would
        otherwise carry it slightly past an old goal).
    """

    accel_max: float
    decel_max: float
    jerk_max: float
    bound: float = math.inf
    brake_jerk_max: float | None = None
    value: float = 0.0
    rate: float = 0.0

    def reset(self, value: float = 0.0) -> None:
        """Jump to ``value`` at rest (used when a loop is (re)engaged)."""
        self.value = float(value)
        self.rate = 0.0

    def _speeding_up(self, goal: float) -> bool:
        return goal * self.value >= 0.0 and abs(goal) > abs(self.value)

    def step(self, goal: float, dt: float, decel_max: float | None = None) -> float:
        """Advance the reference by ``dt`` toward ``goal`` and return it.

        :param goal: wanted final value (already clipped to the allowed range).
        :param dt: time step, s (non-positive steps leave the state unchanged).
        :param decel_max: optional tighter or looser braking limit for this step (faults).
        :return: the new reference value.
        """
        if dt <= 0.0 or not math.isfinite(goal):
            return self.value
        speeding_up = self._speeding_up(goal)
        limit = self.accel_max if speeding_up else (
            self.decel_max if decel_max is None else decel_max)
        jerk = self.jerk_max if speeding_up or self.brake_jerk_max is None \
            else self.brake_jerk_max
        # Rate that can still be tapered to zero before the goal: planned with 80 % of the
        # jerk limit and one step of look-ahead, so that the discrete follower keeps up.
        error = goal - self.value
        ahead = error - self.rate * dt
        if ahead * error <= 0.0:
            ahead = 0.0
        taper = math.sqrt(2.0 * TAPER_JERK_SHARE * jerk * abs(ahead))
        wanted = math.copysign(min(limit, taper), error)
        max_change = jerk * dt
        self.rate += min(max(wanted - self.rate, -max_change), max_change)
        new_value = self.value + self.rate * dt
        # Arrive exactly on the goal instead of dithering around it (the taper makes the
        # remaining rate tiny by then).
        if (goal - self.value) * (goal - new_value) <= 0.0:
            new_value, self.rate = goal, 0.0
        if abs(new_value) > self.bound:
            new_value, self.rate = math.copysign(self.bound, new_value), 0.0
        self.value = new_value
        return self.value
