"""Params files as a node sees them: the one-line errors and the keys nothing reads."""

from __future__ import annotations

import pytest

from pmeds_ros.params_files import (load_sections, params_file_paths, ParamsFileError,
                                    unknown_keys)


def test_params_file_paths_come_from_the_ros_arguments_only():
    argv = ['supervisor', '--params-file', 'not_ros.yaml', '--ros-args', '--params-file',
            'a.yaml', '-p', 'x:=1', '--params-file', 'b.yaml', '--', '--params-file', 'c.yaml']
    assert params_file_paths(argv) == ['a.yaml', 'b.yaml']
    assert params_file_paths(None) == [] and params_file_paths(['--ros-args']) == []


def test_sections_are_flattened(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text('/**:\n  ros__parameters:\n    car:\n      mass_kg: 9.2\n'
                    'supervisor:\n  ros__parameters:\n    speed_kp: 2.0\n')
    assert load_sections(path) == {'/**': {'car.mass_kg': 9.2},
                                   'supervisor': {'speed_kp': 2.0}}
    empty = tmp_path / 'empty.yaml'
    empty.write_text('# nothing yet\n')
    assert load_sections(empty) == {}


@pytest.mark.parametrize('text, reason', [
    (None, 'No such file'),
    ('supervisor:\n  ros__parameters:\n    speed_kp: [1\n', 'not valid YAML (line'),
    ('- a\n- b\n', "expected '<node name>: {ros__parameters"),
    ('supervisor:\n  speed_kp: 2.0\n', "section 'supervisor'"),
])
def test_a_broken_file_is_one_line_naming_it(tmp_path, text, reason):
    path = tmp_path / 'p.yaml'
    if text is not None:
        path.write_text(text)
    with pytest.raises(ParamsFileError) as error:
        load_sections(path)
    message = str(error.value)
    assert reason in message and str(path) in message and '\n' not in message


def test_unknown_keys_own_section_against_the_node_shared_against_every_node():
    sections = {'/**': {'car.mass_kg': 9.2, 'sensor.noise_std_m': 1e-4, 'car.mass_kgg': 1.0,
                        'use_sim_time': True, 'qos_overrides./gap.subscription.depth': 5},
                'supervisor': {'speed_kp': 2.0, 'speed_kpp': 2.0, 'sensor.noise_std_m': 0.1},
                'gap_estimator': {'nonsense': 1}}
    declared = {'car.mass_kg', 'speed_kp'}
    warnings = unknown_keys([('p.yaml', sections)], '/supervisor', declared)
    assert len(warnings) == 3, warnings
    assert any("'car.mass_kgg'" in w and 'any pmeds_ros node' in w for w in warnings)
    # sensor.noise_std_m is physics_sim's: fine under /**, not in the supervisor's own section
    assert any("supervisor: 'sensor.noise_std_m'" in w and '/supervisor' in w
               for w in warnings)
    assert any("'speed_kpp'" in w for w in warnings)
    assert not any('nonsense' in w for w in warnings)     # another node's section


@pytest.mark.parametrize('section, name, applies', [
    ('/**', '/car1/supervisor', True), ('supervisor', '/supervisor', True),
    ('supervisor', '/car1/supervisor', False), ('/car1/supervisor', '/car1/supervisor', True),
    ('/**/supervisor', '/supervisor', True), ('/**/supervisor', '/a/b/supervisor', True),
    ('/car1/*', '/car1/supervisor', True), ('/car1/*', '/car2/supervisor', False),
    ('/**/supervisor', '/supervisor_x', False)])
def test_sections_match_node_names_as_rcl_does(section, name, applies):
    warnings = unknown_keys([('p.yaml', {section: {'speed_kpp': 1.0}})], name, set())
    assert bool(warnings) == applies
