"""Jerk-limited shaping of a target (speed or yaw rate) toward a goal.

The shaped reference moves toward the goal with its rate (acceleration) bounded by one limit
while speeding up and another while braking, and the rate's own change bounded by the jerk
limit.  The rate is tapered as the goal nears (``a <= sqrt(2 j |e|)``) so the reference arrives
without overshoot; that taper is the classic time-optimal jerk-limited approach.

:meth:`ShapedTarget.govern` is a reference governor on top: the reference never runs more than
a lead ahead of what the car does (a target the thrust cannot reach is not chased, so nothing
winds up), and while the goal lowers the magnitude it never lies beyond the measured value (a
stop never asks the car to speed up; docs/control.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: Share of the jerk limit the arrival taper plans with (the rest absorbs discretisation).
TAPER_JERK_SHARE = 0.8
#: A lowered goal moves the reference to the car only when the car is this much slower (m/s
#: or rad/s) and the reference is not yet on its way down: closer, or later in a braking,
#: the car's ripple about it ratcheted the reference down and rocked the chassis at the end
#: of the stop (gaps 1.2 mm off hover 1.2 s after it, against 0.4 mm and 0.4 s).
GOVERN_MARGIN = 0.03


@dataclass
class ShapedTarget:
    """A reference value and its rate, shaped toward a goal under rate and jerk limits.

    :param accel_max: rate limit while |value| grows (speeding up), units/s.
    :param decel_max: rate limit while |value| shrinks or changes sign (braking), units/s.
    :param jerk_max: limit on the change of the rate while speeding up, units/s^2.
    :param brake_jerk_max: the same while braking (None: ``jerk_max``).
    :param stop_jerk_max: the same while the rate still points away from the goal (a goal
        lowered while speeding up: the rise stops this fast; None: as while braking).
    :param bound: the value never leaves [-bound, bound] (a jerk-limited reversal would
        otherwise carry it slightly past an old goal).
    """

    accel_max: float
    decel_max: float
    jerk_max: float
    bound: float = math.inf
    brake_jerk_max: float | None = None
    stop_jerk_max: float | None = None
    value: float = 0.0
    rate: float = 0.0

    def reset(self, value: float = 0.0) -> None:
        """Jump to ``value`` at rest (used when a loop is (re)engaged)."""
        self.value = float(value)
        self.rate = 0.0

    def _speeding_up(self, goal: float) -> bool:
        return goal * self.value >= 0.0 and abs(goal) > abs(self.value)

    def lowering(self, goal: float) -> bool:
        """Return whether ``goal`` lowers the reference's magnitude (or reverses it)."""
        return abs(goal) < abs(self.value) or goal * self.value < 0.0

    def govern(self, measured: float, lead_max: float, goal: float) -> bool:
        """Keep the reference near what the car does; return whether it was moved.

        :param measured: the measured value (speed or yaw rate).
        :param lead_max: the reference is never further than this from ``measured``.
        :param goal: the goal of this step's :meth:`step`; while it lowers the magnitude
            (:meth:`lowering`) the reference never lies further from the goal than
            ``measured`` does (on the same side).
        """
        value = self.value
        lowering = self.lowering(goal)
        if lowering:
            away, car = value - goal, measured - goal
            if away * car > 0.0 and abs(away) > abs(car) + GOVERN_MARGIN \
                    and self.rate * away >= 0.0:
                # A car slower than its reference (a turn took the thrust, or it was still
                # accelerating) brakes from where it is, not from where it was meant to be;
                # with no more rate than the taper allows from there (else the reference
                # would reach the goal at speed and stop dead, the car swinging past).
                self.value = measured
                jerk = self.brake_jerk_max or self.jerk_max
                taper = math.sqrt(2.0 * TAPER_JERK_SHARE * jerk * abs(car))
                self.rate = math.copysign(min(abs(self.rate), taper), self.rate)
                return True
        lead = value - measured
        if lowering and lead * (value - goal) < 0.0:
            # Braking toward a lower goal, a car that runs on is braked on; a reference
            # pulled up to it would ask for less.
            return abs(lead) > lead_max
        if abs(lead) > lead_max:
            # Held at the lead with its rate kept: the rate is the loop's feedforward, and the
            # reference goes on from here once the car follows again (no overshoot then).
            held = measured + math.copysign(lead_max, lead)
            if goal * (measured - goal) > 0.0 and (held - goal) * (measured - goal) > 0.0:
                # A car past a non-zero goal is not followed there: pulled up to it, the
                # reference passed the goal and the loop stopped braking (a full-size turn
                # overshooting 0.15 rad/s took its reference to 0.5 rad/s, the bound).  A
                # car still moving on a goal of 0 is followed as before: held at 0, the
                # full-size car braked past 0 and touched down rolling back at 0.39 m/s.
                held = goal
            self.value = min(max(held, -self.bound), self.bound)
            return True
        return False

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
        if not speeding_up and self.stop_jerk_max is not None \
                and self.rate * (goal - self.value) < 0.0:
            jerk = max(jerk, self.stop_jerk_max)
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
