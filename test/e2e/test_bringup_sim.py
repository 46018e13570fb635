"""End to end: the installed ``bringup`` in simulation, with the real nodes.

Needs every node of the graph installed (physics_sim, gap_estimator, supervisor, recorder).
The helpers here (a watched bringup, leftover checks) serve the scenario tests too.
"""

from __future__ import annotations

import os
from pathlib import Path
import re
import signal
import subprocess
import threading
import time
import uuid

from pmeds_msgs.msg import GapState, SupervisorStatus, WheelRpm
import rclpy
from rclpy.executors import SingleThreadedExecutor
from std_srvs.srv import SetBool

from pmeds_ros.conventions import WHEELS
from pmeds_ros.nodes.common import COMMAND_QOS, LATCHED_QOS
from pmeds_ros.tools.bag_series import read_bag
from rosproc import executable, spin_until

#: Every process started by one test carries this variable, so leftovers can be found.
MARK = 'PMEDS_E2E_MARK'


def marked_env(env: dict) -> dict:
    """Return ``env`` with a mark of this test's own."""
    return {**env, MARK: uuid.uuid4().hex}


def marked_processes(env: dict) -> list[int]:
    """Return the live (non-zombie) pids whose environment carries this test's mark."""
    needle = f'{MARK}={env[MARK]}'.encode()
    found = []
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            if needle not in (entry / 'environ').read_bytes().split(b'\0'):
                continue
            state = (entry / 'stat').read_text().rsplit(') ', 1)[1][0]
        except (OSError, IndexError):
            continue
        if state != 'Z':
            found.append(int(entry.name))
    return found


class Bringup:
    """``bringup`` as a process in its own session (as a shell would run it), output kept."""

    def __init__(self, args: list[str], env: dict) -> None:
        self.proc = subprocess.Popen([executable('bringup'), *args], env=env,
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, start_new_session=True)
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line)

    @property
    def output(self) -> str:
        """Everything bringup printed so far."""
        return ''.join(self.lines)

    def pids(self) -> dict[str, int]:
        """Return node name -> pid of the latest start of each node."""
        found = {}
        for line in list(self.lines):
            m = re.match(r'\[bringup\] started (\S+) \(pid (\d+)\)', line)
            if m:
                found[m.group(1)] = int(m.group(2))
        return found

    def wait_started(self, names: set[str], timeout: float = 60.0) -> dict[str, int]:
        """Wait until every named node was started; return the pids."""
        deadline = time.monotonic() + timeout
        while not names <= set(self.pids()):
            assert time.monotonic() < deadline and self.proc.poll() is None, self.output
            time.sleep(0.1)
        return self.pids()

    def ctrl_c(self) -> None:
        """Send SIGINT to bringup's process group, as Ctrl-C in its terminal would."""
        os.killpg(self.proc.pid, signal.SIGINT)

    def wait(self, timeout: float) -> int:
        """Wait for bringup to exit; return its code."""
        code = self.proc.wait(timeout=timeout)
        self._reader.join(timeout=5.0)
        return code

    def kill_all(self) -> None:
        """Last resort at teardown: SIGINT, then SIGKILL bringup (its nodes follow it)."""
        if self.proc.poll() is None:
            self.ctrl_c()
            try:
                self.proc.wait(timeout=30.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


NODES = {'physics_sim', 'gap_estimator', 'supervisor', 'recorder'}


class Watcher:
    """A test node that follows the car: status, true gaps, measured rpm."""

    def __init__(self, context, namespace: str = '') -> None:
        self.node = rclpy.create_node('e2e_watcher', namespace=namespace, context=context)
        self.status: SupervisorStatus | None = None
        self.heave: list[float] = []
        self.rpm: list[list[float]] = []
        self.node.create_subscription(SupervisorStatus, 'supervisor/status',
                                      lambda m: setattr(self, 'status', m), LATCHED_QOS)
        self.node.create_subscription(GapState, 'sim/gap_truth',
                                      lambda m: self.heave.append(m.heave), COMMAND_QOS)
        self.node.create_subscription(WheelRpm, 'wheel_rpm/measured', lambda m: self.rpm.append(
            [getattr(m, w) for w in WHEELS]), COMMAND_QOS)
        self.levitate = self.node.create_client(SetBool, 'supervisor/levitate')
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)

    def mode(self) -> int | None:
        """The supervisor's latest mode."""
        return None if self.status is None else self.status.mode

    def until(self, cond, timeout: float) -> bool:
        """Spin until ``cond()`` or timeout."""
        return spin_until(self.executor, cond, timeout)

    def close(self) -> None:
        """Destroy the node."""
        self.executor.remove_node(self.node)
        self.node.destroy_node()


def test_namespaced_bringup_runs_and_ctrl_c_leaves_nothing(tmp_path, ros_context, ros_env):
    env = marked_env(ros_env)
    bag = tmp_path / 'bag'
    bringup = Bringup(['namespace:=car1', 'record:=true', f'bag:={bag}'], env)
    watcher = Watcher(ros_context, '/car1')
    try:
        pids = bringup.wait_started(NODES)
        # the supervisor runs on the namespaced sim clock and reports in the namespace
        assert watcher.until(lambda: watcher.mode() == SupervisorStatus.IDLE and
                             len(watcher.heave) > 10, 60.0), bringup.output
        assert sorted(marked_processes(env)) == sorted([bringup.proc.pid, *pids.values()])
        assert watcher.until(lambda: any(                # the recorder is listening too
            i.node_name == 'recorder' for i in
            watcher.node.get_subscriptions_info_by_topic('/car1/sim/gap_truth')), 30.0)
        watcher.until(lambda: False, 2.0)
        bringup.ctrl_c()
        assert bringup.wait(60.0) == 0, bringup.output
    finally:
        watcher.close()
        bringup.kill_all()
    for name, pid in pids.items():
        assert f'{name} (pid {pid}) exited with code 0' in bringup.output, bringup.output
    assert marked_processes(env) == []
    series = read_bag(bag)                         # the recorder closed the bag cleanly
    assert series.get('gap_truth').topic == '/car1/sim/gap_truth'


def test_killed_supervisor_lets_the_motor_side_land_the_car(tmp_path, ros_context, ros_env):
    env = marked_env(ros_env)
    bag = tmp_path / 'bag'
    bringup = Bringup(['record:=true', f'bag:={bag}', 'landing_grace:=30.0'], env)
    watcher = Watcher(ros_context)
    try:
        pids = bringup.wait_started(NODES)
        assert watcher.until(lambda: watcher.mode() == SupervisorStatus.IDLE and
                             len(watcher.heave) > 10, 60.0), bringup.output
        rest = watcher.heave[-1]
        assert watcher.until(lambda: watcher.levitate.service_is_ready(), 30.0)
        deadline = time.monotonic() + 30.0       # refused until its inputs are fresh
        while True:
            future = watcher.levitate.call_async(SetBool.Request(data=True))
            assert watcher.until(lambda: future.done(), 10.0)
            if future.result().success:
                break
            assert time.monotonic() < deadline, future.result().message
            watcher.until(lambda: False, 0.5)
        assert watcher.until(lambda: watcher.mode() == SupervisorStatus.HOVER, 60.0), \
            (watcher.status.mode_name, list(watcher.status.faults), bringup.output[-3000:])
        assert watcher.until(lambda: watcher.heave[-1] > rest + 0.002, 10.0)
        os.kill(pids['supervisor'], signal.SIGKILL)
        killed_at = len(watcher.heave)
        # physics_sim's command timeout brakes the wheels: the car sinks back to rest
        assert watcher.until(lambda: max(abs(r) for r in watcher.rpm[-1]) < 50.0
                             and watcher.heave[-1] < rest + 0.0005, 40.0), \
            (watcher.heave[-1], watcher.rpm[-1], bringup.output)
        assert max(watcher.heave[killed_at:]) < rest + 0.02     # no fling upwards
        assert bringup.wait(90.0) == 1, bringup.output
    finally:
        watcher.close()
        bringup.kill_all()
    out = bringup.output
    assert f'supervisor (pid {pids["supervisor"]}) exited with code -9' in out
    assert 'required node supervisor is gone' in out
    assert marked_processes(env) == []
    truth = read_bag(bag).get('gap_truth')             # the landing is in the bag
    assert truth['heave'].max() > rest + 0.002 and truth['heave'][-1] < rest + 0.0005


def test_respawned_supervisor_comes_back(tmp_path, ros_context, ros_env):
    env = marked_env(ros_env)
    bringup = Bringup(['respawn:=true'], env)
    watcher = Watcher(ros_context)
    try:
        first = bringup.wait_started({'physics_sim', 'gap_estimator', 'supervisor'})
        assert watcher.until(lambda: watcher.mode() == SupervisorStatus.IDLE, 60.0)
        os.kill(first['supervisor'], signal.SIGKILL)
        deadline = time.monotonic() + 30.0
        while bringup.pids()['supervisor'] == first['supervisor']:
            assert time.monotonic() < deadline, bringup.output
            time.sleep(0.1)
        watcher.status = None
        assert watcher.until(lambda: watcher.mode() == SupervisorStatus.IDLE, 60.0), \
            bringup.output
        assert bringup.proc.poll() is None
        bringup.ctrl_c()
        assert bringup.wait(60.0) == 0
    finally:
        watcher.close()
        bringup.kill_all()
    assert 'restarting supervisor in 1 s (1/3)' in bringup.output
    assert marked_processes(env) == []


def test_real_car_graph_on_an_emulated_bus(tmp_path, ros_context, ros_env):
    """use_sim:=false: motor_driver (virtual bus, emulated VESCs) in place of physics_sim,
    wall time, candump log; Ctrl-C leaves nothing behind."""
    env = marked_env(ros_env)
    log = tmp_path / 'can.log'
    bringup = Bringup(['use_sim:=false', 'interface:=virtual', 'channel:=e2e',
                       'emulate_controllers:=true', f'can_log:={log}'], env)
    watcher = Watcher(ros_context)
    try:
        pids = bringup.wait_started({'motor_driver', 'gap_estimator', 'supervisor'})
        assert 'physics_sim' not in pids
        assert watcher.until(lambda: len(watcher.rpm) > 10 and watcher.status is not None,
                             60.0), bringup.output
        assert all(abs(r) < 1.0 for r in watcher.rpm[-1])        # wheels at rest
        bringup.ctrl_c()
        assert bringup.wait(60.0) == 0, bringup.output
    finally:
        watcher.close()
        bringup.kill_all()
    assert marked_processes(env) == []
    assert log.is_file() and log.stat().st_size > 0
