"""Campaign throughput: flights per minute in one process and on a 2-worker LocalCluster.

Flies the first ``--flights`` cases of ``config/campaigns/mass_rpm.yaml`` (the paper's
closed-loop drive, about 28 s of sim time each) twice: one after the other in this process,
then on a ``LocalCluster`` of two worker processes (127.0.0.1, no dashboard).  Prints the
flights per minute of each (the cluster's both with and without its start-up), their ratio
(the issue's goal: >= 1.8x with 2 workers), and one in-process paper flight's speed against
real time (goal: >= 50x; best of ``--repeat``, the flight loop alone and with its set-up).
Figures only, no assertions; on this shared 2-core machine the other tenants' load moves
them (``uptime`` is printed beside them).  Usage: ``python bench/bench_campaign.py
[--flights 10] [--repeat 3]``.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import sys
import time

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def _load() -> str:
    return ' '.join(f'{x:.2f}' for x in os.getloadavg())


def _paper_flight(repeat: int) -> None:
    from pmeds_ros.flight.inprocess import InProcessFlight, node_values
    from pmeds_ros.tools.scenario_steps import load_scenario
    scenario = load_scenario('paper_closed_loop')
    values = node_values(REPO / 'config' / 'prototype.yaml')
    InProcessFlight(scenario, values).run(max_sim_s=1.0)        # kernels loaded, caches warm
    best_run, best_all, sim_s = float('inf'), float('inf'), 0.0
    for _ in range(repeat):
        start = time.perf_counter()
        flight = InProcessFlight(scenario, values)
        built = time.perf_counter()
        result = flight.run()
        end = time.perf_counter()
        sim_s = result.sim_s
        best_run, best_all = min(best_run, end - built), min(best_all, end - start)
    print(f'one in-process paper flight (paper_closed_loop, {sim_s:.2f} s of sim time): '
          f'{best_run:.3f} s wall, {sim_s / best_run:.1f}x real time '
          f'(with its set-up {best_all:.3f} s, {sim_s / best_all:.1f}x); goal >= 50x '
          f'[load {_load()}]')


def _warm_up() -> float:
    """Fly one second of the paper's flight (imports, compiled kernels loaded); return s."""
    start = time.perf_counter()
    from pmeds_ros.flight import fly
    fly('paper_closed_loop', max_sim_s=1.0)
    return time.perf_counter() - start


def _campaign(flights: int) -> None:
    from pmeds_ros.campaign.run import _local_cluster, fly_case, payload
    from pmeds_ros.campaign.spec import load_campaign
    campaign = load_campaign(REPO / 'config' / 'campaigns' / 'mass_rpm.yaml')
    tasks = [payload(campaign, c) for c in campaign.cases()[:flights]]
    _warm_up()
    start = time.perf_counter()
    serial = [fly_case(t) for t in tasks]
    one = time.perf_counter() - start
    print(f'{flights} flights of mass_rpm in one process: {one:.1f} s, '
          f'{60.0 * flights / one:.1f} flights/min [load {_load()}]')

    from distributed import as_completed, Client
    start = time.perf_counter()
    cluster = _local_cluster(2)
    client = Client(cluster)
    try:
        client.run(_warm_up)               # each worker imports and loads its kernels once
        up = time.perf_counter()
        futures = client.map(fly_case, tasks, pure=False)
        results = [f.result() for f in as_completed(futures)]
        end = time.perf_counter()
    finally:
        client.close()
        cluster.close()
    same = sorted(map(repr, (r['figures'] for r in results))) == \
        sorted(map(repr, (r['figures'] for r in serial)))
    steady, whole = end - up, end - start

    def median(key: str, rows: list) -> float:
        return sorted(r[key] for r in rows)[len(rows) // 2]

    print(f'{flights} flights on a 2-worker LocalCluster: {steady:.1f} s '
          f'({60.0 * flights / steady:.1f} flights/min; with the cluster start-up '
          f'{whole:.1f} s, {60.0 * flights / whole:.1f} flights/min) [load {_load()}]')
    print(f'  per flight, median: on the workers {median("wall_s", results):.2f} s wall, '
          f'{median("cpu_s", results):.2f} s CPU; in one process '
          f'{median("wall_s", serial):.2f} s wall, {median("cpu_s", serial):.2f} s CPU '
          '(wall above CPU: the flight waited for a core)')
    print(f'ratio 2 workers / one process: {one / steady:.2f}x ({one / whole:.2f}x with the '
          f'start-up); goal >= 1.8x; the same figures as in one process: {same}')


def main() -> None:
    """Print the figures (see the module docstring)."""
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--flights', type=int, default=10)
    p.add_argument('--repeat', type=int, default=3)
    args = p.parse_args()
    print(f'machine: {os.cpu_count()} cores, load average {_load()}')
    _paper_flight(args.repeat)
    _campaign(args.flights)


if __name__ == '__main__':
    main()
