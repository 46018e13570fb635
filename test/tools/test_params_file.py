"""The shipped params files are laid out from the nodes' specs: every parameter, by node."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from pmeds_ros.params import load_params_file
from pmeds_ros.params_files import load_sections, ParamsFileError
from pmeds_ros.tools import params_file as pf

CONFIG = Path(__file__).resolve().parents[2] / 'config'
CARS = ['prototype.yaml', 'full_size.yaml']


@pytest.mark.parametrize('name', CARS)
def test_the_shipped_file_is_what_the_tool_writes(name):
    path = CONFIG / name
    assert pf.render(path) == path.read_text(), (
        f'config/{name} is stale: python -m pmeds_ros.tools.params_file config/{name}')


def test_the_prototype_file_holds_the_defaults():
    path = CONFIG / 'prototype.yaml'
    assert pf.render(path, defaults=True) == path.read_text(), (
        'a default changed: python -m pmeds_ros.tools.params_file --defaults '
        'config/prototype.yaml')


@pytest.mark.parametrize('name', CARS)
def test_every_parameter_is_listed_once_in_its_section_with_a_comment(name):
    sections = load_sections(CONFIG / name)
    shared = {s.name for s in pf.shared_specs()}
    assert set(sections['/**']) == shared
    for node, specs in pf.node_specs().items():
        own = {s.name for s in specs} - shared - set(pf.RUN_OPTIONS.get(node, ()))
        assert set(sections[f'/**/{node}']) == own, node
    lines = (CONFIG / name).read_text().splitlines()
    for i, line in enumerate(lines):
        if line.startswith('    ') and not line.lstrip().startswith('#'):
            assert lines[i - 1].lstrip().startswith('#'), f'{name}:{i + 1} has no comment'


def test_the_supervisor_gains_are_in_the_supervisor_section():
    values = load_params_file(CONFIG / 'prototype.yaml', 'supervisor')
    assert {'speed_kp', 'speed_ki', 'yaw_kp', 'pitch_damping_n_m_s', 'slew_rpm_per_s',
            'rpm_max', 'cmd_vel_timeout_s'} <= set(values)
    assert 'speed_kp' not in load_params_file(CONFIG / 'prototype.yaml')      # not in /**


def test_laying_out_keeps_values_notes_header_and_calibrated_block(tmp_path):
    path = tmp_path / 'car.yaml'
    path.write_text('# my car\n/**:\n  ros__parameters:\n    car.mass_kg: 12.5  # weighed\n'
                    '    # BEGIN calibrated by python -m pmeds_ros.paper.calibration\n'
                    '    edw.f0_n: 150.0\n    # END calibrated\n'
                    '/**/supervisor:\n  ros__parameters:\n    speed_kp: 2.0\n')
    assert pf.main([str(path)]) == 0
    text = path.read_text()
    assert text.startswith('# my car\n/**/supervisor:\n')
    assert text.index('/**:\n') > text.index('/**/recorder:')          # /** last
    assert '    car.mass_kg: 12.5  # weighed\n' in text
    block = text[text.index(pf.BEGIN):text.index(pf.END)]
    assert 'edw.f0_n: 150.0' in block and block.count(': ') == 1
    assert load_params_file(path, 'supervisor')['speed_kp'] == 2.0
    assert load_params_file(path, 'supervisor')['speed_ki'] == 0.5             # a default
    assert pf.main(['--check', str(path)]) == 0                                # stable
    assert pf.main(['--check', '--defaults', str(path)]) == 1                  # 12.5 kg
    assert pf.main(['--defaults', str(path)]) == 0
    assert load_params_file(path)['car.mass_kg'] == 9.2
    assert '    car.mass_kg: 9.2  # weighed\n' in path.read_text()


def test_a_stale_file_fails_the_check_and_an_unknown_key_is_refused(tmp_path, capsys):
    path = tmp_path / 'car.yaml'
    shutil.copy(CONFIG / 'prototype.yaml', path)
    path.write_text(path.read_text().replace('    car.mass_kg: 9.2\n', '    car.mass_kg: 9.2\n'
                                             '    car.mass_kgg: 1.0\n'))
    assert pf.main(['--check', str(path)]) == 2
    assert "'car.mass_kgg' is not a parameter" in capsys.readouterr().err
    shutil.copy(CONFIG / 'prototype.yaml', path)
    path.write_text(path.read_text() + '    \n')
    assert pf.main(['--check', str(path)]) == 1
    with pytest.raises(ParamsFileError):
        pf.render(tmp_path / 'missing.yaml')


def test_values_keep_their_type():
    assert [pf.format_value(v) for v in (5.0, 4, 1e-5, True, '', 'mcap', (0.2, -0.2))] == [
        '5.0', '4', '1.0e-05', 'true', "''", 'mcap', '[0.2, -0.2]']
