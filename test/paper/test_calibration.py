"""Calibration: reproducible two-stage fit of the committed values, its figures, file writing.

The paper's figures from the full car model with the committed config: test_paper_figures.py.
"""

from __future__ import annotations

import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from pmeds_ros.edw import calibrated
from pmeds_ros.edw.model import make_edw_model
from pmeds_ros.paper import calibration as cal
from pmeds_ros.params import load_params_file

CONFIG = Path(__file__).resolve().parents[2] / 'config'
#: How far a re-fit may land from the committed values.  The optimiser's last digits differ
#: between CPUs (123.78645 vs 123.78661 N for edw.f0_n: 1.3e-6); 1e-4 of f0 moves the hover
#: gap by about a micrometre, far below anything the paper's figures resolve.
FIT_REL = 1e-4
_NUMBER = re.compile(r'-?\d+\.?\d*(?:[eE][-+]?\d+)?')


def _same_file_to_fit_tolerance(written: Path, committed: Path) -> None:
    """The written params file is the committed one: same text around the numbers, and
    the same numbers to :data:`FIT_REL`."""
    a, b = written.read_text(), committed.read_text()
    assert _NUMBER.sub('#', a) == _NUMBER.sub('#', b), f'{written.name}: text differs'
    got, want = load_params_file(written), load_params_file(committed)
    assert got.keys() == want.keys()
    for key, value in want.items():
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            assert got[key] == pytest.approx(value, rel=FIT_REL), key
        else:
            assert got[key] == value, key


@pytest.fixture(scope='module')
def proto_values():
    return load_params_file(CONFIG / 'prototype.yaml')


@pytest.fixture(scope='module')
def full_values():
    return load_params_file(CONFIG / 'full_size.yaml')


@pytest.fixture(scope='module')
def quasi(proto_values):
    return cal.fit_quasi_static(proto_values)


@pytest.fixture(scope='module')
def fitted(proto_values, full_values, quasi):
    # the whole command from scratch: stage 1, stage 2 from it, the full size from that
    # (15-40 s: stage 2 flies about 130 schedules)
    proto = cal.fit_dynamic(proto_values, quasi)
    return proto, cal.fit_full_size(full_values, {**proto_values, **proto})


def test_fit_reproduces_the_committed_values(fitted, proto_values, full_values):
    proto, full = fitted
    assert proto['edw.calibrated_model'] == proto_values['edw.model']
    assert full['edw.calibrated_model'] == full_values['edw.model']
    for committed, fit in ((proto_values, proto), (full_values, full)):
        for key, value in fit.items():
            if isinstance(value, str):
                assert committed[key] == value, key
            else:
                assert committed[key] == pytest.approx(value, rel=FIT_REL), key


def test_fit_prototype_is_both_stages(proto_values, fitted, monkeypatch):
    calls = []
    monkeypatch.setattr(cal, 'fit_quasi_static', lambda v: calls.append('1') or {'a': 1})
    monkeypatch.setattr(cal, 'fit_dynamic', lambda v, start: calls.append(start) or fitted[0])
    assert cal.fit_prototype(proto_values) == fitted[0]
    assert calls == ['1', {'a': 1}]


def _cost(values, p):
    got = cal.stage2_figures({**values, **dict(zip(cal.PROTOTYPE_KEYS, p))})
    return float(np.sum(cal.residuals(got, cal.STAGE2_TARGETS, cal.RUNAWAY_FIGURES) ** 2))


def test_runaway_residuals_grow_like_a_logarithm():
    targets = (('a', 0.0, 0.01), ('b', 0.0, 0.01))
    r = cal.residuals({'a': 1.84, 'b': 1.84}, targets, soft={'b'})
    assert r[0] == pytest.approx(184.0)
    assert r[1] == pytest.approx(math.log(2 * 184.0), rel=1e-4)
    # a car that never moves (v(14) = 0: residual -22) must cost more than a runaway
    assert r[1] ** 2 < 22.0 ** 2


def test_committed_values_are_a_minimum_of_stage_2(proto_values):
    p0 = np.array([proto_values[k] for k in cal.PROTOTYPE_KEYS])
    best = _cost(proto_values, p0)
    for i in range(len(p0)):
        for factor in (0.99, 1.01):
            p = p0.copy()
            p[i] *= factor
            assert _cost(proto_values, p) > best, (cal.PROTOTYPE_KEYS[i], factor)


def test_stage_2_holds_the_static_figures_and_lands_the_speeds(proto_values):
    got = cal.stage2_figures(proto_values)
    assert got['liftoff_lift_over_weight'] == pytest.approx(1.0, abs=0.02)
    assert got['hover_gap_mm'] == pytest.approx(12.3, abs=0.2)
    assert got['cruise_speed_m_s'] == pytest.approx(1.1, rel=0.05)
    assert got['speed_at_14s_m_s'] == pytest.approx(1.1, rel=0.05)
    assert abs(got['cruise_drift_14_17s_m_s']) < 0.05
    assert abs(got['speed_at_23_5s_m_s']) < 0.01
    assert abs(got['speed_at_end_m_s']) < 0.01
    # the price: a lower slip scale than stage 1's moves the thrust peak further from 1200 rpm
    assert 700.0 < got['thrust_peak_rpm'] < 1200.0
    assert 2.0 < got['hover_thrust_n'] < 6.0


def test_the_full_car_needs_stage_2(proto_values, quasi):
    # stage 1's values: the quasi-static car lands at 1.13 m/s, the pitching car overshoots
    # the unstable cruise and is still moving at the end of 4.3
    got = cal.stage2_figures({**proto_values, **quasi})
    assert got['speed_at_14s_m_s'] > 1.2
    assert got['cruise_drift_14_17s_m_s'] > 0.03
    assert got['speed_at_end_m_s'] > 0.3


def test_models_know_whether_they_are_calibrated(proto_values):
    assert make_edw_model(proto_values).calibrated
    other = 'finite_plate' if proto_values['edw.model'] == 'thin_sheet' else 'thin_sheet'
    assert not make_edw_model(proto_values, other).calibrated
    assert make_edw_model(proto_values, 'polynomial').calibrated   # nothing to calibrate


def test_stage_1_meets_the_papers_figures_quasi_statically(proto_values, quasi):
    got = cal.prototype_figures(make_edw_model({**proto_values, **quasi}))
    assert got['liftoff_lift_over_weight'] == pytest.approx(1.0, abs=0.05)
    assert got['hover_gap_mm'] == pytest.approx(12.3, abs=0.5)
    # one slip scale sets the peak, the hover thrust and the thrust slope; the fit trades the
    # peak (about 1200 rpm in Fig. 10b) for the schedules' accelerations
    assert 800.0 < got['thrust_peak_rpm'] < 1400.0
    assert got['cruise_speed_m_s'] == pytest.approx(1.1, rel=0.15)
    assert got['speed_at_14s_m_s'] == pytest.approx(1.1, rel=0.15)
    assert got['stop_time_s'] == pytest.approx(22.5, abs=1.0)
    assert 2.0 < got['hover_thrust_n'] < 10.0


def test_slip_radius_is_near_the_mean_radius_not_the_rim(proto_values):
    r_s = proto_values['edw.slip_radius_m']
    mean = (proto_values['edw.inner_radius_m'] + proto_values['edw.outer_radius_m']) / 2
    assert r_s == pytest.approx(mean, rel=0.05)
    rim = proto_values['edw.outer_radius_m'] + 0.0123
    assert 500 * 2 * math.pi / 60 * rim / 2 > 1.1 * 1.15   # the rim would miss 1.1 m/s


def test_open_loop_cruise_is_unstable(proto_values):
    model = make_edw_model(proto_values)
    v_star = cal.prototype_figures(model)['cruise_speed_m_s']
    rpm = np.array([-3500.0, 4000.0])

    def net(v):
        return float(np.sum(model.forces(rpm, v, 0.0, 0.0123).thrust_n))

    assert abs(net(v_star)) < 1e-9
    assert net(v_star + 0.05) > 0.0 > net(v_star - 0.05)   # a push grows: runaway


def test_full_size_claims_hold(full_values):
    model = make_edw_model(full_values)
    rpm, gap = np.meshgrid(np.linspace(500, 6000, 120), np.linspace(0.0, 0.040, 41))
    assert np.all(model.forces(rpm, 0.0, 0.0, gap).lift_n > 10e3)
    assert 4 * float(model.forces(500.0, 0.0, 0.0, 0.040).lift_n) > 40e3
    _, peak = cal.thrust_peak_rpm(model, 0.040)
    assert peak == pytest.approx(3.7e3, rel=0.05)


def test_writing_changes_only_the_fitted_values(tmp_path):
    path = tmp_path / 'p.yaml'
    shutil.copy(CONFIG / 'prototype.yaml', path)
    path.write_text(path.read_text().replace(
        '    car.mass_kg: 9.2\n', '    car.mass_kg: 9.2\n    motor.added_by_someone_else: 3\n'))
    before = path.read_text(encoding='utf-8').splitlines()
    cal.write_calibrated(path, {'edw.f0_n': 123.5, 'edw.slip_radius_m': 0.04})
    after = path.read_text(encoding='utf-8').splitlines()
    changed = [(a, b) for a, b in zip(before, after) if a != b]
    assert len(after) == len(before)
    assert [b for _, b in changed] == ['    edw.f0_n: 123.5', '    edw.slip_radius_m: 0.04']
    values = load_params_file(path)
    assert values['edw.f0_n'] == 123.5 and values['motor.added_by_someone_else'] == 3


def test_writing_a_key_outside_the_block_is_refused(tmp_path):
    path = tmp_path / 'p.yaml'
    shutil.copy(CONFIG / 'prototype.yaml', path)
    with pytest.raises(ValueError, match='lacks car.mass_kg'):
        cal.write_calibrated(path, {'edw.f0_n': 99.0, 'car.mass_kg': 9.0})


def test_writing_replaces_the_file_atomically(tmp_path):
    path = tmp_path / 'p.yaml'
    shutil.copy(CONFIG / 'prototype.yaml', path)
    before = path.stat().st_ino
    cal.write_calibrated(path, {'edw.f0_n': 99.0})
    assert path.stat().st_ino != before          # renamed over, never truncated in place
    assert sorted(p.name for p in tmp_path.iterdir()) == ['p.yaml']
    assert load_params_file(path)['edw.f0_n'] == 99.0


def test_writing_without_markers_is_refused(tmp_path):
    path = tmp_path / 'bad.yaml'
    path.write_text('/**:\n  ros__parameters:\n    edw.f0_n: 1.0\n', encoding='utf-8')
    with pytest.raises(ValueError, match='BEGIN calibrated'):
        cal.write_calibrated(path, {'edw.f0_n': 2.0})


def test_main_rewrites_the_same_numbers(tmp_path, capsys, monkeypatch, quasi, fitted):
    # the fit itself is checked above; here main() must write exactly what it fits
    monkeypatch.setattr(cal, 'fit_quasi_static', lambda values: dict(quasi))
    monkeypatch.setattr(cal, 'fit_dynamic', lambda values, start: dict(fitted[0]))
    monkeypatch.setattr(cal, 'fit_full_size', lambda values, proto: dict(fitted[1]))
    proto, full = tmp_path / 'prototype.yaml', tmp_path / 'full_size.yaml'
    shutil.copy(CONFIG / 'prototype.yaml', proto)
    shutil.copy(CONFIG / 'full_size.yaml', full)
    defaults = tmp_path / 'calibrated.py'
    assert cal.main(['--prototype', str(proto), '--full-size', str(full),
                     '--defaults', str(defaults)]) == 0
    for written, committed in ((proto, CONFIG / 'prototype.yaml'),
                               (full, CONFIG / 'full_size.yaml')):
        _same_file_to_fit_tolerance(written, committed)
    # the code's defaults get the prototype's values: the module as committed, to FIT_REL
    committed = Path(calibrated.__file__).read_text()
    assert _NUMBER.sub('#', defaults.read_text()) == _NUMBER.sub('#', committed)
    written = {}
    exec(defaults.read_text(), written)                       # noqa: S102 (our own output)
    for key, value in calibrated.PROTOTYPE_CALIBRATED.items():
        assert written['PROTOTYPE_CALIBRATED'][key] == (
            value if isinstance(value, str) else pytest.approx(value, rel=FIT_REL)), key
    out = capsys.readouterr().out
    assert 'hover_gap_mm' in out and 'residual' in out
    assert 'stage 1' in out and 'stage 2' in out and 'speed_at_end_m_s' in out
    assert cal.main(['--prototype', str(tmp_path / 'missing.yaml')]) == 1
    text = proto.read_text().replace('edw.model: thin_sheet', 'edw.model: polynomial')
    proto.write_text(text)
    assert cal.main(['--prototype', str(proto), '--full-size', str(full), '--dry-run']) == 1
    assert 'nothing to fit' in capsys.readouterr().err
