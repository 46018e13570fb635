"""Group the four height sensors' readings into update cycles, on the readings' own stamps.

An update wants one reading of every live sensor.  Readings queue per sensor, so a burst that
an executor hands over one topic at a time (all of ``height/left_front`` first, then the next)
still pairs up in stamp order.  A sensor that stops is waited for until it is silent: its
newest stamp trails the newest of all by the timeout.  So when a sensor dies the estimate
stalls for up to one timeout and then catches up with the queued cycles; waiting less would
split the bursts of a late executor (up to the subscription's queue depth, 5 readings for
sensor-data QoS) into one-sensor updates.  A sensor whose readings arrived after the others
had gone on without it is caught up at the next cycle (all its readings up to the cycle's
time are taken together), so it does not stay behind the others for good.  While the
readings arrive late (their stamps trail the node clock by more than the timeout: a backlog
is being drained), a laggard is waited for longer, ``backlog_timeout_s``: its readings are
most likely still in transit, not lost.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Generic, TypeVar

from pmeds_ros.conventions import N_WHEELS

R = TypeVar('R')


class SensorCycles(Generic[R]):
    """Per-sensor queues of readings, taken one cycle (the oldest of each) at a time."""

    def __init__(self, timeout_s: float, max_queued: int = 64,
                 backlog_timeout_s: float | None = None) -> None:
        """Create empty queues.

        :param timeout_s: a sensor whose newest stamp trails the newest of all by more than
            this is silent and not waited for.
        :param backlog_timeout_s: the same while the readings arrive late (default: the
            timeout).
        :param max_queued: bound of each queue (the oldest reading goes first); only stamps
            far apart or jumping could fill it before a laggard falls silent.
        """
        self.timeout_s = timeout_s
        self.backlog_timeout_s = max(timeout_s, backlog_timeout_s or timeout_s)
        self._wait_s = timeout_s                     # the timeout that applies now
        self.queues: list[deque[tuple[float, R]]] = [deque(maxlen=max_queued)
                                                     for _ in range(N_WHEELS)]
        self.last_stamp = [-math.inf] * N_WHEELS     # newest stamp of each sensor (s)
        self.data_time = -math.inf                   # newest stamp of any sensor (s)
        self._epoch = math.inf                       # first stamp: silence counts from it

    def add(self, sensor: int, reading: R, stamp_s: float, now_s: float | None = None) -> None:
        """Queue a reading stamped ``stamp_s``, received at ``now_s`` (same clock; optional)."""
        self.queues[sensor].append((stamp_s, reading))
        if math.isfinite(stamp_s):
            if now_s is not None:
                late = now_s - stamp_s > self.timeout_s
                self._wait_s = self.backlog_timeout_s if late else self.timeout_s
            # Comparisons, not min/max: this runs for every reading, and the builtins cost.
            if stamp_s < self._epoch:
                self._epoch = stamp_s
            if stamp_s > self.last_stamp[sensor]:
                self.last_stamp[sensor] = stamp_s
            if stamp_s > self.data_time:
                self.data_time = stamp_s

    def silent(self, sensor: int) -> bool:
        """Return True when ``sensor``'s newest stamp trails the newest of all by a timeout."""
        heard = self.last_stamp[sensor]
        if heard < self._epoch:
            heard = self._epoch
        return self.data_time - heard > self._wait_s

    def ready(self) -> bool:
        """Return True when every sensor that is not silent has a reading queued."""
        q = self.queues
        if q[0] and q[1] and q[2] and q[3]:        # the usual case, decided cheaply
            return True
        waiting = False
        for i in range(N_WHEELS):
            if q[i]:
                waiting = True
            elif not self.silent(i):
                return False
        return waiting

    def take(self) -> list[list[R]]:
        """Remove and return one cycle: per sensor its oldest queued reading (or none).

        A sensor that lags, its oldest reading older than another's, also gives every further
        reading up to the newest of the others' oldest, in stamp order.
        """
        cycle_time = -math.inf          # the newest of the finite oldest stamps
        for q in self.queues:
            if q:
                head = q[0][0]
                if head > cycle_time and math.isfinite(head):
                    cycle_time = head
        out: list[list[R]] = []
        for q in self.queues:
            taken = [q.popleft()[1]] if q else []
            while q and q[0][0] <= cycle_time:
                taken.append(q.popleft()[1])
            out.append(taken)
        return out
