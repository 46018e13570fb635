"""A campaign file: one scenario, the parameters to vary, fault cases and pass criteria.

::

    name: mass_rpm                      # the output folder's default name
    scenario: paper_closed_loop         # a named scenario or a YAML file (relative: to this file)
    config: prototype.yaml              # params file as bringup's config:= (default prototype)
    seeds: [0, 1]                       # physics_sim seeds (sensor noise); or a count: 2
    vary:
      grid:                             # every combination
        car.mass_kg: {from: 7.36, to: 11.04, num: 3}
        working_rpm: [3000, 3500, 4000]
      random:                           # and/or samples (crossed with the grid, if both)
        samples: 20
        seed: 1
        params:
          speed_kp: {uniform: [0.5, 2.0]}        # also normal: [mean, sd], choice: [...]
          fault.sensor_bias_m[1]: {uniform: [-0.003, 0.003]}   # one element of a list
    faults:                             # fault cases: every point is flown once per case
      - name: none
      - name: rear motor coasts
        events:
          - at: {uniform: [10, 20]}     # s of scenario time (or a number)
            set: {fault.motor_failed: [left_rear]}
    pass:                               # over the flight's figures; all must hold
      touchdown_sink_m_s: {le: 0.1}
      touchdown_speed_m_s: {abs_le: 0.1}
      overshoot_pct: {le: 5}
      time_to_speed_s: {le: 5}
      faults_reported: {le: 0}
      completed: {ge: 1}

A parameter name is any a flight's node declares (``car.mass_kg``, ``working_rpm``,
``estimator.heave_frequency_hz``, ``fault.sensor_noise_factor[2]`` ...); it is set in every
node that declares it.  Figures are ``report``'s summary figures plus ``time_to_speed_s``,
``overshoot_pct``, ``target_speed_m_s`` and ``completed`` (:mod:`pmeds_ros.flight.inprocess`).
A figure a flight cannot tell (no touch-down, say) fails every criterion on it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import hashlib
import itertools
import json
import math
from pathlib import Path
import re
from typing import Any, Mapping, Sequence

import numpy as np

from pmeds_ros.flight.inprocess import known_names
from pmeds_ros.params_files import read_yaml
from pmeds_ros.tools.run_summary import DESCRIPTIONS

#: Figures a criterion may name.
FIGURES: tuple[str, ...] = tuple(DESCRIPTIONS) + (
    'time_to_speed_s', 'overshoot_pct', 'target_speed_m_s', 'completed')
TESTS = ('le', 'ge', 'abs_le')
DISTRIBUTIONS = ('uniform', 'normal', 'choice')
KEYS = ('name', 'description', 'scenario', 'config', 'seeds', 'vary', 'faults', 'pass')
_ELEMENT = re.compile(r'^(?P<name>[^\[\]]+)\[(?P<index>\d+)\]$')
#: Most flights one file may ask for (a typo in a grid should not start a week of work).
MAX_FLIGHTS = 1_000_000


class CampaignError(ValueError):
    """A campaign file that cannot be flown; the message says where and why, in one line."""


@dataclass(frozen=True)
class Criterion:
    """One pass criterion: ``figure`` ``test`` ``limit`` (le: <=, ge: >=, abs_le: |x| <=)."""

    figure: str
    test: str
    limit: float

    def holds(self, value: float | None) -> bool:
        """Return True when ``value`` meets the criterion (an unknown value never does)."""
        if value is None or not math.isfinite(value):
            return False
        if self.test == 'le':
            return value <= self.limit
        if self.test == 'ge':
            return value >= self.limit
        return abs(value) <= self.limit

    def __str__(self) -> str:
        """Return e.g. ``touchdown_sink_m_s <= 0.1``."""
        op = {'le': '<=', 'ge': '>='}.get(self.test)
        return (f'{self.figure} {op} {self.limit:g}' if op else
                f'abs({self.figure}) <= {self.limit:g}')


@dataclass(frozen=True)
class FaultCase:
    """A named set of timed faults; ``at`` is a number or a distribution mapping."""

    name: str
    events: tuple[tuple[Any, Mapping[str, Any]], ...] = ()


@dataclass(frozen=True)
class Case:
    """One flight of a campaign: everything a worker needs, and nothing it has to read.

    :ivar index: position in the campaign's order (the table's order).
    :ivar id: stable hash of what makes the flight (scenario, values, seed, faults).
    """

    index: int
    id: str
    params: Mapping[str, Any]
    seed: int
    fault_case: str
    fault_events: tuple[tuple[float, Mapping[str, Any]], ...]


@dataclass
class Campaign:
    """A parsed campaign file."""

    name: str
    path: Path
    scenario_ref: str
    scenario_tree: Mapping[str, Any]
    config: Path | None
    seeds: tuple[int, ...]
    grid: dict[str, list[Any]]
    random_samples: int
    random_seed: int
    random_params: dict[str, tuple[str, Any]]
    fault_cases: tuple[FaultCase, ...]
    criteria: tuple[Criterion, ...]
    description: str = ''
    base_values: dict[str, dict[str, Any]] = field(default_factory=dict)

    @property
    def varied(self) -> list[str]:
        """Return the varied parameter names, grid first."""
        return list(self.grid) + [n for n in self.random_params if n not in self.grid]

    def passed(self, figures: Mapping[str, float | None]) -> tuple[bool, list[str]]:
        """Return (all criteria hold, the criteria that do not)."""
        failed = [str(c) for c in self.criteria if not c.holds(figures.get(c.figure))]
        return not failed, failed

    def cases(self) -> list[Case]:
        """Return every flight, in the campaign's order (grid x samples x seeds x faults)."""
        grid_points = [dict(zip(self.grid, combo))
                       for combo in itertools.product(*self.grid.values())] or [{}]
        samples = self._samples() or [{}]
        points = [{**g, **s} for g in grid_points for s in samples]
        config_hash = _digest(self.base_values)
        scenario_hash = _digest(self.scenario_tree)
        out = []
        for p_index, point in enumerate(points):
            for s_index, seed in enumerate(self.seeds):
                for f_index, fault in enumerate(self.fault_cases):
                    rng = np.random.default_rng([self.random_seed, p_index, s_index, f_index])
                    events = tuple((round(float(_draw(at, rng)), 9), dict(settings))
                                   for at, settings in fault.events)
                    key = {'scenario': scenario_hash, 'config': config_hash, 'params': point,
                           'seed': seed, 'faults': [[a, dict(s)] for a, s in events]}
                    out.append(Case(len(out), _digest(key)[:16], dict(point), int(seed),
                                    fault.name, events))
        return out

    def _samples(self) -> list[dict[str, Any]]:
        if not self.random_samples:
            return []
        rng = np.random.default_rng(self.random_seed)
        return [{name: coerce('vary.random', name, _draw({kind: arg}, rng), self.base_values)
                 for name, (kind, arg) in self.random_params.items()}
                for _ in range(self.random_samples)]


def _native(value: Any) -> Any:
    return value.item() if isinstance(value, np.generic) else value


def _digest(tree: Any) -> str:
    text = json.dumps(tree, sort_keys=True, default=str, separators=(',', ':'))
    return hashlib.sha256(text.encode()).hexdigest()


def _draw(spec: Any, rng: np.random.Generator) -> Any:
    if not isinstance(spec, Mapping):
        return spec
    (kind, arg), = spec.items()
    if kind == 'uniform':
        return float(rng.uniform(arg[0], arg[1]))
    if kind == 'normal':
        return float(rng.normal(arg[0], arg[1]))
    return arg[int(rng.integers(len(arg)))]


def _number(where: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise CampaignError(f'{where}: expected a number, got {value!r}')
    return float(value)


def _distribution(where: str, value: Any) -> tuple[str, Any]:
    if not isinstance(value, Mapping) or len(value) != 1 or next(iter(value)) not in \
            DISTRIBUTIONS:
        raise CampaignError(f'{where}: expected one of {{uniform: [lo, hi]}}, '
                            f'{{normal: [mean, sd]}}, {{choice: [...]}}, got {value!r}')
    (kind, arg), = value.items()
    if kind == 'choice':
        if not isinstance(arg, list) or not arg:
            raise CampaignError(f'{where}.choice: expected a non-empty list')
        return kind, arg
    if not isinstance(arg, list) or len(arg) != 2:
        raise CampaignError(f'{where}.{kind}: expected two numbers')
    lo, hi = (_number(f'{where}.{kind}', v) for v in arg)
    if kind == 'uniform' and not lo <= hi:
        raise CampaignError(f'{where}.uniform: low {lo:g} above high {hi:g}')
    if kind == 'normal' and hi < 0:
        raise CampaignError(f'{where}.normal: negative standard deviation {hi:g}')
    return kind, [lo, hi]


def _grid_values(where: str, value: Any) -> list[Any]:
    if isinstance(value, list):
        if not value:
            raise CampaignError(f'{where}: empty list of values')
        return value
    if isinstance(value, Mapping) and set(value) == {'from', 'to', 'num'}:
        num = value['num']
        if isinstance(num, bool) or not isinstance(num, int) or num < 1:
            raise CampaignError(f'{where}.num: expected a whole number >= 1, got {num!r}')
        lo, hi = _number(f'{where}.from', value['from']), _number(f'{where}.to', value['to'])
        return [float(v) for v in np.linspace(lo, hi, num)]
    raise CampaignError(f'{where}: expected a list of values or {{from, to, num}}, '
                        f'got {value!r}')


def check_name(where: str, name: Any, base: Mapping[str, Mapping[str, Any]]) -> None:
    """Refuse a parameter name no node of a flight declares (or a bad list element)."""
    if not isinstance(name, str):
        raise CampaignError(f'{where}: parameter names are strings, got {name!r}')
    m = _ELEMENT.match(name)
    plain = m['name'] if m else name
    if plain not in known_names():
        close = sorted(n for n in known_names() if n.split('.')[-1] == plain.split('.')[-1])
        hint = f' (did you mean {", ".join(close)}?)' if close else ''
        raise CampaignError(f'{where}: no node of a flight declares {plain!r}{hint}')
    if m:
        default = next((v[plain] for v in base.values() if plain in v), None)
        if not isinstance(default, (list, tuple)) or int(m['index']) >= len(default):
            raise CampaignError(f'{where}: {plain} has no element {m["index"]}')


def coerce(where: str, name: str, value: Any, base: Mapping[str, Mapping[str, Any]]) -> Any:
    """Return ``value`` typed as the parameter is (a node refuses 3300 for a float).

    :raises CampaignError: for a value of another kind (text for a number, 2.5 for a count).
    """
    m = _ELEMENT.match(name)
    plain = m['name'] if m else name
    default = next((v[plain] for v in base.values() if plain in v), None)
    if m and isinstance(default, (list, tuple)):
        default = default[int(m['index'])]
    value = _native(value)
    if isinstance(default, bool) or default is None:
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise CampaignError(f'{where}: {name} is a number, got {value!r}')
        return float(value)
    if isinstance(default, int):
        if isinstance(value, float) and value.is_integer():
            return int(value)
        if isinstance(value, bool) or not isinstance(value, int):
            raise CampaignError(f'{where}: {name} is a whole number, got {value!r}')
    return value


def apply_params(base: Mapping[str, Mapping[str, Any]],
                 params: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """Return each node's values with ``params`` laid over every node that declares them.

    ``name[i]`` sets element ``i`` of a list parameter.
    """
    out = {node: dict(values) for node, values in base.items()}
    for name, value in params.items():
        m = _ELEMENT.match(name)
        for values in out.values():
            if m and m['name'] in values:
                items = list(values[m['name']])
                items[int(m['index'])] = value
                values[m['name']] = items
            elif not m and name in values:
                values[name] = value
    return out


def _criteria(where: str, tree: Any) -> tuple[Criterion, ...]:
    if tree is None:
        return ()
    if not isinstance(tree, Mapping):
        raise CampaignError(f'{where}: expected a mapping of figure: {{le|ge|abs_le: limit}}')
    out = []
    for figure, tests in tree.items():
        if figure not in FIGURES:
            raise CampaignError(f'{where}: unknown figure {figure!r}; known: '
                                f'{", ".join(FIGURES)}')
        if not isinstance(tests, Mapping) or not tests:
            raise CampaignError(f'{where}.{figure}: expected {{le|ge|abs_le: limit}}')
        for test, limit in tests.items():
            if test not in TESTS:
                raise CampaignError(f'{where}.{figure}: unknown test {test!r}; known: '
                                    f'{", ".join(TESTS)}')
            out.append(Criterion(figure, test, _number(f'{where}.{figure}.{test}', limit)))
    return tuple(out)


def _fault_cases(where: str, tree: Any) -> tuple[FaultCase, ...]:
    from pmeds_ros.sim.faults import FAULT_PARAMS, parse_faults
    if tree is None:
        return (FaultCase('none'),)
    if not isinstance(tree, list) or not tree:
        raise CampaignError(f'{where}: expected a list of {{name, events}}')
    known = {s.name for s in FAULT_PARAMS}
    cases = []
    for i, item in enumerate(tree, 1):
        here = f'{where}[{i}]'
        if not isinstance(item, Mapping) or 'name' not in item or \
                set(item) - {'name', 'events'}:
            raise CampaignError(f'{here}: expected {{name: ..., events: [...]}}')
        events = []
        for j, event in enumerate(item.get('events') or [], 1):
            at = f'{here}.events[{j}]'
            if not isinstance(event, Mapping) or set(event) != {'at', 'set'}:
                raise CampaignError(f'{at}: expected {{at: seconds, set: {{fault.name: value}}}}')
            when = event['at']
            if isinstance(when, Mapping):
                kind, arg = _distribution(f'{at}.at', when)
                lows = [v for v in (arg if kind == 'choice' else arg[:1])]
                if any(_number(f'{at}.at', v) < 0 for v in lows):
                    raise CampaignError(f'{at}.at: instants must be >= 0')
                when = {kind: arg}
            elif _number(f'{at}.at', when) < 0:
                raise CampaignError(f'{at}.at: instants must be >= 0, got {when}')
            settings = event['set']
            if not isinstance(settings, Mapping) or not settings:
                raise CampaignError(f'{at}.set: expected a mapping of fault.* parameters')
            unknown = sorted(set(settings) - known)
            if unknown:
                raise CampaignError(f'{at}.set: unknown {", ".join(map(str, unknown))}; '
                                    f'known: {", ".join(sorted(known))}')
            try:
                parse_faults(settings)
            except ValueError as err:
                raise CampaignError(f'{at}.set: {err}') from None
            events.append((when, dict(settings)))
        cases.append(FaultCase(str(item['name']), tuple(events)))
    names = [c.name for c in cases]
    if len(set(names)) != len(names):
        raise CampaignError(f'{where}: fault case names must differ, got {names}')
    return tuple(cases)


def _seeds(where: str, value: Any) -> tuple[int, ...]:
    if value is None:
        return (0,)
    if isinstance(value, int) and not isinstance(value, bool):
        if value < 1:
            raise CampaignError(f'{where}: a count of seeds must be >= 1, got {value}')
        return tuple(range(value))
    if isinstance(value, list) and value and all(
            isinstance(v, int) and not isinstance(v, bool) and 0 <= v < 2**31 for v in value):
        return tuple(value)
    raise CampaignError(f'{where}: expected a count or a list of seeds (0 <= seed < 2^31)')


def _resolve_scenario(ref: str, folder: Path) -> tuple[str, Mapping[str, Any]]:
    from pmeds_ros.tools.scenario_steps import named_scenarios, parse_scenario, ScenarioError
    path = Path(ref) if Path(ref).is_absolute() else folder / ref
    if not path.is_file():
        named = named_scenarios()
        if ref not in named:
            raise CampaignError(f'scenario: {ref!r} is neither a file nor a named scenario; '
                                f'named: {", ".join(named)}')
        path = named[ref]
    tree = read_yaml(path, f'scenario {path}', CampaignError)
    try:
        parse_scenario(tree, path.stem)
    except ScenarioError as err:
        raise CampaignError(f'scenario {path}: {" ".join(str(err).split())}') from None
    return str(path), tree


def _resolve_config(value: Any, folder: Path) -> Path | None:
    from pmeds_ros.tools.graph import config_dir
    if value is None:
        value = 'prototype.yaml'
    if value == '':
        return None
    if not isinstance(value, str):
        raise CampaignError(f'config: expected a params file name, got {value!r}')
    for candidate in (Path(value), folder / value, config_dir() / value):
        if candidate.is_file():
            return candidate.resolve()
    raise CampaignError(f'config: {value!r} not found (as given, beside the campaign file, '
                        f'or in {config_dir()})')


def parse_campaign(tree: Any, path: Path) -> Campaign:
    """Parse a campaign's YAML tree (``path``: where relative names are resolved from).

    :raises CampaignError: naming the first problem.
    """
    from pmeds_ros.flight.inprocess import node_values
    if not isinstance(tree, Mapping):
        raise CampaignError('a campaign file is a mapping with at least "scenario"')
    unknown = sorted(set(map(str, tree)) - set(KEYS))
    if unknown:
        raise CampaignError(f'unknown keys {", ".join(unknown)}; known: {", ".join(KEYS)}')
    if not isinstance(tree.get('scenario'), str):
        raise CampaignError('scenario: name a scenario (paper_closed_loop) or a YAML file')
    folder = path.resolve().parent
    scenario_ref, scenario_tree = _resolve_scenario(tree['scenario'], folder)
    config = _resolve_config(tree.get('config'), folder)
    try:
        base = node_values(config)
    except (OSError, ValueError) as err:
        raise CampaignError(f'config {config}: {err}') from None
    vary = tree.get('vary') or {}
    if not isinstance(vary, Mapping) or set(vary) - {'grid', 'random'}:
        raise CampaignError('vary: expected a mapping with grid and/or random')
    grid_tree = vary.get('grid') or {}
    if not isinstance(grid_tree, Mapping):
        raise CampaignError('vary.grid: expected a mapping of parameter: values')
    grid = {}
    for name, values in grid_tree.items():
        check_name('vary.grid', name, base)
        grid[name] = [coerce(f'vary.grid.{name}', name, v, base)
                      for v in _grid_values(f'vary.grid.{name}', values)]
    random_tree = vary.get('random') or {}
    samples, random_seed, random_params = 0, 0, {}
    if random_tree:
        if not isinstance(random_tree, Mapping) or set(random_tree) - {'samples', 'seed',
                                                                       'params'}:
            raise CampaignError('vary.random: expected {samples, seed, params}')
        samples = random_tree.get('samples')
        if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
            raise CampaignError(f'vary.random.samples: expected a whole number >= 1, '
                                f'got {samples!r}')
        random_seed = random_tree.get('seed', 0)
        if isinstance(random_seed, bool) or not isinstance(random_seed, int) or \
                random_seed < 0:
            raise CampaignError(f'vary.random.seed: expected a whole number >= 0, '
                                f'got {random_seed!r}')
        params = random_tree.get('params')
        if not isinstance(params, Mapping) or not params:
            raise CampaignError('vary.random.params: expected a mapping of parameter: '
                                'distribution')
        for name, dist in params.items():
            check_name('vary.random.params', name, base)
            if name in grid:
                raise CampaignError(f'vary.random.params: {name} is also in the grid')
            random_params[name] = _distribution(f'vary.random.params.{name}', dist)
            kind, arg = random_params[name]
            for v in (arg if kind == 'choice' else arg[:1]):
                coerce(f'vary.random.params.{name}', name, v, base)
    seeds = _seeds('seeds', tree.get('seeds'))
    faults = _fault_cases('faults', tree.get('faults'))
    criteria = _criteria('pass', tree.get('pass'))
    campaign = Campaign(
        name=str(tree.get('name') or path.stem), path=path, scenario_ref=scenario_ref,
        scenario_tree=scenario_tree, config=config, seeds=seeds, grid=grid,
        random_samples=samples, random_seed=random_seed, random_params=random_params,
        fault_cases=faults, criteria=criteria, description=str(tree.get('description', '')),
        base_values=base)
    count = (math.prod(len(v) for v in grid.values()) * max(samples, 1) * len(seeds)
             * len(faults))
    if count > MAX_FLIGHTS:
        raise CampaignError(f'{count} flights: more than {MAX_FLIGHTS}; split the campaign')
    _check_values(campaign)
    return campaign


def _check_values(campaign: Campaign) -> None:
    """Refuse grid values the nodes would refuse (one flight's worth of checks per value)."""
    from pmeds_ros.flight.inprocess import NODE_SPECS
    specs = {s.name: s for group in NODE_SPECS.values() for s in group}
    for name, values in campaign.grid.items():
        spec = specs.get(_ELEMENT.match(name)['name'] if _ELEMENT.match(name) else name)
        if spec is None or _ELEMENT.match(name):
            continue
        for value in values:
            problem = spec.check(value)
            if problem:
                raise CampaignError(f'vary.grid.{name}: {problem}')


def load_campaign(path: str | Path) -> Campaign:
    """Read and parse a campaign file.

    :raises CampaignError: for a missing, unreadable or malformed file (one line).
    """
    path = Path(path)
    tree = read_yaml(path, str(path), CampaignError)
    try:
        return parse_campaign(tree, path)
    except CampaignError as err:
        raise CampaignError(f'{path}: {err}') from None


def describe_case(campaign: Campaign, case: Case) -> str:
    """Return a short label of a case: its varied values, seed and fault case."""
    parts = [f'{k}={_fmt(v)}' for k, v in case.params.items()]
    parts.append(f'seed={case.seed}')
    if case.fault_case != 'none' or len(campaign.fault_cases) > 1:
        parts.append(f'faults={case.fault_case}' + ''.join(
            f'@{at:g}s' for at, _ in case.fault_events))
    return ' '.join(parts)


def _fmt(value: Any) -> str:
    return f'{value:.6g}' if isinstance(value, float) else str(value)


def scenario_with_faults(tree: Mapping[str, Any],
                         events: Sequence[tuple[float, Mapping[str, Any]]]) -> dict[str, Any]:
    """Return a scenario tree with the case's timed faults added to its own."""
    out = dict(tree)
    faults = list(out.get('faults') or [])
    faults += [{'at': float(at), 'set': dict(settings)} for at, settings in events]
    if faults:
        out['faults'] = faults
    return out
