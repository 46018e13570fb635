"""Each pmeds_msgs type goes from one process to another over DDS, values intact."""

from __future__ import annotations

import subprocess
import sys
import textwrap

from pmeds_msgs.msg import GapState, SupervisorStatus, WheelRpm
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from pmeds_ros.nodes.common import COMMAND_QOS
from rosproc import spin_until

PUBLISHER = textwrap.dedent('''
    import sys, time, rclpy
    from rclpy.node import Node
    from pmeds_msgs.msg import WheelRpm, GapState, SupervisorStatus
    from pmeds_ros.nodes.common import COMMAND_QOS
    rclpy.init()
    node = Node('test_publisher')
    kind = sys.argv[1]
    msg = {'WheelRpm': WheelRpm(left_front=-3500.0, right_front=-3499.5, left_rear=3500.25,
                                right_rear=4000.0),
           'GapState': GapState(left_front=0.0123, right_rear=0.0121, heave=0.0122,
                                pitch=-0.01, roll_rate=0.5, valid=True, sensors_used=3),
           'SupervisorStatus': SupervisorStatus(mode=SupervisorStatus.DRIVE, mode_name='DRIVE',
                                                target_speed=1.1, faults=['a', 'b'])}[kind]
    pub = node.create_publisher(type(msg), 'probe', COMMAND_QOS)
    end = time.monotonic() + 20
    while time.monotonic() < end:
        pub.publish(msg)
        rclpy.spin_once(node, timeout_sec=0.05)
''')


@pytest.mark.parametrize('kind,check', [
    ('WheelRpm', lambda m: (m.left_front, m.right_front, m.left_rear, m.right_rear)
     == (-3500.0, -3499.5, 3500.25, 4000.0)),
    ('GapState', lambda m: (m.left_front, m.right_rear, m.heave, m.pitch, m.roll_rate,
                            m.valid, m.sensors_used) == (0.0123, 0.0121, 0.0122, -0.01, 0.5,
                                                         True, 3)),
    ('SupervisorStatus', lambda m: (m.mode, m.mode_name, m.target_speed, list(m.faults))
     == (SupervisorStatus.DRIVE, 'DRIVE', 1.1, ['a', 'b'])),
])
def test_message_crosses_processes(kind, check, ros_context, ros_env):
    msg_type = {'WheelRpm': WheelRpm, 'GapState': GapState,
                'SupervisorStatus': SupervisorStatus}[kind]
    proc = subprocess.Popen([sys.executable, '-c', PUBLISHER, kind], env=ros_env)
    try:
        node = Node('test_subscriber', context=ros_context)
        got = []
        node.create_subscription(msg_type, 'probe', got.append, COMMAND_QOS)
        executor = SingleThreadedExecutor(context=ros_context)
        executor.add_node(node)
        assert spin_until(executor, lambda: bool(got), timeout=15.0), 'nothing received'
        assert check(got[0])
        executor.shutdown()
        node.destroy_node()
    finally:
        proc.terminate()
        proc.wait(timeout=10)
