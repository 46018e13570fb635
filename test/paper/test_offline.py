"""Offline paper scenarios: files are produced and the dynamics agree with the statics."""

from pathlib import Path

import numpy as np
import pytest

from pmeds_ros.conventions import WHEELS
from pmeds_ros.edw.model import equilibrium_gap, make_edw_model
from pmeds_ros.paper.checks import Check, checks_for, heave_ring_test
from pmeds_ros.paper.offline import main, paper_figures, run_schedule
from pmeds_ros.params import load_params_file

CONFIG = Path(__file__).resolve().parents[2] / 'config' / 'prototype.yaml'


@pytest.fixture(scope='module')
def values():
    return load_params_file(CONFIG)


@pytest.fixture(scope='module')
def trace_41(values):
    return run_schedule(values, '4.1', record_hz=200.0)


def test_main_writes_csv_figures_and_table(tmp_path, capsys):
    assert main(['4.2', '--out', str(tmp_path), '--config', str(CONFIG)]) == 0
    header = (tmp_path / 'schedule_4.2.csv').read_text().splitlines()[0].split(',')
    for column in ('time_s', 'heave_m', 'pitch_rad', 'roll_rad', 'x_m', 'v_x_m_s',
                   f'rpm_{WHEELS[0]}_rpm', f'relative_rpm_{WHEELS[3]}_rpm',
                   f'gap_{WHEELS[1]}_m', f'thrust_{WHEELS[2]}_n', f'eddy_loss_{WHEELS[0]}_w'):
        assert column in header
    data = np.loadtxt(tmp_path / 'schedule_4.2.csv', delimiter=',', skiprows=1)
    assert data.shape[1] == len(header) and data[-1, 0] == pytest.approx(17.0)
    assert np.all(np.isfinite(data))
    for fig in ('fig16_rpm.png', 'fig17_relative_rpm.png', 'fig18_speed.png'):
        assert (tmp_path / fig).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    summary = (tmp_path / 'summary_4.2.md').read_text()
    assert 'steady speed' in summary and 'steady speed' in capsys.readouterr().out


def test_bad_arguments_exit_with_usage(tmp_path):
    with pytest.raises(SystemExit) as e:
        main(['9.9', '--out', str(tmp_path)])
    assert e.value.code == 2
    with pytest.raises(SystemExit):
        main(['4.1', '--out', str(tmp_path), '--config', str(tmp_path / 'missing.yaml')])


def test_dynamic_liftoff_and_hover_gap_agree_with_the_force_model(values, trace_41):
    model = make_edw_model(values)
    share = values['car.mass_kg'] * 9.80665 / 4.0
    rpm = np.linspace(100.0, 3000.0, 2901)
    lift = model.forces(rpm, 0.0, 0.0, values['car.resting_gap_m']).lift_n
    static_liftoff = rpm[np.argmax(lift >= share)]
    checks = {c.name: c for c in checks_for('4.1', trace_41, values)}
    assert checks['lift-off rpm'].ours == pytest.approx(static_liftoff, rel=0.05)
    static_rise = (equilibrium_gap(model, 3500.0, share) - values['car.resting_gap_m']) * 1e3
    assert checks['rise at 3500 rpm'].ours == pytest.approx(float(static_rise), rel=0.03)
    assert checks['hover lift per wheel'].ours == pytest.approx(share, rel=0.01)


def test_ring_test_shows_light_damping_that_follows_the_parameter(values):
    f, zeta = heave_ring_test(values, duration_s=3.0)
    _, zeta0 = heave_ring_test({**values, 'car.heave_damping_ns_m': 0.0}, duration_s=3.0)
    _, zeta20 = heave_ring_test({**values, 'car.heave_damping_ns_m': 20.0}, duration_s=3.0)
    assert 2.0 < f < 15.0
    expected = 20.0 / (2.0 * values['car.mass_kg'] * 2 * np.pi * f)
    assert zeta20 - zeta0 == pytest.approx(expected, rel=0.2)
    assert abs(zeta0) < 0.01 and zeta0 < zeta < zeta20


def test_check_pass_rules():
    assert Check('a', 1.1, 1.0, 0.15, '').passed
    assert not Check('a', 1.2, 1.0, 0.15, '').passed
    assert Check('a', 1.2, 1.0, None, '').passed is None
    assert not Check('a', float('nan'), 1.0, 0.15, '').passed


def test_paper_figures_gathers_every_check_quickly(values, trace_41):
    figures = paper_figures(values)
    for c in checks_for('4.1', trace_41, values):
        assert figures[c.name] == pytest.approx(c.ours, rel=0.02, nan_ok=True), c.name
    for name in ('4.2 steady speed', '4.3 average deceleration 17-23.5 s',
                 'heave frequency (open loop)'):
        assert np.isfinite(figures[name])
