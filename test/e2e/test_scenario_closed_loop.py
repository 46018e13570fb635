"""End to end: ``scenario paper_closed_loop`` brings up the simulated car, flies it, records it.

Needs every node of the graph installed.  ``PMEDS_E2E_RTF`` sets the real-time factor
(default 0: as fast as the graph answers; in lockstep the same flight at any factor).
"""

from __future__ import annotations

import os
import subprocess

import numpy as np
from rosbags.highlevel import AnyReader

from rosproc import executable
from pmeds_ros.bag.types import typestore
from pmeds_ros.tools.bag_series import read_bag
from test_bringup_sim import marked_env, marked_processes
from pmeds_ros.tools.report import load_config, write_report
from pmeds_ros.tools.run_summary import gaps_calm, summarize
from pmeds_ros.topics import CONTRACT_TOPICS

RTF = os.environ.get('PMEDS_E2E_RTF', '0')
IDLE = 0


def test_closed_loop_flight_is_recorded_and_reported(tmp_path, ros_env):
    env = marked_env(ros_env)
    run_dir = tmp_path / 'run'
    res = subprocess.run([executable('scenario'), 'paper_closed_loop', '--real-time-factor',
                          RTF, '--run-dir', str(run_dir)], env=env, capture_output=True,
                         text=True, timeout=600)
    log = (run_dir / 'bringup.log').read_text() if (run_dir / 'bringup.log').exists() else ''
    assert res.returncode == 0, res.stderr + log[-4000:]
    assert f'run folder: {run_dir.resolve()}' in res.stdout
    assert marked_processes(env) == []
    bag = run_dir / 'bag'

    # every contract topic is in the bag, with its type and message definition
    with AnyReader([bag], default_typestore=typestore()) as reader:
        conns = {c.topic.lstrip('/'): c for c in reader.connections}
        for topic, msgtype in CONTRACT_TOPICS.items():
            assert topic in conns, f'{topic} missing from the bag: {sorted(conns)}'
            conn = conns[topic]
            assert conn.msgtype == msgtype and conn.msgcount > 0
            assert conn.msgdef.data.strip(), f'{topic} has no message definition'
        assert 'float64 left_front' in conns['wheel_rpm/command'].msgdef.data

    bs = read_bag(bag)
    rows = {r.key: r.run for r in summarize(bs, load_config(None))}
    odom, status, truth = bs.get('odom'), bs.get('status'), bs.get('gap_truth')
    assert rows['liftoff_time_s'] is not None                    # lifted off
    assert rows['max_speed_m_s'] >= 1.05                          # reached 1.1 m/s
    i_max = int(np.argmax(odom['vx']))
    assert np.abs(odom['vx'][i_max:]).min() < 0.03                # then stopped
    assert abs(odom['vx'][-1]) < 0.05
    assert status['mode'][-1] == IDLE                             # and landed
    rest = rows['resting_gap_mm'] * 1e-3
    assert truth['heave'].max() > rest + 0.002 and truth['heave'][-1] < rest + 0.0005
    # stopped before the descent; the end of it below closed_loop_min_rpm (re-synchronised to
    # the speed) keeps what drift the closed-loop part left: -0.063 to +0.057 m/s at touchdown
    # seen in 7 runs at factor 2 before re-synchronising (docs/faults.md finding J)
    assert rows['touchdown_time_s'] is not None and abs(rows['touchdown_speed_m_s']) < 0.1
    assert not rows['faults_reported']
    # Issue 17's calm chassis through the graph on sim time: every wheel's gap back within
    # 0.3 mm of hover within 1.5 s of the end of each speed change (in process 0.41 and
    # 0.39 s, test/flight/test_calm_chassis.py).
    calm = gaps_calm(bs)
    print(calm)
    assert [c['goal_m_s'] for c in calm] == [1.1, 0.0]
    assert all(c['calm_s'] is not None and c['calm_s'] <= 1.5 for c in calm), calm

    figures, _ = write_report(bs, tmp_path / 'report', load_config(None))
    assert {'gaps', 'rpm', 'relative_rpm', 'speed', 'modes'} <= set(figures)
    assert np.allclose(figures['speed'].axes[0].lines[0].get_ydata(), odom['vx'])
    assert not subprocess.run(['pgrep', '-f', str(bag)], capture_output=True).stdout
