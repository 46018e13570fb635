"""Lockstep of physics_sim and the nodes that answer its instants, as plain Python (no rclpy).

The world (physics_sim) publishes one control instant at a time and moves past it only once
every participant has answered it; docs/lockstep.md has the protocol and a timeline.

- :class:`WorldLock`: physics_sim's side: who takes part, who has answered, timeouts.
- :class:`InstantWait`: a participant's side: run the work of an instant once that instant's
  input has arrived (the supervisor waits for the gap estimate of its instant).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable

from pmeds_ros.timing import CLOCK_JUMP_BACK_S

#: The participant that answers each instant with its ``wheel_rpm/command`` (stamped with
#: that instant) rather than a DONE; the same string as ``pmeds_msgs/LockstepAck.COMMANDER``.
COMMANDER = 'wheel_rpm/command'
#: Answers of the current instant, in a row, that make a node that sent no READY a
#: participant: a commander at a lower rate than the instants never joins (it is not waited
#: for), one that answers every instant does.
JOIN_STREAK = 2
#: An input stamp this far behind the newest means a restarted clock.
CLOCK_JUMP_BACK_NS = round(CLOCK_JUMP_BACK_S * 1e9)


@dataclass
class WorldLock:
    """Which participants physics_sim waits for at each instant, and whether all answered.

    :param wait_for: participants that must send READY before the first instant.
    :param timeout_s: wall seconds a participant may take to answer an instant; then the
        world goes on without it (it joins again by answering).
    :param start_timeout_s: wall seconds to wait for the READY of ``wait_for``; then the
        world starts without those missing.
    :param created_wall_s: wall time of creation (the start timeout counts from it).
    """

    wait_for: Iterable[str]
    timeout_s: float
    start_timeout_s: float
    created_wall_s: float
    instant_ns: int = 0                        # newest instant published (0: not started)
    timeouts: int = 0                          # participants dropped for not answering
    last_dropped: tuple[str, ...] = ()
    joined: dict[str, int] = field(default_factory=dict)   # name -> newest instant answered
    ready: dict[str, bool] = field(default_factory=dict)   # READY seen: answers each instant?
    ready_wall_s: dict[str, float] = field(default_factory=dict)   # name -> its latest READY
    #: name -> the participants its latest READY says it heard (only nodes that list them)
    heard: dict[str, frozenset[str]] = field(default_factory=dict)
    all_ready_wall_s: float | None = None     # when the last of wait_for first said READY
    _streak: dict[str, tuple[int, int]] = field(default_factory=dict)
    _previous_ns: int = 0
    _published_wall_s: float = 0.0

    def __post_init__(self) -> None:
        self.wait_for = tuple(self.wait_for)
        if not self.timeout_s > 0.0 or not self.start_timeout_s >= 0.0:
            raise ValueError('lockstep timeouts must be positive')

    @property
    def started(self) -> bool:
        """True once the first instant was published."""
        return self.instant_ns > 0

    def on_ready(self, name: str, answers_each_instant: bool, wall_s: float,
                 heard: Iterable[str] | None = None) -> None:
        """Note a participant's READY at ``wall_s`` (ignored once the world runs).

        :param heard: the participants whose READY it heard, from a node that records the
            others (None: a node that does not list them).
        """
        if self.started:
            return                                   # it joins by answering
        self.ready[name] = bool(answers_each_instant)
        self.ready_wall_s[name] = float(wall_s)
        if heard is not None:
            self.heard[name] = frozenset(heard)
        if self.all_ready_wall_s is None and not self.missing():
            self.all_ready_wall_s = float(wall_s)

    def missing(self) -> list[str]:
        """Return the participants of ``wait_for`` that have not sent READY."""
        return [name for name in self.wait_for if name not in self.ready]

    def may_start(self, wall_s: float) -> bool:
        """Return True when the first instant may be published (all READY, or timed out).

        Each of ``wait_for`` must say READY again once all have said it: a READY says that
        the node has matched the publishers it knows, and one said before the last node came
        up (a recorder that did not yet know the supervisor) missed that node's first
        messages.  READY is repeated every 0.1 s, so this costs one period.  That was not
        always enough on a loaded machine (the recorder discovered the supervisor 2 s after
        it came up), so a node that records the others also names whom it has heard, and the
        world waits until it names every other node that said READY.
        """
        if wall_s - self.created_wall_s > self.start_timeout_s:
            return True
        if self.missing():
            return False
        if any(set(self.ready) - {name} - heard for name, heard in self.heard.items()):
            return False
        since = self.all_ready_wall_s
        return since is None or all(self.ready_wall_s[n] > since for n in self.wait_for)

    def published(self, instant_ns: int, wall_s: float) -> None:
        """Note that ``instant_ns`` was published at ``wall_s``; READY answerers join now."""
        if not self.started:
            self.joined.update({n: 0 for n, answers in self.ready.items() if answers})
        self._previous_ns, self.instant_ns = self.instant_ns, int(instant_ns)
        self._published_wall_s = float(wall_s)

    def on_answer(self, name: str, stamp_ns: int) -> None:
        """Note that ``name`` finished the instant ``stamp_ns`` (a DONE, or a command)."""
        if stamp_ns <= 0 or stamp_ns > self.instant_ns:
            return                                   # not an instant of this world
        if name in self.joined:
            self.joined[name] = max(self.joined[name], int(stamp_ns))
            return
        if stamp_ns != self.instant_ns:
            self._streak.pop(name, None)
            return
        last, count = self._streak.get(name, (0, 0))
        if stamp_ns == last:
            return                                   # the same instant answered twice
        count = count + 1 if last == self._previous_ns else 1
        if count >= JOIN_STREAK:
            self._streak.pop(name, None)
            self.joined[name] = int(stamp_ns)
        else:
            self._streak[name] = (int(stamp_ns), count)

    def waiting_for(self) -> list[str]:
        """Return the joined participants that have not answered the current instant."""
        return [n for n, answered in self.joined.items() if answered < self.instant_ns]

    def may_advance(self, wall_s: float) -> bool:
        """Return True when every participant answered the current instant, or timed out.

        A participant silent for ``timeout_s`` is dropped (counted in :attr:`timeouts`, named
        in :attr:`last_dropped`) and the world goes on without it.
        """
        late = self.waiting_for()
        if not late:
            return True
        if wall_s - self._published_wall_s <= self.timeout_s:
            return False
        for name in late:
            del self.joined[name]
        self.timeouts += len(late)
        self.last_dropped = tuple(late)
        return True


class InstantWait:
    """A participant's wait for the input of an instant before doing that instant's work.

    The supervisor's control step of sim instant ``t`` waits for the gap estimate stamped
    ``t``, so that it is computed from that instant's sensor data whatever the order in which
    the clock and the estimate arrive.  A wait longer than ``wait_s`` (wall) gives up and the
    step runs without; from then on the input is not waited for until it arrives for the
    instant at hand again (a dead estimator costs one wait, not one per instant).

    :param wait_s: longest wall wait per instant (0: never wait).
    :param waiting: whether to wait from the start (else once an input has come in time).
    """

    def __init__(self, wait_s: float, waiting: bool = True) -> None:
        self.wait_s = float(wait_s)
        self.due_ns: int | None = None       # the instant whose work waits
        self._due_wall_s = 0.0
        self.input_ns = 0                    # stamp of the newest input
        self.waiting = waiting               # whether the input is waited for now
        self.gave_up = 0
        self.taken_ns = 0                    # the instant whose work ran last

    def engage(self) -> None:
        """Wait for the input from now on (a world that starts in lockstep)."""
        self.waiting = True

    def input(self, stamp_ns: int) -> None:
        """Note an input stamped ``stamp_ns`` (one from far back: the clock was restarted)."""
        stamp_ns = int(stamp_ns)
        back = stamp_ns < self.input_ns - CLOCK_JUMP_BACK_NS
        self.input_ns = stamp_ns if back else max(self.input_ns, stamp_ns)
        if stamp_ns >= self.taken_ns or back:
            self.waiting = True                  # it keeps up again: wait for it

    def due(self, instant_ns: int, wall_s: float) -> None:
        """Note that the work of an instant has fallen due; a newer one replaces an older.

        An instant whose work already ran, or older, is not due again, unless it is from far
        back: the clock was restarted and the instants of the new time line are all due.
        """
        instant_ns = int(instant_ns)
        if self._restarted(instant_ns):
            self.taken_ns, self.due_ns = 0, None
            if self.input_ns > instant_ns + CLOCK_JUMP_BACK_NS:
                self.input_ns = 0                # the input is of the old time line too
        if instant_ns <= self.taken_ns or (self.due_ns is not None and
                                           instant_ns <= self.due_ns):
            return
        self.due_ns = instant_ns
        self._due_wall_s = float(wall_s)

    def ran(self, instant_ns: int) -> None:
        """Note work done for ``instant_ns`` outside :meth:`take` (an e-stop steps at once)."""
        instant_ns = int(instant_ns)
        if self._restarted(instant_ns):
            self.taken_ns, self.due_ns = instant_ns, None
        else:
            self.taken_ns = max(self.taken_ns, instant_ns)
        if self.due_ns is not None and self.due_ns <= self.taken_ns:
            self.due_ns = None

    def _restarted(self, instant_ns: int) -> bool:
        newest = max(self.taken_ns, self.due_ns or 0)
        return instant_ns < newest - CLOCK_JUMP_BACK_NS

    def take(self, wall_s: float) -> int | None:
        """Return the instant whose work should run now (and forget it), or None to wait."""
        if self.due_ns is None:
            return None
        if self.input_ns < self.due_ns and self.waiting and self.wait_s > 0.0:
            if wall_s - self._due_wall_s <= self.wait_s:
                return None
            self.waiting = False
            self.gave_up += 1
        due, self.due_ns = self.due_ns, None
        self.taken_ns = due
        return due
