"""A campaign's figures and lists, from its table (matplotlib, Agg; no rclpy).

- ``distributions.png``: each criterion's figure (then the other figures the flights tell)
  as a histogram, the criterion's limit drawn in;
- ``vs_<parameter>.png``: each criterion's figure against one varied parameter, passing
  flights green, failing ones red;
- ``failing.md``: the failing flights, each with the command that flies it again through the
  whole graph (``scenario``, lockstep, recorder on) and leaves a bag; the files it needs are
  written to ``refly/``;
- ``summary.md``: counts, criteria, where everything is.
"""

from __future__ import annotations

import math
from pathlib import Path
import re
import shlex
from typing import Any, Mapping, Sequence

import yaml

from pmeds_ros.campaign.run import FIGURES
from pmeds_ros.campaign.spec import (Campaign, Case, Criterion, describe_case,
                                     scenario_with_faults)
from pmeds_ros.tools.run_summary import DESCRIPTIONS

#: Figures drawn beyond the criteria's (the ones a tuner asks about first).
MAIN_FIGURES = ('touchdown_sink_m_s', 'touchdown_speed_m_s', 'time_to_speed_s',
                'overshoot_pct', 'max_speed_m_s', 'hover_gap_mm', 'liftoff_time_s',
                'faults_reported')
MAX_PANELS = 12


def _value(row: Mapping[str, str], name: str) -> float | None:
    text = row.get(name, '')
    if text in ('', None):
        return None
    try:
        value = float(text)
    except ValueError:
        return None
    return value if math.isfinite(value) else None


def figure_names(campaign: Campaign, rows: Sequence[Mapping[str, str]]) -> list[str]:
    """Return the figures to draw: the criteria's first, then the main ones the rows tell."""
    names = list(dict.fromkeys(c.figure for c in campaign.criteria))
    names += [n for n in MAIN_FIGURES if n not in names]
    told = [n for n in names if any(_value(r, n) is not None for r in rows)]
    return told[:MAX_PANELS]


def _label(name: str) -> str:
    desc = DESCRIPTIONS.get(name)
    return f'{name} ({desc[1]})' if desc and desc[1] else name


def _limits(campaign: Campaign, name: str) -> list[float]:
    out = []
    for c in campaign.criteria:
        if c.figure == name:
            out += [c.limit, -c.limit] if c.test == 'abs_le' else [c.limit]
    return out


def _grid(n: int):
    import matplotlib.pyplot as plt
    cols = min(3, n)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.0 * rows), squeeze=False)
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    return fig, axes.flat


def draw(campaign: Campaign, rows: Sequence[Mapping[str, str]], out_dir: Path) -> list[Path]:
    """Write the PNG figures; return their paths."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    names = figure_names(campaign, rows)
    written: list[Path] = []
    if not names:
        return written
    passed = [r.get('passed') == 'true' for r in rows]
    fig, axes = _grid(len(names))
    for ax, name in zip(axes, names):
        values = [v for v in (_value(r, name) for r in rows) if v is not None]
        ax.hist(values, bins=max(5, min(40, int(math.sqrt(len(values))) * 2)), color='#4878a8')
        for limit in _limits(campaign, name):
            ax.axvline(limit, color='#c03030', linestyle='--', linewidth=1.2)
        missing = len(rows) - len(values)
        ax.set_title(_label(name) + (f', {missing} n/a' if missing else ''), fontsize=9)
        ax.set_ylabel('flights', fontsize=8)
        ax.tick_params(labelsize=8)
    fig.suptitle(f'{campaign.name}: {sum(passed)} of {len(rows)} flights pass', fontsize=11)
    fig.tight_layout()
    written.append(out_dir / 'distributions.png')
    fig.savefig(written[-1], dpi=80)
    plt.close(fig)

    for param in campaign.varied:
        xs = [_value(r, param) for r in rows]
        if all(x is None for x in xs):
            continue
        fig, axes = _grid(len(names))
        for ax, name in zip(axes, names):
            for ok, color, label in ((True, '#2a9d48', 'pass'), (False, '#c03030', 'fail')):
                pts = [(x, _value(r, name)) for x, r, p in zip(xs, rows, passed)
                       if p == ok and x is not None and _value(r, name) is not None]
                if pts:
                    ax.scatter(*zip(*pts), s=14, color=color, label=label, alpha=0.8)
            for limit in _limits(campaign, name):
                ax.axhline(limit, color='#c03030', linestyle='--', linewidth=1.0)
            ax.set_xlabel(param, fontsize=8)
            ax.set_title(_label(name), fontsize=9)
            ax.tick_params(labelsize=8)
        fig.suptitle(f'{campaign.name}: figures against {param}', fontsize=11)
        fig.tight_layout()
        safe = re.sub(r'[^A-Za-z0-9_.-]+', '_', param).strip('_')
        written.append(out_dir / f'vs_{safe}.png')
        fig.savefig(written[-1], dpi=80)
        plt.close(fig)
    return written


def _set(section: dict, name: str, value: Any, only_if_there: bool = False) -> None:
    """Set ``name`` in a ``ros__parameters`` mapping, flat (``car.mass_kg``) or nested.

    :param only_if_there: set it only where the section already has it.
    """
    if name in section:
        section[name] = value
        return
    keys = name.split('.')
    inner = section
    for key in keys[:-1]:
        if not isinstance(inner.get(key), dict):
            inner = None
            break
        inner = inner[key]
    if inner is not None and keys[-1] in inner:
        inner[keys[-1]] = value
    elif not only_if_there:
        section[name] = value


def _plain(value: Any) -> Any:
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    if isinstance(value, list):
        return [_plain(v) for v in value]
    return value


def refly_files(campaign: Campaign, case: Case, folder: Path) -> tuple[Path, Path]:
    """Write the scenario and params file that fly ``case`` through the graph.

    The params file is the campaign's config with the case's values (and physics_sim's seed)
    set in each declaring node's ``/**/<node>`` section and, where the file has them there,
    in ``/**`` (rcl applies sections in the order they first appear: ``/**`` may come last).
    """
    from pmeds_ros.campaign.spec import apply_params
    from pmeds_ros.flight.inprocess import NODE_SPECS
    folder.mkdir(parents=True, exist_ok=True)
    tree: dict = {}
    if campaign.config is not None:
        tree = yaml.safe_load(campaign.config.read_text(encoding='utf-8')) or {}
    values = apply_params(campaign.base_values, case.params)
    changed = {re.sub(r'\[\d+\]$', '', n) for n in case.params}
    for node, specs in NODE_SPECS.items():
        names = {s.name for s in specs} & changed
        if node == 'physics_sim':
            names |= {'seed'}
        if not names:
            continue
        section = tree.setdefault(f'/**/{node}', {}).setdefault('ros__parameters', {})
        shared = (tree.get('/**') or {}).get('ros__parameters') or {}
        for name in sorted(names):
            value = _plain(values[node][name] if name != 'seed' else case.seed)
            _set(section, name, value)
            _set(shared, name, value, only_if_there=True)
    params = folder / f'{case.id}.params.yaml'
    params.write_text(f'# {campaign.name}, flight {case.index} ({describe_case(campaign, case)})'
                      '\n' + yaml.safe_dump(tree, sort_keys=False), encoding='utf-8')
    scenario = folder / f'{case.id}.scenario.yaml'
    scenario.write_text(yaml.safe_dump(scenario_with_faults(campaign.scenario_tree,
                                                            case.fault_events),
                                       sort_keys=False), encoding='utf-8')
    return scenario, params


def refly_command(scenario: Path, params: Path, run_dir: Path) -> str:
    """Return the shell command that flies a case through the graph and records a bag."""
    return ' '.join(shlex.quote(str(a)) for a in (
        'scenario', scenario.resolve(), '--real-time-factor', '0', '--run-dir', run_dir,
        '--bringup-arg', f'config:={params.resolve()}'))


def write_failing(campaign: Campaign, rows: Sequence[Mapping[str, str]],
                  out_dir: Path) -> list[tuple[Mapping[str, str], str]]:
    """Write ``failing.md`` (and ``refly/``); return (row, command) of each failing flight."""
    cases = {c.id: c for c in campaign.cases()}
    failing = []
    for row in rows:
        if row.get('passed') == 'true' or row['id'] not in cases:
            continue
        case = cases[row['id']]
        scenario, params = refly_files(campaign, case, out_dir / 'refly')
        command = refly_command(scenario, params, Path('runs') / f'{campaign.name}_{case.id}')
        failing.append((row, command))
    lines = [f'# {campaign.name}: failing flights', '',
             f'{len(failing)} of {len(rows)} flights fail a criterion '
             f'({"; ".join(str(c) for c in campaign.criteria) or "no criteria"}).', '']
    if failing:
        lines += ['Each command flies the flight again through the whole graph (bringup, '
                  'lockstep, recorder) and leaves its bag and bring-up log in the run folder; '
                  '`report <run>/bag` draws it.', '']
    for row, command in failing:
        case = cases[row['id']]
        why = row.get('failed_criteria') or ''
        if row.get('failure'):
            why += ('; ' if why else '') + f'scenario: {row["failure"]}'
        lines += [f'## flight {case.index} `{case.id}`: {describe_case(campaign, case)}', '',
                  f'- fails: {why}', '', '```bash', command, '```', '']
    (out_dir / 'failing.md').write_text('\n'.join(lines), encoding='utf-8')
    return failing


def write_summary(campaign: Campaign, rows: Sequence[Mapping[str, str]], out_dir: Path,
                  figures: Sequence[Path], failing: Sequence) -> str:
    """Write ``summary.md``; return its text."""
    criteria: Sequence[Criterion] = campaign.criteria
    lines = [f'# Campaign {campaign.name}', '', campaign.description, '',
             f'- scenario: `{campaign.scenario_ref}`; config: `{campaign.config or "bare"}`',
             f'- varied: {", ".join(campaign.varied) or "nothing"}; seeds: '
             f'{", ".join(map(str, campaign.seeds))}; fault cases: '
             f'{", ".join(c.name for c in campaign.fault_cases)}',
             f'- flights: {len(rows)}; pass: {len(rows) - len(failing)}; fail: {len(failing)}',
             '', '| criterion | flights failing it |', '|---|---:|']
    for c in criteria:
        lines.append(f'| {c} | {sum(str(c) in (r.get("failed_criteria") or "") for r in rows)} |')
    lines += ['', 'Table: `results.csv`; failing flights and how to fly them again: '
              '`failing.md`; figures: ' + ', '.join(f'`{p.name}`' for p in figures), '']
    text = '\n'.join(lines)
    (out_dir / 'summary.md').write_text(text, encoding='utf-8')
    return text


__all__ = ['draw', 'FIGURES', 'refly_command', 'refly_files', 'write_failing',
           'write_summary']
