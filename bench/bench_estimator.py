"""Figures of the gap estimator: core cost per update, accuracy, and the node's latency.

- cost of the pure core per 4-sensor update (CPU time of the thread, and wall time);
- ``--accuracy``: RMS errors on synthetic motions and on the car simulator, and the response
  to a 6 Hz heave with the model's frequency right and 10 % off;
- ``--node``: from publishing a cycle's last Range to receiving its GapState, with the node in
  a process of its own (as deployed) over DDS on this host;
- ``--floor``: the node's CPU share fed by physics_sim at real time, beside a bare rclpy
  stand-in on the same heights that publishes a GapState per cycle and computes nothing
  (what rclpy alone costs for this traffic).

Prints figures; asserts nothing.  Run: ``.venv/bin/python bench/bench_estimator.py
[--accuracy]``, and for ``--node`` first ``source scripts/env.sh``.
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from pmeds_ros.estimation.config import EstimatorConfig  # noqa: E402
from pmeds_ros.estimation.estimator import GapEstimator, RangeReading  # noqa: E402
from pmeds_ros.estimation.evaluate import (heave_sine_response, on_simulator,  # noqa: E402
                                           on_synthetic)
from pmeds_ros.estimation.kernels import COMPILED  # noqa: E402
from pmeds_ros.estimation.synthetic import (corrupt, motion, ranges_of,  # noqa: E402
                                            SENSOR_RATE_HZ)
from pmeds_ros.params import load_params_file  # noqa: E402


def core_cost(model: str, n: int = 4000, skew_s: float = 0.0,
              block: int = 250) -> dict[str, dict[str, float]]:
    """Return the cost per 4-sensor update in microseconds (median and 99th percentile).

    CPU time of this thread (what the update costs, whatever else the machine runs) and wall
    time (what it costs here and now, preemption included), of the estimator as it runs
    (``fast``: compiled Kalman kernels when numba is there) and of its plain-numpy reference
    (``reference``, ``compiled=False``).  The two are fed the same readings in alternating
    blocks, so both see the same phases of a shared machine's load and their ratio holds.

    :param model: ``estimator.process_model``.
    :param n: number of updates timed.
    :param skew_s: spread of the four sensors' sample instants within one cycle.
    :param block: updates timed in a row before switching to the other estimator.
    """
    cfg = EstimatorConfig.from_params({'estimator.process_model': model})
    t = np.arange(n) / SENSOR_RATE_HZ
    plane, _ = motion('hover', t)
    z = corrupt(ranges_of(plane, cfg), np.random.default_rng(0), 1e-4, 0.002)
    skew = np.arange(4) * skew_s / 3.0
    readings = [[RangeReading(float(z[k, i]), float(t[k] + skew[i]), 0.002, 0.08)
                 for i in range(4)] for k in range(n)]
    runs = {'fast': (GapEstimator(cfg), [], []),
            'reference': (GapEstimator(cfg, compiled=False), [], [])}
    for first in range(0, n, block):
        for est, cpu, wall in runs.values():
            for k in range(first, min(first + block, n)):
                row = readings[k]
                start_cpu, start_wall = time.thread_time_ns(), time.perf_counter_ns()
                for i in range(4):
                    est.add_reading(i, row[i], row[i].stamp_s)
                cpu.append((time.thread_time_ns() - start_cpu) / 1e3)
                wall.append((time.perf_counter_ns() - start_wall) / 1e3)
    out = {}
    for run, (_, cpu, wall) in runs.items():
        out[run] = {}
        for name, values in (('cpu', cpu), ('wall', wall)):
            body = sorted(values[n // 10:])
            out[run][f'{name}_median_us'] = statistics.median(body)
            out[run][f'{name}_p99_us'] = body[int(0.99 * len(body))]
    return out


def print_accuracy() -> None:
    """Print RMS errors (mm, mm/s) on synthetic motions and on the simulator."""
    print('accuracy, RMS over 2.7 s after the start; gap: worst wheel (goals 0.05 hover, '
          '0.1 driving, 0.15 one sensor lost):')
    for model in ('oscillator', 'constant_acceleration'):
        params = {'estimator.process_model': model}
        for kind in ('hover', 'accelerate'):
            for dead in (None, 1):
                e = [on_synthetic(kind, seed, params, dead) for seed in (1, 2, 3)]
                print(f'  synthetic {model:22s} {kind:10s} '
                      f'{"one dead" if dead is not None else "all four":8s} gap '
                      f'{max(x.worst_gap_rms for x in e) * 1e3:.4f} mm   heave rate '
                      f'{max(x.heave_rate_rms for x in e) * 1e3:5.2f} mm/s (motion '
                      f'{e[0].truth_heave_rate_rms * 1e3:4.1f})')
    values = load_params_file(Path(__file__).resolve().parents[1] / 'config/prototype.yaml')
    cases = [('hover', {}), ('rear -500 rpm', {'rear_drop_rpm': 500.0}),
             ('RF dead', {'failed': 'right_front'}),
             ('LF stuck', {'failed': 'left_front', 'fault': 'stuck'})]
    for name, kwargs in cases:
        e = [on_simulator(values, seed=seed, **kwargs) for seed in (1, 2, 3)]
        print(f'  simulator {name:14s} gap {max(x.worst_gap_rms for x in e) * 1e3:.4f} mm   '
              f'heave rate {max(x.heave_rate_rms for x in e) * 1e3:5.2f} mm/s (motion '
              f'{e[0].truth_heave_rate_rms * 1e3:4.1f})')
    print('6 Hz heave of 0.5 mm: gain and lag of heave, then of heave rate:')
    for model_hz in (6.0, 5.5, 6.6):
        g, lag, rg, rlag = heave_sine_response(model_hz)
        print(f'  model {model_hz:.1f} Hz: heave x{g:.3f} {lag * 1e3:+.2f} ms   '
              f'rate x{rg:.3f} {rlag * 1e3:+.2f} ms')


def node_latency(seconds: float = 5.0) -> dict[str, float]:
    """Return Range -> GapState latency figures (ms) of the node running as a process."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.time import Time
    from sensor_msgs.msg import Range

    from pmeds_msgs.msg import GapState
    from pmeds_ros.conventions import HEIGHT_TOPICS
    from pmeds_ros.nodes.common import COMMAND_QOS, SENSOR_QOS

    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               ROS_DOMAIN_ID=str(random.randrange(50, 102)))   # <= 101: below ephemeral ports
    os.environ.update(env)
    root = Path(__file__).resolve().parents[1]
    proc = subprocess.Popen([sys.executable, '-m', 'pmeds_ros.nodes.gap_estimator',
                             '--ros-args', '--params-file', str(root / 'config/prototype.yaml')],
                            env=env, cwd=root, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    ctx = Context()
    rclpy.init(context=ctx)
    node = Node('bench_estimator', context=ctx)
    pubs = [node.create_publisher(Range, t, SENSOR_QOS) for t in HEIGHT_TOPICS]
    sent: dict[int, float] = {}
    latency: list[float] = []

    def on_gap(msg: GapState) -> None:
        key = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if key in sent:
            latency.append((time.perf_counter() - sent.pop(key)) * 1e3)

    node.create_subscription(GapState, 'gap', on_gap, COMMAND_QOS)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    cfg = EstimatorConfig.from_params()
    ranges = ranges_of(np.array([[0.0075, 0.002, -0.003]]), cfg)[0]

    def publish_cycle() -> None:
        stamp_ns = node.get_clock().now().nanoseconds
        stamp = Time(nanoseconds=stamp_ns).to_msg()
        noisy = ranges + np.random.default_rng(stamp_ns % 2**32).normal(0, 1e-4, 4)
        for i, pub in enumerate(pubs):
            msg = Range(min_range=0.002, max_range=0.08, range=float(noisy[i]))
            msg.header.stamp = stamp
            pub.publish(msg)
        sent[stamp_ns] = time.perf_counter()

    period = 1.0 / SENSOR_RATE_HZ
    try:
        deadline = time.monotonic() + 60.0          # start-up and discovery, not timed
        while not latency and time.monotonic() < deadline:
            publish_cycle()
            executor.spin_once(timeout_sec=period)
        latency.clear()
        sent.clear()
        next_t = time.perf_counter()
        end = next_t + seconds
        while next_t < end:
            publish_cycle()
            next_t += period
            while time.perf_counter() < next_t:
                executor.spin_once(timeout_sec=max(0.0, next_t - time.perf_counter()))
        for _ in range(20):
            executor.spin_once(timeout_sec=0.01)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
    body = sorted(latency)
    cycles = int(seconds * SENSOR_RATE_HZ)
    return {'received': len(latency), 'sent': cycles,
            'median_ms': statistics.median(body) if body else float('nan'),
            'p99_ms': body[int(0.99 * len(body))] if body else float('nan')}


def node_cpu_per_cycle(n: int = 2000) -> dict[str, float]:
    """Return the node's own CPU time per cycle (us): four Range callbacks and a publish.

    The callbacks are called directly on a node in this process, so DDS delivery and the
    executor are left out and the figure does not depend on what else the machine runs.
    """
    import rclpy
    from rclpy.context import Context
    from rclpy.time import Time
    from sensor_msgs.msg import Range

    from pmeds_ros.nodes.gap_estimator import GapEstimatorNode

    ctx = Context()
    rclpy.init(context=ctx)
    node = GapEstimatorNode(context=ctx)
    cfg = EstimatorConfig.from_params()
    z = corrupt(ranges_of(np.tile([0.0075, 0.002, -0.003], (n, 1)), cfg),
                np.random.default_rng(0), 1e-4)
    t0 = node.get_clock().now().nanoseconds
    msgs = []
    for k in range(n):
        row = []
        for i in range(4):
            m = Range(min_range=0.002, max_range=0.08, range=float(z[k, i]))
            m.header.stamp = Time(nanoseconds=t0 + k * 5_000_000).to_msg()
            row.append(m)
        msgs.append(row)
    cpu = []
    try:
        for row in msgs:
            start = time.thread_time_ns()
            for i, m in enumerate(row):
                node._on_range(i, m)
            cpu.append((time.thread_time_ns() - start) / 1e3)
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    body = sorted(cpu[n // 10:])
    return {'published': node.published, 'median_us': statistics.median(body),
            'p99_us': body[int(0.99 * len(body))]}


def bare() -> int:
    """Run the bare stand-in: the four heights in, a GapState out per cycle, no estimation.

    It has the node's timers too (doing nothing): on sim time a timer costs the executor work
    at every clock message.
    """
    import rclpy
    from sensor_msgs.msg import Range

    from pmeds_msgs.msg import GapState
    from pmeds_ros.conventions import HEIGHT_TOPICS
    from pmeds_ros.nodes.common import COMMAND_QOS, SENSOR_QOS, spin_node

    def build():
        node = rclpy.create_node('bare_estimator')
        pub = node.create_publisher(GapState, 'bare/gap', COMMAND_QOS)
        seen = [0]

        def on_range(msg: Range) -> None:
            seen[0] += 1
            if seen[0] % 4 == 0:
                gap = GapState(left_front=msg.range, right_front=msg.range,
                               left_rear=msg.range, right_rear=msg.range, valid=True)
                gap.header.stamp = msg.header.stamp
                pub.publish(gap)
        for topic in HEIGHT_TOPICS:
            node.create_subscription(Range, topic, on_range, SENSOR_QOS)
        # the node's own timers, on the same clock: the quiet-sensor poll and diagnostics
        node.create_timer(EstimatorConfig.from_params().sensor_timeout, lambda: None)
        node.create_timer(1.0, lambda: None)
        return node
    return spin_node(build, sys.argv)


def node_floor(seconds: float = 10.0) -> dict[str, float]:
    """Return the CPU shares (% of one core) of gap_estimator and its bare stand-in.

    Both run at once on the heights of one physics_sim at real_time_factor 1 (all on sim
    time, in the nodes' executor), so both see the same traffic and the same machine.
    """
    from bench_physics_sim import group_cpu_s, start_sim, stop_processes
    root = Path(__file__).resolve().parents[1]
    sim_args = ['--ros-args', '-p', 'use_sim_time:=true']
    procs = {
        'sim': start_sim(1.0, []),
        'gap_estimator': subprocess.Popen(
            [sys.executable, '-m', 'pmeds_ros.nodes.gap_estimator', *sim_args,
             '--params-file', str(root / 'config/prototype.yaml')], cwd=root,
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True),
        'bare': subprocess.Popen([sys.executable, __file__, '--bare', *sim_args], cwd=root,
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                 start_new_session=True),
    }
    try:
        time.sleep(6.0)                       # start-up, kernels, discovery
        names = ('gap_estimator', 'bare')
        cpu0, t0 = {n: group_cpu_s(procs[n].pid) for n in names}, time.monotonic()
        time.sleep(seconds)
        cpu1, t1 = {n: group_cpu_s(procs[n].pid) for n in names}, time.monotonic()
    finally:
        stop_processes(procs.values())
    return {f'{n}_percent': 100.0 * (cpu1[n] - cpu0[n]) / (t1 - t0) for n in names}


def main() -> None:
    """Print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--node', action='store_true', help='also time the ROS node')
    parser.add_argument('--accuracy', action='store_true', help='also print accuracy figures')
    parser.add_argument('--floor', action='store_true',
                        help='also the node\'s CPU beside a bare rclpy stand-in')
    parser.add_argument('--bare', action='store_true', help=argparse.SUPPRESS)
    args, _ = parser.parse_known_args()
    if args.bare:
        raise SystemExit(bare())
    print('gap estimator core, one update of four Range readings (goal < 50 us; Kalman '
          f'kernels {"compiled" if COMPILED else "NOT compiled: numpy reference"}):')
    for model in ('oscillator', 'constant_acceleration'):
        for skew in (0.0, 0.004):
            both = core_cost(model, skew_s=skew)
            r, ref = both['fast'], both['reference']
            what = 'same instant' if skew == 0.0 else f'spread {skew * 1e3:.0f} ms'
            print(f'  {model:22s} {what:14s} cpu median {r["cpu_median_us"]:6.1f} us '
                  f'p99 {r["cpu_p99_us"]:6.1f} us | wall median {r["wall_median_us"]:6.1f} us '
                  f'p99 {r["wall_p99_us"]:7.1f} us | numpy reference cpu median '
                  f'{ref["cpu_median_us"]:6.1f} us, '
                  f'{ref["cpu_median_us"] / r["cpu_median_us"]:.1f}x')
    if args.accuracy:
        print_accuracy()
    if args.floor:
        r = node_floor()
        print(f'gap_estimator node on physics_sim\'s heights at real time: CPU '
              f'{r["gap_estimator_percent"]:.1f} % of one core; bare rclpy stand-in on the '
              f'same heights (the floor) {r["bare_percent"]:.1f} %: '
              f'{r["gap_estimator_percent"] / max(r["bare_percent"], 1e-9):.2f}x the floor')
    if args.node:
        r = node_cpu_per_cycle()
        print('gap_estimator node, CPU per cycle (4 Range callbacks + GapState publish, '
              f'in-process): median {r["median_us"]:.1f} us   p99 {r["p99_us"]:.1f} us')
        r = node_latency()
        print('gap_estimator node, last Range of a cycle published -> GapState received '
              '(separate process, DDS on this host):')
        print(f'  {r["received"]} of {r["sent"]} cycles answered; median {r["median_ms"]:.2f} ms'
              f'   p99 {r["p99_ms"]:.2f} ms')


if __name__ == '__main__':
    main()
