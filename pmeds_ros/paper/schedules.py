"""The paper's open-loop rpm schedules (Section 4) as functions of time.

Each schedule is a piecewise-linear rpm *magnitude* for the front and the rear wheel pairs;
:meth:`Schedule.rpm` turns it into the four signed wheel rpm of DESIGN §2 (front negative, rear
positive) through :data:`pmeds_ros.conventions.HOVER_SIGN`.

- ``4.1`` static suspension: all wheels 0 -> 4000 rpm at 200 rpm/s (600 rpm at 3 s).
- ``4.2`` acceleration and uniform speed: all 0 -> 3500 over 1-8 s, rear 3500 -> 3000 over
  9-10 s, rear 3000 -> 4000 over 13-14 s (cruise at front 3500 / rear 4000).
- ``4.3`` deceleration and braking: 4.2, then rear 4000 -> 4500 over 17-18 s and back to 3500
  over 22.5-23.5 s (static hover again).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pmeds_ros.conventions import FRONT_REAR, HOVER_SIGN


@dataclass(frozen=True)
class Schedule:
    """An open-loop schedule: front and rear rpm magnitudes linear between breakpoints."""

    name: str
    title: str
    duration_s: float
    front: tuple[tuple[float, float], ...]
    rear: tuple[tuple[float, float], ...]

    def magnitudes(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Return the front and rear rpm magnitudes at time(s) ``t`` (held outside the span).

        :param t: time in seconds from the start of the schedule, scalar or array.
        """
        t = np.asarray(t, dtype=float)
        front = np.interp(t, [p[0] for p in self.front], [p[1] for p in self.front])
        rear = np.interp(t, [p[0] for p in self.rear], [p[1] for p in self.rear])
        return front, rear

    def rpm(self, t: np.ndarray | float) -> np.ndarray:
        """Return the four signed wheel speeds (LF, RF, LR, RR, rpm) at time(s) ``t``.

        :param t: time in seconds, scalar or array of shape (T,).
        :returns: shape (4,) for a scalar ``t``, else (T, 4).
        """
        front, rear = self.magnitudes(t)
        is_front = FRONT_REAR > 0
        mag = np.where(is_front, front[..., None], rear[..., None])
        return HOVER_SIGN * mag


_ALL_UP_42 = ((0.0, 0.0), (1.0, 0.0), (8.0, 3500.0))

SCHEDULES: dict[str, Schedule] = {
    '4.1': Schedule(
        name='4.1', title='Static suspension: all wheels 0 -> 4000 rpm at 200 rpm/s',
        duration_s=22.0,
        front=((0.0, 0.0), (20.0, 4000.0)),
        rear=((0.0, 0.0), (20.0, 4000.0))),
    '4.2': Schedule(
        name='4.2', title='Acceleration and uniform speed: rear 3500 -> 3000 -> 4000 rpm',
        duration_s=17.0,
        front=_ALL_UP_42,
        rear=_ALL_UP_42 + ((9.0, 3500.0), (10.0, 3000.0), (13.0, 3000.0), (14.0, 4000.0))),
    '4.3': Schedule(
        name='4.3', title='Deceleration and braking: rear 4000 -> 4500 -> 3500 rpm',
        duration_s=27.0,
        front=_ALL_UP_42,
        rear=_ALL_UP_42 + ((9.0, 3500.0), (10.0, 3000.0), (13.0, 3000.0), (14.0, 4000.0),
                           (17.0, 4000.0), (18.0, 4500.0), (22.5, 4500.0), (23.5, 3500.0))),
}


def get_schedule(name: str) -> Schedule:
    """Return the schedule called ``name`` ('4.1', '4.2' or '4.3').

    :raises KeyError: with the known names, when ``name`` is not one of them.
    """
    try:
        return SCHEDULES[name]
    except KeyError:
        raise KeyError(f'unknown schedule {name!r}; known: {", ".join(SCHEDULES)}') from None
