"""bench/lockstep_floor.py's bare nodes carry the timers the real nodes create.

``--like-nodes`` gives each bare node of the floor its real node's timers (period, sim time or
wall), copied into ``NODE_TIMERS``: built here with the prototype's config, each real node's
timers are read back and compared, so that a changed rate or clock shows up as a failure
rather than as a floor that quietly measures something else.
"""

from __future__ import annotations

from pathlib import Path
import sys

from rclpy.clock import ClockType
from rclpy.parameter import Parameter

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / 'bench'))

from lockstep_floor import NODE_TIMERS  # noqa: E402

from pmeds_ros.nodes.common import LockstepReady  # noqa: E402

CONFIG = ['--ros-args', '--params-file', str(REPO / 'config' / 'prototype.yaml')]
SIM_TIME = Parameter('use_sim_time', value=True)


def _timers(node) -> list[tuple[float, bool]]:
    """Return (period s, on sim time) of the node's steady timers, sorted.

    LockstepReady's READY timer is left out: it ends at the world's first instant.
    """
    return sorted((round(t.timer_period_ns * 1e-9, 9), t.clock.clock_type == ClockType.ROS_TIME)
                  for t in node.timers
                  if not isinstance(getattr(t.callback, '__self__', None), LockstepReady))


def _expected(role: str) -> list[tuple[float, bool]]:
    return sorted((float(p), bool(s)) for p, s in NODE_TIMERS[role])


def test_the_floors_timers_are_the_nodes_timers(ros_context, tmp_path):
    from pmeds_ros.nodes.gap_estimator import GapEstimatorNode
    from pmeds_ros.nodes.physics_sim import PhysicsSim
    from pmeds_ros.nodes.recorder import Recorder
    from pmeds_ros.nodes.supervisor import SupervisorNode
    from pmeds_ros.tools.scenario import ScenarioRunner
    built = {
        'estimator': GapEstimatorNode(context=ros_context, cli_args=CONFIG,
                                      parameter_overrides=[SIM_TIME]),
        'commander': SupervisorNode(context=ros_context, cli_args=CONFIG,
                                    parameter_overrides=[SIM_TIME]),
        'recorder': Recorder(context=ros_context, cli_args=CONFIG, parameter_overrides=[
            SIM_TIME, Parameter('output', value=str(tmp_path / 'bag'))]),
        # the lockstep flight of bench_lockstep: as fast as the graph answers
        'world': PhysicsSim(context=ros_context, cli_args=CONFIG, parameter_overrides=[
            Parameter('real_time_factor', value=0.0)]),
        'scenario': ScenarioRunner(context=ros_context),
    }
    try:
        found = {role: _timers(node) for role, node in built.items()}
    finally:
        for node in built.values():
            node.destroy_node()
    assert found == {role: _expected(role) for role in built}
