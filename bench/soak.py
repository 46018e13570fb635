"""Soak: the whole simulated car in real time for ten minutes, its timing, memory and CPU.

Run ``source scripts/env.sh && python bench/soak.py [--minutes 10] [--domain N]``.  It starts
``bringup`` (use_sim, real_time_factor 1, every node at its default rates, DDS on localhost in
a domain of its own), lifts the car off and flies a repeating pattern (hover, forward, stop,
backward, turn) through ``cmd_vel`` while it measures, from a node of its own:

- ``wheel_rpm/command`` timing: the supervisor's command period on sim time (header stamps)
  and on arrival (wall), p50 / p99 / max, and the gaps longer than two periods;
- memory: RSS of every node process sampled from /proc each second, its slope (MB/min) by
  least squares over the run after a one-minute warm-up;
- CPU: each process's share of one core over the run, from /proc/<pid>/stat;
- physics_sim's achieved real-time factor and overruns, and the supervisor's mode changes.

Budgets (stated here, checked at the end): command period p99 <= 2 periods, gaps > 2 periods
<= 0.1 % of periods, RSS slope <= 1 MB/min per node, no FAULT, no node lost.  Results go to
``bench/results/soak_<date>.json`` and ``.md``; the exit code is 0 only within budget.
"""

from __future__ import annotations

import argparse
from datetime import datetime, timezone
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'test'))
sys.path.insert(0, str(ROOT / 'test' / 'faults'))
RESULTS = ROOT / 'bench' / 'results'
COMMAND_PERIOD_S = 0.005          # the supervisor's 200 Hz
#: Sim stamps are whole nanoseconds; their float seconds differ by rounding, far less than this.
STAMP_TOLERANCE_S = 1e-6
NODES = ('physics_sim', 'gap_estimator', 'supervisor')   # bringup use_sim:=true
BUDGET = {'period_p99_periods': 2.0, 'long_gap_fraction': 1e-3, 'rss_slope_mb_per_min': 1.0}
# (duration s, target speed m/s, yaw rate rad/s): a repeating flight pattern
PATTERN = [(10.0, 0.0, 0.0), (15.0, 0.5, 0.0), (10.0, 0.0, 0.0), (15.0, -0.5, 0.0),
           (10.0, 0.0, 0.0), (10.0, 0.0, 0.3), (10.0, 0.0, 0.0)]


def running(pid: int) -> bool:
    """Return whether a process runs (a zombie does not)."""
    from graph_harness import proc_stat
    try:
        return proc_stat(pid)[0] != 'Z'
    except OSError:
        return False


def percentiles(values: np.ndarray) -> dict[str, float]:
    """Return p50, p99 and max of a sample (NaN when empty)."""
    if values.size == 0:
        return {'p50': float('nan'), 'p99': float('nan'), 'max': float('nan'), 'n': 0}
    return {'p50': float(np.percentile(values, 50)), 'p99': float(np.percentile(values, 99)),
            'max': float(values.max()), 'n': int(values.size)}


def slope_per_min(t: np.ndarray, y: np.ndarray) -> float:
    """Return the least-squares slope of ``y`` against ``t`` (s), per minute."""
    if t.size < 3:
        return float('nan')
    return float(np.polyfit(t, y, 1)[0] * 60.0)


class Sampler(threading.Thread):
    """Samples RSS and CPU time of the node processes once a second."""

    def __init__(self, pids: dict[str, int]) -> None:
        super().__init__(daemon=True)
        self.pids = pids
        self.rows: dict[str, list[tuple[float, int, float]]] = {n: [] for n in pids}
        self.stop_event = threading.Event()

    def run(self) -> None:
        """Sample until stopped."""
        from graph_harness import cpu_seconds, rss_bytes
        t0 = time.monotonic()
        while not self.stop_event.wait(1.0):
            now = time.monotonic() - t0
            for name, pid in self.pids.items():
                try:
                    self.rows[name].append((now, rss_bytes(pid), cpu_seconds(pid)))
                except (OSError, IndexError, ValueError):
                    pass


def start_bringup(env: dict, log: Path) -> tuple[subprocess.Popen, dict[str, int]]:
    """Start bringup and wait until it reports every node's pid."""
    from graph_harness import installed, read_started
    exe = installed('bringup')
    if exe is None:
        raise SystemExit('bringup is not installed: run scripts/setup.sh')
    out = log.open('w')
    proc = subprocess.Popen([exe, 'use_sim:=true', 'real_time_factor:=1.0'], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            cwd=ROOT)
    pids = read_started(proc.stdout, 3, 60.0, out.write)

    def forward() -> None:   # keep draining bringup's output so no node blocks on a pipe
        for line in proc.stdout:
            out.write(line)
        out.close()
    threading.Thread(target=forward, daemon=True).start()
    return proc, pids


def take_off(obs, stats: dict) -> bool:
    """Lift off (after clearing a FAULT at once with estop); count the attempts."""
    from graph_harness import DRIVE, FAULT, HOVER, lift_off, to_idle
    if obs.mode() in (HOVER, DRIVE):
        return True
    try:
        if obs.mode() == FAULT:
            stats['faults'].append(list(obs.latest('supervisor/status').faults))
        to_idle(obs, 60.0, quick=True)
        stats['liftoffs'] += 1
        lift_off(obs, 60.0)
        return True
    except AssertionError as err:
        stats['liftoff_failures'].append(str(err)[:300])
        return False


def start_harness(env: dict, workdir: Path) -> tuple[object, dict[str, int]]:
    """Start the same graph through the test harness (``python -m`` for nodes not installed)."""
    from graph_harness import Graph
    graph = Graph(env, workdir, real_time_factor=1.0)
    graph.start(*NODES)
    return graph, {n: graph.pid(n) for n in NODES}


def bringup_ready() -> bool:
    """Return whether every node is an installed executable (setup.py EXECUTABLES)."""
    from graph_harness import _setup_executables, installed
    listed = _setup_executables()
    return all(n in listed and installed(n) for n in NODES + ('bringup',))


class _Stop:
    """Set by SIGINT / SIGTERM: end early, still write the figures.

    A plain attribute: a signal handler must take no lock (threading.Event.set takes one, and
    deadlocks when the signal lands while the main thread is inside it).
    """

    requested = False


STOP = _Stop()


def _request_stop(*_: object) -> None:
    STOP.requested = True


def fly(obs, minutes: float, stats: dict) -> None:
    """Lift off and fly the pattern until ``minutes`` of wall time have passed.

    A FAULT (a spurious one under load, say) is counted with its reasons, cleared at once and
    the car lifted off again, so that the run keeps loading the graph as in flight.
    """
    from geometry_msgs.msg import Twist
    pub = obs.publisher('cmd_vel', Twist)
    stats.update(liftoffs=0, liftoff_failures=[], faults=[])
    assert obs.spin_until(lambda: obs.latest('sim/gap_truth') is not None, 60.0), 'no sim'
    obs.spin(2.0)
    end = time.monotonic() + minutes * 60.0
    while time.monotonic() < end and not STOP.requested:
        for duration, speed, yaw in PATTERN:
            if time.monotonic() >= end or STOP.requested:
                break
            if not take_off(obs, stats):
                continue
            until = min(end, time.monotonic() + duration)
            while time.monotonic() < until and not STOP.requested:
                msg = Twist()
                msg.linear.x, msg.angular.z = speed, yaw
                pub.publish(msg)
                obs.spin(0.05)
            if time.monotonic() >= end:
                break


def analyse(obs, sampler: Sampler, wall_s: float) -> dict:
    """Return the figures of the report from the records."""
    from graph_harness import stamp_s
    commands = list(obs.records['wheel_rpm/command'])
    arrival = np.array([w for w, _, _ in commands])
    sim = np.array([stamp_s(m) for _, _, m in commands])
    sim_periods = np.diff(sim) if sim.size > 1 else np.zeros(0)
    wall_periods = np.diff(arrival) if arrival.size > 1 else np.zeros(0)
    result = {
        'wall_s': wall_s,
        'commands': int(arrival.size),
        'command_rate_wall_hz': float(arrival.size / max(np.ptp(arrival), 1e-9))
        if arrival.size > 1 else 0.0,
        'command_period_sim_ms': {k: v * 1e3 if k != 'n' else v
                                  for k, v in percentiles(sim_periods).items()},
        'command_period_wall_ms': {k: v * 1e3 if k != 'n' else v
                                   for k, v in percentiles(wall_periods).items()},
        'long_gaps_sim': int(np.sum(sim_periods > 2 * COMMAND_PERIOD_S + STAMP_TOLERANCE_S)),
        'long_gaps_wall': int(np.sum(wall_periods > 2 * COMMAND_PERIOD_S)),
        'nodes': {},
    }
    for name, rows in sampler.rows.items():
        if not rows:
            continue
        t = np.array([r[0] for r in rows])
        rss = np.array([r[1] for r in rows]) / 1e6
        cpu = np.array([r[2] for r in rows])
        warm = t >= min(60.0, t[-1] / 2)
        result['nodes'][name] = {
            'rss_mb_start': float(rss[0]), 'rss_mb_end': float(rss[-1]),
            'rss_mb_max': float(rss.max()),
            'rss_slope_mb_per_min': slope_per_min(t[warm], rss[warm]),
            'cpu_percent_of_one_core': float(100.0 * (cpu[-1] - cpu[0])
                                             / max(t[-1] - t[0], 1e-9)),
            # after the warm-up only: a short soak's start-up (imports, kernels) is not flying
            'cpu_percent_warm': float(100.0 * (cpu[warm][-1] - cpu[warm][0])
                                      / max(t[warm][-1] - t[warm][0], 1e-9)),
        }
    sim_diag = obs.diag.get('physics_sim: simulation', {})
    result['physics_sim'] = {k: sim_diag.get(k) for k in (
        'achieved_factor', 'overruns', 'lost_sim_time_s', 'sim_time_s', 'diverged')}
    modes = obs.modes_since(0.0)
    result['supervisor_modes'] = modes
    result['mode_changes'] = [(round(w - obs.t0, 2), round(t, 3), m, f)
                              for w, t, m, f in obs.mode_changes]
    status = obs.latest('supervisor/status')
    result['supervisor_faults'] = list(status.faults) if status is not None else ['no status']
    return result


def verdict(result: dict, lost: list[str]) -> dict[str, bool]:
    """Return which budgets held."""
    from graph_harness import FAULT
    periods = max(result['command_period_sim_ms']['n'], 1)
    return {
        'period_p99': result['command_period_sim_ms']['p99']
        <= (BUDGET['period_p99_periods'] * COMMAND_PERIOD_S + STAMP_TOLERANCE_S) * 1e3,
        'long_gaps': result['long_gaps_sim'] / periods <= BUDGET['long_gap_fraction'],
        'memory_flat': all(n['rss_slope_mb_per_min'] <= BUDGET['rss_slope_mb_per_min']
                           for n in result['nodes'].values()),
        'no_fault': FAULT not in result['supervisor_modes'],
        'no_node_lost': not lost,
    }


def markdown(result: dict, held: dict[str, bool]) -> str:
    """Return the report as a markdown page."""
    sim, wall = result['command_period_sim_ms'], result['command_period_wall_ms']
    lines = [
        f'# Soak run {result["date"]}', '',
        f'{result["minutes"]:g} min wall, real_time_factor 1, started by {result["launcher"]} on '
        f'{os.cpu_count()} cores; {result["commands"]} wheel commands '
        f'({result["command_rate_wall_hz"]:.1f} Hz on arrival).', '',
        '| command period | p50 ms | p99 ms | max ms | > 2 periods |',
        '|---|---|---|---|---|',
        f'| sim time (header stamps) | {sim["p50"]:.2f} | {sim["p99"]:.2f} | {sim["max"]:.2f} '
        f'| {result["long_gaps_sim"]} |',
        f'| wall (arrival at observer) | {wall["p50"]:.2f} | {wall["p99"]:.2f} | '
        f'{wall["max"]:.2f} | {result["long_gaps_wall"]} |', '',
        '| node | CPU % of a core | RSS start MB | RSS end MB | RSS slope MB/min |',
        '|---|---|---|---|---|']
    for name, n in result['nodes'].items():
        lines.append(f'| {name} | {n["cpu_percent_of_one_core"]:.1f} | {n["rss_mb_start"]:.1f} '
                     f'| {n["rss_mb_end"]:.1f} | {n["rss_slope_mb_per_min"]:+.3f} |')
    ps = result['physics_sim']
    lines += ['', f'physics_sim: achieved factor {ps["achieved_factor"]}, overruns '
              f'{ps["overruns"]}, lost sim time {ps["lost_sim_time_s"]} s, sim time '
              f'{ps["sim_time_s"]} s.',
              f'Lift-offs: {result.get("liftoffs")} ({len(result.get("liftoff_failures", []))} '
              f'failed); FAULTs: {len(result.get("faults", []))} '
              f'{result.get("faults", [])[:5]}; faults at the end: '
              f'{result["supervisor_faults"] or "none"}.', '',
              f'Budgets (p99 <= {BUDGET["period_p99_periods"]:g} periods, gaps > 2 periods <= '
              f'{BUDGET["long_gap_fraction"]:.1%}, RSS slope <= '
              f'{BUDGET["rss_slope_mb_per_min"]:g} MB/min, no FAULT, no node lost): '
              + ', '.join(f'{k} {"held" if v else "MISSED"}' for k, v in held.items()) + '.']
    return '\n'.join(lines) + '\n'


def main(argv: list[str] | None = None) -> int:
    """Run the soak and write its figures; exit 0 when every budget held."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--minutes', type=float, default=10.0)
    parser.add_argument('--domain', type=int, default=None)
    parser.add_argument('--json', type=Path, default=None,
                        help='write the result here instead of bench/results/ '
                        '(bench/cpu_table.py reads it)')
    parser.add_argument('--launcher', choices=('bringup', 'harness'), default=None,
                        help='how to start the graph (default: bringup once every node is '
                        'installed, else the test harness with python -m)')
    args = parser.parse_args(argv)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    from graph_harness import free_domain
    os.environ['ROS_DOMAIN_ID'] = str(args.domain if args.domain is not None
                                      else free_domain())
    env = dict(os.environ, PYTHONUNBUFFERED='1')
    RESULTS.mkdir(parents=True, exist_ok=True)
    date = datetime.now(timezone.utc).strftime('%Y%m%d_%H%M%S')

    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions
    from graph_harness import Observer
    launcher = args.launcher or ('bringup' if bringup_ready() else 'harness')
    if launcher == 'bringup':
        proc, pids = start_bringup(env, RESULTS / f'soak_{date}.log')
    else:
        proc, pids = start_harness(env, RESULTS / f'soak_{date}_logs')
    sampler = Sampler(pids)
    sampler.start()
    ctx = Context()
    rclpy.init(context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _request_stop)
    small = {t: 1000 for t in Observer.TOPICS}
    small['wheel_rpm/command'] = int(args.minutes * 60 * 250 + 10_000)
    small['supervisor/status'] = int(args.minutes * 60 * 60 + 10_000)
    obs = Observer(ctx, 'soak_observer', keep_per_topic=small)
    stats: dict = {}
    start = time.monotonic()
    try:
        fly(obs, args.minutes, stats)
        obs.spin(1.0)
    finally:
        stats['interrupted'] = STOP.requested
        wall_s = time.monotonic() - start
        sampler.stop_event.set()
        lost = [n for n, pid in pids.items() if not running(pid)]
        result = analyse(obs, sampler, wall_s)
        result.update(date=date, minutes=args.minutes, launcher=launcher,
                      domain=int(os.environ['ROS_DOMAIN_ID']), pids=pids, lost_nodes=lost,
                      **stats)
        held = verdict(result, lost)
        result['budgets'] = {**BUDGET, 'held': held}
        obs.close()
        rclpy.try_shutdown(context=ctx)
        if launcher == 'bringup':
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
        else:
            proc.stop()
    if args.json is not None:
        args.json.write_text(json.dumps(result, indent=2, default=str))
    else:
        (RESULTS / f'soak_{date}.json').write_text(json.dumps(result, indent=2, default=str))
        (RESULTS / f'soak_{date}.md').write_text(markdown(result, held))
    print(markdown(result, held))
    return 0 if all(held.values()) else 1


if __name__ == '__main__':
    raise SystemExit(main())
