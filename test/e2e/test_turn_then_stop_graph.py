"""End to end: issue 17's turn-then-stop through the node graph on sim time.

``scenario turn_then_stop`` (physics_sim + gap_estimator + supervisor + recorder); the same
figures as the in-process flight (``test/flight/test_turn_then_stop.py``), and the
supervisor's status reports the speed limit while turning.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from rosbags.highlevel import AnyReader

from rosproc import executable
from pmeds_ros.bag.types import typestore
from pmeds_ros.control.supervisor import SPEED_LIMITED_TURNING
from pmeds_ros.tools.bag_series import read_bag
from test_bringup_sim import marked_env, marked_processes

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'flight'))
from test_turn_then_stop import check, turn_then_stop_figures  # noqa: E402

RTF = os.environ.get('PMEDS_E2E_RTF', '0')


def test_turn_then_stop_through_the_graph(tmp_path, ros_env):
    env = marked_env(ros_env)
    run_dir = tmp_path / 'run'
    res = subprocess.run([executable('scenario'), 'turn_then_stop', '--real-time-factor', RTF,
                          '--run-dir', str(run_dir)], env=env, capture_output=True, text=True,
                         timeout=600)
    log = (run_dir / 'bringup.log').read_text() if (run_dir / 'bringup.log').exists() else ''
    assert res.returncode == 0, res.stderr + log[-4000:]
    assert marked_processes(env) == []
    bag = run_dir / 'bag'
    check(turn_then_stop_figures(read_bag(bag)))
    with AnyReader([bag], default_typestore=typestore()) as reader:
        conns = [c for c in reader.connections if c.topic.lstrip('/') == 'supervisor/status']
        limits = {tuple(reader.deserialize(raw, c.msgtype).limits)
                  for c, _, raw in reader.messages(connections=conns)}
    assert (SPEED_LIMITED_TURNING,) in limits, limits
