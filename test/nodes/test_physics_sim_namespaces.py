"""Two physics_sim instances under /car1 and /car2: no cross-talk, same seed -> same noise.

The namespace comes from ``--ros-args -r __ns:=/carN`` exactly as on a command line (the node's
``cli_args``); each sim spins in a thread of its own.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
from pmeds_msgs.msg import WheelRpm
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Range

from pmeds_ros.nodes.common import COMMAND_QOS, SENSOR_QOS
from pmeds_ros.nodes.physics_sim import PhysicsSim

CONFIG = Path(__file__).resolve().parents[2] / 'config' / 'prototype.yaml'
CARS = ('car1', 'car2')


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _common_stamps(got: dict) -> set[int]:
    return set.intersection(*({_ns(m.header.stamp) for m in got[car]['range']} for car in CARS))


def test_two_namespaced_sims_side_by_side(ros_context):
    sims, executors, threads = [], [], []
    for car in CARS:
        sim = PhysicsSim(context=ros_context, cli_args=[
            '--ros-args', '-r', f'__ns:=/{car}', '--params-file', str(CONFIG),
            '-p', 'real_time_factor:=3.0', '-p', 'seed:=7', '-p', 'command_timeout_s:=5.0'])
        executor = SingleThreadedExecutor(context=ros_context)
        executor.add_node(sim)
        sims.append(sim)
        executors.append(executor)
        threads.append(threading.Thread(target=executor.spin, daemon=True))
    probe = Node('ns_probe', context=ros_context)
    got = {car: {'clock': [], 'measured': [], 'range': [], 'diagnostics': []} for car in CARS}
    deep = QoSProfile(depth=500, reliability=SENSOR_QOS.reliability)
    for car in CARS:
        probe.create_subscription(Clock, f'/{car}/clock', got[car]['clock'].append, COMMAND_QOS)
        probe.create_subscription(WheelRpm, f'/{car}/wheel_rpm/measured',
                                  got[car]['measured'].append, 500)
        probe.create_subscription(Range, f'/{car}/height/left_front', got[car]['range'].append,
                                  deep)
        probe.create_subscription(DiagnosticArray, f'/{car}/diagnostics',
                                  got[car]['diagnostics'].append, 500)
    command = probe.create_publisher(WheelRpm, '/car1/wheel_rpm/command', COMMAND_QOS)
    params = AsyncParameterClient(probe, '/car2/physics_sim')
    spin = SingleThreadedExecutor(context=ros_context)
    spin.add_node(probe)
    try:
        for t in threads:
            t.start()
        assert sims[0].get_fully_qualified_name() == '/car1/physics_sim'
        assert params.wait_for_services(timeout_sec=10.0)
        future = params.set_parameters([Parameter('fault.sensor_dead', value=['right_rear'])])
        spin.spin_until_future_complete(future, timeout_sec=10.0)
        assert future.result().results[0].successful
        deadline = time.monotonic() + 30.0
        # No command yet: wait until the probe heard both cars at the same sim instants. Hearing
        # each once is not enough, the two can be heard first at stamps that never overlap (a
        # sim that started later, a late match, a best-effort loss under load; once in CI).
        while len(_common_stamps(got)) < 5:
            assert time.monotonic() < deadline, 'no height readings at common sim instants'
            spin.spin_once(timeout_sec=0.01)
        first_cmd_ns = sims[0].now_ns   # car1 cannot have a command before this instant
        end_ns = first_cmd_ns + 2_000_000_000
        while min(s.now_ns for s in sims) < end_ns:
            assert time.monotonic() < deadline, 'sims stuck'
            command.publish(WheelRpm(left_front=-2000.0, right_front=-2000.0,
                                     left_rear=2000.0, right_rear=2000.0))
            spin.spin_once(timeout_sec=0.01)
        while not all(got[car]['range'] and _ns(got[car]['range'][-1].header.stamp) > end_ns
                      - 300_000_000 for car in CARS):   # let the probe catch up
            assert time.monotonic() < deadline, 'probe did not catch up'
            spin.spin_once(timeout_sec=0.01)
        names = dict(probe.get_topic_names_and_types())
        assert '/car1/clock' in names and '/car2/clock' in names
        assert '/clock' not in names and '/wheel_rpm/measured' not in names
        m1, m2 = got['car1']['measured'][-1], got['car2']['measured'][-1]
        assert abs(m1.left_rear) > 300.0, 'car1 follows its own command'
        assert m2.left_rear == 0.0 and m2.left_front == 0.0, 'car2 must not hear car1'
        assert got['car1']['clock'] and got['car2']['clock']
        faults = {car: {s.name for a in got[car]['diagnostics'] for s in a.status
                        if ': fault ' in s.name} for car in CARS}
        assert faults == {'car1': set(), 'car2': {'physics_sim: fault height sensor right_rear '
                                                  'dead'}}
        # same seed: identical sensor noise at identical sim instants (before car1 moved)
        readings = [{_ns(m.header.stamp): m.range for m in got[car]['range']} for car in CARS]
        common = sorted(t for t in set(readings[0]) & set(readings[1]) if t < first_cmd_ns)
        assert common
        np.testing.assert_array_equal([readings[0][t] for t in common],
                                      [readings[1][t] for t in common])
        late = [t for t in set(readings[0]) & set(readings[1]) if t > end_ns - 500_000_000]
        assert late and any(readings[0][t] != readings[1][t] for t in late), \
            'car1 lifted, car2 did not'
    finally:
        for executor in executors:
            executor.shutdown()
        for t in threads:
            t.join(timeout=5.0)
        spin.shutdown()
        for sim in sims:
            sim.destroy_node()
        probe.destroy_node()
