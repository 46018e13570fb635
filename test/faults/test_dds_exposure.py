"""DDS exposure: every process stays on localhost in the run's domain; security is enforced.

- The harness's and ``bringup``'s processes all carry ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
  and the run's ROS_DOMAIN_ID (read from /proc/<pid>/environ).
- Their sockets: with LOCALHOST, no participant binds the domain's multicast discovery port
  (no multicast discovery), but Fast DDS still binds its unicast ports on 0.0.0.0, where a
  peer that knows this host's address could reach them; the opt-in whitelist profile
  ``config/dds/fastdds_localhost.xml`` puts them on 127.0.0.1 (README, docs/faults.md).
  (Shown from the sockets alone: a peer on another interface would need multicast or traffic
  off loopback, which no test here may send.)
- ROS_SECURITY_ENABLE=true with ROS_SECURITY_STRATEGY=Enforce and no keystore: a node refuses
  to start; Permissive starts unsecured; a keystore enclave fails because the Fast DDS of
  the PyPI wheels has no security plugins.
"""

from __future__ import annotations

from pathlib import Path
import subprocess
import time

from graph_harness import (children, domain_ports, environ, Graph, installed, node_command,
                           read_started, REPO, udp_sockets)

LOOPBACK_PROFILE = REPO / 'config' / 'dds' / 'fastdds_localhost.xml'   # opt-in (README)


def _domain_sockets(pid: int, domain: int) -> list[tuple[str, int]]:
    ports = domain_ports(domain)
    return [(a, p) for a, p in udp_sockets(pid) if p in ports]


def _wait_sockets(pid: int, domain: int, timeout: float = 20.0) -> list[tuple[str, int]]:
    """Wait until the process's participant has bound its domain ports."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        found = _domain_sockets(pid, domain)
        if len(found) >= 2:
            return found
        time.sleep(0.2)
    return _domain_sockets(pid, domain)


def test_harness_graph_is_localhost_only(ros_env, tmp_path):
    domain = int(ros_env['ROS_DOMAIN_ID'])
    with Graph(ros_env, tmp_path, params={'recorder': {'output': str(tmp_path / 'bag')}}) as g:
        g.start('physics_sim', 'gap_estimator', 'supervisor', 'recorder')
        for name, node in g.nodes.items():
            env = environ(node.pid)
            assert env.get('ROS_AUTOMATIC_DISCOVERY_RANGE') == 'LOCALHOST', (name, g.logs())
            assert env.get('ROS_DOMAIN_ID') == str(domain), name
            assert 'ROS_STATIC_PEERS' not in env, name
        for name, node in g.nodes.items():
            sockets = _wait_sockets(node.pid, domain)
            assert node.alive(), g.logs()
            assert sockets, f'{name} bound no port of domain {domain}: {udp_sockets(node.pid)}'
            multicast_port = domain_ports(domain)[0]
            assert multicast_port not in [p for _, p in sockets], \
                f'{name} listens for multicast discovery: {sockets}'
            # What LOCALHOST does not do: the unicast ports listen on every interface.
            assert {a for a, _ in sockets} <= {'0.0.0.0', '127.0.0.1'}, sockets


def test_loopback_profile_binds_domain_ports_on_127_0_0_1(ros_env, tmp_path):
    domain = int(ros_env['ROS_DOMAIN_ID'])
    env = dict(ros_env, FASTRTPS_DEFAULT_PROFILES_FILE=str(LOOPBACK_PROFILE))
    with Graph(env, tmp_path, params={'recorder': {'output': str(tmp_path / 'bag')}}) as g:
        g.start('gap_estimator', 'recorder')
        for name, node in g.nodes.items():
            sockets = _wait_sockets(node.pid, domain)
            assert node.alive(), g.logs()
            assert len(sockets) >= 2, sockets
            assert {a for a, _ in sockets} == {'127.0.0.1'}, f'{name}: {sockets}'


def test_bringup_passes_localhost_to_every_node(ros_env, tmp_path):
    bringup = installed('bringup')
    assert bringup, 'bringup is not installed (scripts/setup.sh)'
    proc = subprocess.Popen([bringup, 'record:=true', f'bag:={tmp_path / "bag"}',
                             'landing_grace:=1.0', 'stop_timeout:=5.0'],
                            env=ros_env, cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    lines: list[str] = []
    try:
        pids = read_started(proc.stdout, 4, 30.0, lines.append)
        assert set(pids) == {'physics_sim', 'gap_estimator', 'supervisor', 'recorder'}, \
            ''.join(lines)
        everyone = {**pids, **{f'bringup child {c}': c for p in pids.values()
                               for c in children(p)}}
        for name, pid in everyone.items():
            env = environ(pid)
            assert env.get('ROS_AUTOMATIC_DISCOVERY_RANGE') == 'LOCALHOST', name
            assert env.get('ROS_DOMAIN_ID') == ros_env['ROS_DOMAIN_ID'], name
    finally:
        proc.send_signal(2)
        out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 0, ''.join(lines) + out


def _run_recorder(env: dict, tmp_path: Path, *extra: str, timeout: float = 30.0):
    """Start a recorder; return (exit code, or None if it got as far as creating its bag,
    output, bag).  Judged by what the process did, not by a wall-clock wait: a loaded
    machine takes more than 6 s just to import rclpy."""
    bag = tmp_path / 'bag'
    cmd = node_command('recorder') + ['--ros-args', *extra, '-p', f'output:={bag}']
    proc = subprocess.Popen(cmd, env=env, cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    deadline = time.monotonic() + 60.0
    while proc.poll() is None and not bag.exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    if proc.poll() is not None:
        out, _ = proc.communicate(timeout=timeout)
        return proc.returncode, out, bag
    proc.send_signal(2)
    out, _ = proc.communicate(timeout=timeout)
    return None, out, bag


def test_security_enforce_without_keystore_refuses_to_start(ros_env, tmp_path):
    env = dict(ros_env, ROS_SECURITY_ENABLE='true', ROS_SECURITY_STRATEGY='Enforce')
    env.pop('ROS_SECURITY_KEYSTORE', None)
    code, out, bag = _run_recorder(env, tmp_path)
    assert code is not None and code != 0, f'a node started unsecured under Enforce:\n{out}'
    assert 'failed to initialize rcl' in out, out
    assert not bag.exists(), 'the node got as far as its own start-up'


def test_security_permissive_without_keystore_runs_unsecured(ros_env, tmp_path):
    env = dict(ros_env, ROS_SECURITY_ENABLE='true', ROS_SECURITY_STRATEGY='Permissive')
    env.pop('ROS_SECURITY_KEYSTORE', None)
    code, out, bag = _run_recorder(env, tmp_path)
    assert code is None, f'Permissive must run (without security):\n{out}'
    assert bag.exists(), out


def test_security_keystore_needs_plugins_this_fast_dds_lacks(ros_env, tmp_path):
    # An enclave folder is found; the participant then needs the DDS security plugins.
    keystore = tmp_path / 'keystore'
    (keystore / 'enclaves' / 'recorder').mkdir(parents=True)
    env = dict(ros_env, ROS_SECURITY_ENABLE='true', ROS_SECURITY_STRATEGY='Enforce',
               ROS_SECURITY_KEYSTORE=str(keystore))
    code, out, _ = _run_recorder(env, tmp_path, '--enclave', '/recorder')
    assert code is not None and code != 0, out
    assert 'Found security directory' in out, out
    libs = list((REPO / '.venv' / 'lib').glob('libfastrtps.so*'))
    plugins = any(b'DDS:Auth:PKI-DH' in lib.read_bytes() for lib in libs)
    if plugins:   # a Fast DDS with security: the empty enclave lacks its certificates
        assert 'security' in out.lower(), out
    else:
        assert "doesn't have the security libraries" in out, out
