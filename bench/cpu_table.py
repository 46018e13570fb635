"""The CPU issue's table in one run: every figure beside its baseline measured in the same run.

Run ``source scripts/env.sh && python bench/cpu_table.py [--seconds 10] [--soak-minutes 1]``
(about eight minutes).  It calls the other benchmarks and prints one Markdown table:

- supervisor core, one DRIVE step: beside its numpy path (``bench_supervisor.core_cost``);
- supervisor node at 200 Hz: beside the SingleThreadedExecutor and the bare rclpy stand-in
  with the same traffic, the floor (``bench_supervisor.node_bench``);
- gap estimator core, one update: beside its numpy reference (``bench_estimator.core_cost``);
- physics_sim at real_time_factor 1: beside the SingleThreadedExecutor and its bare stand-in
  (``bench_physics_sim.measure``, ``measure_bare``);
- physics_sim as fast as possible, every topic subscribed: beside the SingleThreadedExecutor
  and its bare stand-in publishing as fast as it can;
- the gap_estimator node on physics_sim's heights: beside a bare stand-in with its traffic and
  timers (``bench_estimator.node_floor``);
- the whole graph flying, per node: beside the SingleThreadedExecutor (``bench/soak.py``, CPU
  after its warm-up).

A shared machine moves the absolute figures by 2-10x from one hour to the next: the ratio to
the baseline is the figure to compare.  Prints figures; asserts nothing.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import subprocess
import sys
import tempfile

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import bench_estimator  # noqa: E402
import bench_physics_sim  # noqa: E402
import bench_supervisor  # noqa: E402

SOAK_NODES = ('physics_sim', 'gap_estimator', 'supervisor')


def soak_cpu(minutes: float, executor: str) -> dict[str, float]:
    """Fly the soak for ``minutes`` with every node in ``executor``; CPU % per node."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / 'soak.json'
        subprocess.run([sys.executable, str(HERE / 'soak.py'), '--minutes', str(minutes),
                        '--json', str(out)], env=dict(os.environ, PMEDS_EXECUTOR=executor),
                       stdout=subprocess.DEVNULL, check=False, timeout=600 + 120 * minutes)
        nodes = json.loads(out.read_text())['nodes'] if out.exists() else {}
    return {n: nodes[n]['cpu_percent_warm'] for n in SOAK_NODES if n in nodes}


def rows(seconds: float, soak_minutes: float) -> list[tuple[str, str, str, str, str]]:
    """Measure every figure; return (what, now, baseline, ratio, goal) rows."""
    table = []
    compiled, numpy_path = bench_supervisor.core_cost()
    table.append(('supervisor core, one DRIVE step', f'{compiled:.0f} us p50',
                  f'numpy path {numpy_path:.0f} us', f'{numpy_path / compiled:.1f}x faster',
                  '<= 100 us'))
    node = {ex: bench_supervisor.node_bench(executor=ex) for ex in ('single', 'events')}
    if all(node.values()):
        now, single = node['events'], node['single']
        table.append(('supervisor node at 200 Hz', f'{now["cpu_percent"]:.1f} % of a core',
                      f'single {single["cpu_percent"]:.1f} %; floor '
                      f'{now["floor_percent"]:.1f} %',
                      f'{now["cpu_percent"] / single["cpu_percent"]:.2f} of single; '
                      f'{now["cpu_percent"] / now["floor_percent"]:.2f}x floor', '<= 10 %'))
    for model in ('oscillator', 'constant_acceleration'):
        both = bench_estimator.core_cost(model)
        fast = both['fast']['cpu_median_us']
        ref = both['reference']['cpu_median_us']
        table.append((f'gap estimator core, one update ({model})', f'{fast:.1f} us median',
                      f'numpy reference {ref:.1f} us', f'{ref / fast:.1f}x faster', '<= 50 us'))
    real = {ex: bench_physics_sim.measure(1.0, seconds, [], ex) for ex in ('single', 'events')}
    floor = bench_physics_sim.measure_bare(seconds)
    now, single = real['events']['cpu_percent'], real['single']['cpu_percent']
    table.append(('physics_sim at real_time_factor 1', f'{now:.1f} % of a core',
                  f'single {single:.1f} %; floor {floor:.1f} %',
                  f'{now / single:.2f} of single; {now / floor:.2f}x floor', '<= 10 %'))
    fast = {ex: bench_physics_sim.measure(0.0, seconds, [], ex) for ex in ('single', 'events')}
    floor = bench_physics_sim.measure_bare(seconds, fast=True)
    now, single = fast['events'], fast['single']
    table.append(('physics_sim as fast as possible, all topics subscribed',
                  f'{now["wall_factor"]:.1f}x wall; {now["sim_per_cpu_s"]:.1f} sim s per CPU s',
                  f'single {single["wall_factor"]:.1f}x wall, '
                  f'{single["sim_per_cpu_s"]:.1f} sim s per CPU s; floor {floor:.1f}',
                  f'{now["sim_per_cpu_s"] / single["sim_per_cpu_s"]:.2f}x single; '
                  f'{now["sim_per_cpu_s"] / floor:.2f} of floor', '>= 25x'))
    est = bench_estimator.node_floor(seconds)
    table.append(('gap_estimator node on physics_sim at real time',
                  f'{est["gap_estimator_percent"]:.1f} % of a core',
                  f'floor {est["bare_percent"]:.1f} %',
                  f'{est["gap_estimator_percent"] / est["bare_percent"]:.2f}x floor', '<= 10 %'))
    soak = {ex: soak_cpu(soak_minutes, ex) for ex in ('single', 'events')}
    if soak['events'] and soak['single']:
        names = [n for n in SOAK_NODES if n in soak['events'] and n in soak['single']]
        table.append(('whole graph flying, per node (' + ' / '.join(names) + ')',
                      ' / '.join(f'{soak["events"][n]:.1f}' for n in names) + ' %',
                      'single ' + ' / '.join(f'{soak["single"][n]:.1f}' for n in names) + ' %',
                      ' / '.join(f'{soak["events"][n] / soak["single"][n]:.2f}'
                                 for n in names) + ' of single', '<= 10 % each'))
    return table


def main() -> int:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=10.0,
                        help='wall seconds per physics_sim run')
    parser.add_argument('--soak-minutes', type=float, default=1.0,
                        help='minutes of each whole-graph flight')
    args = parser.parse_args()
    table = rows(args.seconds, args.soak_minutes)
    print(f'\n{os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at the end\n')
    print('| what | now | baseline in the same run | ratio | goal (quiet machine) |')
    print('|---|---|---|---|---|')
    for row in table:
        print('| ' + ' | '.join(row) + ' |')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
