"""bringup's process handling, with small fake nodes (no DDS): reports, respawn, clean exits.

The real bringup executable runs a graph file whose executables are scripts written here, so
these tests do not wait for the other engineers' nodes.
"""

from __future__ import annotations

import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import time

import pytest
import yaml

from rosproc import executable, NodeProcess

#: A fake node says "up" only once Ctrl-C is handled (a Python still starting under load
#: died of it without its "clean stop"), and a crashing one waits for a calm one to be up.
FAKE_NODE = '''#!{python}
import os, signal, sys, time
mode = sys.argv[1]
here = os.path.dirname(os.path.abspath(__file__))
if mode == 'stubborn':
    signal.signal(signal.SIGINT, signal.SIG_IGN)
if mode == 'crash':
    print('fake node up', mode, ' '.join(sys.argv[2:4]), flush=True)
    end = time.monotonic() + 20
    while not os.path.exists(os.path.join(here, 'calm_up')) and time.monotonic() < end:
        time.sleep(0.02)
    time.sleep(0.5)
    sys.exit(3)
try:
    print('fake node up', mode, ' '.join(sys.argv[2:4]), flush=True)
    if mode == 'calm':
        open(os.path.join(here, 'calm_up'), 'w').close()
    while True:
        time.sleep(0.05)
except KeyboardInterrupt:
    print('fake node: clean stop', flush=True)
'''


def _fake(tmp: Path, mode: str) -> str:
    path = tmp / f'fake_{mode}'
    path.write_text(FAKE_NODE.format(python=sys.executable))
    path.chmod(0o755)
    wrapper = tmp / f'node_{mode}'
    wrapper.write_text(f'#!/bin/sh\nexec {path} {mode} "$@"\n')
    wrapper.chmod(0o755)
    return str(wrapper)


def _graph(tmp: Path, nodes: dict) -> Path:
    (tmp / 'car.yaml').write_text('/**:\n  ros__parameters:\n    car.mass_kg: 9.2\n')
    path = tmp / 'graph.yaml'
    path.write_text(yaml.safe_dump({
        'arguments': {'landing_grace': {'default': 0.5}, 'stop_timeout': {'default': 2.0},
                      'use_sim': {'default': True}},
        'params_files': ['car.yaml'], 'nodes': nodes}))
    return path


@pytest.fixture
def start(ros_env):
    """Start ``bringup`` on a graph; one a failed test left running is stopped afterwards."""
    started: list[NodeProcess] = []

    def _start(graph: Path) -> subprocess.Popen:
        started.append(NodeProcess('bringup', [f'graph:={graph}'], env=ros_env))
        return started[-1].proc

    yield _start
    for bringup in started:
        if bringup.alive():
            bringup.stop()      # SIGINT (bringup stops its nodes), SIGKILL if it hangs


def _wait_for_pids(proc: subprocess.Popen, count: int, timeout: float = 20.0) -> tuple:
    """Read bringup's output until ``count`` nodes are started; return their pids and lines."""
    pids, lines = {}, []
    deadline = time.monotonic() + timeout
    while len(pids) < count and time.monotonic() < deadline:
        line = proc.stdout.readline()
        lines.append(line)
        m = re.match(r'\[bringup\] started (\S+) \(pid (\d+)\)', line)
        if m:
            pids[m.group(1)] = int(m.group(2))
    assert len(pids) == count, ''.join(lines)
    return pids, lines


def _wait_for_lines(proc: subprocess.Popen, text: str, count: int,
                    timeout: float = 20.0) -> list[str]:
    """Read bringup's output until ``count`` more lines hold ``text``; return the lines."""
    lines: list[str] = []
    deadline = time.monotonic() + timeout
    while sum(text in line for line in lines) < count and time.monotonic() < deadline:
        lines.append(proc.stdout.readline())
    assert sum(text in line for line in lines) >= count, ''.join(lines)
    return lines


def _gone(pid: int) -> bool:
    """True when no process (not even a zombie) has this pid."""
    try:
        with open(f'/proc/{pid}/stat') as f:
            return f.read().split(') ')[1][0] == 'Z'
    except (FileNotFoundError, ProcessLookupError):   # reaped before or while reading
        return True


def _finish(proc: subprocess.Popen, timeout: float = 20.0) -> str:
    out, _ = proc.communicate(timeout=timeout)
    return out


def test_ctrl_c_stops_every_node_and_kills_stragglers(tmp_path, start):
    graph = _graph(tmp_path, {
        'alpha': {'executable': _fake(tmp_path, 'calm')},
        'beta': {'executable': _fake(tmp_path, 'stubborn')},
        'gamma': {'executable': _fake(tmp_path, 'calm'), 'required': False}})
    proc = start(graph)
    pids, early = _wait_for_pids(proc, 3)
    early += _wait_for_lines(proc, 'fake node up', 3 - ''.join(early).count('fake node up'))
    assert not any(_gone(p) for p in pids.values())
    proc.send_signal(signal.SIGINT)
    out = ''.join(early) + _finish(proc)   # a node's first line may come before the last pid
    assert proc.returncode == 0, out
    assert all(_gone(p) for p in pids.values()), out
    assert 'beta (pid %d) ignored SIGINT: killing it' % pids['beta'] in out
    assert out.count('fake node: clean stop') == 2
    # the nodes got their ROS arguments: name and params file
    assert '[alpha] fake node up calm --ros-args -r' in out


def test_lost_required_node_ends_the_bringup_after_the_grace(tmp_path, start):
    graph = _graph(tmp_path, {
        'steady': {'executable': _fake(tmp_path, 'calm')},
        'flaky': {'executable': _fake(tmp_path, 'crash')}})
    proc = start(graph)
    pids, _ = _wait_for_pids(proc, 2)
    out = _finish(proc)
    assert proc.returncode == 1, out
    assert f'flaky (pid {pids["flaky"]}) exited with code 3' in out, out
    assert 'required node flaky is gone' in out, out
    assert out.index('required node flaky is gone') < out.index('fake node: clean stop'), out
    assert all(_gone(p) for p in pids.values()), out


def test_respawn_restarts_then_gives_up(tmp_path, start):
    graph = _graph(tmp_path, {
        'steady': {'executable': _fake(tmp_path, 'calm'), 'required': False},
        'flaky': {'executable': _fake(tmp_path, 'crash'), 'respawn': True,
                  'respawn_delay': 0.2, 'respawn_max': 2}})
    proc = start(graph)
    out = _finish(proc, timeout=30.0)
    assert proc.returncode == 1, out
    assert out.count('started flaky') == 3
    assert 'restarting flaky in 0.2 s (1/2)' in out and '(2/2)' in out


def test_optional_node_loss_keeps_the_rest_running(tmp_path, start):
    graph = _graph(tmp_path, {
        'steady': {'executable': _fake(tmp_path, 'calm')},
        'extra': {'executable': _fake(tmp_path, 'crash'), 'required': False}})
    proc = start(graph)
    pids, _ = _wait_for_pids(proc, 2)
    deadline = time.monotonic() + 10
    while not _gone(pids['extra']) and time.monotonic() < deadline:
        time.sleep(0.1)
    time.sleep(1.0)
    assert proc.poll() is None and not _gone(pids['steady'])
    proc.send_signal(signal.SIGTERM)
    out = _finish(proc)
    assert proc.returncode == 0 and 'extra' in out and _gone(pids['steady'])


def test_nodes_die_with_a_killed_bringup(tmp_path, start):
    graph = _graph(tmp_path, {'alpha': {'executable': _fake(tmp_path, 'calm')},
                              'beta': {'executable': _fake(tmp_path, 'calm')}})
    proc = start(graph)
    pids, _ = _wait_for_pids(proc, 2)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    deadline = time.monotonic() + 10
    while not all(_gone(p) for p in pids.values()) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert all(_gone(p) for p in pids.values())


#: A Ctrl-C that lands while bringup's main thread holds one of its locks (its output lock,
#: or the internal lock of a threading.Event it waits on): the handler must return.
STOP_UNDER_LOCKS = """
import contextlib, os, signal, threading
from pmeds_ros.tools.bringup import Bringup
bringup = Bringup([])
signal.signal(signal.SIGINT, bringup.request_stop)
with contextlib.ExitStack() as held:
    for value in vars(bringup).values():
        lock = value._cond if isinstance(value, threading.Event) else value
        if hasattr(lock, 'acquire') and hasattr(lock, 'release'):
            held.enter_context(lock)
    os.kill(os.getpid(), signal.SIGINT)
    signal.pthread_sigmask(signal.SIG_BLOCK, [])   # a call: the handler runs here at latest
print('stop requested:', bringup.stop_requested is True)
"""


def test_ctrl_c_handler_takes_no_lock_the_main_thread_may_hold(ros_env):
    # threading.Event.set from the handler hung bringup once in CI (no output after Ctrl-C):
    # the signal had come while the main thread was inside the event's own lock.
    res = subprocess.run([sys.executable, '-c', STOP_UNDER_LOCKS], env=ros_env,
                         capture_output=True, text=True, timeout=30)
    assert res.returncode == 0 and 'stop requested: True' in res.stdout, res.stderr


def test_bad_arguments_exit_2(ros_env):
    res = subprocess.run([executable('bringup'), 'use_sim:=perhaps'], env=ros_env,
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and 'use_sim must be true or false' in res.stderr


def test_can_in_the_loop_at_another_speed_is_refused_by_bringup_and_scenario(ros_env, tmp_path):
    res = subprocess.run([executable('bringup'), 'can_in_the_loop:=true', 'lockstep:=true'],
                         env=ros_env, capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and 'can_in_the_loop:=true needs lockstep:=false' in res.stderr
    # the scenario tool says so itself, before any bring-up starts
    res = subprocess.run([executable('scenario'), 'paper_closed_loop_can', '--real-time-factor',
                          '0', '--run-dir', str(tmp_path / 'run')], env=ros_env,
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2, res.stderr
    assert 'can_in_the_loop:=true needs real_time_factor:=1.0' in res.stderr
    assert not (tmp_path / 'run' / 'bringup.log').exists()
