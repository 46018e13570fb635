"""supervisor: cmd_vel, gap, odom and measured rpm in; wheel rpm commands and status out.

A thin node around :class:`pmeds_ros.control.supervisor.Supervisor`: it declares the
parameters, stamps every input with the node's clock, runs the core at ``rate_hz`` and
publishes ``wheel_rpm/command``, ``supervisor/status`` (latched; on every change and at
``status_rate_hz``) and ``diagnostics``.  Services ``supervisor/levitate`` (SetBool) and
``supervisor/estop`` (Trigger) forward to the core.  Gains and limits change at run time,
checked together; car and EDW values are fixed.

The motor driver's controller alarms reach the core from ``diagnostics`` (the entries with
the values ``wheel`` and ``alarm``): each is a FAULT naming the wheel and the reason.

On sim time it is physics_sim's lockstep commander (docs/lockstep.md): the step of an instant
waits for that instant's gap estimate and the command is stamped with the instant it answers.
On the wall clock nothing waits.
"""

from __future__ import annotations

import time
from typing import Any

from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from pmeds_msgs.msg import GapState, SupervisorStatus, WheelRpm
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.time import Time
from std_srvs.srv import SetBool, Trigger

from pmeds_ros import topics
from pmeds_ros.can.health import alarms_by_wheel
from pmeds_ros.control.inputs import GapInput
from pmeds_ros.control.modes import Mode
from pmeds_ros.control.supervisor import Supervisor
from pmeds_ros.control.supervisor_params import CAR_SPECS, SUPERVISOR_PARAMS
from pmeds_ros.conventions import WHEELS
from pmeds_ros.edw.model import EDW_PARAMS
from pmeds_ros.nodes.common import (check_on_set, COMMAND_OUT_QOS, COMMAND_QOS, declare_specs,
                                    diagnostic_array, diagnostic_status, ERROR, LATCHED_QOS,
                                    LockstepReady, OK, spin_node, stamp_ns, stamp_s, WARN)
from pmeds_ros.params import ParamSpec, view_type
from pmeds_ros.sim.lockstep import COMMANDER, InstantWait

NODE_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec('use_stamped_twist', False, 'cmd_vel is geometry_msgs/TwistStamped (twist_mux, '
              'ros2_controllers) instead of Twist', read_only=True),
    ParamSpec('rate_hz', 200.0, 'rate of the control step and of wheel_rpm/command, Hz',
              10.0, 2000.0, read_only=True),
    ParamSpec('status_rate_hz', 10.0, 'supervisor/status rate besides every change, Hz',
              0.1, 100.0, read_only=True),
    ParamSpec('diagnostics_rate_hz', 1.0, 'diagnostics rate, Hz', 0.1, 10.0, read_only=True),
    ParamSpec('lockstep_gap_wait_s', 0.25, 'on sim time: wall seconds the step of an instant '
              'waits for the gap estimate of that instant (lockstep, docs/lockstep.md); after '
              'one wait gives up, none until the estimate is back; 0: never wait.  Keep it '
              'below physics_sim\'s lockstep_timeout_s, so that a step without its estimate '
              'still answers the world in time.  On the wall clock the step never waits',
              0.0, 10.0, read_only=True),
)
FIXED = frozenset(s.name for s in CAR_SPECS + EDW_PARAMS)
ALL_PARAMS = NODE_PARAMS + SUPERVISOR_PARAMS + CAR_SPECS + EDW_PARAMS
NodeParams = view_type(ALL_PARAMS, 'SupervisorNodeParams')


class SupervisorNode(Node):
    """Run the supervisor core on ROS topics and services."""

    def __init__(self, **kwargs: Any) -> None:
        """Declare parameters, build the core, wire topics, services and timers."""
        super().__init__('supervisor', **kwargs)
        self.values = declare_specs(self, ALL_PARAMS)
        self.p = NodeParams.of(self.values)
        self.core = Supervisor(self.values)
        check_on_set(self, ALL_PARAMS, self._apply_parameters)

        self.command_pub = self.create_publisher(WheelRpm, topics.WHEEL_RPM_COMMAND,
                                                 COMMAND_OUT_QOS)
        self.status_pub = self.create_publisher(SupervisorStatus, topics.SUPERVISOR_STATUS,
                                                LATCHED_QOS)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS,
                                                     COMMAND_QOS)
        stamped = self.p.use_stamped_twist
        self.create_subscription(TwistStamped if stamped else Twist, topics.CMD_VEL,
                                 self.on_twist_stamped if stamped else self.on_twist,
                                 COMMAND_QOS)
        self._input_subs = [
            self.create_subscription(GapState, topics.GAP, self.on_gap, COMMAND_QOS),
            self.create_subscription(Odometry, topics.ODOM, self.on_odom, COMMAND_QOS),
            self.create_subscription(WheelRpm, topics.WHEEL_RPM_MEASURED, self.on_measured,
                                     COMMAND_QOS)]
        # The motor driver's controller alarms (wheel and reason) come on diagnostics.
        self.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self.on_diagnostics,
                                 COMMAND_QOS)
        self.create_service(SetBool, topics.LEVITATE_SERVICE, self.on_levitate)
        self.create_service(Trigger, topics.ESTOP_SERVICE, self.on_estop)

        self.on_sim_time = bool(self.get_parameter('use_sim_time').value)
        # waits from the first instant in a world that starts on its READY, else once a
        # stamped estimate came in time
        self.gap_wait = InstantWait(self.p.lockstep_gap_wait_s if self.on_sim_time
                                    else 0.0, waiting=False)
        self.create_timer(1.0 / self.p.rate_hz, self._on_period)
        if self.gap_wait.wait_s > 0.0:     # gives up a wait even while sim time stands still
            self.create_timer(min(0.05, self.gap_wait.wait_s / 5.0), self._run_due,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.create_timer(1.0 / self.p.status_rate_hz, self.publish_status)
        self.create_timer(1.0 / self.p.diagnostics_rate_hz, self.publish_diagnostics)
        self.lockstep = LockstepReady(self, COMMANDER, True,
                                      [self.command_pub, *self._input_subs],
                                      on_ready=self.gap_wait.engage)
        self._last_key: tuple | None = None
        self._clock_jumps = 0
        self._step_times: list[float] = []
        self.publish_status()
        self.get_logger().info(f'supervisor up: {self.p.rate_hz:.0f} Hz, working '
                               f'{self.p.working_rpm:.0f} rpm')

    def now(self) -> float:
        """Return the node clock's time, s."""
        return self.get_clock().now().nanoseconds * 1e-9

    def _apply_parameters(self, changed: dict[str, Any]) -> str | None:
        fixed = sorted(set(changed) & (FIXED | {s.name for s in NODE_PARAMS}))
        if fixed:
            return f'fixed while running (restart to change): {", ".join(fixed)}'
        problems = self.core.set_params(changed)
        if problems:
            return '; '.join(problems)
        self.values.update(changed)
        self.p = NodeParams.of(self.values)
        return None

    # -- inputs -------------------------------------------------------------------------------
    def on_twist(self, msg: Twist) -> None:
        """Take a target speed and yaw rate (ignored unless levitating, or when bad)."""
        self.core.set_twist(self.now(), msg.linear.x, msg.angular.z)

    def on_twist_stamped(self, msg: TwistStamped) -> None:
        """Take a stamped Twist as a plain one (its stamp is not trusted across clocks)."""
        self.on_twist(msg.twist)

    def on_gap(self, msg: GapState) -> None:
        """Take a gap estimate."""
        gaps = [msg.left_front, msg.right_front, msg.left_rear, msg.right_rear]
        stamp = msg.header.stamp
        self.core.set_gap(self.now(), GapInput(
            gaps, msg.heave, msg.heave_rate, msg.pitch, msg.pitch_rate, msg.roll,
            msg.roll_rate, msg.valid))
        instant = stamp_ns(stamp)
        if instant:                                    # an unstamped estimate is waited for never
            if self.gap_wait.waiting:
                # its instant is due a step even when the timer did not fire for it (the
                # first instant, a clock message late or lost: rclpy's is best effort); never
                # a step before the clock, whose time the inputs carry
                self.gap_wait.due(max(instant, self.get_clock().now().nanoseconds),
                                  time.monotonic())
            self.gap_wait.input(instant)
        self._run_due()

    def on_odom(self, msg: Odometry) -> None:
        """Take forward speed, lateral speed and yaw rate (twist in base_link)."""
        twist = msg.twist.twist
        self.core.set_odom(self.now(), twist.linear.x, twist.angular.z, twist.linear.y)

    def on_measured(self, msg: WheelRpm) -> None:
        """Take the measured wheel rpm, and when they were measured (the header stamp)."""
        self.core.set_measured_rpm(self.now(), [getattr(msg, w) for w in WHEELS],
                                   measured_at=stamp_s(msg.header.stamp))

    def on_diagnostics(self, msg: DiagnosticArray) -> None:
        """Take the motor driver's controller alarms (other nodes' entries are ignored)."""
        alarms = alarms_by_wheel({kv.key: kv.value for kv in status.values}
                                 for status in msg.status)
        if alarms is not None:
            self.core.set_motor_alarms(self.now(), alarms)

    # -- services -----------------------------------------------------------------------------
    def on_levitate(self, request: SetBool.Request,
                    response: SetBool.Response) -> SetBool.Response:
        """Lift off (true) or land (false); the answer says whether it was accepted."""
        # On sim time a request is judged at the instant of the last step: the clock message
        # of the next instant may or may not be in yet, the step of it cannot be (in
        # lockstep the caller holds the world until answered), so every run judges alike.
        at = None if self.on_sim_time else self.now()
        response.success, response.message = self.core.levitate(bool(request.data), at)
        self.get_logger().info(f'levitate {request.data}: {response.message}')
        self.publish_status()
        return response

    def on_estop(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        """Stop all motors at once and publish the zero command without waiting a step."""
        response.success, response.message = self.core.estop()
        self.get_logger().warning(response.message)
        self.step()
        return response

    # -- outputs ------------------------------------------------------------------------------
    def _on_period(self) -> None:
        """Step now, or (sim time) once the gap estimate of this instant is in."""
        self.gap_wait.due(self.get_clock().now().nanoseconds, time.monotonic())
        self._run_due()

    def _run_due(self) -> None:
        instant = self.gap_wait.take(time.monotonic())
        if instant is not None:
            self.step(instant)

    def step(self, instant_ns: int | None = None) -> None:
        """Run one control step for ``instant_ns`` (default: now) and publish its command.

        A change of mode goes out before the command: whoever waits for the command of an
        instant (the scenario tool) has seen the mode it was computed in.
        """
        start = time.perf_counter()
        if instant_ns is None:                 # (an e-stop steps at once: not due again)
            instant_ns = self.get_clock().now().nanoseconds
            self.gap_wait.ran(instant_ns)
        stamp = Time(nanoseconds=instant_ns).to_msg()
        rpm, status = self.core.update(instant_ns * 1e-9)
        key = (status.mode, status.phase, tuple(status.faults), tuple(status.limits))
        if key != self._last_key:
            self.publish_status(stamp)
        msg = WheelRpm()
        msg.header.stamp = stamp
        msg.left_front, msg.right_front, msg.left_rear, msg.right_rear = (float(x) for x in rpm)
        self.command_pub.publish(msg)
        self._step_times.append(time.perf_counter() - start)
        jumps = status.counters['clock_jumps_back']
        if jumps != self._clock_jumps:
            self._clock_jumps = jumps
            self.get_logger().warning(
                f'clock jumped back (restarted simulator?): inputs dropped, now {status.mode_name}'
                + (f' {status.phase}' if status.phase else ''))

    def publish_status(self, stamp: TimeMsg | None = None) -> None:
        """Publish the latched status (every change, and at status_rate_hz)."""
        status = self.core.status()
        self._last_key = (status.mode, status.phase, tuple(status.faults),
                          tuple(status.limits))
        msg = SupervisorStatus()
        msg.header.stamp = stamp if stamp is not None else self.get_clock().now().to_msg()
        msg.mode = status.mode
        msg.mode_name = status.mode_name
        msg.target_speed = float(status.target_speed)
        msg.measured_speed = float(status.measured_speed)
        msg.target_yaw_rate = float(status.target_yaw_rate)
        msg.faults = list(status.faults)
        msg.limits = list(status.limits)
        self.status_pub.publish(msg)

    def publish_diagnostics(self) -> None:
        """Publish mode, faults, counters, input ages and the step's cost."""
        status = self.core.status()
        level = ERROR if status.mode in (Mode.FAULT, Mode.ESTOP) else OK
        if level == OK and (status.counters['twists_ignored_invalid'] or status.limits):
            level = WARN
        now = self.now()
        values: dict[str, Any] = {'mode': status.mode_name, 'phase': status.phase,
                                  'faults': '; '.join(status.faults),
                                  'limits': '; '.join(status.limits),
                                  'target_speed': f'{status.target_speed:.3f}',
                                  'measured_speed': f'{status.measured_speed:.3f}'}
        for name, stamped in (('gap', self.core.gap), ('odom', self.core.odom),
                              ('measured_rpm', self.core.measured),
                              ('cmd_vel', self.core.twist)):
            age = now - stamped.stamp if stamped.stamp is not None else float('inf')
            values[f'age {name} (s)'] = f'{age:.3f}'
        # How close this flight came to the in-flight lag and fall limits (rpm_lag_max,
        # rpm_fall_max): the margin those limits have on this car.
        for name, peaks in (('rpm lag peak (rpm)', self.core.monitor.lag_peak),
                            ('rpm fall peak (rpm)', self.core.monitor.fall_peak)):
            peak, i = peaks.largest()
            values[name] = f'{peak:.1f} ({WHEELS[i] if peak > 0.0 else "none"})'
        # counters never overwrite the fields above (a counter is also called 'faults')
        values.update({k if k not in values else f'{k} (count)': v
                       for k, v in status.counters.items()})
        if self._step_times:
            values['step mean (ms)'] = f'{1e3 * sum(self._step_times) / len(self._step_times):.3f}'
            values['step max (ms)'] = f'{1e3 * max(self._step_times):.3f}'
            self._step_times.clear()
        first = status.faults or status.limits
        message = status.mode_name + (f': {first[0]}' if first else '')
        self.diagnostics_pub.publish(diagnostic_array(
            self, [diagnostic_status(f'{self.get_name()}: supervisor', level, message, values)]))


def main(args: list[str] | None = None) -> int:
    """Run the supervisor node."""
    return spin_node(SupervisorNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
