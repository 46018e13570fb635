"""bag -> series -> figures and summary, on a synthetic bag written with rosbags."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from pmeds_ros.conventions import relative_rpm
from pmeds_ros.edw.model import make_edw_model
from pmeds_ros.tools.bag_series import match_topic, read_bag
from pmeds_ros.tools.report import load_config, main, write_report
from pmeds_ros.tools.run_summary import edw_forces, summarize
from synthetic_bag import write_run

DT = 1.0 / 50.0


@pytest.fixture(scope='module')
def run(tmp_path_factory):
    path = tmp_path_factory.mktemp('report') / 'bag'
    truth = write_run(path)
    return path, truth


def test_series_hold_the_bag_data(run):
    path, truth = run
    bs = read_bag(path)
    assert bs.get('gap') is None and bs.get('cmd_vel') is None       # not in this bag
    rpm = bs.get('rpm_measured')
    assert rpm.topic == '/car1/wheel_rpm/measured'
    np.testing.assert_allclose(rpm.t, truth['t'], atol=1e-6)          # header stamps, from 0
    np.testing.assert_allclose(rpm.wheels(), truth['rpm'])
    np.testing.assert_allclose(bs.get('odom')['vx'], truth['vx'])
    np.testing.assert_allclose(bs.get('gap_truth')['heave'], truth['heave'])
    np.testing.assert_array_equal(bs.get('status')['mode'], truth['mode'][::5])
    assert bs.mode_names[2] == 'HOVER'


def test_topic_matching():
    names = ['/car1/gap', '/car2/gap', '/car1/sim/gap_truth']
    assert match_topic(names, 'gap') == '/car1/gap'
    assert match_topic(names, 'gap', 'car2') == '/car2/gap'
    assert match_topic(names, 'odom') is None
    assert match_topic(['/gap_other'], 'gap') is None


def test_summary_numbers_match_the_run(run):
    path, truth = run
    rows = {r.key: r for r in summarize(read_bag(path), load_config(None))}
    t, heave = truth['t'], truth['heave']
    i_lift = int(np.flatnonzero(heave > 0.0055)[0])
    assert rows['liftoff_time_s'].run == pytest.approx(t[i_lift])
    assert rows['liftoff_rpm'].run == pytest.approx(np.abs(truth['rpm'][i_lift]).mean())
    assert rows['liftoff_rpm'].paper == 600.0
    assert rows['resting_gap_mm'].run == pytest.approx(5.0)
    assert rows['max_gap_mm'].run == pytest.approx(8.0)
    assert rows['hover_gap_mm'].run == pytest.approx(8.0)
    assert rows['hover_rise_mm'].run == pytest.approx(3.0)
    assert 0.0 < rows['hover_edw_efficiency'].run < 1.0
    assert rows['hover_rpm'].run == pytest.approx(3500.0)
    assert rows['max_speed_m_s'].run == pytest.approx(1.1)
    assert rows['average_accel_m_s2'].run == pytest.approx(0.25, rel=0.02)
    assert rows['average_decel_m_s2'].run == pytest.approx(0.2, rel=0.02)
    assert rows['stop_time_s'].run == pytest.approx((1.045 - 0.02) / 0.2, abs=2 * DT)
    assert rows['touchdown_time_s'].run == pytest.approx(25 + 2.5 / 1.5, abs=2 * DT)
    assert rows['touchdown_sink_m_s'].run == pytest.approx(0.0015, rel=0.05)
    assert rows['touchdown_speed_m_s'].run == pytest.approx(0.0)
    assert rows['duration_s'].run == pytest.approx(t[-1])
    assert rows['faults_reported'].run == 0.0
    lift = rows['hover_lift_per_wheel_n'].run
    assert lift is not None and lift > 0 and rows['hover_lift_per_wheel_n'].paper == 23.0


def test_report_writes_figures_from_the_bag(run, tmp_path):
    path, truth = run
    values = load_config(None)
    bs = read_bag(path)
    figures, rows = write_report(bs, tmp_path, values)
    assert {'gaps', 'gap_vs_rpm', 'rpm', 'relative_rpm', 'speed', 'modes', 'forces',
            'efficiency'} <= set(figures)
    for name in figures:
        png = tmp_path / f'{name}.png'
        assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and png.stat().st_size > 5000
    rpm_lines = figures['rpm'].axes[0].lines
    np.testing.assert_allclose(rpm_lines[0].get_ydata(), truth['rpm'][:, 0])   # LF measured
    np.testing.assert_allclose(rpm_lines[1].get_ydata(), truth['rpm'][:, 0])   # LF command
    rel = figures['relative_rpm'].axes[0].lines
    outer = values['edw.outer_radius_m']
    np.testing.assert_allclose(rel[3].get_ydata(),
                               relative_rpm(truth['rpm'][:, 3], truth['vx'], outer))
    np.testing.assert_allclose(figures['speed'].axes[0].lines[0].get_ydata(), truth['vx'])
    heave_line = [ln for ln in figures['gaps'].axes[0].lines if ln.get_label() == 'heave'][0]
    np.testing.assert_allclose(heave_line.get_ydata(), truth['heave'] * 1e3)
    forces = edw_forces(bs, values)
    model = make_edw_model(values)
    i = 400                                              # 8 s: hovering at 3500 rpm
    expect = model.forces(truth['rpm'][i], truth['vx'][i], 0.0, truth['heave'][i])
    np.testing.assert_allclose(forces['lift_n'][i], expect.lift_n)
    np.testing.assert_allclose(figures['forces'].axes[0].lines[0].get_ydata(),
                               forces['lift_n'][:, 0])
    data = json.loads((tmp_path / 'summary.json').read_text())
    by_key = {r.key: r for r in rows}
    assert data['max_speed_m_s']['run'] == pytest.approx(by_key['max_speed_m_s'].run)
    with (tmp_path / 'summary.csv').open() as f:
        table = {row['key']: row for row in csv.DictReader(f)}
    assert float(table['hover_rpm']['run']) == pytest.approx(3500.0)
    assert '| largest forward speed (`max_speed_m_s`) | 1.1 | 1.1 | m/s |' in \
        (tmp_path / 'summary.md').read_text()


def test_report_command_line(run, tmp_path, capsys):
    path, _ = run
    assert main([str(path), '--out', str(tmp_path / 'out')]) == 0
    assert (tmp_path / 'out' / 'speed.png').is_file()
    assert 'figures and summary' in capsys.readouterr().out
    assert main([str(tmp_path / 'nothing')]) == 2
    assert 'not a rosbag2 bag' in capsys.readouterr().err


def test_bag_without_odometry_gives_fewer_figures(tmp_path):
    from pmeds_ros.bag.types import typestore
    from pmeds_ros.bag.writer import SplitBagWriter
    store = typestore()
    bag = SplitBagWriter(tmp_path / 'bag', store)
    for i in range(20):
        msg = store.types['pmeds_msgs/msg/WheelRpm'](
            store.types['std_msgs/msg/Header'](store.types['builtin_interfaces/msg/Time'](
                i, 0), ''), -100.0 * i, -100.0 * i, 100.0 * i, 100.0 * i)
        bag.write('wheel_rpm/measured', 'pmeds_msgs/msg/WheelRpm', i * 10**9,
                  bytes(store.serialize_cdr(msg, 'pmeds_msgs/msg/WheelRpm')))
    bag.close()
    figures, rows = write_report(read_bag(tmp_path / 'bag'), tmp_path / 'r', {})
    assert set(figures) == {'rpm'}
    assert {r.key: r.run for r in rows}['max_speed_m_s'] is None
    assert Path(tmp_path / 'r' / 'summary.md').is_file()
