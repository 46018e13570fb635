"""How fast physics_sim runs: sustained real-time factor and CPU use (prints the figures).

Starts the node as a process with every topic at its default rate and subscribes to all of
them (raw, so this process stays cheap), then measures

1. as fast as possible (``real_time_factor:=0``): sim seconds per wall second, and sim seconds
   per CPU second of the node's process group (the factor one free core would sustain; this
   stays honest on a loaded machine, where the wall figure drops with the CPU share);
2. at ``real_time_factor:=1``: the node's CPU use (% of one core), in the EventsExecutor the
   nodes spin in and in rclpy's SingleThreadedExecutor as the baseline, with their ratio,
   and a bare rclpy stand-in publishing the same messages at the same rates (the floor);
3. the node's hot path in-process without DDS (cost of one sim second of steps + messages).

Run: ``source scripts/env.sh && python bench/bench_physics_sim.py [--seconds 10]``.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Iterable

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / 'config' / 'prototype.yaml'
#: What physics_sim publishes (all subscribed while it is measured).
PUBLISHED = ('wheel_rpm/measured', 'height/left_front', 'height/right_front',
             'height/left_rear', 'height/right_rear', 'odom', 'sim/gap_truth', 'joint_states',
             'clock')
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(50 + os.getpid() % 52))   # <= 101: not ephemeral


def group_cpu_s(pgid: int) -> float:
    """User + system CPU seconds of every process in a process group (all threads)."""
    total = 0
    for entry in os.listdir('/proc'):
        if not entry.isdigit():
            continue
        try:
            with open(f'/proc/{entry}/stat') as f:
                fields = f.read().rsplit(')', 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == pgid:   # fields after the name: state ppid pgrp ...
            total += int(fields[11]) + int(fields[12])
    return total / os.sysconf('SC_CLK_TCK')


def stop_processes(procs: Iterable[subprocess.Popen], timeout: float = 15.0) -> None:
    """SIGINT every process, then wait for each; kill one that outlives ``timeout``."""
    for p in procs:
        p.send_signal(signal.SIGINT)
    for p in procs:
        try:
            p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            p.kill()


def start_sim(factor: float, extra: list[str], executor: str = 'events') -> subprocess.Popen:
    """Start physics_sim at a factor, as its own process group, in the named executor."""
    from pmeds_ros.nodes.common import EXECUTOR_ENV
    return subprocess.Popen(
        [sys.executable, '-m', 'pmeds_ros.nodes.physics_sim', '--ros-args', '--params-file',
         str(CONFIG), '-p', f'real_time_factor:={factor}', '-p', 'diagnostics_period_s:=0.25',
         *extra],
        cwd=REPO, env={**os.environ, EXECUTOR_ENV: executor}, start_new_session=True,
        stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)


def measure(factor: float, seconds: float, extra: list[str] = (),
            executor: str = 'events') -> dict[str, float]:
    """Run the sim with a subscriber on every topic; return wall factor, CPU figures."""
    import rclpy
    from rclpy.node import Node

    from pmeds_ros.nodes.common import COMMAND_QOS, SENSOR_QOS
    from pmeds_ros.topics import CONTRACT_TOPICS, message_class

    published = PUBLISHED
    proc = start_sim(factor, list(extra), executor)
    rclpy.init()
    node = Node('bench_listener')
    counts = {t: 0 for t in published}
    sim_times: list[tuple[float, float]] = []

    def count(topic):
        def on(_data) -> None:
            counts[topic] += 1
        return on

    for topic in published:
        qos = SENSOR_QOS if topic.startswith('height/') else COMMAND_QOS
        node.create_subscription(message_class(CONTRACT_TOPICS[topic]), topic, count(topic),
                                 qos, raw=True)

    def on_diag(msg) -> None:
        for status in msg.status:
            if status.name.endswith(': simulation'):
                values = {kv.key: kv.value for kv in status.values}
                sim_times.append((time.monotonic(), float(values['sim_time_s']),
                                  float(values['lost_sim_time_s'])))
    node.create_subscription(message_class('diagnostic_msgs/msg/DiagnosticArray'),
                             'diagnostics', on_diag, COMMAND_QOS)
    try:
        warm_end = time.monotonic() + 4.0   # start-up, numba cache load, discovery
        while time.monotonic() < warm_end or not sim_times:
            rclpy.spin_once(node, timeout_sec=0.05)
        cpu0, t_cpu0 = group_cpu_s(proc.pid), time.monotonic()
        start, n0 = sim_times[-1], len(sim_times)
        counts0 = dict(counts)
        end = time.monotonic() + seconds
        while time.monotonic() < end or len(sim_times) == n0:
            rclpy.spin_once(node, timeout_sec=0.05)
        cpu1, t_cpu1, last = group_cpu_s(proc.pid), time.monotonic(), sim_times[-1]
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=15)
        node.destroy_node()
        rclpy.try_shutdown()
    wall, sim_s, cpu = last[0] - start[0], last[1] - start[1], cpu1 - cpu0
    lost = last[2] - start[2]
    return {'wall_factor': sim_s / wall, 'lost_sim_s': lost,
            'sim_per_cpu_s': sim_s / cpu if cpu else 0.0,
            'cpu_percent': 100.0 * cpu / (t_cpu1 - t_cpu0),
            'received_per_sim_s': {t: (counts[t] - counts0[t]) / sim_s for t in published}}


def hot_path(sim_seconds: float = 3.0) -> float:
    """Wall seconds per sim second of the node's stepping and publishing, in-process."""
    import rclpy

    from pmeds_ros.nodes.physics_sim import PhysicsSim
    rclpy.init(args=['--ros-args', '--params-file', str(CONFIG)])
    node = PhysicsSim()
    try:
        node.gate.offer([-3500.0, -3500.0, 3500.0, 3500.0], 0.0)
        node.gate.configure(timeout_s=1e6)
        end = 1000 + int(sim_seconds * 1000)
        while node.pacer.steps < 1000:
            node._advance(node._steps_to_event())
        t0 = time.perf_counter()
        while node.pacer.steps < end:   # what the pacing timer does, minus the waiting
            node._advance(node._steps_to_event())
        return (time.perf_counter() - t0) / sim_seconds
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def bare_world(fast: bool = False) -> int:
    """Run a bare rclpy stand-in of physics_sim at real time: its floor of CPU.

    Every 5 ms a clock and four heights, every other one odom, measured rpm, gap truth and
    joint states, with physics_sim's types, QoS and executor loop, and no physics.  ``fast``:
    as many of those 5 ms ticks as it can, in bursts of 5 ms of wall time as physics_sim's
    own as-fast-as-possible loop, the clock carrying the sim time (ticks x 5 ms).
    """
    import rclpy
    from nav_msgs.msg import Odometry
    from pmeds_msgs.msg import GapState, WheelRpm
    from rclpy.time import Time
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState, Range

    from pmeds_ros.nodes.common import COMMAND_QOS, SENSOR_QOS, spin_node

    def build():
        node = rclpy.create_node('bare_world')
        types = {'wheel_rpm/measured': WheelRpm, 'odom': Odometry, 'sim/gap_truth': GapState,
                 'joint_states': JointState, 'clock': Clock}
        pubs = {t: node.create_publisher(types.get(t, Range), t,
                                         SENSOR_QOS if t.startswith('height/') else COMMAND_QOS)
                for t in PUBLISHED}
        ticks = [0]

        def tick() -> None:
            ticks[0] += 1
            stamp = Time(nanoseconds=ticks[0] * 5_000_000).to_msg() if fast \
                else node.get_clock().now().to_msg()
            pubs['clock'].publish(Clock(clock=stamp))
            for topic, pub in pubs.items():
                if topic.startswith('height/'):
                    msg = Range(range=0.01)
                    msg.header.stamp = stamp
                    pub.publish(msg)
                elif topic != 'clock' and ticks[0] % 2 == 0:
                    msg = types[topic]()
                    msg.header.stamp = stamp
                    pub.publish(msg)

        def burst() -> None:
            end = time.monotonic() + 0.005
            while time.monotonic() < end:
                tick()
        if fast:
            node.create_timer(0.001, burst)
        else:
            node.create_timer(0.005, tick)
        return node
    return spin_node(build, sys.argv)


def measure_bare(seconds: float, fast: bool = False) -> float:
    """Return the bare stand-in's CPU (% of one core) with a subscriber on every topic.

    ``fast``: the stand-in as fast as it can; return its sim seconds per CPU second instead
    (from the clock it publishes), the floor of physics_sim's own figure.
    """
    import rclpy
    from rclpy.node import Node

    from pmeds_ros.nodes.common import COMMAND_QOS, SENSOR_QOS, stamp_ns
    from pmeds_ros.topics import CONTRACT_TOPICS, message_class
    proc = subprocess.Popen([sys.executable, __file__, '--bare-world'] +
                            (['--fast'] if fast else []), cwd=REPO,
                            start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.STDOUT)
    rclpy.init()
    node = Node('bench_listener')
    sim_ns = [0]

    def on_clock(msg) -> None:
        sim_ns[0] = max(sim_ns[0], stamp_ns(msg.clock))
    for topic in PUBLISHED:
        qos = SENSOR_QOS if topic.startswith('height/') else COMMAND_QOS
        if topic == 'clock':
            node.create_subscription(message_class(CONTRACT_TOPICS[topic]), topic, on_clock,
                                     qos)
        else:
            node.create_subscription(message_class(CONTRACT_TOPICS[topic]), topic,
                                     lambda _d: None, qos, raw=True)
    try:
        warm_end = time.monotonic() + 4.0
        while time.monotonic() < warm_end:
            rclpy.spin_once(node, timeout_sec=0.05)
        cpu0, t0, sim0 = group_cpu_s(proc.pid), time.monotonic(), sim_ns[0]
        end = t0 + seconds
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
        cpu1, t1, sim1 = group_cpu_s(proc.pid), time.monotonic(), sim_ns[0]
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=15)
        node.destroy_node()
        rclpy.try_shutdown()
    if fast:
        return (sim1 - sim0) * 1e-9 / max(cpu1 - cpu0, 1e-9)
    return 100.0 * (cpu1 - cpu0) / (t1 - t0)


def main() -> int:
    """Print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=10.0, help='wall seconds per run')
    parser.add_argument('--param', action='append', default=[], metavar='NAME:=VALUE',
                        help='extra node parameter, e.g. clock_rate_hz:=1000.0 (repeatable)')
    parser.add_argument('--bare-world', action='store_true', help=argparse.SUPPRESS)
    parser.add_argument('--fast', action='store_true', help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.bare_world:
        return bare_world(args.fast)
    extra = [a for p in args.param for a in ('-p', p)]
    if extra:
        print('node parameters: ' + ' '.join(args.param))
    print(f'machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} '
          '(other processes share the cores: compare sim s per CPU s)')
    fast = measure(0.0, args.seconds, extra)
    print(f'as fast as possible: {fast["wall_factor"]:.1f} x wall clock; '
          f'{fast["sim_per_cpu_s"]:.1f} sim s per CPU s of the node (= factor on one free core)')
    floor_fast = measure_bare(args.seconds, fast=True)
    print(f'  bare rclpy stand-in with the same messages per sim second (the floor): '
          f'{floor_fast:.1f} sim s per CPU s; physics_sim reaches '
          f'{fast["sim_per_cpu_s"] / floor_fast:.2f} of it')
    print('  messages received per sim second: ' + ', '.join(
        f'{t} {n:.0f}' for t, n in fast['received_per_sim_s'].items()))
    real = {}
    for executor in ('single', 'events'):      # the baseline first
        real[executor] = run = measure(1.0, args.seconds, extra, executor)
        print(f'real_time_factor 1, {executor}: CPU {run["cpu_percent"]:.1f} % of one core '
              f'(achieved factor {run["wall_factor"]:.3f}; {run["lost_sim_s"]:.2f} s of sim '
              'time dropped when the process was held up longer than max_lag_s)')
    print(f'  CPU events / single: '
          f'{real["events"]["cpu_percent"] / real["single"]["cpu_percent"]:.2f}')
    floor = measure_bare(args.seconds)
    print(f'  bare rclpy stand-in with the same traffic (the floor): CPU {floor:.1f} % of one '
          f'core; physics_sim / floor {real["events"]["cpu_percent"] / floor:.2f}')
    cost = hot_path()
    print(f'hot path in-process (no subscribers): {1000 * cost:.1f} ms per sim second '
          f'-> {1 / cost:.1f} x on one core')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
