"""Helpers for tests that start our executables as processes and talk to them over DDS."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path
from typing import Callable

REPO = Path(__file__).resolve().parents[1]

#: The highest ROS domain id the tests use: above it a domain's ports (7400 + 250 x id) lie in
#: Linux's ephemeral range (32768 up), where any outgoing socket can take one (ROS 2 docs,
#: "The ROS_DOMAIN_ID"; seen as a stray 0.0.0.0 socket in domain 109's ports).
MAX_DOMAIN_ID = 101


def worker_domains() -> list[int]:
    """Return the ROS domains this test process may use (1 to :data:`MAX_DOMAIN_ID`).

    Under pytest-xdist (``scripts/test.sh`` runs two workers) each worker takes every n-th
    domain, so two workers picking a free domain at the same moment never pick the same one.
    """
    worker = os.environ.get('PYTEST_XDIST_WORKER', '')
    count = int(os.environ.get('PYTEST_XDIST_WORKER_COUNT', '1') or 1)
    index = int(worker[2:]) if worker.startswith('gw') and worker[2:].isdigit() else 0
    return [d for d in range(1, MAX_DOMAIN_ID + 1) if d % count == index % count]


def executable(name: str) -> str:
    """Resolve an executable the way `ros2 run pmeds_ros <name>` does.

    ament index -> package prefix -> ``lib/pmeds_ros/<name>``.
    """
    from ament_index_python.packages import get_package_prefix
    path = Path(get_package_prefix('pmeds_ros')) / 'lib' / 'pmeds_ros' / name
    if not (path.is_file() and os.access(path, os.X_OK)):
        raise FileNotFoundError(f'{path} is not an installed executable (run scripts/setup.sh)')
    return str(path)


class NodeProcess:
    """One executable started as a process group, stopped with SIGINT (then SIGKILL)."""

    def __init__(self, name: str, args: list[str] = (), env: dict | None = None,
                 cwd: str | None = None) -> None:
        self.name = name
        self.proc = subprocess.Popen([executable(name), *args], env=env, cwd=cwd,
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, start_new_session=True)
        self.output = ''

    def alive(self) -> bool:
        """Return True while the process runs."""
        return self.proc.poll() is None

    def stop(self, sig: int = signal.SIGINT, timeout: float = 15.0) -> int:
        """Send ``sig``; wait for exit (SIGKILL after ``timeout``); return the exit code."""
        if self.alive():
            self.proc.send_signal(sig)
        try:
            out, _ = self.proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            out, _ = self.proc.communicate()
        self.output += out or ''
        return self.proc.returncode

    def __enter__(self) -> 'NodeProcess':
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def spin_until(executor, condition: Callable[[], bool], timeout: float) -> bool:
    """Spin ``executor`` until ``condition()`` holds or ``timeout`` s pass; return it."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        executor.spin_once(timeout_sec=0.02)
    return condition()
