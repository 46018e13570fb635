"""End to end: the whole graph started bare (no params file) flies the prototype.

``scenario step_and_turn`` with ``config:=''``: physics_sim, gap_estimator and supervisor start
with their defaults only, and the flight must meet the supervisor's step-response goals
(:mod:`pmeds_ros.tools.step_figures`): 1.1 m/s within 5 s and overshoot at most 5 %, stopped
within 6.5 s, 0.5 rad/s of yaw +-10 %.
"""

from __future__ import annotations

import subprocess

from rosproc import executable, REPO
from pmeds_ros.tools.step_figures import missed, step_figures
from test_bringup_sim import marked_env, marked_processes

SCENARIO = REPO / 'config' / 'scenarios' / 'step_and_turn.yaml'


def test_the_graph_started_bare_meets_the_step_response_goals(tmp_path, ros_env):
    env = marked_env(ros_env)
    run_dir = tmp_path / 'bare'
    res = subprocess.run([executable('scenario'), str(SCENARIO), '--real-time-factor', '0',
                          '--run-dir', str(run_dir), '--bringup-arg', 'config:='],
                         env=env, capture_output=True, text=True, timeout=600)
    log = (run_dir / 'bringup.log').read_text() if (run_dir / 'bringup.log').exists() else ''
    assert res.returncode == 0, res.stderr + log[-4000:]
    assert '--params-file' not in log, 'the nodes were to start bare'
    assert marked_processes(env) == []
    figures = step_figures(run_dir / 'bag')
    assert not missed(figures), figures
