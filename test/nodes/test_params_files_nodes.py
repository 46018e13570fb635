"""Params files at a node's start: a typo is named, a broken file stops it with one line,
and the registry of every node's parameter names is the nodes' own declarations."""

from __future__ import annotations

import subprocess
import sys
import time
from array import array

import pytest

from pmeds_ros.params import load_params_file
from rosproc import executable, REPO

CONFIG = REPO / 'config' / 'prototype.yaml'


def test_a_key_no_node_reads_is_named_at_start(tmp_path, ros_env):
    typo = tmp_path / 'typo.yaml'
    typo.write_text('/**:\n  ros__parameters:\n    car.mass_kgg: 9.0\n'
                    'supervisor:\n  ros__parameters:\n    speed_kpp: 2.0\n    speed_kp: 2.0\n')
    proc = subprocess.Popen([executable('supervisor'), '--ros-args', '--params-file',
                             str(CONFIG), '--params-file', str(typo)], env=ros_env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines = []
    try:
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and sum('is not a parameter' in x for x in lines) < 2:
            line = proc.stdout.readline()
            if not line:
                break
            lines.append(line)
    finally:
        proc.terminate()
        proc.communicate(timeout=20)
    out = ''.join(lines)
    assert "[WARN]" in out and "supervisor: 'speed_kpp' is not a parameter of /supervisor" \
        in out, out
    assert "/**: 'car.mass_kgg' is not a parameter of any pmeds_ros node" in out, out
    assert "'speed_kp'" not in out.replace("'speed_kpp'", '')    # the right key is quiet


@pytest.mark.parametrize('text', [None, 'supervisor:\n  ros__parameters:\n    speed_kp: [1\n'])
def test_a_missing_or_broken_params_file_exits_2_with_one_line(tmp_path, ros_env, text):
    path = tmp_path / 'p.yaml'
    if text is not None:
        path.write_text(text)
    proc = subprocess.run([executable('recorder'), '--ros-args', '--params-file', str(path)],
                          env=ros_env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0] and 'Traceback' not in proc.stderr, \
        proc.stderr


@pytest.fixture(scope='module')
def bare_values(tmp_path_factory):
    """Build every node once, bare; return {fully qualified name: {parameter: value}}."""
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter
    from pmeds_ros.nodes.gap_estimator import GapEstimatorNode
    from pmeds_ros.nodes.live_view import LiveView
    from pmeds_ros.nodes.motor_driver import MotorDriver
    from pmeds_ros.nodes.physics_sim import PhysicsSim
    from pmeds_ros.nodes.recorder import Recorder
    from pmeds_ros.nodes.supervisor import SupervisorNode
    from pmeds_ros.tools.teleop_keyboard import TeleopKeyboard
    ctx = Context()
    rclpy.init(context=ctx)
    bag = tmp_path_factory.mktemp('registry') / 'bag'
    values = {}
    try:
        for cls, extra in ((GapEstimatorNode, {}), (MotorDriver, {'autostart': False}),
                           (PhysicsSim, {}), (Recorder, {'output': str(bag)}),
                           (SupervisorNode, {}), (TeleopKeyboard, {}),
                           (LiveView, {'port': 0})):           # any free port
            node = cls(context=ctx, parameter_overrides=[
                Parameter(k, value=v) for k, v in extra.items()])
            try:
                names = node.list_parameters([], 0).names
                # a parameter declared by type alone (the recorder's topics) has no value
                values[node.get_fully_qualified_name()] = {
                    name: _plain(node.get_parameter_or(name).value) for name in names}
            finally:
                node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
    return values


def _plain(value):
    return list(value) if isinstance(value, (array, tuple)) else value


@pytest.fixture(scope='module')
def declared_by_node(bare_values):
    """Return {fully qualified name: declared parameter names}."""
    return {node: set(values) for node, values in bare_values.items()}


@pytest.mark.parametrize('node', ['supervisor', 'gap_estimator', 'physics_sim',
                                  'motor_driver', 'recorder', 'live_view'])
def test_a_bare_node_has_the_values_of_the_prototype_params_file(bare_values, node):
    bare = bare_values[f'/{node}']
    listed = load_params_file(CONFIG, node)          # /** and /**/<node>
    shared = load_params_file(CONFIG)
    assert {k for k in listed if k not in shared} <= set(bare)
    differ = {k: (bare[k], v) for k, v in listed.items() if k in bare and bare[k] != v}
    assert not differ, f'{node}: bare default vs config/prototype.yaml: {differ}'


def test_the_registry_of_parameter_names_is_what_the_nodes_declare(declared_by_node):
    from pmeds_ros.param_names import BUILTIN, KNOWN
    declared = set().union(*declared_by_node.values()) - BUILTIN
    assert declared == KNOWN, (f'add to pmeds_ros/param_names.py: {sorted(declared - KNOWN)}; '
                               f'drop: {sorted(KNOWN - declared)}')


@pytest.mark.parametrize('name', ['prototype.yaml', 'full_size.yaml'])
def test_the_shipped_params_files_hold_no_key_a_node_would_ignore(declared_by_node, name):
    from pmeds_ros.params_files import load_sections, unknown_keys
    files = [(name, load_sections(REPO / 'config' / name))]
    for node, declared in declared_by_node.items():
        assert unknown_keys(files, node, declared) == [], node


@pytest.mark.parametrize('name', ['prototype.yaml', 'full_size.yaml'])
def test_a_command_line_value_overrides_the_shipped_file(tmp_path, name):
    """rcl applies a file's sections in the order they first appear and adds ``-p`` to
    ``/**``: with a node section after ``/**`` the node's file value would silently win."""
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    later = tmp_path / 'launch_params.yaml'      # what launch_ros writes for a dict
    later.write_text('/**:\n  ros__parameters:\n    speed_ki: 0.25\n')
    ctx = Context()
    rclpy.init(context=ctx, args=[
        '--ros-args', '-r', '__node:=supervisor', '--params-file', str(REPO / 'config' / name),
        '-p', 'speed_kp:=2.5', '-p', 'car.mass_kg:=9.5', '--params-file', str(later)])
    try:
        node = Node('supervisor', context=ctx)
        got = [node.declare_parameter(n, 0.0).value
               for n in ('speed_kp', 'car.mass_kg', 'speed_ki', 'yaw_kp')]
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
    file_yaw_kp = load_params_file(REPO / 'config' / name, 'supervisor')['yaw_kp']
    assert got == [2.5, 9.5, 0.25, file_yaw_kp]


def test_a_renamed_parameter_takes_its_old_name_with_a_warning(ros_env):
    # command_timeout became command_timeout_s: an old params file keeps working for a release
    code = ('import rclpy\nfrom pmeds_ros.nodes.physics_sim import PhysicsSim\n'
            'rclpy.init(args=["--ros-args", "-p", "command_timeout:=2"])\n'
            'node = PhysicsSim()\n'
            'print("value", node.get_parameter("command_timeout_s").value, node.gate.timeout_s)\n'
            'node.destroy_node()\nrclpy.shutdown()\n')
    proc = subprocess.run([sys.executable, '-c', code], env=ros_env, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert 'value 2.0 2.0' in proc.stdout, proc.stdout + proc.stderr
    assert "'command_timeout' is deprecated: use 'command_timeout_s'" in proc.stderr, \
        proc.stderr
