"""teleop_keyboard: drive the car from a terminal (teleop_twist_keyboard's keys, plus L/D/SPACE).

Usage: ``teleop_keyboard [--ros-args -r __ns:=/car1 -p speed:=0.5 -p turn:=1.0]``.  Plain Twist
on ``cmd_vel``, re-sent at ``repeat_rate`` Hz so that the supervisor's command timeout does not
zero a held target; ``L`` lifts off (supervisor/levitate true), ``D`` lands (false), SPACE is the
emergency stop (supervisor/estop).  The terminal is put in raw mode and restored on exit.
"""

from __future__ import annotations

import os
import select
import sys
import termios
import tty

from geometry_msgs.msg import Twist
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from std_srvs.srv import SetBool, Trigger

from pmeds_ros import topics
from pmeds_ros.nodes.common import COMMAND_QOS, declare_specs
from pmeds_ros.params import ParamSpec
from pmeds_ros.tools.teleop_keys import handle_key, HELP, status_line, TeleopState

TELEOP_PARAMS = (
    ParamSpec('speed', 0.5, 'initial linear speed scale, m/s', 0.0, 50.0),
    ParamSpec('turn', 1.0, 'initial angular speed scale, rad/s', 0.0, 10.0),
    ParamSpec('max_speed', 2.0, 'the speed scale never grows above this, m/s', 0.0, 50.0),
    ParamSpec('max_turn', 2.0, 'the turn scale never grows above this, rad/s', 0.0, 10.0),
    ParamSpec('repeat_rate', 10.0, 'Hz at which the current Twist is re-sent (0: only on '
              'key presses)', 0.0, 100.0),
)


class TeleopKeyboard(Node):
    """Turn key presses into Twists and supervisor requests."""

    def __init__(self, **kwargs) -> None:
        super().__init__('teleop_keyboard', **kwargs)
        self.values = declare_specs(self, TELEOP_PARAMS)
        self.state = TeleopState(speed=self.values['speed'], turn=self.values['turn'])
        self.cmd_pub = self.create_publisher(Twist, topics.CMD_VEL, COMMAND_QOS)
        self.levitate = self.create_client(SetBool, topics.LEVITATE_SERVICE)
        self.estop = self.create_client(Trigger, topics.ESTOP_SERVICE)
        if self.values['repeat_rate'] > 0.0:
            self.create_timer(1.0 / self.values['repeat_rate'], self.send_twist)
        self.say = print

    def send_twist(self) -> None:
        """Publish the current target."""
        msg = Twist()
        msg.linear.x, msg.angular.z = self.state.twist
        self.cmd_pub.publish(msg)

    def _request(self, client, request, what: str) -> None:
        if not client.service_is_ready():
            self.say(f'{what}: {client.srv_name} is not available (is the supervisor up?)')
            return
        future = client.call_async(request)
        future.add_done_callback(lambda f: self.say(
            f'{what}: ' + ('ok' if f.result() and f.result().success else 'refused')
            + (f' ({f.result().message})' if f.result() and f.result().message else '')))

    def key(self, key: str) -> bool:
        """Handle one key press; return False when it asks to quit."""
        result = handle_key(self.state, key, self.values['max_speed'], self.values['max_turn'])
        self.state = result.state
        self.send_twist()
        if result.action == 'quit':
            return False
        if result.action == 'levitate':
            self._request(self.levitate, SetBool.Request(data=True), 'lift off')
        elif result.action == 'land':
            self._request(self.levitate, SetBool.Request(data=False), 'land')
        elif result.action == 'estop':
            self._request(self.estop, Trigger.Request(), 'EMERGENCY STOP')
        self.say(status_line(self.state))
        return True


def _raw_print(text: str = '') -> None:
    """Print in raw mode, where a newline no longer returns the carriage."""
    sys.stdout.write(text.replace('\n', '\r\n') + '\r\n')
    sys.stdout.flush()


def main(args: list[str] | None = None) -> int:
    """Run the teleop until Ctrl-C; the terminal is restored whatever happens."""
    argv = sys.argv[1:] if args is None else list(args)
    if '-h' in argv or '--help' in argv:
        print('usage: teleop_keyboard [--ros-args -r __ns:=/car1 -p speed:=0.5 ...]\n'
              'Drive the car from this terminal: plain Twist on cmd_vel.\n' + HELP)
        return 0
    fd = sys.stdin.fileno()
    if not os.isatty(fd):
        print('teleop_keyboard needs a terminal on stdin', file=sys.stderr)
        return 2
    rclpy.init(args=args)
    saved = termios.tcgetattr(fd)
    node = None
    try:
        node = TeleopKeyboard()
        node.say = _raw_print
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        tty.setraw(fd)
        _raw_print(HELP)
        running = True
        while running and rclpy.ok():
            ready, _, _ = select.select([fd], [], [], 0.02)
            if ready:
                data = os.read(fd, 32).decode('utf-8', errors='ignore')
                for ch in data:
                    if not node.key(ch):
                        running = False
                        break
            executor.spin_once(timeout_sec=0.0)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        termios.tcsetattr(fd, termios.TCSADRAIN, saved)
        if node is not None:
            node.state = handle_key(node.state, '\x03').state
            node.send_twist()          # a last zero target on the way out
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
