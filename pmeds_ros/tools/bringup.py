"""bringup: every node of one car as its own process, from ``config/graph.yaml``.

Usage: ``bringup [use_sim:=true] [record:=true] [namespace:=car1] [real_time_factor:=1.0]
[config:=<params file>] [bag:=<dir>] [graph:=<graph file>] [can_in_the_loop:=true]
[--dry-run]``.

``can_in_the_loop:=true`` starts physics_sim and a motor_driver together: the car's wheels turn
as the motor controllers measured them (emulated: ``interface:=virtual
emulate_controllers:=true``; real ones on a bench: the default socketcan can0).  It runs at real
time without lockstep (docs/lockstep.md); bringup says so, and refuses ``lockstep:=true`` or
another ``real_time_factor`` given with it.

It reports each process's state (started, pid, exited with code), restarts nodes whose graph
entry says ``respawn``, and shuts everything down on Ctrl-C or SIGTERM (SIGINT to each, the
recorder last, then SIGKILL for stragglers).  When a required node is lost and not restarted,
the rest keep running for ``landing_grace`` seconds (the motor side's own command timeout lands
the car meanwhile, and the recorder records it), then it shuts down and exits 1.
"""

from __future__ import annotations

import ctypes
import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time
from typing import Callable, Sequence, TextIO

from pmeds_ros.tools.graph import (default_graph, GraphError, implied_notes, load_graph,
                                   NodePlan, PACKAGE, parse_launch_args, plan,
                                   resolve_args)

_PR_SET_PDEATHSIG = 1
STOP_TIMEOUT_S = 10.0


def resolve_executable(name: str) -> str:
    """Find an executable as ``ros2 run pmeds_ros <name>`` does (or take an absolute path).

    :raises FileNotFoundError: when it is not installed.
    """
    if os.path.isabs(name):
        path = Path(name)
    else:
        from ament_index_python.packages import get_package_prefix
        path = Path(get_package_prefix(PACKAGE)) / 'lib' / PACKAGE / name
    if not (path.is_file() and os.access(path, os.X_OK)):
        raise FileNotFoundError(f'{path} is not an installed executable (run scripts/setup.sh)')
    return str(path)


try:   # looked up once here: the forked child must not dlopen (other threads may hold locks)
    _PRCTL = ctypes.CDLL(None, use_errno=True).prctl
except (OSError, AttributeError):
    _PRCTL = None


def _die_with_parent() -> None:
    """Run in the child: get SIGTERM if bringup itself dies, so no node is left behind."""
    if _PRCTL is not None:
        _PRCTL(_PR_SET_PDEATHSIG, signal.SIGTERM)


class NodeProcess:
    """One node's process and what bringup knows about it."""

    def __init__(self, node_plan: NodePlan, executable: str) -> None:
        self.plan = node_plan
        self.command = [executable, *node_plan.ros_args()]
        self.proc: subprocess.Popen | None = None
        self.restarts = 0
        self.restart_at: float | None = None
        self.finished = False    # exited and not to be restarted

    @property
    def name(self) -> str:
        """The node's name."""
        return self.plan.name

    def alive(self) -> bool:
        """Return True while the process runs."""
        return self.proc is not None and self.proc.poll() is None


class Bringup:
    """Start, watch and stop the processes of a plan.

    :param plans: the graph's processes in start order.
    :param out: where state reports and the nodes' prefixed output go.
    :param resolve: executable name -> path.
    :param landing_grace: wall seconds the rest keeps running after a required node is lost.
    """

    def __init__(self, plans: Sequence[NodePlan], out: TextIO = sys.stdout,
                 resolve: Callable[[str], str] = resolve_executable,
                 landing_grace: float = 10.0, stop_timeout: float = STOP_TIMEOUT_S) -> None:
        self.nodes = [NodeProcess(p, resolve(p.executable)) for p in plans]
        self.out = out
        self.landing_grace = landing_grace
        self.stop_timeout = stop_timeout
        # Set by the signal handler, so a plain flag: a handler that takes a lock deadlocks
        # when the signal lands while the main thread holds it (threading.Event.set does;
        # seen as a bringup that hung on Ctrl-C, printing nothing).
        self.stop_requested = False
        self._lock = threading.Lock()

    def say(self, text: str) -> None:
        """Write one state report line."""
        with self._lock:
            self.out.write(f'[bringup] {text}\n')
            self.out.flush()

    def _forward(self, node: NodeProcess, stream: TextIO) -> None:
        for line in stream:
            with self._lock:
                self.out.write(f'[{node.name}] {line}')
                self.out.flush()

    def start(self, node: NodeProcess) -> None:
        """Start one node's process with its output forwarded, prefixed by its name."""
        node.proc = subprocess.Popen(
            node.command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            stdin=subprocess.DEVNULL, start_new_session=True,
            preexec_fn=_die_with_parent if _PRCTL is not None else None)
        node.restart_at = None
        threading.Thread(target=self._forward, args=(node, node.proc.stdout),
                         daemon=True).start()
        self.say(f'started {node.name} (pid {node.proc.pid}): {" ".join(node.command)}')

    def request_stop(self, *_: object) -> None:
        """Ask the watch loop to shut everything down (signal handler: takes no lock)."""
        self.stop_requested = True

    def _pause(self, seconds: float) -> None:
        """Sleep ``seconds``, or less once a stop is requested."""
        end = time.monotonic() + seconds
        while not self.stop_requested and time.monotonic() < end:
            time.sleep(max(0.0, min(end - time.monotonic(), 0.05)))

    def _on_exit(self, node: NodeProcess, now: float) -> str | None:
        """Handle a node that exited; return why the bring-up must end, if it must."""
        code = node.proc.returncode
        self.say(f'{node.name} (pid {node.proc.pid}) exited with code {code}')
        if node.plan.respawn and node.restarts < node.plan.respawn_max:
            node.restarts += 1
            node.restart_at = now + node.plan.respawn_delay
            self.say(f'restarting {node.name} in {node.plan.respawn_delay:g} s '
                     f'({node.restarts}/{node.plan.respawn_max})')
            return None
        node.finished = True
        if node.plan.required:
            return f'required node {node.name} is gone'
        return None

    def watch(self, poll_s: float = 0.1) -> int:
        """Run until Ctrl-C/SIGTERM (exit 0) or the loss of a required node (exit 1)."""
        reason = None
        while not self.stop_requested and reason is None:
            now = time.monotonic()
            for node in self.nodes:
                if node.finished:
                    continue
                if node.restart_at is not None:
                    if now >= node.restart_at:
                        self.start(node)
                elif not node.alive():
                    reason = self._on_exit(node, now) or reason
            self._pause(poll_s)
        if reason is None:
            self.say('shutting down')
            self.shutdown()
            return 0
        self.say(f'{reason}: the motor side\'s command timeout lands the car; shutting down '
                 f'the rest in {self.landing_grace:g} s')
        self._pause(self.landing_grace)
        self.shutdown()
        return 1

    def shutdown(self, timeout: float | None = None) -> None:
        """SIGINT every node (the recorder after the others), then SIGKILL what remains."""
        timeout = self.stop_timeout if timeout is None else timeout
        for node in self.nodes:
            node.restart_at = None
        last = [n for n in self.nodes if n.plan.executable.endswith('recorder')]
        first = [n for n in self.nodes if n not in last]
        for group in (first, last):
            for node in group:
                if node.alive():
                    node.proc.send_signal(signal.SIGINT)
            deadline = time.monotonic() + timeout
            for node in group:
                if node.proc is None:
                    continue
                try:
                    node.proc.wait(timeout=max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    self.say(f'{node.name} (pid {node.proc.pid}) ignored SIGINT: killing it')
                    os.killpg(node.proc.pid, signal.SIGKILL)
                    node.proc.wait()
                if not node.finished:
                    self.say(f'{node.name} (pid {node.proc.pid}) exited with code '
                             f'{node.proc.returncode}')
                    node.finished = True

    def run(self) -> int:
        """Start every node, then watch them (see :meth:`watch`)."""
        try:
            for node in self.nodes:
                if self.stop_requested:
                    break
                self.start(node)
            return self.watch()
        finally:
            for node in self.nodes:     # never leave a process behind, whatever happened
                if node.alive():
                    os.killpg(node.proc.pid, signal.SIGKILL)


def _usage() -> str:
    graph = default_graph()
    lines = ['usage: bringup [name:=value ...] [graph:=<file>] [--dry-run]', '', 'arguments:']
    for name, spec in graph.arguments.items():
        default = spec['default']
        text = str(default).lower() if isinstance(default, bool) else repr(default)
        lines.append(f'  {name}:={text}  {spec.get("description", "")}')
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    """Bring up one car; exit 0 after Ctrl-C, 1 when a required node was lost, 2 on bad use."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if '--ros-args' in argv:                      # ros2 run may append these; not ours
        argv = argv[:argv.index('--ros-args')]
    if '-h' in argv or '--help' in argv:
        print(_usage())
        return 0
    dry_run = '--dry-run' in argv
    argv = [a for a in argv if a != '--dry-run']
    try:
        given = parse_launch_args(argv)
        graph_file = given.pop('graph', None)
        graph = load_graph(graph_file) if graph_file else default_graph()
        plans = plan(graph, given)
        values = resolve_args(graph, given)
        notes = implied_notes(graph, given)
        if dry_run:
            for p in plans:
                print(' '.join([p.executable, *p.ros_args()]))
            return 0
        bringup = Bringup(plans, landing_grace=float(values.get('landing_grace', 10.0)),
                          stop_timeout=float(values.get('stop_timeout', STOP_TIMEOUT_S)))
    except (GraphError, FileNotFoundError, ValueError) as err:
        print(f'bringup: {err}', file=sys.stderr)
        return 2
    for note in notes:     # e.g. CAN in the loop: real time, no lockstep (docs/lockstep.md)
        bringup.say(f'{note}')
    signal.signal(signal.SIGINT, bringup.request_stop)
    signal.signal(signal.SIGTERM, bringup.request_stop)
    return bringup.run()


if __name__ == '__main__':
    raise SystemExit(main())
