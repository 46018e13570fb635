"""Scenarios as data: YAML steps and their checks (no rclpy; the sequencer is sequencer.py).

A scenario file::

    name: paper_closed_loop
    description: lift off, hover, 1.1 m/s, cruise, brake, hover, land
    bringup: {supervisor: true}        # extra bring-up arguments (optional)
    abort_on: [FAULT]                  # fail at once in these modes (default; [] for none)
    steps:
      - wait_until: {mode: IDLE}       # conditions: mode, mode_not, speed_ge, speed_le,
        timeout: 30                    #   abs_speed_le, heave_ge, heave_le (all must hold)
      - levitate: true                 # supervisor/levitate (false, or `land`, lands)
        retry_for: 10                  # ask again (every 0.5 s) while refused, up to 10 s
      - wait: 2.0                      # seconds of sim time
      - twist: {linear_x: 1.1, angular_z: 0.0}
        until: {speed_ge: 1.05}        # or duration: 5.0
        timeout: 20
      - estop                          # supervisor/estop
      - rpm: {schedule: '4.2'}         # open loop, straight to wheel_rpm/command: a paper
      - rpm: {to: [0, 0, 0, 0], duration: 8}   # schedule, a ramp from the held rpm, or
      - rpm: {points: [[0, -3500, -3500, 3500, 3500], [2, ...]]}   # [t, LF, RF, LR, RR] rows
    faults:                            # optional: physics_sim fault.* parameters set at
      - at: 12.0                       #   these seconds of sim time from the first step
        set: {fault.motor_failed: [left_rear]}

A twist stays in force (and is re-published) until the next twist step, ``land`` or
``estop``; the last rpm command is held the same way until the next rpm step.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from pmeds_ros.conventions import N_WHEELS
from pmeds_ros.params_files import read_yaml

#: SupervisorStatus mode constants by name (pmeds_msgs/SupervisorStatus).
MODES: dict[str, int] = {'IDLE': 0, 'LIFTOFF': 1, 'HOVER': 2, 'DRIVE': 3, 'LANDING': 4,
                         'FAULT': 5, 'ESTOP': 6}
CONDITIONS = ('mode', 'mode_not', 'speed_ge', 'speed_le', 'abs_speed_le', 'heave_ge',
              'heave_le')
KINDS = ('levitate', 'land', 'estop', 'wait', 'wait_until', 'twist', 'rpm')
DEFAULT_TIMEOUT_S = 30.0


class ScenarioError(ValueError):
    """A scenario file is malformed; the message names the step and the problem."""


@dataclass(frozen=True)
class Step:
    """One step: its kind, its settings, and a label for the progress line."""

    kind: str
    label: str
    value: Any = None                       # levitate: bool; wait: seconds; twist: (vx, wz)
    duration: float | None = None           # seconds (wait, timed twist, rpm)
    until: Mapping[str, Any] | None = None  # conditions (wait_until, twist ... until)
    timeout: float | None = None
    rpm_times: np.ndarray | None = None     # rpm: breakpoints, s from the step's start
    rpm_values: np.ndarray | None = None    # rpm: (T, 4) signed rpm; NaN row 0 = held rpm
    retry_for: float = 0.0                  # service steps: ask again while refused, s


@dataclass(frozen=True)
class FaultEvent:
    """physics_sim ``fault.*`` parameters to set at ``at_s`` of scenario time."""

    at_s: float
    values: Mapping[str, Any]


@dataclass
class Scenario:
    """A parsed scenario."""

    name: str
    description: str
    steps: list[Step]
    bringup: dict[str, Any] = field(default_factory=dict)
    abort_on: tuple[int, ...] = (MODES['FAULT'],)   # modes that end the flight at once
    faults: tuple[FaultEvent, ...] = ()             # in the order of their times

    @property
    def needs_supervisor(self) -> bool:
        """True when a step talks to the supervisor (services, twists, modes)."""
        return any(s.kind in ('levitate', 'land', 'estop', 'twist') or
                   (s.until and ('mode' in s.until or 'mode_not' in s.until))
                   for s in self.steps)

    @property
    def sim_seconds(self) -> float:
        """An upper bound of the scenario's sim time (timeouts count in full)."""
        return sum((s.duration if s.duration is not None else (s.timeout or 0.0))
                   for s in self.steps)


def _number(where: str, value: Any, low: float = 0.0) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= low:
        raise ScenarioError(f'{where}: expected a number >= {low:g}, got {value!r}')
    return float(value)


def _modes(where: str, value: Any) -> tuple[int, ...]:
    names = value if isinstance(value, list) else [value]
    out = []
    for name in names:
        if str(name).upper() not in MODES:
            raise ScenarioError(f'{where}: unknown mode {name!r}; known: {", ".join(MODES)}')
        out.append(MODES[str(name).upper()])
    return tuple(out)


def _conditions(where: str, value: Any) -> dict[str, Any]:
    if not isinstance(value, Mapping) or not value:
        raise ScenarioError(f'{where}: conditions must be a mapping of {", ".join(CONDITIONS)}')
    out: dict[str, Any] = {}
    for key, v in value.items():
        if key not in CONDITIONS:
            raise ScenarioError(f'{where}: unknown condition {key!r}; known: '
                                f'{", ".join(CONDITIONS)}')
        if key in ('mode', 'mode_not'):
            out[key] = _modes(f'{where}.{key}', v)
        else:
            out[key] = _number(f'{where}.{key}', v, low=-1e9)
    return out


def _rpm_step(where: str, spec: Any) -> tuple[np.ndarray, np.ndarray, float]:
    if not isinstance(spec, Mapping):
        raise ScenarioError(f'{where}: rpm needs schedule, to or points')
    if 'schedule' in spec:
        from pmeds_ros.paper.schedules import get_schedule
        try:
            schedule = get_schedule(str(spec['schedule']))
        except KeyError as err:
            raise ScenarioError(f'{where}: {err.args[0]}') from None
        times = np.arange(0.0, schedule.duration_s + 1e-9, 0.05)
        return times, schedule.rpm(times), schedule.duration_s
    if 'to' in spec:
        target = np.asarray(spec['to'], dtype=float).reshape(-1)
        if target.shape != (N_WHEELS,):
            raise ScenarioError(f'{where}: rpm.to needs {N_WHEELS} values (LF, RF, LR, RR)')
        duration = _number(f'{where}.duration', spec.get('duration', 0.0))
        return (np.array([0.0, duration]), np.vstack([np.full(N_WHEELS, np.nan), target]),
                duration)
    if 'points' in spec:
        try:
            rows = np.asarray(spec['points'], dtype=float)
        except (TypeError, ValueError):
            raise ScenarioError(f'{where}: rpm.points must be rows of numbers') from None
        if rows.ndim != 2 or rows.shape[1] != 1 + N_WHEELS or len(rows) < 1:
            raise ScenarioError(f'{where}: rpm.points rows are [t, LF, RF, LR, RR]')
        if np.any(np.diff(rows[:, 0]) < 0) or rows[0, 0] < 0:
            raise ScenarioError(f'{where}: rpm.points times must start >= 0 and not decrease')
        return rows[:, 0], rows[:, 1:], float(rows[-1, 0])
    raise ScenarioError(f'{where}: rpm needs one of schedule, to, points')


def parse_step(index: int, item: Any) -> Step:
    """Parse one step of a scenario (``index`` counts from 1, for messages)."""
    where = f'step {index}'
    if isinstance(item, str):
        item = {item: True}
    if not isinstance(item, Mapping):
        raise ScenarioError(f'{where}: expected a mapping such as {{wait: 2.0}}, got {item!r}')
    kinds = [k for k in item if k in KINDS]
    if len(kinds) != 1:
        raise ScenarioError(f'{where}: needs exactly one of {", ".join(KINDS)}; got '
                            f'{", ".join(map(str, item)) or "nothing"}')
    kind = kinds[0]
    extra = set(item) - {kind, 'duration', 'until', 'timeout', 'label', 'retry_for'}
    if extra:
        raise ScenarioError(f'{where}: unknown keys {sorted(extra)}')
    value = item[kind]
    label = str(item.get('label', kind))
    timeout = _number(f'{where}.timeout', item['timeout']) if 'timeout' in item else None
    retry = _number(f'{where}.retry_for', item['retry_for']) if 'retry_for' in item else 0.0
    if 'retry_for' in item and kind not in ('land', 'levitate', 'estop'):
        raise ScenarioError(f'{where}: retry_for belongs to levitate, land and estop')
    if kind == 'land':
        return Step('levitate', str(item.get('label', 'land')), False, retry_for=retry)
    if kind == 'levitate':
        if not isinstance(value, bool):
            raise ScenarioError(f'{where}: levitate must be true or false')
        return Step(kind, label if 'label' in item else ('lift off' if value else 'land'), value,
                    retry_for=retry)
    if kind == 'estop':
        return Step(kind, label, retry_for=retry)
    if kind == 'wait':
        return Step(kind, label if 'label' in item else f'wait {value}s',
                    duration=_number(f'{where}.wait', value))
    if kind == 'wait_until':
        until = _conditions(f'{where}.wait_until', value)
        return Step(kind, label if 'label' in item else f'wait until {value}', until=until,
                    timeout=DEFAULT_TIMEOUT_S if timeout is None else timeout)
    if kind == 'twist':
        if not isinstance(value, Mapping) or set(value) - {'linear_x', 'angular_z'}:
            raise ScenarioError(f'{where}: twist takes linear_x (m/s) and angular_z (rad/s)')
        vx = _number(f'{where}.linear_x', value.get('linear_x', 0.0), low=-1e3)
        wz = _number(f'{where}.angular_z', value.get('angular_z', 0.0), low=-1e3)
        if ('duration' in item) == ('until' in item):
            raise ScenarioError(f'{where}: a twist needs either duration or until')
        default = f'twist {vx:g} m/s {wz:g} rad/s'
        if 'duration' in item:
            return Step(kind, label if 'label' in item else default, (vx, wz),
                        duration=_number(f'{where}.duration', item['duration']))
        return Step(kind, label if 'label' in item else f'{default} until {item["until"]}',
                    (vx, wz),
                    until=_conditions(f'{where}.until', item['until']),
                    timeout=DEFAULT_TIMEOUT_S if timeout is None else timeout)
    times, values, duration = _rpm_step(where, value)
    if 'duration' in item and 'schedule' not in value:
        duration = _number(f'{where}.duration', item['duration'])
    default = f'rpm schedule {value["schedule"]}' if 'schedule' in value else 'rpm'
    return Step(kind, label if 'label' in item else default, duration=duration,
                rpm_times=times, rpm_values=values)


def parse_fault_events(where: str, value: Any) -> tuple[FaultEvent, ...]:
    """Parse a ``faults`` list: ``[{at: seconds, set: {fault.name: value, ...}}, ...]``.

    Each ``set`` is checked as physics_sim checks its ``fault.*`` parameters.

    :raises ScenarioError: naming the bad entry.
    """
    from pmeds_ros.sim.faults import FAULT_PARAMS, parse_faults
    known = {s.name for s in FAULT_PARAMS}
    if not isinstance(value, list):
        raise ScenarioError(f'{where}: faults must be a list of {{at: s, set: {{...}}}}')
    events = []
    for i, item in enumerate(value, 1):
        here = f'{where}.faults[{i}]'
        if not isinstance(item, Mapping) or set(item) != {'at', 'set'}:
            raise ScenarioError(f'{here}: expected {{at: seconds, set: {{fault.name: value}}}}')
        settings = item['set']
        if not isinstance(settings, Mapping) or not settings:
            raise ScenarioError(f'{here}.set: expected a mapping of fault.* parameters')
        unknown = sorted(set(settings) - known)
        if unknown:
            raise ScenarioError(f'{here}.set: unknown {", ".join(map(str, unknown))}; known: '
                                f'{", ".join(sorted(known))}')
        try:
            parse_faults(settings)
        except ValueError as err:
            raise ScenarioError(f'{here}.set: {err}') from None
        events.append(FaultEvent(_number(f'{here}.at', item['at']), dict(settings)))
    return tuple(sorted(events, key=lambda e: e.at_s))


def parse_scenario(tree: Any, name: str = 'scenario') -> Scenario:
    """Parse a scenario from its YAML tree.

    :raises ScenarioError: naming the first bad step and what is wrong with it.
    """
    if not isinstance(tree, Mapping) or not isinstance(tree.get('steps'), list):
        raise ScenarioError(f'{name}: a scenario needs a "steps" list')
    if not tree['steps']:
        raise ScenarioError(f'{name}: the steps list is empty')
    bringup = tree.get('bringup') or {}
    if not isinstance(bringup, Mapping):
        raise ScenarioError(f'{name}: bringup must be a mapping of bring-up arguments')
    try:
        steps = [parse_step(i + 1, item) for i, item in enumerate(tree['steps'])]
    except ScenarioError as err:
        raise ScenarioError(f'{name}: {err}') from None
    abort_on = _modes(f'{name}: abort_on', tree['abort_on']) if tree.get('abort_on') else ()
    if 'abort_on' not in tree:
        abort_on = (MODES['FAULT'],)
    faults = parse_fault_events(name, tree['faults']) if tree.get('faults') else ()
    return Scenario(name=str(tree.get('name', name)), description=str(tree.get('description', '')),
                    steps=steps, bringup=dict(bringup), abort_on=abort_on, faults=faults)


def scenario_dirs() -> list[Path]:
    """Return where named scenarios live: the installed share folder, then the source's."""
    from pmeds_ros.tools.graph import config_dir
    dirs = [config_dir() / 'scenarios', Path(__file__).resolve().parents[2] / 'config'
            / 'scenarios']
    return [d for i, d in enumerate(dirs) if d.is_dir() and d not in dirs[:i]]


def named_scenarios() -> dict[str, Path]:
    """Return ``name -> file`` of every named scenario."""
    found: dict[str, Path] = {}
    for folder in scenario_dirs():
        for path in sorted(folder.glob('*.yaml')):
            found.setdefault(path.stem, path)
    return found


def load_scenario(name_or_path: str) -> Scenario:
    """Load a named scenario (``paper_4_2``) or a YAML file.

    :raises ScenarioError: for an unknown name or a malformed file.
    """
    path = Path(name_or_path)
    if not path.is_file():
        known = named_scenarios()
        if name_or_path not in known:
            raise ScenarioError(f'{name_or_path!r} is neither a file nor a named scenario; '
                                f'named: {", ".join(known) or "none"}')
        path = known[name_or_path]
    return parse_scenario(read_yaml(path, str(path), ScenarioError), path.stem)
