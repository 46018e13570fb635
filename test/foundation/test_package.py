"""The package itself: manifest valid, executables installed where `ros2 run` looks, lint."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

from catkin_pkg.package import parse_package
import pytest
from rclpy.node import Node

from rosproc import executable, REPO
from rosproc import NodeProcess

sys.path.insert(0, str(REPO))
from setup import EXECUTABLES  # noqa: E402  (the one list of executables)

NODES = {'supervisor', 'gap_estimator', 'motor_driver', 'physics_sim', 'recorder', 'live_view'}


@pytest.mark.parametrize('manifest', ['package.xml', 'msg_defs/package.xml'])
def test_package_xml_is_valid_format_3(manifest):
    pkg = parse_package(REPO / manifest)
    pkg.validate()
    assert pkg.package_format == 3


@pytest.mark.parametrize('name', sorted(EXECUTABLES))
def test_executable_resolves_and_starts(name, ros_env, tmp_path, ros_context):
    path = Path(executable(name))
    assert path.parent.name == 'pmeds_ros' and path.parent.parent.name == 'lib'
    if name in NODES:
        args = {'recorder': ['-p', f'output:={tmp_path}/bag'],
                'motor_driver': ['-p', 'interface:=virtual', '-p', 'emulate_controllers:=true'],
                'live_view': ['-p', 'port:=0'],              # any free port
                }.get(name, [])
        node = NodeProcess(name, ['--ros-args', *args], env=ros_env, cwd=str(tmp_path))
        # up = visible in the ROS graph (a cold start may first compile the physics kernel)
        probe = Node('test_probe', context=ros_context)
        deadline = time.monotonic() + 60.0
        while name not in probe.get_node_names() and node.alive():
            assert time.monotonic() < deadline, f'{name} never joined the graph'
            time.sleep(0.2)
        probe.destroy_node()
        time.sleep(1.0)
        assert node.alive(), f'{name} died at start:\n{node.stop()}{node.output}'
        assert node.stop() == 0, node.output
    else:
        done = subprocess.run([str(path), '--help'], env=ros_env, capture_output=True,
                              text=True, timeout=60)
        assert done.returncode == 0, done.stderr
        assert 'usage' in done.stdout.lower()


def _python_files():
    files = [p for d in ('pmeds_ros', 'test', 'bench', 'launch') for p in (REPO / d).rglob('*.py')]
    return [str(p) for p in files + [REPO / 'setup.py']]


def test_flake8_ament_configuration():
    done = subprocess.run([sys.executable, '-m', 'flake8', '--config', str(REPO / 'setup.cfg'),
                           *_python_files()], capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr


def test_pep257_docstrings():
    files = [f for f in _python_files() if '/test/' not in f]
    done = subprocess.run([sys.executable, '-m', 'pydocstyle', '--convention=pep257',
                           '--add-ignore=D100,D104,D105,D107', *files],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr
