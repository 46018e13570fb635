"""Noticing a clock that runs backwards; stamps in seconds.

Under sim time a restarted simulator starts its clock again at 0; without sim time a stepped
system clock (NTP, a manual ``date``) does the same.  Stamps and arrival times from before
the jump then lie in the future, and "now minus then" stays negative: an old input looks
fresh for ever.  A core that keeps times asks :class:`BackwardJump` on every call and drops
what it holds from before the jump.
"""

from __future__ import annotations

import math

#: A step back larger than this is a jump (s).  One /clock publisher is monotonic; a stepped
#: system clock moves by much more; jitter of float seconds is far less.
CLOCK_JUMP_BACK_S = 0.1


def stamp_seconds(sec: int, nanosec: int) -> float:
    """Return a ``builtin_interfaces/Time`` stamp in seconds, as every core receives it.

    One formula everywhere: the in-process flight agrees with the graph to the last bit.
    """
    return sec + nanosec * 1e-9


class BackwardJump:
    """Watch one clock for steps back; count them."""

    def __init__(self, tolerance_s: float = CLOCK_JUMP_BACK_S) -> None:
        """Start with no time seen."""
        self.tolerance_s = tolerance_s
        self.latest = -math.inf
        self.count = 0

    def check(self, now_s: float) -> float:
        """Return how far the clock went back at ``now_s`` (0.0: it did not jump).

        After a jump ``now_s`` is the latest time: the clock's new time line.
        """
        if self.latest <= now_s < math.inf:     # the usual case: on, or the same time
            self.latest = now_s
            return 0.0
        if not math.isfinite(now_s):
            return 0.0
        back = self.latest - now_s
        if back > self.tolerance_s:
            self.count += 1
            self.latest = now_s
            return back
        self.latest = max(self.latest, now_s)
        return 0.0
