"""CPU share of live_view with one Foxglove client subscribed to everything (prints figures).

Flies nothing: ``bringup`` at real_time_factor 1 (physics_sim, gap_estimator, supervisor in
lockstep publish every topic at the graph's rates) and, side by side on that graph, measured
from /proc over the same wall seconds (a shared machine's load moves within minutes: only
figures of the same window compare), each process in a session of its own as bringup starts
its nodes:

- ``live_view``: this checkout's, with the command line ``bringup live_view:=true`` gives
  it, and a Foxglove client in this process subscribed to every channel it advertises;
- ``baseline`` (``--baseline DIR``): another checkout's live_view (``git worktree add DIR
  <commit>``), the same command line on its own port, with its own client;
- ``floor``: a bare rclpy node (``--floor``) with raw subscriptions to the same topics and
  QoS, spinning in the same executor, doing nothing with what it takes: what any viewer of
  the whole graph costs in this Python before it sends anything;
- ``floor+sdk``: the same, each raw message handed at once to foxglove-sdk's ``Channel.log``
  (the subscription's callback is the SDK's own method: no Python of ours) on a server with
  the same channels, with its own client subscribed to everything.

Then live_view (and the baseline) with no client: they then hold no subscription.  The
issue's goal is <= 10 % of a core for live_view with its client.  No assertion.

Run: ``source scripts/env.sh && python bench/bench_live_view.py [--seconds 20] [--rounds 3]
[--baseline DIR]`` (``PMEDS_BENCH_PYSPY=out.txt``: also a py-spy profile of the first window,
``--gil``: the samples where live_view's Python holds the interpreter).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import re
import socket
import statistics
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


def shares(pids: dict[str, int], seconds: float) -> dict[str, float]:
    """Return each process's CPU use over the same ``seconds`` of wall time, % of one core."""
    c0, t0 = {k: cpu_s(p) for k, p in pids.items()}, time.monotonic()
    time.sleep(seconds)
    c1, t1 = {k: cpu_s(p) for k, p in pids.items()}, time.monotonic()
    return {k: 100.0 * (c1[k] - c0[k]) / (t1 - t0) for k in pids}


def floor(port: int | None) -> int:
    """Run a stand-in: raw subscriptions to every contract topic, as live_view makes them.

    :param port: None: bare (a callback that counts); a port: each message to foxglove-sdk's
        ``Channel.log`` of a server with live_view's channels on that port.
    """
    import rclpy
    from pmeds_ros.live.channels import ClientTwists, served_topics
    from pmeds_ros.live.server import LiveServer
    from pmeds_ros.nodes.common import make_executor
    from pmeds_ros.nodes.live_view import VIEW_LATCHED_QOS, VIEW_QOS
    from pmeds_ros.topics import CMD_VEL, CONTRACT_TOPICS, message_class, SUPERVISOR_STATUS
    rclpy.init()
    node = rclpy.create_node('live_view_floor' if port is None else 'live_view_floor_sdk')
    count = [0]

    def take(_data: bytes) -> None:
        count[0] += 1
    server = None
    if port is not None:
        server = LiveServer(served_topics(node.resolve_topic_name),
                            ClientTwists(node.resolve_topic_name(CMD_VEL), lambda x, z: None),
                            [], lambda *a: (False, 'no services'), port=port)
    for topic, type_name in CONTRACT_TOPICS.items():
        resolved = node.resolve_topic_name(topic)
        callback = take if server is None else server.channels[resolved].base.log
        node.create_subscription(message_class(type_name), topic, callback,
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
        if server is not None:
            server.stop()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


class Reader:
    """A Foxglove client subscribed to every channel of a server, read in its own thread."""

    def __init__(self, port: int, timeout: float = 60.0) -> None:
        from foxglove_client import FoxgloveClient
        deadline = time.monotonic() + timeout
        while True:
            try:
                self.client = FoxgloveClient(f'ws://127.0.0.1:{port}')
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.3)
        self.client.pump(1.0)
        self.topics = sorted(self.client.topics())
        self.client.subscribe(*self.topics)
        self.count = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        while not self._stop.is_set():
            self.client.pump(0.2)
            received = self.client.received
            self.count += sum(len(v) for v in received.values())
            received.clear()

    def close(self) -> None:
        """Stop reading and close the connection."""
        self._stop.set()
        self._thread.join(5.0)
        self.client.close()


def viewer_command(tree: Path, name: str, port: int) -> list[str]:
    """Return the command line of a live_view as ``bringup live_view:=true`` plans it.

    Its code is the checkout ``tree``'s; its node name and port are ``name`` and ``port``.
    Every viewer measured runs this way, the candidate too, so that they differ only in code.
    """
    from pmeds_ros.tools.graph import default_graph, plan
    (node,) = [p for p in plan(default_graph(), {'live_view': True, 'live_port': port})
               if p.name == 'live_view']
    args = [re.sub(r'^__node:=live_view$', f'__node:={name}', a) for a in node.ros_args()]
    code = ('import sys; sys.path.insert(0, sys.argv.pop(1)); '
            'from pmeds_ros.nodes.live_view import main; sys.exit(main())')
    return [sys.executable, '-c', code, str(tree), *args]


def main() -> int:
    """Run the measurements and print them."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seconds', type=float, default=20.0, help='wall seconds per window')
    parser.add_argument('--rounds', type=int, default=1, help='windows measured (medians)')
    parser.add_argument('--baseline', type=Path, default=None,
                        help='a checkout whose live_view runs beside, for comparison')
    parser.add_argument('--floor', action='store_true', help=argparse.SUPPRESS)
    parser.add_argument('--floor-sdk', type=int, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.floor or args.floor_sdk is not None:
        return floor(args.floor_sdk)
    from rosproc import executable

    env = {**os.environ, 'PYTHONUNBUFFERED': '1'}
    # each measured process in a session of its own, as bringup starts its nodes: with the
    # kernel's autogroup scheduling a process sharing its session (and so its CPU share) with
    # busy others is run late and takes several messages a wake-up; alone, it is woken for
    # each one, and took twice the CPU on a loaded machine (docs/performance.md, live_view)
    alone = dict(env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                 stderr=subprocess.DEVNULL, start_new_session=True)
    bringup = subprocess.Popen([executable('bringup')], env=env, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL, start_new_session=True)
    procs = [bringup]
    readers: dict[str, Reader] = {}
    try:
        trees = {'live_view': REPO}
        if args.baseline is not None:
            trees['baseline'] = args.baseline.resolve()
        pids, ports = {}, {}
        for name, tree in trees.items():
            ports[name] = _free_port()
            viewer = subprocess.Popen(viewer_command(tree, name, ports[name]), **alone)
            procs.insert(0, viewer)
            pids[name] = viewer.pid
        pid = pids['live_view']
        ports['floor+sdk'] = _free_port()
        stand_in = {**alone, 'stdout': subprocess.PIPE, 'text': True}
        bare = subprocess.Popen([sys.executable, __file__, '--floor'], **stand_in)
        with_sdk = subprocess.Popen([sys.executable, __file__, '--floor-sdk',
                                     str(ports['floor+sdk'])], **stand_in)
        procs[:0] = [bare, with_sdk]
        bare.stdout.readline()
        with_sdk.stdout.readline()
        pids.update({'floor': bare.pid, 'floor+sdk': with_sdk.pid})
        readers = {name: Reader(p) for name, p in ports.items()}
        time.sleep(5.0)                                   # warm up: every subscription matched
        if os.environ.get('PMEDS_BENCH_PYSPY'):           # a profile of the first window
            subprocess.Popen(['py-spy', 'record', '--gil', '-p', str(pid), '-d',
                              str(int(args.seconds)), '-o', os.environ['PMEDS_BENCH_PYSPY'],
                              '-f', 'raw', '-r', '100'])
        windows, rates, loads = [], [], []
        threads0 = thread_cpu_s(pid)
        for _ in range(args.rounds):
            counts0 = {k: r.count for k, r in readers.items()}
            t0 = time.monotonic()
            windows.append(shares(pids, args.seconds))
            dt = time.monotonic() - t0
            rates.append({k: (r.count - counts0[k]) / dt for k, r in readers.items()})
            loads.append(os.getloadavg()[0])
        threads = {k: 100.0 * (v - threads0.get(k, 0.0)) / (args.seconds * args.rounds)
                   for k, v in thread_cpu_s(pid).items()}
        topics = readers['live_view'].topics
        for name in ('live_view', 'baseline'):
            if name in readers:
                readers.pop(name).close()
        time.sleep(3.0)                                   # subscriptions dropped
        idle = shares({k: pids[k] for k in ('live_view', 'baseline') if k in pids},
                      args.seconds)
    finally:
        for reader in readers.values():
            reader.close()
        stop_processes(procs)

    def median(name: str, table: list[dict[str, float]]) -> float:
        return statistics.median(w[name] for w in table)
    names = list(pids)
    print(f'{args.rounds} window(s) of {args.seconds:.0f} s, the processes side by side on '
          f'one graph; load average (1 min) {", ".join(f"{x:.2f}" for x in loads)}')
    print(f'live_view served {len(topics)} channels to its client')
    print(f'{"":24s}' + ''.join(f'{n:>12s}' for n in names))
    for i, w in enumerate(windows):
        print(f'{f"window {i + 1}, % of a core":24s}' + ''.join(f'{w[n]:12.1f}' for n in names))
    print(f'{"median":24s}' + ''.join(f'{median(n, windows):12.1f}' for n in names))
    print(f'{"messages/s to its client":24s}' + ''.join(
        f'{median(n, rates):12.0f}' if n in rates[0] else f'{"-":>12s}' for n in names))
    lv = median('live_view', windows)
    print(f'live_view / floor {lv / median("floor", windows):.2f}, / floor+sdk '
          f'{lv / median("floor+sdk", windows):.2f}' + (
              f', / baseline {lv / median("baseline", windows):.2f}' if 'baseline' in pids
              else ''))
    print('live_view by thread: ' + ', '.join(f'{k} {v:.1f} %' for k, v in sorted(
        threads.items(), key=lambda kv: -kv[1]) if v >= 0.05))
    print('with no client: ' + ', '.join(f'{k} {v:.1f} %' for k, v in idle.items()))
    print('goal (issue 20): live_view <= 10 % of a core with one client subscribed to everything')
    print(f'load average at the end: {os.getloadavg()[0]:.2f} (1 min)')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
