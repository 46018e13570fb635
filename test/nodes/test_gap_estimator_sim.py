"""gap_estimator against physics_sim over DDS: the estimate matches sim/gap_truth.

The simulated car is started hovering at 3500 rpm (wheel_rpm/command held there), the
estimator runs on sim time; each GapState is compared with the truth of the same instant.
The probe is physics_sim's lockstep commander (docs/lockstep.md): it says READY and answers
each gap estimate with the hover command stamped with its instant, so the world waits for
every estimate, and no reading or estimate is lost to a loaded machine.
"""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
from pmeds_msgs.msg import GapState, WheelRpm
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from pmeds_ros.conventions import hover_rpm
from pmeds_ros.nodes.common import COMMAND_QOS, LockstepReady
from pmeds_ros.nodes.gap_estimator import GapEstimatorNode
from pmeds_ros.nodes.physics_sim import PhysicsSim
from pmeds_ros.sim.lockstep import COMMANDER

CONFIG = Path(__file__).resolve().parents[2] / 'config' / 'prototype.yaml'
PARAMS = ['--ros-args', '--params-file', str(CONFIG)]


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def test_estimate_matches_the_simulators_truth_in_hover(ros_context):
    ctx = ros_context
    sim = PhysicsSim(context=ctx, cli_args=PARAMS,
                     parameter_overrides=[Parameter('real_time_factor', value=1.0),
                                          Parameter('gap_truth_rate_hz', value=200.0),
                                          Parameter('seed', value=3),
                                          Parameter('lockstep_wait_for', value=COMMANDER)])
    est = GapEstimatorNode(context=ctx, cli_args=PARAMS,
                           parameter_overrides=[Parameter('use_sim_time', value=True)])
    probe = Node('gap_sim_probe', context=ctx,
                 parameter_overrides=[Parameter('use_sim_time', value=True)])
    cmd = probe.create_publisher(WheelRpm, 'wheel_rpm/command', COMMAND_QOS)
    got: dict[int, GapState] = {}
    truth: dict[int, GapState] = {}

    def on_gap(estimate: GapState) -> None:
        got[_ns(estimate.header.stamp)] = estimate
        msg.header.stamp = estimate.header.stamp          # the answer to this instant
        cmd.publish(msg)
    gap_sub = probe.create_subscription(GapState, 'gap', on_gap, COMMAND_QOS)
    ready = LockstepReady(probe, COMMANDER, True, [cmd, gap_sub])   # noqa: F841 (its timer)
    probe.create_subscription(GapState, 'sim/gap_truth',
                              lambda m: truth.__setitem__(_ns(m.header.stamp), m), COMMAND_QOS)
    msg = WheelRpm()
    msg.left_front, msg.right_front, msg.left_rear, msg.right_rear = hover_rpm(3500.0).tolist()
    # The simulator spins in a thread of its own, as it would run in a process of its own.
    sim_executor = SingleThreadedExecutor(context=ctx)
    sim_executor.add_node(sim)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(est)
    executor.add_node(probe)
    sim.sim.reset(wheel_rpm=hover_rpm(3500.0))          # start in hover, not at rest
    end_ns = 4_000_000_000
    thread = threading.Thread(target=lambda: [sim_executor.spin_once(timeout_sec=0.01)
                                              for _ in iter(lambda: sim.now_ns < end_ns, False)])
    try:
        cmd.publish(msg)                                  # held from the start
        thread.start()
        while thread.is_alive():
            executor.spin_once(timeout_sec=0.01)
        thread.join()
    finally:
        sim_executor.shutdown()
        executor.shutdown()
        for node in (sim, est, probe):
            node.destroy_node()
    common = sorted(t for t in set(got) & set(truth) if t > 1_000_000_000)
    # in lockstep from its second instant on: an estimate and a truth for every 5 ms
    assert len(common) >= 599, f'only {len(common)} instants with both estimate and truth'
    valid = [t for t in common if got[t].valid]
    assert len(valid) == len(common), f'{len(common) - len(valid)} invalid estimates'
    assert COMMANDER in sim.lock.joined, 'the probe never joined the lockstep'
    fields = ('left_front', 'right_front', 'left_rear', 'right_rear')
    err = np.array([[getattr(got[t], f) - getattr(truth[t], f) for f in fields] for t in valid])
    rms = np.sqrt(np.mean(err ** 2, axis=0))
    # The core meets 0.05 mm on the same simulator (test/estimation/test_against_sim.py);
    # through DDS, with other noise draws and dropped readings, it must stay close to that.
    assert rms.max() <= 0.06e-3, f'RMS gap error per wheel {rms * 1e3} mm'
    rate_err = np.array([got[t].heave_rate - truth[t].heave_rate for t in valid])
    assert np.sqrt(np.mean(rate_err ** 2)) <= 3e-3
