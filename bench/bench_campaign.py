"""Campaign throughput: flights per minute in one process and on a 2-worker LocalCluster.

1. One in-process paper flight (``paper_closed_loop``, 28 s of sim time) against real time
   (the issue's goal: >= 50x), ``--repeat`` times, each in a fresh ``InProcessFlight`` with
   its summary figures.  With ``--baseline DIR`` (another checkout, e.g. ``git worktree add
   ../base origin/main``) the same flight is flown by that code too, in two server
   processes that take turns flight by flight, so that the other tenants' load falls on both
   alike; best and median wall and CPU time of each, and their ratio.
2. The first ``--flights`` cases of ``config/campaigns/mass_rpm.yaml``, ``--rounds`` times:
   one after the other in this process, then on a ``LocalCluster`` of two worker processes
   as ``campaign`` makes it (``run.QUIET_DASK``), and on one with Dask's default settings
   (the baseline of those), workers warmed up first.  Flights per minute of each, the
   ratio to one process (goal: >= 1.8x with 2 workers), and the CPU this process and the
   workers spent while the cluster flew.  Beside them, the same flights on two plain worker
   processes (``ProcessPoolExecutor``, no Dask): the most two processes get from this
   machine's two cores in that minute, the ceiling the clusters are measured against.

Figures only, no assertions; on this shared 2-core machine the other tenants' load moves
them (the load average is printed beside them).  Usage: ``python bench/bench_campaign.py
[--flights 10] [--rounds 3] [--repeat 8] [--baseline DIR]``.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
from statistics import median
import subprocess
import sys
import time

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def _load() -> str:
    return ' '.join(f'{x:.2f}' for x in os.getloadavg())


def _reference_s() -> float:
    """Return the best of three runs of a fixed pure-Python loop, s: this minute's CPU speed.

    This machine's speed moves by the hour with no load or steal to show for it (on
    2026-12-24 the same flight took 0.40 s at 15:48 and 0.86 s at 16:24, and a pure-Python
    loop 1.8x longer too): an absolute figure (50x real time) is read beside this one.
    """
    best = math.inf
    for _ in range(3):
        start, total = time.perf_counter(), 0.0
        for i in range(1_000_000):
            total += abs(i * 0.5 - 3.0)
        best = min(best, time.perf_counter() - start)
    return best


def _serve(root: str) -> None:
    """Fly the paper flight with the code of ``root`` for each line read; print its times."""
    sys.path.insert(0, root)
    from pmeds_ros.flight.inprocess import InProcessFlight, node_values
    from pmeds_ros.tools.scenario_steps import load_scenario
    scenario = load_scenario('paper_closed_loop')
    values = node_values(Path(root) / 'config' / 'prototype.yaml')
    InProcessFlight(scenario, values).run()        # kernels loaded (or compiled), caches warm
    print('ready', flush=True)
    for _ in sys.stdin:
        cpu, start = time.process_time(), time.perf_counter()
        result = InProcessFlight(scenario, values).run()
        print(f'{time.perf_counter() - start} {time.process_time() - cpu} {result.sim_s}',
              flush=True)


def _paper_flight(repeat: int, baseline: str | None) -> None:
    roots = {'this code': str(REPO)}
    if baseline:
        roots['baseline'] = str(Path(baseline).resolve())
    servers = {name: subprocess.Popen([sys.executable, __file__, '--serve', root],
                                      stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
               for name, root in roots.items()}
    try:
        for name, server in servers.items():
            if server.stdout.readline().strip() != 'ready':
                raise RuntimeError(f'the flight server of {name} did not start')
        times: dict[str, list] = {name: [] for name in servers}
        for i in range(repeat):
            order = list(servers) if i % 2 == 0 else list(reversed(servers))
            for name in order:
                servers[name].stdin.write('fly\n')
                servers[name].stdin.flush()
                times[name].append(tuple(map(float, servers[name].stdout.readline().split())))
    finally:
        for server in servers.values():
            server.stdin.close()
            server.wait()
    best = {}
    for name, rows in times.items():
        walls, cpus, sim_s = sorted(r[0] for r in rows), sorted(r[1] for r in rows), rows[0][2]
        best[name] = walls[0], cpus[0]
        print(f'one in-process paper flight, {name} (paper_closed_loop, {sim_s:.2f} s of sim '
              f'time, {repeat} flights): wall best {walls[0]:.3f} s = '
              f'{sim_s / walls[0]:.1f}x real time, median {median(walls):.3f} s = '
              f'{sim_s / median(walls):.1f}x; CPU best {cpus[0]:.3f} s = '
              f'{sim_s / cpus[0]:.1f}x, median {median(cpus):.3f} s'
              + ('; goal >= 50x' if name == 'this code' else '') + f' [load {_load()}]')
    if 'baseline' in best:
        (wall, cpu), (wall0, cpu0) = best['this code'], best['baseline']
        print(f'  baseline / this code: wall best {wall0 / wall:.2f}x, '
              f'CPU best {cpu0 / cpu:.2f}x')


def _warm_up() -> int:
    """Fly one second of the paper's flight (imports, compiled kernels loaded); return the pid."""
    from pmeds_ros.flight import fly
    fly('paper_closed_loop', max_sim_s=1.0)
    return os.getpid()


def _cpu(pids: list[int]) -> list[float]:
    import psutil
    return [sum(psutil.Process(p).cpu_times()[:2]) for p in pids]


def _on_cluster(tasks: list, quiet: bool) -> tuple[float, float, list, float, list]:
    """Fly ``tasks`` on a fresh 2-worker LocalCluster; return wall (start-up, steady), etc."""
    import dask
    from distributed import as_completed, Client, LocalCluster
    from pmeds_ros.campaign import run
    start = time.perf_counter()
    if quiet:
        cluster = run._local_cluster(2)
        client = run.client(cluster)
    else:                 # the same cluster with Dask's default settings
        cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                               host='127.0.0.1', dashboard_address=None, silence_logs=40,
                               scheduler_kwargs={'dashboard_address': '127.0.0.1:0'})
        client = Client(cluster)
    assert quiet or dask.config.get('distributed.worker.profile.enabled')
    try:
        pids = list(client.run(_warm_up).values())   # each worker loads its kernels once
        up = time.perf_counter()
        before, parent = _cpu(pids), time.process_time()
        futures = client.map(run.fly_case, tasks, pure=False)
        results = [f.result() for f in as_completed(futures)]
        end = time.perf_counter()
        parent_cpu = time.process_time() - parent
        workers_cpu = [b - a for a, b in zip(before, _cpu(pids))]
    finally:
        client.close()
        cluster.close()
    return end - start, end - up, results, parent_cpu, workers_cpu


def _on_pool(tasks: list) -> float:
    """Fly ``tasks`` on two plain worker processes, warmed up; return the wall time of it.

    No Dask: what two processes flying at once get from this machine's two cores (shared
    caches, memory and the host's scheduling), the ceiling of any 2-worker cluster here.
    """
    from concurrent.futures import ProcessPoolExecutor
    import multiprocessing
    from pmeds_ros.campaign.run import fly_case
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context('spawn'),
                             initializer=_warm_up) as pool:
        list(pool.map(_warm_up_task, range(2)))     # both workers up and warm
        start = time.perf_counter()
        list(pool.map(fly_case, tasks, chunksize=1))
        return time.perf_counter() - start


def _warm_up_task(_: int) -> int:
    time.sleep(0.2)               # long enough that the other worker takes the other one
    return os.getpid()


def _campaign(flights: int, rounds: int) -> None:
    from pmeds_ros.campaign.run import fly_case, payload
    from pmeds_ros.campaign.spec import load_campaign
    campaign = load_campaign(REPO / 'config' / 'campaigns' / 'mass_rpm.yaml')
    tasks = [payload(campaign, c) for c in campaign.cases()[:flights]]
    if len(tasks) < flights:
        print(f'mass_rpm has {len(tasks)} cases: flying those, not {flights}')
    flights = len(tasks)
    _warm_up()
    ratios: dict[str, list[float]] = {'campaign (QUIET_DASK)': [], 'Dask defaults': [],
                                      'two plain processes': []}
    for k in range(rounds):
        start = time.perf_counter()
        serial = [fly_case(t) for t in tasks]
        one = time.perf_counter() - start
        print(f'round {k + 1}: {flights} flights of mass_rpm in one process: {one:.1f} s, '
              f'{60.0 * flights / one:.1f} flights/min, {sum(r["cpu_s"] for r in serial):.2f} '
              f's CPU [load {_load()}]')
        order = list(ratios) if k % 2 == 0 else list(reversed(ratios))
        for name in order:
            if name == 'two plain processes':
                pool = _on_pool(tasks)
                ratios[name].append(one / pool)
                print(f'  two plain processes (no Dask, the machine\'s ceiling): {pool:.1f} s, '
                      f'{60.0 * flights / pool:.1f} flights/min, {one / pool:.2f}x one process '
                      f'[load {_load()}]')
                continue
            whole, steady, results, parent, workers = _on_cluster(tasks, name != 'Dask defaults')
            same = sorted(map(repr, (r['figures'] for r in results))) == \
                sorted(map(repr, (r['figures'] for r in serial)))
            ratios[name].append(one / steady)
            print(f'  2-worker LocalCluster, {name}: {steady:.1f} s, '
                  f'{60.0 * flights / steady:.1f} flights/min, {one / steady:.2f}x one process '
                  f'(with the start-up {whole:.1f} s, {one / whole:.2f}x); CPU: this process '
                  f'{parent:.2f} s ({100.0 * parent / steady:.1f} % of a core), workers '
                  f'{" + ".join(f"{w:.2f}" for w in workers)} s for flights of '
                  f'{sum(r["cpu_s"] for r in results):.2f} s; same figures: {same} '
                  f'[load {_load()}]')
    for name, values in ratios.items():
        values.sort()
        print(f'ratio 2 workers / one process, {name}: median {median(values):.2f}x '
              f'(of {", ".join(f"{v:.2f}" for v in values)})'
              + ('' if name == 'two plain processes' else '; goal >= 1.8x'))


def main() -> None:
    """Print the figures (see the module docstring)."""
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--flights', type=int, default=10)
    p.add_argument('--rounds', type=int, default=3)
    p.add_argument('--repeat', type=int, default=8)
    p.add_argument('--baseline', help='another checkout to fly the paper flight with too')
    p.add_argument('--serve', help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.serve:
        _serve(args.serve)
        return
    print(f'machine: {os.cpu_count()} cores, load average {_load()}, reference loop '
          f'{_reference_s():.3f} s (see _reference_s)')
    _paper_flight(args.repeat, args.baseline)
    _campaign(args.flights, args.rounds)


if __name__ == '__main__':
    main()
