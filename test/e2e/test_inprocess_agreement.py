"""End to end: the in-process flight is the lockstep graph's flight, command for command.

``agree.yaml`` (about 4.5 s of sim time: lift off, a 2 mm bias set on one height sensor at 2 s
through the scenario's ``faults``, land while still rising) is flown through the whole graph
(bringup: physics_sim, gap_estimator, supervisor, recorder, in lockstep, as fast as it
answers) and by :func:`pmeds_ros.flight.fly` in this process, both from
``config/prototype.yaml`` with seed 0 (sensor noise on; the graph's lockstep waits made
longer, which changes no flight, only how long a stalled node is waited for).  The
pipeline's order is reproduced in-process (docs/campaigns.md), so the tolerance is the
determinism test's: every
``wheel_rpm/command`` the same to 1e-9 rpm at every sim stamp up to the scenario's end, and
the same mode changes at the same stamps.
"""

from __future__ import annotations

import dataclasses
import subprocess

import numpy as np
import yaml

from rosproc import executable, REPO
from pmeds_ros.flight import fly
from pmeds_ros.tools.compare_runs import differences, FlightTrace, read_trace
from pmeds_ros.tools.scenario_steps import load_scenario
from test_bringup_sim import marked_env, marked_processes

SCENARIO = REPO / 'test' / 'e2e' / 'agree.yaml'
CONFIG = REPO / 'config' / 'prototype.yaml'


def _patient_config(tmp_path):
    """Return the prototype's params with lockstep waits long enough for a loaded machine.

    A node stalled past the supervisor's ``lockstep_gap_wait_s`` (0.25 s) makes the graph
    fly another flight; 2 s here (physics_sim's ``lockstep_timeout_s`` above it).  Neither
    value is a parameter of the flight itself.
    """
    tree = yaml.safe_load(CONFIG.read_text())
    tree['/**/supervisor']['ros__parameters']['lockstep_gap_wait_s'] = 2.0
    tree['/**/physics_sim']['ros__parameters']['lockstep_timeout_s'] = 5.0
    path = tmp_path / 'patient.yaml'
    path.write_text(yaml.safe_dump(tree))
    return path


def test_the_in_process_flight_is_the_graph_flight(tmp_path, ros_env):
    env = marked_env(ros_env)
    run_dir = tmp_path / 'graph'
    res = subprocess.run([executable('scenario'), str(SCENARIO), '--real-time-factor', '0',
                          '--run-dir', str(run_dir), '--bringup-arg',
                          f'config:={_patient_config(tmp_path)}'],
                         env=env, capture_output=True, text=True, timeout=300)
    log = (run_dir / 'bringup.log').read_text() if (run_dir / 'bringup.log').exists() else ''
    assert res.returncode == 0, res.stderr + log[-4000:]
    assert 'going on without' not in log and 'patient.yaml' in log, log[-4000:]
    assert marked_processes(env) == []

    flight = fly(SCENARIO, config=CONFIG, seed=0)
    assert flight.failure is None
    end = max(flight.commands)
    assert min(flight.commands) == 5_000_000 and len(flight.commands) == end // 5_000_000
    graph = read_trace(run_dir / 'bag')
    assert set(flight.commands) <= set(graph.commands), 'an instant the graph did not answer'
    graph = FlightTrace({t: v for t, v in graph.commands.items() if t <= end},
                        [m for m in graph.mode_changes if m[0] <= end])
    modes = [m for _, m in flight.mode_changes]
    assert modes == [0, 1, 4], modes              # IDLE, LIFTOFF, LANDING
    assert differences(graph, FlightTrace(flight.commands, flight.mode_changes),
                       tolerance_rpm=1e-9) == []

    # the bias mattered: without it the commands differ by far more than the tolerance
    unbiased = fly(dataclasses.replace(load_scenario(str(SCENARIO)), faults=()),
                   config=CONFIG, seed=0)
    assert max(np.max(np.abs(unbiased.commands[t] - flight.commands[t]))
               for t in flight.commands) > 1.0
