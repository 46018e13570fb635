"""A peer that listens to ``diagnostics`` for a while and prints how many arrived.

Run as a script by the tests: ``python probe_peer.py <seconds>``.  DDS settings come from the
environment, so a test can make this participant reach the graph through one interface only
(``fastdds_interface_template.xml``), as a peer on another machine would.
"""

import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node


def main() -> int:
    """Count diagnostics for argv[1] seconds; print ``received <n>``."""
    rclpy.init()
    node = Node('probe_peer')
    count = [0]
    node.create_subscription(DiagnosticArray, 'diagnostics',
                             lambda _: count.__setitem__(0, count[0] + 1), 10)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    end = time.monotonic() + float(sys.argv[1])
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    print(f'received {count[0]}', flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
