"""CPU share of live_view with one Foxglove client subscribed to everything (prints figures).

Flies nothing: ``bringup live_view:=true`` at real_time_factor 1 (physics_sim, gap_estimator,
supervisor in lockstep publish every topic at the graph's rates), a Foxglove client in this
process subscribed to every channel the server advertises, reading all of it.  Measured from
/proc over the same wall seconds, one after the other in the same run:

1. live_view serving that client (every contract topic forwarded, the scene at 10 Hz);
2. the floor: a bare rclpy node (``--floor``) with raw subscriptions to the same topics and
   the same QoS, spinning in the same executor, doing nothing with what it takes (what any
   viewer of the whole graph costs in this Python, before it sends anything);
3. live_view with no client (it then holds no subscription).

The issue's goal is <= 10 % of a core for (1).  No assertion: a shared machine's figures move
with its load, compare (1) with (2) of the same run.

Run: ``source scripts/env.sh && python bench/bench_live_view.py [--seconds 20]``
(``PMEDS_BENCH_PYSPY=out.txt``: also a py-spy profile of (1), if py-spy is installed).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import re
import socket
import subprocess
import sys
import threading
import time

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / 'test'))
sys.path.insert(0, str(REPO / 'bench'))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(50 + os.getpid() % 52))   # <= 101: not ephemeral

from bench_physics_sim import stop_processes  # noqa: E402


def cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process (all its threads)."""
    with open(f'/proc/{pid}/stat') as f:
        fields = f.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def thread_cpu_s(pid: int) -> dict[str, float]:
    """Return CPU seconds by thread name (threads of one name added up)."""
    found: dict[str, float] = {}
    for task in Path(f'/proc/{pid}/task').iterdir():
        try:
            text = (task / 'stat').read_text()
        except OSError:
            continue
        name = text[text.index('(') + 1:text.rindex(')')]
        fields = text.rsplit(')', 1)[1].split()
        found[name] = found.get(name, 0.0) + (int(fields[11]) + int(fields[12])) / \
            os.sysconf('SC_CLK_TCK')
    return found


def share(pid: int, seconds: float, while_waiting=None) -> float:
    """Return a process's CPU use over ``seconds`` of wall time, % of one core."""
    c0, t0 = cpu_s(pid), time.monotonic()
    end = t0 + seconds
    while time.monotonic() < end:
        if while_waiting is not None:
            while_waiting(min(0.2, end - time.monotonic()))
        else:
            time.sleep(min(0.2, max(end - time.monotonic(), 0.0)))
    return 100.0 * (cpu_s(pid) - c0) / (time.monotonic() - t0)


def floor() -> int:
    """Run the stand-in: raw subscriptions to every contract topic, as live_view makes them."""
    import rclpy
    from pmeds_ros.nodes.common import make_executor
    from pmeds_ros.nodes.live_view import VIEW_LATCHED_QOS, VIEW_QOS
    from pmeds_ros.topics import CONTRACT_TOPICS, message_class, SUPERVISOR_STATUS
    rclpy.init()
    node = rclpy.create_node('live_view_floor')
    count = [0]

    def take(_data: bytes) -> None:
        count[0] += 1
    for topic, type_name in CONTRACT_TOPICS.items():
        node.create_subscription(message_class(type_name), topic, take,
                                 VIEW_LATCHED_QOS if topic == SUPERVISOR_STATUS else VIEW_QOS,
                                 raw=True)
    executor = make_executor()
    executor.add_node(node)
    print('floor up', flush=True)
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    finally:
        print(f'floor took {count[0]} messages', flush=True)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def main() -> int:
    """Run the three measurements and print them."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seconds', type=float, default=20.0, help='wall seconds per figure')
    parser.add_argument('--floor', action='store_true', help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.floor:
        return floor()
    from foxglove_client import FoxgloveClient
    from rosproc import executable

    port = _free_port()
    env = {**os.environ, 'PYTHONUNBUFFERED': '1'}
    bringup = subprocess.Popen([executable('bringup'), 'live_view:=true', f'live_port:={port}'],
                               env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                               text=True, start_new_session=True)
    lines: list[str] = []
    threading.Thread(target=lambda: lines.extend(bringup.stdout), daemon=True).start()
    procs = [bringup]
    try:
        deadline = time.monotonic() + 60.0
        pid = None
        while pid is None:
            found = [re.search(r'started live_view \(pid (\d+)\)', x) for x in list(lines)]
            pid = next((int(m.group(1)) for m in found if m), None)
            if time.monotonic() > deadline or bringup.poll() is not None:
                print(''.join(lines), file=sys.stderr)
                return 1
            time.sleep(0.2)
        while True:
            try:
                client = FoxgloveClient(f'ws://127.0.0.1:{port}')
                break
            except OSError:
                time.sleep(0.3)
        client.pump(1.0)
        topics = sorted(client.topics())
        client.subscribe(*topics)
        client.pump(5.0)                                 # warm up: subscriptions matched
        before = sum(len(v) for v in client.received.values())
        if os.environ.get('PMEDS_BENCH_PYSPY'):          # a profile of the served minute
            subprocess.Popen(['py-spy', 'record', '-p', str(pid), '-d', str(int(args.seconds)),
                              '-o', os.environ['PMEDS_BENCH_PYSPY'], '-f', 'raw', '-r', '200'])
        threads0 = thread_cpu_s(pid)
        served = share(pid, args.seconds, client.pump)
        threads = {k: 100.0 * (v - threads0.get(k, 0.0)) / args.seconds
                   for k, v in thread_cpu_s(pid).items()}
        rate = (sum(len(v) for v in client.received.values()) - before) / args.seconds
        client.close()

        stand_in = subprocess.Popen([sys.executable, __file__, '--floor'], env=env,
                                    stdout=subprocess.PIPE, text=True)
        procs.insert(0, stand_in)
        stand_in.stdout.readline()
        time.sleep(5.0)                                  # matched, as live_view was
        bare = share(stand_in.pid, args.seconds)
        stop_processes([stand_in])
        procs.remove(stand_in)
        idle = share(pid, args.seconds)
    finally:
        stop_processes(procs)
    print(f'live_view, one client subscribed to all {len(topics)} channels '
          f'({rate:.0f} messages/s to it): {served:.1f} % of a core')
    print(f'floor, a bare rclpy node with raw subscriptions to the same topics: {bare:.1f} %'
          f' (live_view / floor: {served / bare:.2f})' if bare > 0 else 'floor: 0 %')
    print('  by thread: ' + ', '.join(f'{k} {v:.1f} %' for k, v in sorted(
        threads.items(), key=lambda kv: -kv[1]) if v >= 0.05))
    print(f'live_view with no client: {idle:.1f} %')
    print('goal (issue 20): <= 10 % of a core with one client subscribed to everything')
    print(f'load average: {os.getloadavg()[0]:.2f} (1 min)')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
