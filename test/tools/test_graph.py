"""The graph description and its planner: what bringup and the launch file start."""

from __future__ import annotations

import importlib.util
from pathlib import Path
import subprocess
import sys
import types

import pytest
import yaml

from rosproc import executable, REPO
from pmeds_ros.tools.graph import (default_graph, format_value, GraphError, implied_notes,
                                   load_graph, NodePlan, parse_launch_args, plan)

LAUNCH_FILE = REPO / 'launch' / 'pmeds.launch.py'


def _by_name(plans: list[NodePlan]) -> dict[str, NodePlan]:
    return {p.name: p for p in plans}


def test_sim_graph_by_default():
    plans = _by_name(plan(default_graph(), {}))
    assert set(plans) == {'physics_sim', 'gap_estimator', 'supervisor'}
    prototype = str((REPO / 'config' / 'prototype.yaml').resolve())
    for p in plans.values():
        assert p.params_files[0] == prototype and p.namespace == '' and p.required
    assert dict(plans['physics_sim'].parameters) == {
        'real_time_factor': 1.0, 'lockstep': True,
        'lockstep_wait_for': 'gap_estimator,wheel_rpm/command', 'can_in_the_loop': False}
    assert 'use_sim_time' not in dict(plans['physics_sim'].parameters)    # the clock source
    assert dict(plans['supervisor'].parameters)['use_sim_time'] is True
    assert plans['supervisor'].remappings == ()          # no namespace: /clock is the clock


def test_physics_sim_waits_for_the_lockstep_participants_it_is_started_with():
    def wait_for(**given) -> str:
        return dict(_by_name(plan(default_graph(), given))['physics_sim'].parameters)[
            'lockstep_wait_for']
    assert wait_for(supervisor='false') == 'gap_estimator'          # nobody commands
    assert wait_for(lockstep_with='scenario') == 'gap_estimator,wheel_rpm/command,scenario'
    assert dict(_by_name(plan(default_graph(), {'lockstep': 'false'}))[
        'physics_sim'].parameters)['lockstep'] is False


def test_real_car_in_a_namespace_with_recording():
    args = parse_launch_args(['use_sim:=false', 'record:=true', 'namespace:=car1',
                              'bag:=runs/b', 'channel:=can1', 'real_time_factor:=4'])
    plans = _by_name(plan(default_graph(), args))
    assert set(plans) == {'motor_driver', 'gap_estimator', 'supervisor', 'recorder'}
    assert all(p.namespace == '/car1' for p in plans.values())
    assert dict(plans['motor_driver'].parameters) == {
        'interface': 'socketcan', 'channel': 'can1', 'emulate_controllers': False,
        'can_log': ''}
    assert dict(plans['recorder'].parameters) == {'output': 'runs/b'}   # wall time
    assert not plans['recorder'].required


def test_sim_namespace_remaps_the_clock_of_sim_time_nodes():
    plans = _by_name(plan(default_graph(), {'namespace': '/car1/', 'record': 'true'}))
    for name in ('gap_estimator', 'supervisor', 'recorder'):
        assert plans[name].remappings == (('/clock', '/car1/clock'),)
    assert plans['physics_sim'].remappings == ()
    args = plans['supervisor'].ros_args()
    assert args[:4] == ['--ros-args', '-r', '__node:=supervisor', '-r']
    assert '__ns:=/car1' in args and '/clock:=/car1/clock' in args
    assert args[-2:] == ['-p', 'use_sim_time:=true']


def test_bad_arguments_are_refused():
    with pytest.raises(GraphError, match='unknown argument'):
        plan(default_graph(), {'use_simulation': 'true'})
    with pytest.raises(GraphError, match='use_sim must be true or false'):
        plan(default_graph(), {'use_sim': 'maybe'})
    with pytest.raises(GraphError, match='must be a number'):
        plan(default_graph(), {'real_time_factor': 'fast'})
    with pytest.raises(GraphError, match='does not exist'):
        plan(default_graph(), {'config': 'no_such_car.yaml'})
    with pytest.raises(GraphError, match='expected name:=value'):
        parse_launch_args(['use_sim=true'])


def test_an_empty_config_starts_every_node_bare():
    plans = plan(default_graph(), {'config': ''})
    assert plans and all(p.params_files == () for p in plans)
    assert '--params-file' not in plans[0].ros_args()


def test_format_value_keeps_ros_types():
    assert format_value(1.0) == '1.0' and format_value(4.0) == '4.0'
    assert float(format_value(1e-5)) == 1e-5 and '.' in format_value(1e-5)
    assert format_value(True) == 'true' and format_value(3) == '3'
    assert format_value('') == "''" and format_value('true') == "'true'"
    assert format_value('can0') == 'can0'


def test_node_file_and_custom_graph(tmp_path: Path):
    (tmp_path / 'car.yaml').write_text('/**:\n  ros__parameters:\n    car.mass_kg: 9.2\n')
    (tmp_path / 'a.yaml').write_text('/**:\n  ros__parameters:\n    x: 1\n')
    graph_file = tmp_path / 'graph.yaml'
    graph_file.write_text(yaml.safe_dump({
        'arguments': {'fast': {'default': False}},
        'params_files': ['car.yaml'],
        'nodes': {'a': {'executable': '/bin/true', 'when': 'not fast',
                        'remappings': {'x': 'y'}},
                  'b': {'executable': 'b', 'when': 'fast', 'respawn': True}}}))
    graph = load_graph(graph_file)
    (a,) = plan(graph, {})
    assert a.params_files == (str(tmp_path / 'car.yaml'), str(tmp_path / 'a.yaml'))
    assert a.remappings == (('x', 'y'),)
    (b,) = plan(graph, {'fast': 'true'})
    assert b.respawn and b.params_files == (str(tmp_path / 'car.yaml'),)
    graph_file.write_text(yaml.safe_dump({'nodes': {'a': {'executable': 'a', 'colour': 1}}}))
    with pytest.raises(GraphError, match='unknown keys'):
        load_graph(graph_file)


def test_bringup_dry_run_prints_the_plan(ros_env):
    out = subprocess.run([executable('bringup'), '--dry-run', 'namespace:=car2',
                          'record:=true'], env=ros_env, capture_output=True, text=True,
                         timeout=60, check=True).stdout.splitlines()
    plans = plan(default_graph(), {'namespace': 'car2', 'record': 'true'})
    assert out == [' '.join([p.executable, *p.ros_args()]) for p in plans]


class _FakeAction:
    """Records the keyword arguments a launch action was built with."""

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


class _FakeLaunchDescription(list):
    def __init__(self, entities):
        super().__init__(entities)


class _FakeOpaqueFunction(_FakeAction):
    def execute(self, context):
        return self.kwargs['function'](context)


def _fake_launch_modules() -> dict[str, types.ModuleType]:
    launch = types.ModuleType('launch')
    launch.LaunchDescription = _FakeLaunchDescription
    actions = types.ModuleType('launch.actions')
    actions.DeclareLaunchArgument = _FakeAction
    actions.OpaqueFunction = _FakeOpaqueFunction
    actions.Shutdown = _FakeAction
    launch_ros = types.ModuleType('launch_ros')
    ros_actions = types.ModuleType('launch_ros.actions')
    ros_actions.Node = _FakeAction
    launch.actions, launch_ros.actions = actions, ros_actions
    return {'launch': launch, 'launch.actions': actions, 'launch_ros': launch_ros,
            'launch_ros.actions': ros_actions}


@pytest.mark.parametrize('given', [
    {}, {'use_sim': 'false', 'record': 'true', 'namespace': 'car1'},
    {'namespace': 'car3', 'record': 'true', 'real_time_factor': '8.0', 'respawn': 'true'},
])
def test_launch_file_builds_the_bringup_graph(monkeypatch, given):
    """The launch file, run through launch's own entry points (faked here: launch is not
    installed), starts exactly the nodes, parameters and remappings of bringup's plan."""
    for name, module in _fake_launch_modules().items():
        monkeypatch.setitem(sys.modules, name, module)
    spec = importlib.util.spec_from_file_location('pmeds_launch', LAUNCH_FILE)
    launch_file = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(launch_file)
    description = launch_file.generate_launch_description()
    declared = {a.args[0]: a.kwargs['default_value'] for a in description[:-1]}
    assert set(declared) == set(default_graph().arguments)
    context = types.SimpleNamespace(launch_configurations={**declared, **given})
    nodes = description[-1].execute(context)
    expected = plan(default_graph(), given)
    assert [n.kwargs['name'] for n in nodes] == [p.name for p in expected]
    for node, p in zip(nodes, expected):
        k = node.kwargs
        assert (k['package'], k['executable']) == ('pmeds_ros', p.executable)
        assert k['namespace'] == p.namespace
        assert k['parameters'] == [*p.params_files, dict(p.parameters)]
        assert k['remappings'] == list(p.remappings) and k['respawn'] == p.respawn
        assert (k['on_exit'] is not None) == (p.required and not p.respawn)


def test_live_view_is_a_viewer_on_sim_time_started_on_request():
    assert 'live_view' not in _by_name(plan(default_graph(), {}))
    plans = _by_name(plan(default_graph(), {'live_view': 'true', 'live_port': '9001',
                                            'client_publish': 'true'}))
    live = plans['live_view']
    assert dict(live.parameters) == {'port': 9001, 'client_publish': True,
                                     'use_sim_time': True}
    assert not live.required
    # never a lockstep participant: physics_sim waits for nobody more
    assert dict(plans['physics_sim'].parameters)['lockstep_wait_for'] == \
        'gap_estimator,wheel_rpm/command'


def test_can_in_the_loop_runs_physics_sim_and_motor_driver_at_real_time():
    given = {'can_in_the_loop': 'true', 'interface': 'virtual', 'emulate_controllers': 'true'}
    plans = _by_name(plan(default_graph(), given))
    assert set(plans) == {'physics_sim', 'motor_driver', 'gap_estimator', 'supervisor'}
    sim = dict(plans['physics_sim'].parameters)
    assert sim['can_in_the_loop'] is True and sim['lockstep'] is False
    assert sim['real_time_factor'] == 1.0
    driver = dict(plans['motor_driver'].parameters)
    assert driver['emulate_controllers'] is True and 'use_sim_time' not in driver
    assert implied_notes(default_graph(), given) == ['can_in_the_loop:=true: lockstep:=false']
    # said explicitly, the same values are no news; contrary ones are refused, naming both
    assert implied_notes(default_graph(), {**given, 'lockstep': 'false'}) == []
    for bad in ({'lockstep': 'true'}, {'real_time_factor': '0'}, {'use_sim': 'false'}):
        with pytest.raises(GraphError, match=f'can_in_the_loop:=true needs {next(iter(bad))}'):
            plan(default_graph(), {**given, **bad})
    # the real car has no physics_sim, with or without the loop's argument
    assert 'physics_sim' not in _by_name(plan(default_graph(), {'use_sim': 'false'}))


def test_or_conditions_and_requires_are_checked(tmp_path: Path):
    graph = tmp_path / 'g.yaml'
    graph.write_text(yaml.safe_dump({
        'arguments': {'a': {'default': False, 'requires': {'b': True}},
                      'b': {'default': False}},
        'nodes': {'n': {'executable': 'x', 'when': 'not b or a'}}}))
    g = load_graph(graph)
    assert [p.name for p in plan(g, {})] == ['n']
    assert [p.name for p in plan(g, {'a': 'true'})] == ['n']     # a sets b, a still true
    assert plan(g, {'b': 'true'}) == []
    graph.write_text(yaml.safe_dump({
        'arguments': {'a': {'default': False, 'requires': {'nothing': 1}}},
        'nodes': {'n': {'executable': 'x'}}}))
    with pytest.raises(GraphError, match='requires'):
        load_graph(graph)
