"""The scenario sequencer: what to command now, from sim time and the observed state (no rclpy).

The caller (the ``scenario`` tool, or a test) calls :meth:`Sequencer.update` with the time and
what it last saw (mode, speed, heave); the sequencer answers with the twist and rpm to publish,
the service calls to make, and whether the scenario is finished or failed.  Service answers
come back through :meth:`Sequencer.answer`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import sys
import time
from typing import Any, Mapping

import numpy as np

from pmeds_ros.conventions import N_WHEELS
from pmeds_ros.tools.scenario_steps import MODES, Scenario, Step

_MODE_NAMES = {v: k for k, v in MODES.items()}
RETRY_PERIOD_S = 0.5     # between requests of a refused service step with retry_for


@dataclass
class Observed:
    """The latest state seen on the car's topics (None: nothing seen yet)."""

    mode: int | None = None
    speed: float | None = None     # odom twist.linear.x, m/s
    heave: float | None = None     # gap at the chassis centre, m
    faults: tuple[str, ...] = ()   # the supervisor's active faults

    def describe(self) -> str:
        """Return the state for a failure message."""
        mode = 'none' if self.mode is None else _MODE_NAMES.get(self.mode, str(self.mode))
        speed = 'none' if self.speed is None else f'{self.speed:.3f} m/s'
        heave = 'none' if self.heave is None else f'{self.heave * 1e3:.2f} mm'
        return f'mode {mode}, speed {speed}, heave {heave}'


@dataclass(frozen=True)
class Call:
    """A service call to make: ``levitate`` (SetBool with ``value``) or ``estop`` (Trigger)."""

    id: int
    service: str
    value: bool | None = None


@dataclass
class Output:
    """What to do now."""

    twist: tuple[float, float] | None      # (linear.x, angular.z) to publish, or nothing
    rpm: np.ndarray | None                 # four signed rpm for wheel_rpm/command, or nothing
    calls: list[Call] = field(default_factory=list)
    faults: list[Mapping[str, Any]] = field(default_factory=list)   # fault.* to set now
    step: int = 0                          # index of the current step (len(steps) when done)
    label: str = ''
    fraction: float = 0.0                  # progress, 0..1
    done: bool = False
    failure: str | None = None


def holds(conditions: Mapping[str, Any], seen: Observed) -> bool:
    """Return True when every condition holds for what was seen (unknown values never do)."""
    for key, want in conditions.items():
        if key in ('mode', 'mode_not'):
            if seen.mode is None or (seen.mode in want) != (key == 'mode'):
                return False
            continue
        value = seen.heave if key.startswith('heave') else seen.speed
        if value is None:
            return False
        if key == 'abs_speed_le':
            value = abs(value)
        if (value < want) if key.endswith('_ge') else (value > want):
            return False
    return True


class Sequencer:
    """Step through a scenario as time passes.

    :param scenario: the parsed scenario.
    """

    def __init__(self, scenario: Scenario) -> None:
        self.steps = scenario.steps
        self.abort_on = scenario.abort_on
        self.fault_events = scenario.faults
        self._faults_sent = 0
        self.index = 0
        self.start: float | None = None
        self.twist: tuple[float, float] | None = None
        self.rpm: np.ndarray | None = None
        self.failure: str | None = None
        self._next_id = 1
        self._pending: int | None = None
        self._answers: dict[int, tuple[bool, str]] = {}
        self._rpm_from: np.ndarray | None = None
        self._retry_at = 0.0

    @property
    def done(self) -> bool:
        """True once every step has finished (and none failed)."""
        return self.failure is None and self.index >= len(self.steps)

    def answer(self, call_id: int, success: bool, message: str = '') -> None:
        """Report the service's answer to a call made earlier."""
        self._answers[call_id] = (bool(success), str(message))

    def _fail(self, step: Step, text: str) -> None:
        self.failure = f'step {self.index + 1} ({step.label}): {text}'

    def _advance(self, t: float) -> None:
        self.index += 1
        self.start = t
        self._pending = None
        self._retry_at = 0.0
        self._rpm_from = None

    def _rpm_at(self, step: Step, elapsed: float) -> np.ndarray:
        if self._rpm_from is None:
            self._rpm_from = self.rpm.copy() if self.rpm is not None else np.zeros(N_WHEELS)
        values = step.rpm_values.copy()
        if np.isnan(values[0]).any():              # `to`: ramp from the rpm held at the start
            values[0] = self._rpm_from
        t = min(max(elapsed, 0.0), float(step.rpm_times[-1]))
        return np.array([np.interp(t, step.rpm_times, values[:, w]) for w in range(N_WHEELS)])

    def _call(self, step: Step, calls: list[Call], elapsed: float) -> bool:
        """Make the step's call; return True when it was answered yes.

        A refused call is made again every ``RETRY_PERIOD_S`` while the step is younger than
        its ``retry_for`` (a supervisor refuses lift-off until its inputs are fresh).
        """
        if self._pending is None:
            if elapsed < self._retry_at:
                return False
            self._pending = self._next_id
            self._next_id += 1
            service = 'levitate' if step.kind == 'levitate' else 'estop'
            calls.append(Call(self._pending, service, step.value if service == 'levitate'
                              else None))
            return False
        if self._pending not in self._answers:
            return False
        success, message = self._answers.pop(self._pending)
        if not success:
            if elapsed + RETRY_PERIOD_S <= step.retry_for:
                self._pending = None
                self._retry_at = elapsed + RETRY_PERIOD_S
                return False
            self._fail(step, f'the supervisor refused: {message or "no reason given"}')
            return False
        if step.kind == 'estop' or step.value is False:
            self.twist = None                       # landing or stopped: no more targets
        return True

    def _step_finished(self, step: Step, elapsed: float, seen: Observed,
                       calls: list[Call], t: float) -> bool:
        if step.kind in ('levitate', 'estop'):
            return self._call(step, calls, elapsed)
        if step.kind == 'twist':
            self.twist = step.value
        if step.kind == 'rpm':
            self.rpm = self._rpm_at(step, elapsed)
        if step.duration is not None:
            return elapsed >= step.duration
        if holds(step.until, seen):
            return True
        if elapsed >= step.timeout:
            self._fail(step, f'not reached within {step.timeout:g} s; last seen '
                       f'{seen.describe()}')
        return False

    def update(self, t: float, seen: Observed) -> Output:
        """Advance to time ``t`` (s, sim time) given what was seen; return what to do now."""
        calls: list[Call] = []
        self._check_abort(seen)
        while self.failure is None and self.index < len(self.steps):
            step = self.steps[self.index]
            if self.start is None:
                self.start = t
            if not self._step_finished(step, t - self.start, seen, calls, t):
                break
            self._advance(t)
        faults = []
        events = self.fault_events
        while (self.failure is None and self._faults_sent < len(events)
               and events[self._faults_sent].at_s <= t + 1e-9):
            faults.append(events[self._faults_sent].values)
            self._faults_sent += 1
        return Output(twist=self.twist, rpm=None if self.rpm is None else self.rpm.copy(),
                      calls=calls, faults=faults, step=self.index, label=self._label(),
                      fraction=self._fraction(t), done=self.done, failure=self.failure)

    def _check_abort(self, seen: Observed) -> None:
        """Fail at once in an abort mode, unless the current step waits for that mode."""
        if self.failure is not None or self.index >= len(self.steps):
            return
        if seen.mode is None or seen.mode not in self.abort_on:
            return
        step = self.steps[self.index]
        if step.until and seen.mode in step.until.get('mode', ()):
            return
        faults = ', '.join(seen.faults) or 'none reported'
        self._fail(step, f'the supervisor went to {_MODE_NAMES.get(seen.mode, seen.mode)} '
                   f'(faults: {faults})')

    def _label(self) -> str:
        if self.index >= len(self.steps):
            return 'done'
        return self.steps[self.index].label

    def _fraction(self, t: float) -> float:
        if not self.steps:
            return 1.0
        within = 0.0
        if self.index < len(self.steps) and self.start is not None:
            step = self.steps[self.index]
            span = step.duration if step.duration is not None else step.timeout
            within = min(1.0, (t - self.start) / span) if span else 0.0
        return min(1.0, (self.index + within) / len(self.steps))


def progress_line(out: Output, t: float, total: int, width: int = 30) -> str:
    """Return a plain-text progress bar for stderr."""
    filled = int(round(out.fraction * width))
    bar = '#' * filled + '.' * (width - filled)
    step = min(out.step + 1, total)
    return f'[{bar}] {out.fraction * 100:5.1f}%  t={t:7.2f} s  step {step}/{total}: {out.label}'


class Progress:
    """A plain-text progress bar on stderr (redrawn in place on a terminal)."""

    def __init__(self, total: int, stream=sys.stderr) -> None:
        self.total = total
        self.stream = stream
        self.tty = stream.isatty()
        self.last_wall = 0.0
        self.last_step = -1
        self.last_line = ''

    def show(self, out: Output, t: float, force: bool = False) -> None:
        """Draw the bar (at most 4 times a second, and at every new step)."""
        now = time.monotonic()
        if not (force or out.step != self.last_step or now - self.last_wall > 0.25):
            return
        line = progress_line(out, t, self.total)
        if self.tty:
            self.stream.write('\r' + line.ljust(100)[:100])
        elif (force or out.step != self.last_step) and line != self.last_line:
            self.stream.write(line + '\n')
            self.last_line = line
        self.stream.flush()
        self.last_wall, self.last_step = now, out.step

    def end(self) -> None:
        """Finish the bar's line."""
        if self.tty:
            self.stream.write('\n')
            self.stream.flush()
