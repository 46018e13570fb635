"""End to end: a flight in lockstep is the same flight at any speed, under load, and bare.

The ``scenario`` tool flies ``config/scenarios/step_and_turn.yaml`` (lift off, 1.1 m/s, stop,
0.5 m/s at 0.5 rad/s, land) through the whole graph (bringup: physics_sim, gap_estimator,
supervisor, recorder) twice:

- as fast as the graph answers, every node started bare (``config:=''``, no params file):
  the flight meets the supervisor's step-response goals
  (:mod:`pmeds_ros.tools.step_figures`);
- at real time with ``config/prototype.yaml`` and a busy loop stealing a core.

Both bags must hold the same ``wheel_rpm/command`` at every sim stamp (to 1e-9 rpm) and the
same mode changes, from the first instant on: lockstep makes the flight a pure function of its
scenario, parameters and seed, and the bare defaults are the prototype's.
"""

from __future__ import annotations

import subprocess
import sys

from rosproc import executable, REPO
from pmeds_ros.tools.compare_runs import differences, read_trace
from pmeds_ros.tools.step_figures import missed, step_figures
from test_bringup_sim import marked_env, marked_processes

SCENARIO = REPO / 'config' / 'scenarios' / 'step_and_turn.yaml'
BUSY = 'import time\nend = time.monotonic() + 300\nwhile time.monotonic() < end: pass\n'


def _fly(tmp_path, env, name: str, factor: str, *bringup_args: str) -> str:
    run_dir = tmp_path / name
    extra = [a for arg in bringup_args for a in ('--bringup-arg', arg)]
    res = subprocess.run([executable('scenario'), str(SCENARIO), '--real-time-factor', factor,
                          '--run-dir', str(run_dir), *extra], env=env, capture_output=True,
                         text=True, timeout=600)
    log = (run_dir / 'bringup.log').read_text() if (run_dir / 'bringup.log').exists() else ''
    assert res.returncode == 0, res.stderr + log[-4000:]
    assert 'lockstep: world starts' in log and 'going on without' not in log, log[-4000:]
    return log


def test_the_same_flight_bare_as_fast_as_possible_and_from_the_file_under_load(tmp_path,
                                                                               ros_env):
    env = marked_env(ros_env)
    log = _fly(tmp_path, env, 'bare', '0', 'config:=')
    assert '--params-file' not in log, 'the nodes were to start bare'
    figures = step_figures(tmp_path / 'bare' / 'bag')
    assert not missed(figures), figures

    busy = subprocess.Popen([sys.executable, '-c', BUSY])
    try:
        log = _fly(tmp_path, env, 'loaded', '1')
    finally:
        busy.kill()
        busy.wait()
    assert 'prototype.yaml' in log
    assert marked_processes(env) == []

    # the whole bag: the world starts once the recorder is READY, so both hold every instant
    bare = read_trace(tmp_path / 'bare' / 'bag').until_landed()
    loaded = read_trace(tmp_path / 'loaded' / 'bag').until_landed()
    assert len(bare.commands) > 8000, 'a flight of 40 s and more at 200 Hz'
    assert min(bare.commands) == 5_000_000, 'the bag starts at the first instant (5 ms)'
    modes = [mode for _, mode in bare.mode_changes]
    assert modes[:3] == [0, 1, 2] and modes[-2:] == [4, 0], modes   # IDLE, LIFTOFF, HOVER..
    assert differences(bare, loaded, tolerance_rpm=1e-9) == [], log[-6000:]
