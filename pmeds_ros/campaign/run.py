"""Flying a campaign: every case in this process or on Dask, each result kept as it comes.

The table (CSV, ``results.csv``) gets one row per finished flight, appended and flushed at
once, so a campaign that is killed, or loses a worker, keeps every flight that finished; run
again, it flies only the cases whose id is not in the table yet.  Once all are flown the
table is rewritten in the campaign's order with the pass/fail of the file's criteria: the same
file gives the same table.

Dask: a :class:`distributed.LocalCluster` of this machine's cores by default (worker
processes, one thread each, bound to 127.0.0.1, no dashboard), or any scheduler's address
(``tcp://HOST:8786``) whose workers have pmeds_ros installed: each task carries its scenario
and every node's parameter values, so a worker reads no file of ours.  A worker lost mid-flight
has its flight flown again elsewhere by the scheduler.
"""

from __future__ import annotations

import csv
import io
import math
import os
from pathlib import Path
import sys
import time
from typing import Any, Callable, Iterable, Mapping

from pmeds_ros.campaign.spec import (apply_params, Campaign, Case, FIGURES,
                                     scenario_with_faults)

TABLE = 'results.csv'
FIXED_COLUMNS = ('index', 'id', 'fault_case', 'fault_at_s')
TAIL_COLUMNS = ('seed',) + FIGURES + ('passed', 'failed_criteria', 'failure', 'sim_s')


def payload(campaign: Campaign, case: Case) -> dict[str, Any]:
    """Return what a worker needs to fly ``case``: plain data only."""
    values = apply_params(campaign.base_values, case.params)
    values['physics_sim']['seed'] = case.seed
    return {'id': case.id, 'scenario': scenario_with_faults(campaign.scenario_tree,
                                                            case.fault_events),
            'name': Path(campaign.scenario_ref).stem, 'values': values}


#: The interpreter's thread switch interval while a flight runs, s (Python's default: 5 ms).
#: On a Dask worker the event loop's thread asks for the GIL for its heartbeats and monitors,
#: and every 5 ms it may take it from the flight: 0.1 s slices made two workers' flights 2 %
#: faster (docs/performance.md); the loop still answers within 0.1 s, far inside Dask's
#: timeouts.  Alone in a process the flight holds the GIL throughout either way.
FLIGHT_SWITCH_INTERVAL_S = 0.1


def fly_case(task: Mapping[str, Any]) -> dict[str, Any]:
    """Fly one case (on a worker); return its id, figures, failure, sim, wall and CPU time."""
    from pmeds_ros.flight.inprocess import InProcessFlight
    from pmeds_ros.tools.scenario_steps import parse_scenario
    start, cpu = time.perf_counter(), time.process_time()
    scenario = parse_scenario(task['scenario'], task['name'])
    switch = sys.getswitchinterval()
    sys.setswitchinterval(FLIGHT_SWITCH_INTERVAL_S)
    try:
        result = InProcessFlight(scenario, task['values']).run()
    finally:
        sys.setswitchinterval(switch)
    return {'id': task['id'], 'figures': dict(result.figures), 'failure': result.failure,
            'sim_s': result.sim_s, 'wall_s': time.perf_counter() - start,
            'cpu_s': time.process_time() - cpu}


def columns(campaign: Campaign) -> list[str]:
    """Return the table's columns: case, varied parameters, seed, figures, verdict."""
    return list(FIXED_COLUMNS) + campaign.varied + list(TAIL_COLUMNS)


def _cell(value: Any) -> str:
    if value is None:
        return ''
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ''
    return str(value)


def make_row(campaign: Campaign, case: Case, result: Mapping[str, Any]) -> dict[str, str]:
    """Return the table row of a flown case (pass/fail by the campaign's criteria)."""
    figures = result['figures']
    passed, failed = campaign.passed(figures)
    row = {'index': str(case.index), 'id': case.id, 'fault_case': case.fault_case,
           'fault_at_s': _cell(case.fault_events[0][0] if case.fault_events else None),
           'seed': str(case.seed), 'passed': _cell(passed), 'failed_criteria': '; '.join(failed),
           'failure': ' '.join((result['failure'] or '').split()),
           'sim_s': _cell(float(result['sim_s']))}
    for name in campaign.varied:
        row[name] = _cell(case.params.get(name))
    for name in FIGURES:
        value = figures.get(name)
        row[name] = _cell(None if value is None else float(value))
    return row


def _parse(text: str) -> float | None:
    return float(text) if text not in ('', None) else None


def read_table(path: Path) -> list[dict[str, str]]:
    """Return the rows of a table; a last line cut short by a kill is dropped."""
    if not path.is_file():
        return []
    text = path.read_text(encoding='utf-8')
    if text and not text.endswith('\n'):
        text = text[:text.rfind('\n') + 1]
    reader = csv.DictReader(io.StringIO(text))
    return [row for row in reader if None not in row.values() and None not in row]


def rejudge(campaign: Campaign, row: Mapping[str, str]) -> dict[str, str]:
    """Return a stored row judged again by the campaign's criteria (they may have changed)."""
    figures = {name: _parse(row.get(name, '')) for name in FIGURES}
    passed, failed = campaign.passed(figures)
    out = dict(row)
    out['passed'], out['failed_criteria'] = _cell(passed), '; '.join(failed)
    return out


class Table:
    """The campaign's CSV table: appended row by row, rewritten in order at the end."""

    def __init__(self, path: Path, fields: list[str]) -> None:
        self.path, self.fields = path, fields
        rows = read_table(path)
        if rows and list(rows[0]) != fields:
            raise ValueError(f'{path} has other columns than this campaign (an edited file?); '
                             'move it away or give another --out')
        self.rows = {row['id']: row for row in rows}
        # start clean from what was read (drops a torn last line)
        self._rewrite(list(self.rows.values()))
        self._file = path.open('a', encoding='utf-8', newline='')
        self._writer = csv.DictWriter(self._file, fieldnames=fields, lineterminator='\n')

    def _rewrite(self, rows: list[Mapping[str, str]]) -> None:
        tmp = self.path.with_suffix('.tmp')
        with tmp.open('w', encoding='utf-8', newline='') as f:
            writer = csv.DictWriter(f, fieldnames=self.fields, lineterminator='\n')
            writer.writeheader()
            writer.writerows(rows)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, self.path)

    def add(self, row: dict[str, str]) -> None:
        """Append one row and put it on disk before returning."""
        self._writer.writerow(row)
        self._file.flush()
        os.fsync(self._file.fileno())
        self.rows[row['id']] = row

    def close(self) -> None:
        """Close the file (every row added is on disk already)."""
        self._file.close()

    def finish(self, order: list[str], campaign: Campaign) -> list[dict[str, str]]:
        """Rewrite the table in the campaign's order, judged by its criteria; return it."""
        self._file.close()
        rows = [rejudge(campaign, self.rows[i]) for i in order if i in self.rows]
        self._rewrite(rows)
        return rows


#: Dask's housekeeping this process, its LocalCluster's scheduler and nannies, and their
#: workers do less of (the defaults in brackets).  Idle, the defaults took 3.5 % of a core in
#: this process and 2.7 % in each worker, 0.7 % and 0.4 % with these (docs/campaigns.md):
#: on a machine with one core per worker that is CPU the flights do not get.  What is left
#: is what a campaign uses: no dashboard to draw a profile (10 ms), the event loop's health
#: tick (20 ms) still finds a loop blocked for its 3 s limit, memory is still watched (100
#: ms) a little less often, and a flight is too long for work stealing (1 s) to pay.
QUIET_DASK: dict[str, Any] = {
    'distributed.worker.profile.enabled': False,
    'distributed.admin.tick.interval': '1s',
    'distributed.admin.system-monitor.interval': '5s',          # [500ms]
    'distributed.worker.memory.monitor-interval': '1s',         # [100ms]
    'distributed.scheduler.work-stealing': False,
}


def _local_cluster(workers: int):
    """Return a LocalCluster of worker processes on 127.0.0.1, without a dashboard.

    The scheduler's HTTP server (health checks; the dashboard is off) takes a free loopback
    port, not 8787, so that two campaigns on one machine do not contend for it.  Built with
    :data:`QUIET_DASK` (the nannies hand it on to their workers).
    """
    import dask
    from distributed import LocalCluster
    with dask.config.set(QUIET_DASK):
        return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                            host='127.0.0.1', dashboard_address=None, silence_logs=40,
                            scheduler_kwargs={'dashboard_address': '127.0.0.1:0'})


def client(address: Any):
    """Return a Dask Client of a scheduler's address or a cluster, its own ticks quiet."""
    import dask
    from distributed import Client
    with dask.config.set({'distributed.admin.tick.interval': QUIET_DASK[
            'distributed.admin.tick.interval']}):
        return Client(address)


def run_cases(tasks: list[dict[str, Any]], scheduler: str | None, workers: int,
              on_result: Callable[[dict[str, Any]], None]) -> None:
    """Fly ``tasks``: in this process (``workers`` 0, no scheduler) or on Dask.

    ``on_result`` is called in this process with each result as its flight finishes.
    """
    if not tasks:
        return
    if scheduler is None and workers == 0:
        for task in tasks:
            on_result(fly_case(task))
        return
    from distributed import as_completed
    cluster = None if scheduler else _local_cluster(workers)
    dask_client = client(scheduler if scheduler else cluster)
    try:
        futures = dask_client.map(fly_case, tasks, key=[f'flight-{t["id"]}' for t in tasks],
                                  pure=False, retries=2)
        for future in as_completed(futures):
            on_result(future.result())
            future.release()
    finally:
        dask_client.close()
        if cluster is not None:
            cluster.close()


def run_campaign(campaign: Campaign, out_dir: Path, scheduler: str | None = None,
                 workers: int | None = None,
                 progress: Callable[[Iterable], Any] | None = None) -> dict[str, Any]:
    """Fly every case not in the table yet; return the finished table and counts.

    :param workers: LocalCluster size (default: this machine's cores; 0: no Dask).
    :param progress: called with (done, total) after each flight, e.g. to draw a bar.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    cases = campaign.cases()
    table = Table(out_dir / TABLE, columns(campaign))
    by_id = {c.id: c for c in cases}
    todo = [c for c in cases if c.id not in table.rows]
    if workers is None:
        workers = os.cpu_count() or 1
    done = len(cases) - len(todo)
    if progress is not None:
        progress(done, len(cases))
    start = time.monotonic()

    def take(result: dict[str, Any]) -> None:
        nonlocal done
        table.add(make_row(campaign, by_id[result['id']], result))
        done += 1
        if progress is not None:
            progress(done, len(cases))

    try:
        run_cases([payload(campaign, c) for c in todo], scheduler, workers, take)
    except BaseException:
        table.close()          # every finished flight is on disk already
        raise
    rows = table.finish([c.id for c in cases], campaign)
    return {'rows': rows, 'flown': len(todo), 'skipped': len(cases) - len(todo),
            'total': len(cases), 'wall_s': time.monotonic() - start}


#: What two tables of the same campaign may differ by, figure by figure, on two machines
#: (numba's and the optimiser's floats can differ in their last digits across CPUs, and a
#: threshold crossing can then move by one sample): times by one 100 Hz odometry sample,
#: lengths by a micrometre, speeds by 0.1 mm/s, rpm by 0.5 rpm, forces by a millinewton.
TOLERANCES: dict[str, float] = {
    '_s': 0.0105, '_mm': 1e-3, '_m_s': 1e-4, '_m_s2': 1e-3, '_rpm': 0.5, '_n': 1e-3,
    '_pct': 0.01, 'efficiency': 1e-4}


def tolerance(column: str) -> float:
    """Return the tolerance of a figure column (0: must be equal)."""
    if column == 'sim_s':
        return 0.0
    for suffix in sorted(TOLERANCES, key=len, reverse=True):
        if column.endswith(suffix):
            return TOLERANCES[suffix]
    return 0.0


def compare_tables(a: list[Mapping[str, str]], b: list[Mapping[str, str]]) -> list[str]:
    """Return how two tables of one campaign differ beyond :data:`TOLERANCES` (empty: same).

    Cases, parameters, seeds, verdicts and failures must be equal; figures within tolerance.
    """
    if [r['id'] for r in a] != [r['id'] for r in b]:
        return [f'other flights: {len(a)} vs {len(b)} rows or another order']
    problems = []
    for ra, rb in zip(a, b):
        for column in ra:
            x, y = ra[column], rb.get(column)
            if x == y:
                continue
            tol = tolerance(column) if column in FIGURES else 0.0
            try:
                close = tol > 0 and abs(float(x) - float(y)) <= tol
            except (TypeError, ValueError):
                close = False
            if not close:
                problems.append(f'flight {ra["index"]} {column}: {x!r} vs {y!r}')
    return problems
