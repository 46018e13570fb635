"""What the physics_sim node does around the car model, as plain Python (no rclpy).

- :data:`SIM_PARAMS`: the node's own parameters (pacing, publish rates, command timeout).
- :class:`CommandGate`: refuses bad wheel commands (the last valid one stays) and applies the
  motor controllers' own command timeout, in sim time.
- :class:`SimPacer`: how many fixed physics steps are due for a wall-clock instant at a
  real-time factor, with a bounded catch-up (overruns are counted, not chased forever).
- :func:`period_steps`: a publish rate as a whole number of physics steps.

The lockstep with the rest of the graph is :mod:`pmeds_ros.sim.lockstep` (docs/lockstep.md).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from pmeds_ros.conventions import N_WHEELS
from pmeds_ros.params import ParamSpec, view_type
from pmeds_ros.wheel_commands import REASONS, screen

TIMEOUT_ACTIONS = ('brake', 'coast')

SIM_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec('real_time_factor', 1.0, 'sim seconds per wall second (1 = wall clock, 10 = ten '
              'times faster; 0 = as fast as possible)', 0.0, 1000.0, dynamic_typing=True),
    ParamSpec('seed', 0, 'seed of the sensor noise (the physics itself is deterministic)',
              0, 2**31 - 1, read_only=True),
    ParamSpec('clock_rate_hz', 200.0, 'clock messages per sim second (at most one per physics '
              'step); at least the rate of the fastest timer of any use_sim_time node, whose '
              'periods should be multiples of its period', 1.0, 1e6, read_only=True),
    ParamSpec('odom_rate_hz', 100.0, 'odom rate (Hz of sim time)', 0.1, 1e6, read_only=True),
    ParamSpec('gap_truth_rate_hz', 100.0, 'sim/gap_truth rate (Hz of sim time)', 0.1, 1e6,
              read_only=True),
    ParamSpec('measured_rate_hz', 100.0, 'wheel_rpm/measured rate (Hz of sim time)', 0.1, 1e6,
              read_only=True),
    ParamSpec('joint_states_rate_hz', 100.0, 'joint_states rate (Hz of sim time)', 0.1, 1e6,
              read_only=True),
    ParamSpec('diagnostics_period_s', 0.5, 'wall seconds between diagnostics', 0.01, 60.0,
              read_only=True),
    ParamSpec('command_timeout_s', 0.5, 'sim seconds without a valid wheel_rpm/command after '
              'which the motors time out, as a VESC does', 0.001, 3600.0,
              old_names=('command_timeout',)),
    ParamSpec('timeout_action', 'brake', 'what timed-out motors do: brake to 0 rpm or coast',
              choices=TIMEOUT_ACTIONS),
    ParamSpec('tick_sim_period_s', 0.005, 'sim seconds between two pacing ticks (commands are '
              'taken between ticks); the wall period, this / real_time_factor, is kept within '
              '1-20 ms', 1e-4, 1.0, read_only=True),
    # CAN and the controllers run on the wall clock: the graph cannot hold them (lockstep) nor
    # speed them up (docs/lockstep.md, "CAN in the loop").
    ParamSpec('can_in_the_loop', False, 'each wheel\'s speed is taken from wheel_rpm/measured of '
              'a motor_driver (emulated VESCs on the virtual bus, or real ones on a bench) '
              'instead of the motor model; wheel_rpm/command is left to the motor_driver and '
              'wheel_rpm/measured and joint_states to it; needs lockstep:=false and '
              'real_time_factor 1 (the controllers run on the wall clock)', read_only=True),
    ParamSpec('lockstep', True, 'sim time advances past a control instant only once the graph '
              'has answered it (docs/lockstep.md): a run is then a pure function of its '
              'scenario, parameters and seed; false: a free-running clock paced by '
              'real_time_factor alone', read_only=True),
    # Long enough for a node stalled by a loaded machine (a drop changes the flight); a dead
    # node costs it once.
    ParamSpec('lockstep_timeout_s', 2.0, 'wall seconds a lockstep participant may take to '
              'answer an instant before the world goes on without it (counted and reported '
              'on diagnostics; it joins again by answering)', 0.01, 60.0),
    ParamSpec('lockstep_wait_for', '', 'comma-separated lockstep participants that must say '
              'READY before the first instant (bringup fills it in: gap_estimator, '
              'wheel_rpm/command for the supervisor, scenario); empty: start at once',
              read_only=True),
    ParamSpec('lockstep_start_timeout_s', 60.0, 'wall seconds to wait for the READY of '
              'lockstep_wait_for before the world starts without the missing ones', 0.0,
              3600.0, read_only=True),
    # Small on purpose: a long catch-up burst floods the nodes downstream with readings of
    # the past (the gap estimator then sees every sensor as stale); running slower is better.
    ParamSpec('max_lag_s', 0.02, 'wall seconds the simulation may fall behind its factor '
              'before the backlog is dropped (free-running: an overrun is counted; in '
              'lockstep the graph set the pace)', 0.001, 10.0),
)
#: Typed view of them: ``SimParams.of(values).real_time_factor``.
SimParams = view_type(SIM_PARAMS, 'SimParams')


MIN_TICK_S, MAX_TICK_S = 0.001, 0.020


def tick_period(sim_period_s: float, factor: float) -> float:
    """Return the wall period of the pacing timer: ``sim_period_s / factor`` within 1-20 ms.

    Each tick takes the commands that arrived since the last one, so its sim-time period is the
    command granularity; a shorter wall period than 1 ms costs more CPU (rclpy's executor)
    than it gives.  Factor 0 (as fast as possible) ticks back to back: the shortest period.

    :param sim_period_s: wanted sim seconds per tick.
    :param factor: real-time factor (0: as fast as possible).
    """
    if factor <= 0.0:
        return MIN_TICK_S
    return min(MAX_TICK_S, max(MIN_TICK_S, sim_period_s / factor))


def period_steps(rate_hz: float, physics_rate_hz: float) -> int:
    """Return a publish period in whole physics steps (at least one step).

    :param rate_hz: wanted rate (Hz of sim time).
    :param physics_rate_hz: physics step rate (Hz).
    """
    if not (rate_hz > 0.0 and physics_rate_hz > 0.0):
        raise ValueError(f'rates must be positive, got {rate_hz} and {physics_rate_hz}')
    return max(1, int(round(physics_rate_hz / rate_hz)))


class CommandGate:
    """The last valid wheel command and the motors' command timeout.

    Before the first valid command the motors are idle (released at 0 rpm).  A command with
    any NaN, infinite or out-of-range (|rpm| > limit) value is refused whole and counted; the
    last valid one stays.  When no valid command arrived for ``timeout_s`` of sim time the
    motors brake to 0 rpm or coast, as ``action`` says, until the next valid command.

    :param rpm_limit: the motors' rpm limit.
    :param timeout_s: command timeout (sim seconds).
    :param action: 'brake' or 'coast'.
    """

    def __init__(self, rpm_limit: float, timeout_s: float = 0.5,
                 action: str = 'brake') -> None:
        self.rpm_limit = float(rpm_limit)
        self.timeout_s = float(timeout_s)
        self.action = action
        self._check()
        self.rpm = np.zeros(N_WHEELS)
        self.last_valid_s: float | None = None
        self.accepted = 0
        self.refused = dict.fromkeys(REASONS, 0)

    def _check(self) -> None:
        if self.action not in TIMEOUT_ACTIONS:
            raise ValueError(f'timeout_action {self.action!r} is not one of '
                             f'{", ".join(TIMEOUT_ACTIONS)}')
        if not self.timeout_s > 0.0:
            raise ValueError(f'command_timeout_s must be positive, got {self.timeout_s}')

    def configure(self, timeout_s: float | None = None, action: str | None = None) -> None:
        """Change the timeout and/or the timeout action.

        :raises ValueError: for a bad value (nothing is changed then).
        """
        old = self.timeout_s, self.action
        self.timeout_s = old[0] if timeout_s is None else float(timeout_s)
        self.action = old[1] if action is None else action
        try:
            self._check()
        except ValueError:
            self.timeout_s, self.action = old
            raise

    @property
    def refused_total(self) -> int:
        """Number of commands refused so far."""
        return sum(self.refused.values())

    def offer(self, rpm: Sequence[float], now_s: float) -> str | None:
        """Take a command received at sim time ``now_s``; return why it was refused, or None."""
        screened = screen(rpm, self.rpm_limit)
        if screened.reason is not None:
            self.refused[screened.reason] += 1
            return screened.detail
        self.rpm = screened.rpm.copy()
        self.last_valid_s = float(now_s)
        self.accepted += 1
        return None

    def mode(self, now_s: float) -> str:
        """Return 'idle' (no command yet), 'active' or 'timed_out' at sim time ``now_s``."""
        if self.last_valid_s is None:
            return 'idle'
        if now_s - self.last_valid_s >= self.timeout_s:
            return 'timed_out'
        return 'active'

    def deadline_s(self) -> float | None:
        """Sim time at which the current command times out (None before the first one)."""
        return None if self.last_valid_s is None else self.last_valid_s + self.timeout_s

    def output(self, now_s: float) -> tuple[np.ndarray, bool]:
        """Return (rpm to command, whether the motors are released to coast) at ``now_s``."""
        mode = self.mode(now_s)
        if mode == 'active':
            return self.rpm, False
        if mode == 'idle':
            return np.zeros(N_WHEELS), True
        return np.zeros(N_WHEELS), self.action == 'coast'


#: Steps counted as due before their exact wall instant (float rounding of the wall clock).
PACE_SLACK_STEPS = 1e-3


class SimPacer:
    """Fixed physics steps due at wall-clock instants, for a real-time factor.

    Sim time runs ``factor`` times as fast as the wall clock from an anchor; a factor of 0
    means as fast as possible (``due`` then offers ``burst_steps`` each time).  When the
    backlog exceeds ``max_lag_s`` of wall time the pacer drops it, counts an overrun and the
    lost sim time, and carries on from now: the simulation then runs slower than asked but
    never tries to catch up in one long burst.

    :param step_s: physics step (s).
    :param factor: real-time factor (>= 0).
    :param max_lag_s: tolerated backlog (wall s).
    :param wall_now: wall time of the start (s, any monotonic clock).
    :param burst_steps: steps offered per call in as-fast-as-possible mode (the caller's own
        wall budget per call usually ends the burst first).
    """

    def __init__(self, step_s: float, factor: float, max_lag_s: float, wall_now: float,
                 burst_steps: int = 10_000) -> None:
        if not step_s > 0.0:
            raise ValueError(f'step must be positive, got {step_s}')
        self.step_s = float(step_s)
        self.max_lag_s = float(max_lag_s)
        self.burst_steps = int(burst_steps)
        self.steps = 0
        self.overruns = 0
        self.lost_sim_s = 0.0
        self.factor = 0.0
        self.set_factor(factor, wall_now)

    def set_factor(self, factor: float, wall_now: float) -> None:
        """Change the real-time factor from ``wall_now`` on (no jump in sim time)."""
        if not (math.isfinite(factor) and factor >= 0.0):
            raise ValueError(f'real_time_factor must be >= 0, got {factor}')
        self.factor = float(factor)
        self._anchor_wall = float(wall_now)
        self._anchor_steps = self.steps

    def behind(self, wall_now: float) -> int:
        """Return how many steps the simulation is behind its factor (no side effects)."""
        if self.factor == 0.0:
            return 0
        # a thousandth of a step of slack: a monotonic clock's seconds since boot lose their
        # last digits in (wall_now - anchor) (1e-10 s at 10 days), which times factor / step
        # made a step due at exactly its instant come out one short, and never come
        return self._anchor_steps + math.floor(
            (wall_now - self._anchor_wall) * self.factor / self.step_s + PACE_SLACK_STEPS) \
            - self.steps

    def due(self, wall_now: float) -> int:
        """Return how many steps should run now to keep pace (0 when ahead)."""
        if self.factor == 0.0:
            return self.burst_steps
        behind = self.behind(wall_now)
        if behind * self.step_s > self.max_lag_s * self.factor:
            self.overruns += 1
            self.lost_sim_s += behind * self.step_s
            self._anchor_wall = float(wall_now)
            self._anchor_steps = self.steps
            return 0
        return max(0, behind)

    def allows(self, n_steps: int, wall_now: float) -> bool:
        """Return True when ``n_steps`` more steps keep within the factor (lockstep pacing).

        As :meth:`due`, a backlog beyond ``max_lag_s`` is dropped and counted (in lockstep
        it is the graph that answered too slowly), so a slow stretch is not followed by a
        burst faster than the factor.
        """
        if self.factor == 0.0:
            return True
        behind = self.behind(wall_now)
        if behind < n_steps:
            return False
        if (behind - n_steps) * self.step_s > self.max_lag_s * self.factor:
            self.overruns += 1
            self.lost_sim_s += (behind - n_steps) * self.step_s
            self._anchor_wall = float(wall_now)
            self._anchor_steps = self.steps + n_steps
        return True

    def advanced(self, n_steps: int) -> None:
        """Record that ``n_steps`` steps ran."""
        self.steps += int(n_steps)
