"""Test isolation: DDS stays on 127.0.0.1 and in a domain of this run's own.

This runs before any test module imports rclpy, so every node, in this process or started as a
subprocess, inherits the settings.
"""

from __future__ import annotations

import fcntl
import os
import random
import shutil
import socket
import tempfile
from pathlib import Path

import pytest

from rosproc import worker_domains

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.pop('ROS_STATIC_PEERS', None)


#: Lock files held for the life of the test process: one per domain it uses (see below).
_DOMAIN_LOCKS: list = []


def _claim(domain: int) -> bool:
    """Take the machine-wide lock of ``domain``; False when another test run holds it.

    A free port alone is not enough on a shared machine: two runs that pick a domain before
    either has started a node pick the same one, and one run's observer then hears the
    other's graph.
    """
    path = Path(tempfile.gettempdir()) / f'pmeds_test_domain_{domain}.lock'
    handle = open(path, 'a')
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        handle.close()
        return False
    _DOMAIN_LOCKS.append(handle)
    return True


def _free_domain_id() -> int:
    """Pick a domain no other test run on this host holds, with its first port free.

    Domains 1 to :data:`rosproc.MAX_DOMAIN_ID` only, this worker's share of them; the first
    participant port is 7400 + 250 * id + 10.
    """
    rng = random.Random(os.getpid())
    domains = worker_domains()
    for _ in range(200):
        domain = rng.choice(domains)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            try:
                s.bind(('127.0.0.1', 7400 + 250 * domain + 10))
            except OSError:
                continue
        if _claim(domain):
            return domain
    return rng.choice(domains)


# a pytest-xdist worker inherits the controller's choice: it takes one of its own share
if 'PMEDS_TEST_DOMAIN_ID' not in os.environ or 'PYTEST_XDIST_WORKER' in os.environ:
    os.environ['PMEDS_TEST_DOMAIN_ID'] = str(_free_domain_id())
os.environ['ROS_DOMAIN_ID'] = os.environ['PMEDS_TEST_DOMAIN_ID']


@pytest.fixture
def ros_env() -> dict[str, str]:
    """Environment for subprocesses: this run's DDS isolation, unbuffered Python."""
    env = dict(os.environ)
    env['PYTHONUNBUFFERED'] = '1'
    return env


@pytest.fixture
def ros_context():
    """An rclpy Context of the test's own, shut down afterwards."""
    import rclpy
    from rclpy.context import Context
    ctx = Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


@pytest.fixture
def tmp_run(tmp_path: Path) -> Path:
    """A scratch folder that is removed even when a node left files behind."""
    yield tmp_path
    shutil.rmtree(tmp_path, ignore_errors=True)
