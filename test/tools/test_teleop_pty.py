"""The installed teleop_keyboard through a pseudo-terminal, against a test subscriber."""

from __future__ import annotations

import os
import subprocess
import termios
import time

from geometry_msgs.msg import Twist
import rclpy
from rclpy.executors import SingleThreadedExecutor
from std_srvs.srv import SetBool, Trigger

from pmeds_ros.nodes.common import COMMAND_QOS
from rosproc import executable, spin_until


def test_keys_become_twists_and_service_calls(ros_context, ros_env):
    node = rclpy.create_node('teleop_test', context=ros_context)
    twists, levitate, estops = [], [], []
    node.create_subscription(Twist, 'cmd_vel', lambda m: twists.append(
        (round(m.linear.x, 6), round(m.angular.z, 6))), COMMAND_QOS)

    def on_levitate(req, resp):
        levitate.append(req.data)
        resp.success = True
        return resp

    def on_estop(req, resp):
        estops.append(True)
        resp.success = True
        return resp
    node.create_service(SetBool, 'supervisor/levitate', on_levitate)
    node.create_service(Trigger, 'supervisor/estop', on_estop)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)

    master, slave = os.openpty()
    before = termios.tcgetattr(slave)
    proc = subprocess.Popen([executable('teleop_keyboard'), '--ros-args', '-p',
                             'repeat_rate:=0.0'], stdin=slave, stdout=slave, stderr=slave,
                            env=ros_env, start_new_session=True)
    screen = b''

    def read_screen() -> None:
        nonlocal screen
        import select
        while select.select([master], [], [], 0)[0]:
            screen += os.read(master, 4096)
    try:
        assert spin_until(executor, lambda: (read_screen(), b'Moving' in screen)[1], 30.0), \
            screen
        assert spin_until(executor, lambda: node.count_publishers('cmd_vel') > 0, 15.0)
        time.sleep(0.5)                                   # let discovery settle both ways

        def press(key: bytes, cond) -> None:
            os.write(master, key)
            assert spin_until(executor, cond, 10.0), (key, twists, screen)
        press(b'i', lambda: (0.5, 0.0) in twists)
        press(b'q', lambda: (0.55, 0.0) in twists)
        press(b'j', lambda: (0.0, 1.1) in twists)
        press(b'k', lambda: twists[-1] == (0.0, 0.0))
        press(b'L', lambda: levitate == [True])
        press(b'D', lambda: levitate == [True, False])
        press(b' ', lambda: estops == [True])
        read_screen()
        assert b'EMERGENCY STOP: ok' in screen or spin_until(
            executor, lambda: (read_screen(), b'EMERGENCY STOP: ok' in screen)[1], 5.0)
        assert b'\r\n' in screen                          # raw mode: we return the carriage
        os.write(master, b'\x03')                         # Ctrl-C arrives as a byte in raw mode
        assert proc.wait(timeout=15) == 0
        assert termios.tcgetattr(slave) == before         # the terminal is restored
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        os.close(master)
        os.close(slave)
        executor.remove_node(node)
        node.destroy_node()
