"""How much faster than real time the paper's closed-loop flight runs in lockstep, and why.

Flies ``scenario paper_closed_loop --real-time-factor 0`` (as fast as the graph answers,
recorder on) and, from an observer node in this process, times each control period on the
wall clock: when the instant's ``clock``, its ``gap`` estimate and its ``wheel_rpm/command``
arrived here.  Prints the speed against real time, the period split into hops
(physics_sim -> gap_estimator, -> supervisor, -> back to physics_sim and the next instant),
and each node's CPU share.  Usage: ``python bench/bench_lockstep.py [--factor 0]``.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import time

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / 'bench'))

NODES = ('physics_sim', 'gap_estimator', 'supervisor', 'recorder', 'scenario')


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _cpu_ticks() -> dict[str, float]:
    """CPU seconds so far of every process whose command line names one of NODES."""
    out = {}
    hz = os.sysconf('SC_CLK_TCK')
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmd = (entry / 'cmdline').read_bytes().split(b'\0')
            fields = (entry / 'stat').read_text().rsplit(')', 1)[1].split()
        except OSError:
            continue
        name = next((n for n in NODES for part in cmd[:2] if part.endswith(n.encode())), None)
        if name:
            out[name] = out.get(name, 0.0) + (int(fields[11]) + int(fields[12])) / hz
    return out


def main() -> int:
    """Fly once and print the figures."""
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--factor', default='0', help='real_time_factor (0: as fast as possible)')
    args = p.parse_args()
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile
    from rosgraph_msgs.msg import Clock
    from pmeds_msgs.msg import GapState, WheelRpm

    rclpy.init()
    node = rclpy.create_node('bench_lockstep')
    arrivals: dict[str, dict[int, int]] = {'clock': {}, 'gap': {}, 'command': {}}
    qos = QoSProfile(depth=1000)
    last_clock_ns = [0]          # wall time of the newest clock message

    def on_clock(m: Clock) -> None:
        last_clock_ns[0] = arrivals['clock'].setdefault(_ns(m.clock), time.monotonic_ns())
    node.create_subscription(Clock, 'clock', on_clock, qos)
    node.create_subscription(GapState, 'gap', lambda m: arrivals['gap'].setdefault(
        _ns(m.header.stamp), time.monotonic_ns()), qos)
    node.create_subscription(WheelRpm, 'wheel_rpm/command', lambda m: arrivals[
        'command'].setdefault(_ns(m.header.stamp), time.monotonic_ns()), qos)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    run = Path(tempfile.mkdtemp(prefix='bench_lockstep_'))
    proc = subprocess.Popen(['scenario', 'paper_closed_loop', '--real-time-factor', args.factor,
                             '--run-dir', str(run / 'run')], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    cpu0 = cpu1 = started = None
    wall1 = last_sample = 0.0
    while proc.poll() is None:
        executor.spin_once(timeout_sec=0.05)
        now = time.monotonic()
        if started is None and arrivals['clock']:
            started, cpu0 = now, _cpu_ticks()
        flying = now - last_clock_ns[0] * 1e-9 < 0.2
        if started is not None and flying and now - last_sample > 1.0:
            # the last sample while the world still moves: the graph's shutdown is no flight
            cpu1, wall1, last_sample = _cpu_ticks(), now, now
    stderr = proc.stderr.read()
    node.destroy_node()
    rclpy.shutdown()
    if proc.returncode != 0 or started is None:
        print(stderr[-3000:])
        return 1
    wall = wall1 - started
    clocks = sorted(t for t, at in arrivals['clock'].items() if at <= wall1 * 1e9)
    sim = (clocks[-1] - clocks[0]) * 1e-9
    print(f'paper_closed_loop in lockstep at real_time_factor {args.factor}, recorder on '
          f'({os.cpu_count()} cores, {os.uname().machine}):')
    print(f'  {sim:.2f} s of sim time in {wall:.2f} s of wall time: '
          f'{sim / wall:.2f}x real time ({len(clocks)} instants, '
          f'{1e3 * wall / len(clocks):.2f} ms each)')
    hops = {'heights+clock -> gap (gap_estimator)': [], 'gap -> command (supervisor)': [],
            'command -> next clock (scenario DONE, physics_sim steps)': []}
    for t, nxt in zip(clocks, clocks[1:]):
        c, g, k = arrivals['clock'][t], arrivals['gap'].get(t), arrivals['command'].get(t)
        if g is None or k is None or g < c or k < g:
            continue
        hops['heights+clock -> gap (gap_estimator)'].append(g - c)
        hops['gap -> command (supervisor)'].append(k - g)
        hops['command -> next clock (scenario DONE, physics_sim steps)'].append(
            arrivals['clock'][nxt] - k)
    print('  one control period, as seen arriving here (median / p90 ms):')
    for name, values in hops.items():
        v = np.array(values) * 1e-6
        if len(v):
            print(f'    {name:58s} {np.median(v):6.2f} / {np.percentile(v, 90):6.2f}')
    print('  CPU per node over the flight (% of one core):')
    for name in NODES:
        if name in cpu1:
            print(f'    {name:14s} {100 * (cpu1[name] - cpu0.get(name, 0.0)) / wall:5.1f}')
    from lockstep_floor import measure
    for like_nodes, what in ((False, 'the same chain of bare rclpy nodes'),
                             (True, "the same with the nodes' sim-time clocks and timers")):
        rate, floor = measure(like_nodes=like_nodes)
        print(f'  the middleware floor, {what} (bench/lockstep_floor.py): '
              f'{1e3 / rate:.2f} ms an instant, at most {floor:.2f}x real time; the flight '
              f'takes {wall / len(clocks) * rate:.2f}x its time')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
