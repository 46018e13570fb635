"""A graph of real node processes on sim time, and an observer node in the test process.

- :func:`node_command`: how to start a node (the installed executable, else ``python -m``).
- :class:`Graph`: starts, kills and restarts node processes with the run's DDS isolation
  (LOCALHOST, the run's own ROS_DOMAIN_ID from ``test/conftest.py``); output goes to log files
  (a pipe nobody reads would block a chatty node).
- :mod:`observer` (re-exported here): the test's observer node, a foreign publisher, flight
  helpers; :mod:`procfs` (re-exported here): environment, RSS, CPU time, UDP sockets of a
  process and free ROS domains.

Import with ``from graph_harness import ...`` (test/faults is on pytest's rootdir path).
"""

from __future__ import annotations

from contextlib import contextmanager
import os
import re
import signal
import subprocess
import sys
from pathlib import Path
from typing import Callable, IO, Iterable, Iterator

# the harness is one import for the tests: re-export the observer's and /proc's helpers
from observer import (DRIVE, ESTOP, FAULT, ForeignPublisher, HOVER, IDLE, LANDING,  # noqa: F401
                      lift_off, LIFTOFF, NO_SIM_FAULTS, Observer, RESTING_GAP_M, rpm_of,
                      set_sim_faults, stamp_s, to_idle, wait_mode)
from procfs import (busy_domains, children, cpu_seconds, domain_ports, environ,  # noqa: F401
                    free_domain, proc_stat, rss_bytes, udp_sockets)

REPO = Path(__file__).resolve().parents[2]
CONFIG = REPO / 'config' / 'prototype.yaml'
NODE_MODULES = {
    'physics_sim': 'pmeds_ros.nodes.physics_sim',
    'gap_estimator': 'pmeds_ros.nodes.gap_estimator',
    'supervisor': 'pmeds_ros.nodes.supervisor',
    'motor_driver': 'pmeds_ros.nodes.motor_driver',
    'recorder': 'pmeds_ros.nodes.recorder',
}
#: Nodes that follow physics_sim's clock.
SIM_TIME_NODES = ('gap_estimator', 'supervisor', 'recorder')


def installed(name: str) -> str | None:
    """Return the installed executable of ``name`` (as ``ros2 run`` finds it), or None."""
    try:
        from ament_index_python.packages import get_package_prefix
        path = Path(get_package_prefix('pmeds_ros')) / 'lib' / 'pmeds_ros' / name
    except Exception:   # noqa: BLE001 - no ament index: not installed
        return None
    return str(path) if path.is_file() and os.access(path, os.X_OK) else None


def node_command(name: str) -> list[str]:
    """Return the command that starts node ``name``.

    The installed executable when the lead has added it to setup.py EXECUTABLES and its module
    exists, else ``python -m pmeds_ros.nodes.<name>`` from this checkout.
    """
    module = NODE_MODULES.get(name, f'pmeds_ros.nodes.{name}')
    exe = installed(name)
    if exe is not None and name in _setup_executables():
        return [exe]
    return [sys.executable, '-m', module]


def _setup_executables() -> dict[str, str]:
    """setup.py's EXECUTABLES (a stale script in install/ may point at a dropped entry)."""
    import runpy
    return runpy.run_path(str(REPO / 'setup.py'), run_name='setup_py').get('EXECUTABLES', {})


class NodeProc:
    """One node process: started in its own session, output appended to a log file."""

    def __init__(self, name: str, command: list[str], env: dict, log: Path) -> None:
        self.name, self.command, self.env, self.log = name, command, env, log
        self.proc: subprocess.Popen | None = None
        self.starts = 0

    def start(self) -> None:
        """Start (or restart) the process."""
        with self.log.open('a') as out:
            out.write(f'--- start {self.starts}: {" ".join(self.command)}\n')
            out.flush()
            self.proc = subprocess.Popen(self.command, env=self.env, cwd=REPO, stdout=out,
                                         stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                         start_new_session=True)
        self.starts += 1

    @property
    def pid(self) -> int:
        """Return the process id."""
        return self.proc.pid

    def alive(self) -> bool:
        """Return True while the process runs."""
        return self.proc is not None and self.proc.poll() is None

    def send(self, sig: int) -> None:
        """Send ``sig`` to the process group (a wrapper script's child too)."""
        if self.alive():
            os.killpg(self.proc.pid, sig)

    def stop(self, sig: int | None = signal.SIGINT, timeout: float = 10.0) -> int | None:
        """Send ``sig`` (None: sent already), wait for the exit (SIGKILL after ``timeout``).

        :returns: the exit code.
        """
        if self.proc is None:
            return None
        if sig is not None:
            self.send(sig)
        try:
            self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.send(signal.SIGKILL)
            self.proc.wait()
        return self.proc.returncode

    def output(self) -> str:
        """Return everything the process wrote so far."""
        return self.log.read_text(errors='replace') if self.log.exists() else ''


def _participants(names: Iterable[str]) -> str:
    """Return physics_sim's ``lockstep_wait_for`` for a graph of ``names`` (graph.yaml)."""
    from pmeds_ros.tools.graph import default_graph, lockstep_participants
    nodes = default_graph().nodes
    return ','.join(lockstep_participants(nodes[n] for n in names if n in nodes))


class Graph:
    """Node processes of one car on sim time (physics_sim is the clock).

    :param env: environment of the run (``ros_env`` fixture: LOCALHOST and its own domain).
    :param workdir: folder for logs and bags.
    :param real_time_factor: physics_sim's speed against the wall clock.
    :param params: per node, extra ``-p name:=value`` parameters (already formatted strings).
    """

    def __init__(self, env: dict, workdir: Path, real_time_factor: float = 1.0,
                 params: dict[str, dict[str, str]] | None = None) -> None:
        self.env = dict(env)
        self.env['PYTHONUNBUFFERED'] = '1'
        self.workdir = Path(workdir)
        self.workdir.mkdir(parents=True, exist_ok=True)
        self.factor = real_time_factor
        self.params = params or {}
        self.nodes: dict[str, NodeProc] = {}

    def args(self, name: str) -> list[str]:
        """Return the ROS arguments of node ``name``."""
        args = ['--ros-args', '-r', f'__node:={name}', '--params-file', str(CONFIG)]
        if name in SIM_TIME_NODES:
            args += ['-p', 'use_sim_time:=true']
        if name == 'physics_sim':
            args += ['-p', f'real_time_factor:={float(self.factor)}']
        for key, value in self.params.get(name, {}).items():
            args += ['-p', f'{key}:={value}']
        return args

    def start(self, *names: str) -> None:
        """Start (or restart) the named nodes.

        physics_sim started first, with the others of the same call, waits for their READY
        and then for every instant's answer, as under ``bringup`` (config/graph.yaml's
        ``lockstep_participant``): the flight is the same on a loaded machine.  Restarted, it
        waits for no READY (the nodes said theirs to the old clock); they join it by answering.
        """
        for name in names:
            node = self.nodes.get(name)
            if node is None:
                args = self.args(name)
                if name == 'physics_sim' and 'lockstep_wait_for' not in self.params.get(
                        name, {}) and (wait_for := _participants([*names, *self.nodes])):
                    args += ['-p', f'lockstep_wait_for:={wait_for}']
                node = NodeProc(name, node_command(name) + args, self.env,
                                self.workdir / f'{name}.log')
                self.nodes[name] = node
            elif name == 'physics_sim':    # a restart: nobody says READY to a new clock
                node.command = node_command(name) + self.args(name) + [
                    '-p', "lockstep_wait_for:=''"]
            if not node.alive():
                node.start()

    def kill(self, name: str, sig: int = signal.SIGKILL) -> None:
        """Kill one node (SIGKILL by default: no clean-up of its own) and reap it."""
        self.nodes[name].stop(sig, timeout=10.0)

    def alive(self, name: str) -> bool:
        """Return True while node ``name`` runs."""
        return name in self.nodes and self.nodes[name].alive()

    def pid(self, name: str) -> int:
        """Return the process id of node ``name``."""
        return self.nodes[name].pid

    def output(self, name: str) -> str:
        """Return the log of node ``name``."""
        return self.nodes[name].output() if name in self.nodes else ''

    def dead(self) -> list[str]:
        """Return the names of started nodes that are no longer running."""
        return [n for n, p in self.nodes.items() if p.proc is not None and not p.alive()]

    def logs(self) -> str:
        """Return the tail of every node's log, for assertion messages."""
        return '\n'.join(f'===== {n}\n{p.output()[-3000:]}' for n, p in self.nodes.items())

    def stop(self) -> None:
        """SIGINT every node (recorder last), SIGKILL what does not exit."""
        order = sorted(self.nodes.values(), key=lambda p: p.name == 'recorder')
        for node in order:
            node.send(signal.SIGINT)
        for node in order:
            node.stop(None, timeout=10.0)

    def __enter__(self) -> 'Graph':
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


@contextmanager
def observed_graph(workdir: Path, *names: str, real_time_factor: float = 1.0,
                   params: dict[str, dict[str, str]] | None = None,
                   timeout: float = 60.0) -> Iterator[tuple[Graph, Observer]]:
    """Start ``names`` in a free domain of their own with an observer; yield both at IDLE.

    For the module-scoped graphs of the fault tests: everything is stopped on exit.
    """
    import rclpy
    from rclpy.context import Context
    env = dict(os.environ, ROS_DOMAIN_ID=str(free_domain()))
    with Graph(env, workdir, real_time_factor=real_time_factor, params=params) as graph:
        graph.start(*names)
        ctx = Context()
        rclpy.init(context=ctx, domain_id=int(env['ROS_DOMAIN_ID']))
        obs = Observer(ctx)
        try:
            assert wait_mode(obs, IDLE, timeout), graph.logs()
            yield graph, obs
        finally:
            obs.close()
            rclpy.try_shutdown(context=ctx)


#: a topic each node publishes, to tell a restarted node's output from its dead one's
OWN_TOPIC = {'supervisor': 'supervisor/status', 'gap_estimator': 'gap',
             'physics_sim': 'sim/gap_truth'}


def restart_dead(graph: Graph, obs: Observer, timeout: float) -> list[str]:
    """Restart every dead node and wait until each publishes again; return their names.

    Until then the observer's latest message and the DDS graph still show the dead process
    (a SIGKILLed participant leaves no goodbye): a service call could go to it and be lost.
    """
    import time
    dead = graph.dead()
    restarted = time.monotonic()
    graph.start(*dead)
    for name in dead:
        topic = OWN_TOPIC.get(name)
        assert topic is None or obs.spin_until(
            lambda: bool(obs.records[topic]) and obs.records[topic][-1][0] > restarted,
            timeout), f'restarted {name} does not publish {topic}: {graph.output(name)[-2000:]}'
    return dead


def read_started(stream: IO[str], count: int, timeout: float,
                 keep: Callable[[str], object]) -> dict[str, int]:
    """Read ``bringup``'s output until ``count`` nodes were started; return name -> pid.

    :param keep: called with every line read (to log or collect it).
    """
    import time
    pids: dict[str, int] = {}
    deadline = time.monotonic() + timeout
    while len(pids) < count and time.monotonic() < deadline:
        line = stream.readline()
        if not line:
            break
        keep(line)
        m = re.match(r'\[bringup\] started (\S+) \(pid (\d+)\)', line)
        if m:
            pids[m.group(1)] = int(m.group(2))
    return pids
