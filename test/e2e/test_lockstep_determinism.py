"""End to end: a flight in lockstep is the same flight at any speed and under load.

The ``scenario`` tool flies a short closed-loop flight through the whole graph (bringup:
physics_sim, gap_estimator, supervisor, recorder) twice: as fast as the graph answers, then
at real time with a busy loop stealing a core.  Both bags must hold the same
``wheel_rpm/command`` at every sim stamp (to 1e-9 rpm) and the same mode changes, from the
first instant on.
"""

from __future__ import annotations

import subprocess
import sys

import yaml

from rosproc import executable
from pmeds_ros.tools.compare_runs import differences, read_trace
from test_bringup_sim import marked_env, marked_processes

FLIGHT = {'name': 'lockstep_check', 'description': 'lift off, 0.6 m/s with yaw, stop, land',
          'steps': [
              {'wait_until': {'mode': 'IDLE'}, 'timeout': 30},
              {'levitate': True, 'retry_for': 15},
              {'wait_until': {'mode': 'HOVER'}, 'timeout': 25},
              {'twist': {'linear_x': 0.6, 'angular_z': 0.3}, 'duration': 1.5},
              {'twist': {'linear_x': 0.0, 'angular_z': 0.0}, 'until': {'abs_speed_le': 0.05},
               'timeout': 10},
              {'land': True, 'retry_for': 5},
              {'wait_until': {'mode': 'IDLE'}, 'timeout': 30}]}
BUSY = 'import time\nend = time.monotonic() + 120\nwhile time.monotonic() < end: pass\n'


def _fly(tmp_path, env, name: str, factor: str) -> object:
    scenario = tmp_path / 'flight.yaml'
    scenario.write_text(yaml.safe_dump(FLIGHT))
    run_dir = tmp_path / name
    res = subprocess.run([executable('scenario'), str(scenario), '--real-time-factor', factor,
                          '--run-dir', str(run_dir)], env=env, capture_output=True, text=True,
                         timeout=300)
    log = (run_dir / 'bringup.log').read_text() if (run_dir / 'bringup.log').exists() else ''
    assert res.returncode == 0, res.stderr + log[-4000:]
    assert 'lockstep: world starts' in log and 'going on without' not in log, log[-4000:]
    return read_trace(run_dir / 'bag')


def test_the_same_flight_as_fast_as_possible_and_at_real_time_under_load(tmp_path, ros_env):
    env = marked_env(ros_env)
    fast = _fly(tmp_path, env, 'fast', '0')
    busy = subprocess.Popen([sys.executable, '-c', BUSY])
    try:
        loaded = _fly(tmp_path, env, 'loaded', '1')
    finally:
        busy.kill()
        busy.wait()
    assert marked_processes(env) == []
    # the whole bag: the world starts once the recorder is READY, so both hold every instant
    fast, loaded = fast.until_landed(), loaded.until_landed()
    assert len(fast.commands) > 1000, 'a flight of several seconds at 200 Hz'
    assert min(fast.commands) == 5_000_000, 'the bag starts at the first instant (5 ms)'
    assert [mode for _, mode in fast.mode_changes] == [0, 1, 2, 3, 4, 0]   # IDLE..LANDING, IDLE
    assert differences(fast, loaded, tolerance_rpm=1e-9) == []
