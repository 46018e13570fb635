"""The edw_map command line: values, maps and errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pmeds_ros.edw.model import make_edw_model
from pmeds_ros.params import load_params_file
from pmeds_ros.tools.edw_map import main, parse_values

CONFIG = Path(__file__).resolve().parents[2] / 'config'
PROTO = str(CONFIG / 'prototype.yaml')


def run_json(capsys, *argv):
    assert main(['--config', PROTO, '--json', *argv]) == 0
    return json.loads(capsys.readouterr().out)


def test_json_is_exactly_lift_and_thrust_of_the_model(capsys):
    got = run_json(capsys, '--rpm', '3500', '--gap', '0.0123')
    assert set(got) == {'lift_n', 'thrust_n'}
    f = make_edw_model(load_params_file(PROTO)).forces(3500.0, 0.0, 0.0, 0.0123)
    assert got['lift_n'] == pytest.approx(float(f.lift_n), rel=1e-12)
    assert got['thrust_n'] == pytest.approx(float(f.thrust_n), rel=1e-12)


def test_gap_in_mm_speed_and_model_override(capsys):
    a = run_json(capsys, '--rpm', '-2000', '--gap', '0.008', '--speed', '0.5')
    b = run_json(capsys, '--rpm', '-2000', '--gap-mm', '8', '--speed', '0.5')
    assert a == b and a['thrust_n'] < 0.0
    assert main(['--config', PROTO, '--json', '--rpm', '-2000', '--gap-mm', '8',
                 '--model', 'finite_plate']) == 0
    out, err = capsys.readouterr()
    c = json.loads(out)
    assert 'fitted for thin_sheet' in err
    f = make_edw_model(load_params_file(PROTO), 'finite_plate').forces(-2000.0, 0, 0, 0.008)
    assert c['lift_n'] == pytest.approx(float(f.lift_n), rel=1e-12)


def test_plain_output_and_table(capsys):
    assert main(['--config', PROTO, '--rpm', '3500', '--gap', '0.01']) == 0
    assert 'lift_n:' in capsys.readouterr().out
    assert main(['--config', PROTO, '--rpm', '0:1000:500', '--gap-mm', '5:6:1']) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0] == 'rpm,gap_m,lift_n,thrust_n' and len(lines) == 1 + 3 * 2


@pytest.mark.parametrize('config', ['prototype.yaml', 'full_size.yaml'])
def test_ranges_write_figure_pngs(tmp_path, capsys, config):
    argv = ['--config', str(CONFIG / config), '--rpm', '0:6000:200',
            '--gap', '0.005:0.015:0.002', '--out', str(tmp_path)]
    assert main(argv) == 0
    stem = Path(config).stem
    for name in ('lift', 'thrust'):
        png = tmp_path / f'{stem}_{name}.png'
        assert png.stat().st_size > 5000
        assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    table = np.loadtxt(tmp_path / f'{stem}_forces.csv', delimiter=',', skiprows=1)
    assert table.shape == (31 * 6, 4)


@pytest.mark.parametrize('argv', [
    ['--rpm', 'fast', '--gap', '0.01'],
    ['--rpm', '100:0:10', '--gap', '0.01'],
    ['--rpm', '0:100:0', '--gap', '0.01'],
    ['--rpm', '100'],
    ['--rpm', '100', '--gap', '0.01', '--gap-mm', '10'],
    ['--rpm', '0:100:10', '--gap', '0.01', '--json'],
    ['--rpm', '100', '--gap', '0.01', '--model', 'magic'],
    ['--rpm', '100', '--gap', 'nan'],
])
def test_bad_input_exits_nonzero_with_a_message(capsys, argv):
    with pytest.raises(SystemExit) as exc:
        main(['--config', PROTO, *argv])
    assert exc.value.code == 2
    assert 'error' in capsys.readouterr().err


def test_missing_config_is_an_error(capsys, tmp_path):
    with pytest.raises(SystemExit) as exc:
        main(['--config', str(tmp_path / 'none.yaml'), '--rpm', '1', '--gap', '0.01'])
    assert exc.value.code == 2
    assert 'none.yaml' in capsys.readouterr().err


def test_parse_values_includes_the_stop():
    np.testing.assert_allclose(parse_values('0.005:0.015:0.001'),
                               np.linspace(0.005, 0.015, 11))
    assert parse_values('-3').tolist() == [-3.0]
