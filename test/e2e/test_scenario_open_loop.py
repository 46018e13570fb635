"""End to end: ``scenario paper_4_2`` sends the paper's open-loop schedule to physics_sim.

Needs physics_sim, gap_estimator and recorder installed (no supervisor: the scenario's
bring-up runs with ``supervisor:=false``).
"""

from __future__ import annotations

import os
import subprocess

import numpy as np

from rosproc import executable
from pmeds_ros.paper.schedules import get_schedule
from pmeds_ros.tools.bag_series import read_bag
from test_bringup_sim import marked_env, marked_processes

RTF = os.environ.get('PMEDS_E2E_RTF', '2.0')


def test_open_loop_schedule_reaches_the_simulator(tmp_path, ros_env):
    env = marked_env(ros_env)
    run_dir = tmp_path / 'run'
    res = subprocess.run([executable('scenario'), 'paper_4_2', '--real-time-factor', RTF,
                          '--run-dir', str(run_dir)], env=env, capture_output=True, text=True,
                         timeout=600)
    log = (run_dir / 'bringup.log').read_text() if (run_dir / 'bringup.log').exists() else ''
    assert res.returncode == 0, res.stderr + log[-4000:]
    assert 'started supervisor' not in log
    assert marked_processes(env) == []
    bs = read_bag(run_dir / 'bag')
    command, measured, truth = bs.get('rpm_command'), bs.get('rpm_measured'), bs.get('gap_truth')
    schedule = get_schedule('4.2')
    t = command.t - command.t[0]
    during = t <= schedule.duration_s - 0.1
    # each command is the schedule at its own stamp, within a publishing period
    expect_lo = schedule.rpm(np.maximum(t[during] - 0.1, 0.0))
    expect_hi = schedule.rpm(t[during] + 0.1)
    got = command.wheels()[during]
    assert np.all(got >= np.minimum(expect_lo, expect_hi) - 1e-6)
    assert np.all(got <= np.maximum(expect_lo, expect_hi) + 1e-6)
    assert np.abs(command.wheels()[-1]).max() < 1.0          # ramped down to rest at the end
    # the simulator followed: front negative and rear positive at the cruise
    t_cruise = command.t[0] + 16.0
    i = int(np.searchsorted(measured.t, t_cruise))
    np.testing.assert_allclose(measured.wheels()[i], [-3500, -3500, 4000, 4000], atol=150.0)
    rest = float(np.median(truth['heave'][:20]))
    assert truth['heave'].max() > rest + 0.002                # lifted off
    assert truth['heave'][-1] < rest + 0.0005                 # and landed again
