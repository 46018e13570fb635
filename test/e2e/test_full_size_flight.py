"""End to end: the full-size car (config/full_size.yaml) lifts off, drives at 10 m/s, lands.

``scenario full_size_drive`` with ``config:=full_size.yaml`` through the whole graph
(physics_sim, gap_estimator, supervisor, recorder), as fast as the graph answers.  The figures
printed here are the README's (full-size column).
"""

from __future__ import annotations

import subprocess

import numpy as np

from rosproc import executable, REPO
from pmeds_ros.params import load_params_file
from pmeds_ros.tools.bag_series import read_bag
from pmeds_ros.tools.run_summary import summarize
from pmeds_ros.tools.step_figures import held
from test_bringup_sim import marked_env, marked_processes

CONFIG = REPO / 'config' / 'full_size.yaml'
SCENARIO = REPO / 'config' / 'scenarios' / 'full_size_drive.yaml'


def test_the_full_size_car_lifts_off_drives_at_10_m_s_and_lands(tmp_path, ros_env):
    env = marked_env(ros_env)
    run_dir = tmp_path / 'full_size'
    res = subprocess.run([executable('scenario'), str(SCENARIO), '--real-time-factor', '0',
                          '--run-dir', str(run_dir), '--bringup-arg', f'config:={CONFIG}'],
                         env=env, capture_output=True, text=True, timeout=900)
    log = (run_dir / 'bringup.log').read_text() if (run_dir / 'bringup.log').exists() else ''
    assert res.returncode == 0, res.stderr + log[-4000:]
    assert marked_processes(env) == []
    bs = read_bag(run_dir / 'bag')
    rows = {r.key: r.run for r in summarize(bs, load_params_file(CONFIG))}
    odom, cmd = bs.get('odom'), bs.get('cmd_vel')
    start = float(cmd.t[np.argmax(np.isclose(cmd['linear_x'], 10.0))])
    reach = held(odom.t, np.abs(odom['vx'] - 10.0) <= 0.5, start, 2.0)
    print(f'full size: lift-off {rows["liftoff_rpm"]:.0f} rpm, hover gap '
          f'{rows["hover_gap_mm"]:.1f} mm, 10 m/s +-5 % held 2 s after {reach:.1f} s, '
          f'top {rows["max_speed_m_s"]:.2f} m/s, touch-down sink {rows["touchdown_sink_m_s"]:.3f}'
          f' m/s at {rows["touchdown_speed_m_s"]:.3f} m/s')
    assert rows['liftoff_rpm'] is not None and rows['liftoff_rpm'] < 150.0
    assert 40.0 < rows['hover_gap_mm'] < 80.0                 # airborne well clear of 20 mm
    assert reach <= 20.0, f'10 m/s +-5 % not held within 20 s ({reach})'
    assert rows['max_speed_m_s'] <= 10.5                      # at most 5 % overshoot
    assert rows['touchdown_time_s'] is not None
    assert abs(rows['touchdown_speed_m_s']) < 0.1 and rows['touchdown_sink_m_s'] < 0.1
    assert not rows['faults_reported']
    assert bs.get('status')['mode'][-1] == 0                 # IDLE
