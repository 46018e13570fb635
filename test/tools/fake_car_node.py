"""The fake car of test_scenario_runner as a process of its own (for bring-up graphs in tests).

Run as ``fake_car_node.py --ros-args ...``; stops on SIGINT.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path[:0] = [str(Path(__file__).resolve().parent), str(Path(__file__).resolve().parents[1])]

import rclpy  # noqa: E402
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor  # noqa: E402

from test_scenario_runner import FakeCar  # noqa: E402


def main() -> int:
    """Spin the fake car until SIGINT."""
    rclpy.init(args=sys.argv)
    car = FakeCar(rclpy.get_default_context())
    executor = SingleThreadedExecutor()
    executor.add_node(car.node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        car.node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
