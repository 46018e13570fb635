"""motor_driver: wheel_rpm/command -> four VESC motor controllers on CAN, and their status back.

A lifecycle node: configure opens the bus (and, with ``emulate_controllers``, four emulated
VESCs on the virtual bus), activate starts commanding, deactivate brakes and stops commanding,
cleanup closes the bus, shutdown brakes and closes.  With ``autostart`` (the default) it
configures and activates itself, since the lifecycle CLI is not always at hand.

The protocol, the command timeout with its ramp-down landing and the bus handling live in
``pmeds_ros.can``; this node only moves data between ROS and that core.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace

import can
from diagnostic_msgs.msg import DiagnosticArray
from pmeds_msgs.msg import WheelRpm
from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from sensor_msgs.msg import JointState

from pmeds_ros.can.bus import BUS_PARAMS, BusStats, CanBus
from pmeds_ros.can.driver import DRIVER_PARAMS, MotorDriverCore
from pmeds_ros.can.emulator import EmulatedControllers, VescModel
from pmeds_ros.can.health import bus_health, controller_health, ERROR, OK, WARN
from pmeds_ros.can.wheels import WHEEL_PARAMS, wheel_table
from pmeds_ros.conventions import JOINT_NAMES, rpm_to_rad_s, WHEELS
from pmeds_ros.nodes import common
from pmeds_ros.params import ParamSpec
from pmeds_ros.vesc_firmware import VescConfig
from pmeds_ros.topics import DIAGNOSTICS, JOINT_STATES, WHEEL_RPM_COMMAND, WHEEL_RPM_MEASURED

NODE_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec('autostart', True, 'configure and activate on start (no lifecycle tools needed)'),
    ParamSpec('emulate_controllers', False,
              'virtual bus only: run four emulated VESCs on the same channel'),
    ParamSpec('emulate_silent_id', -1,
              'with emulate_controllers: this controller id never transmits (-1: none)',
              min=-1, max=254),
    ParamSpec('emulate.v_in_v', [24.0] * 4,
              'with emulate_controllers: input voltage each emulated controller reports and '
              'runs on, V, in wheel order (LF, RF, LR, RR); acts at once'),
    ParamSpec('emulate.temp_fet_c', [30.0] * 4,
              'with emulate_controllers: FET temperature of each, deg C, in wheel order'),
    ParamSpec('emulate.temp_motor_c', [30.0] * 4,
              'with emulate_controllers: motor temperature of each, deg C, in wheel order'),
    ParamSpec('emulate.motor_open', [False] * 4,
              'with emulate_controllers: a failed motor (no current flows, it coasts, STATUS '
              'still comes), in wheel order'),
    # CAN in the loop the car's wheels turn at the reported speed, so STATUS's sampling is a
    # delay the real wheel does not have (docs/lockstep.md); the real VESC sets it in VESC Tool
    # (App Settings > General > CAN Status Rate 1).
    ParamSpec('emulate.status_rate_hz', 50.0,
              'with emulate_controllers: STATUS rate of each emulated controller, Hz (the '
              'VESC\'s CAN Status Rate 1; STATUS_4 and STATUS_5 stay at 5 Hz)',
              min=1.0, max=1000.0),
    ParamSpec('diagnostics_rate_hz', 1.0, 'Hz of the diagnostics message', min=0.1, max=50.0,
              old_names=('diagnostics_rate',)),
    ParamSpec('configure_retry_period_s', 2.0,
              's between autostart attempts while the bus cannot be opened (e.g. can0 not up '
              'yet); 0: exit with an error instead', min=0.0, max=3600.0,
              old_names=('configure_retry_period',)),
)
MOTOR_DRIVER_PARAMS = NODE_PARAMS + BUS_PARAMS + DRIVER_PARAMS + WHEEL_PARAMS
# Changed at run time, these act at once; the others at the next configure.
#: Parameters that change a running driver core: parameter name -> core attribute.
_LIVE = {'command_timeout_s': 'command_timeout', 'ramp_down_rpm_per_s': 'ramp_down_rate',
         'status_timeout_s': 'status_timeout'}
_LEVELS = {OK: common.OK, WARN: common.WARN, ERROR: common.ERROR}

SUCCESS = TransitionCallbackReturn.SUCCESS
FAILURE = TransitionCallbackReturn.FAILURE


class MotorDriver(LifecycleNode):
    """Lifecycle node driving four VESCs over CAN."""

    def __init__(self, **kwargs) -> None:
        super().__init__('motor_driver', **kwargs)
        self.values = common.declare_specs(self, MOTOR_DRIVER_PARAMS)
        wheel_table(self.values)            # refuse a bad table now, with every reason
        if _emulate_problem(self.values):
            raise ValueError(f'motor_driver: {_emulate_problem(self.values)}')
        if self.values['emulate_controllers'] and self.values['interface'] != 'virtual':
            raise ValueError('motor_driver: emulate_controllers needs interface:=virtual, '
                             f'not {self.values["interface"]!r}')
        common.check_on_set(self, MOTOR_DRIVER_PARAMS, self._apply_parameters)
        self.core: MotorDriverCore | None = None
        self.bus: CanBus | None = None
        self.emulator: EmulatedControllers | None = None
        self.active = False
        self._last_error = ''
        self._statuses_published = 0
        self._alarms_published: tuple = ()
        self._bus_reported: BusStats | None = None      # the bus as last reported
        self._control_timer = None
        self._retry_timer = None
        self._measured_pub = None
        self._joint_pub = None
        self.create_subscription(WheelRpm, WHEEL_RPM_COMMAND, self.on_command,
                                 common.COMMAND_QOS)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS,
                                                     common.COMMAND_QOS)
        # Hardware timing follows the steady clock even with use_sim_time (stamps follow ROS).
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0 / self.values['diagnostics_rate_hz'], self.publish_diagnostics,
                          clock=self._steady)
        if self.values['autostart'] and not self._autostart():
            if self.values['configure_retry_period_s'] <= 0.0:
                raise OSError(f'motor_driver: cannot open CAN {self.values["interface"]} '
                              f'{self.values["channel"]}: {self._last_error}')
            self._retry_timer = self.create_timer(self.values['configure_retry_period_s'],
                                                  self._retry_autostart, clock=self._steady)

    def _autostart(self) -> bool:
        if self.trigger_configure() != SUCCESS:
            return False
        return self.trigger_activate() == SUCCESS

    def _retry_autostart(self) -> None:
        if self._state_machine.current_state[1] != 'unconfigured' or self._autostart():
            self.destroy_timer(self._retry_timer)
            self._retry_timer = None
            self.get_logger().info('autostart done')

    # Lifecycle transitions.
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Open the bus (and the emulated controllers); FAILURE leaves it unconfigured."""
        v = self.values
        try:
            self.core = MotorDriverCore.from_params(v)
            if v['emulate_controllers']:
                silent = [v['emulate_silent_id']] if v['emulate_silent_id'] >= 0 else []
                self.emulator = EmulatedControllers(
                    v['channel'], [m.controller_id for m in self.core.motors], silent,
                    _emulated_models(self.core, v)).start()
                self._emulate_conditions()
            self.bus = CanBus(v['interface'], v['channel'], v['bitrate'], v['can_log'],
                              v['send_backoff_min_s'], v['send_backoff_max_s'],
                              v['reopen_after_failures'],
                              max_in_flight=v['max_frames_in_flight'])
            self.bus.open()
        except (ValueError, can.CanError, OSError, ImportError) as err:
            self._last_error = str(err)
            self.get_logger().error(f'configure failed: {err}', throttle_duration_sec=30.0)
            self._release()
            return FAILURE
        self._last_error = ''
        self._send(self.core.ping_frames())
        self._measured_pub = self.create_lifecycle_publisher(WheelRpm, WHEEL_RPM_MEASURED,
                                                             common.COMMAND_QOS)
        self._joint_pub = self.create_lifecycle_publisher(JointState, JOINT_STATES,
                                                          common.COMMAND_QOS)
        self._control_timer = self.create_timer(1.0 / v['command_rate_hz'], self.on_control_tick,
                                                clock=self._steady)
        self.get_logger().info(f'CAN {v["interface"]} {v["channel"]} open'
                               + (' with emulated controllers' if self.emulator else ''))
        return super().on_configure(state)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Start commanding: idle (braking) until the first valid command."""
        self.core.start(time.monotonic())
        self.active = True
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Brake every motor and stop commanding."""
        self.active = False
        self._send(self.core.brake_frames(), final=True)
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Close the bus and drop the publishers and the control timer."""
        self._release()
        return super().on_cleanup(state)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Brake (if the bus is open) and close everything."""
        self._brake_and_release()
        return SUCCESS

    def destroy_node(self) -> None:
        """Leave the motors braked and the bus closed, however the process ends."""
        self._brake_and_release()
        super().destroy_node()

    # Data paths.
    def on_command(self, msg: WheelRpm) -> None:
        """Hand a wheel_rpm/command to the driver core (while active)."""
        if not self.active:
            return
        if not self.core.command([getattr(msg, w) for w in WHEELS], time.monotonic()):
            self.get_logger().warning(f'refused command: {self.core.last_refusal}',
                                      throttle_duration_sec=1.0)

    def on_control_tick(self) -> None:
        """Drain received frames; while active, send one frame per controller and publish."""
        now = time.monotonic()
        for frame in self.bus.drain():
            self.core.handle_frame(frame, now)
        if not self.active:
            return
        self._send(self.core.tick(now))
        alarms = self.core.alarm_state()
        if alarms != self._alarms_published:
            # An alarm goes out at once, not at the next diagnostics period: the supervisor
            # takes its reason from there into the FAULT it raises.
            self.publish_diagnostics()
        statuses = sum(ws.status_count for ws in self.core.wheel_status)
        if statuses != self._statuses_published:
            self._statuses_published = statuses
            self._publish_measured(now)

    def publish_diagnostics(self) -> None:
        """Publish the bus's and each controller's health on diagnostics."""
        name = self.get_name()
        if self.core is None or self.bus is None:
            status = common.diagnostic_status(
                f'{name}: CAN bus', common.ERROR,
                f'not configured{": " + self._last_error if self._last_error else ""}',
                {'interface': self.values['interface'], 'channel': self.values['channel']})
            self.diagnostics_pub.publish(common.diagnostic_array(self, [status]))
            return
        self.bus.flush_log()
        self._alarms_published = self.core.alarm_state()
        stats = self.bus.stats()
        items = [bus_health(self.core, stats, self.values['interface'], self.values['channel'],
                            self._bus_reported)]
        self._bus_reported = stats
        items += controller_health(self.core, stats, time.monotonic())
        statuses = [common.diagnostic_status(f'{name}: {h.name}', _LEVELS[h.level], h.message,
                                             h.values, hardware_id=h.name)
                    for h in items]
        self.diagnostics_pub.publish(common.diagnostic_array(self, statuses))

    def _publish_measured(self, now: float) -> None:
        rpm = self.core.measured_rpm(now)
        stamp = self.get_clock().now().to_msg()
        msg = WheelRpm()
        msg.header.stamp = stamp
        msg.header.frame_id = 'base_link'
        for wheel, value in zip(WHEELS, rpm):
            setattr(msg, wheel, float(value))
        self._measured_pub.publish(msg)
        joints = JointState(name=list(JOINT_NAMES),
                            velocity=[float(rpm_to_rad_s(x)) for x in rpm])
        joints.header.stamp = stamp
        angle = self.core.wheel_angle()
        if not any(math.isnan(a) for a in angle):
            joints.position = [float(a) for a in angle]
        self._joint_pub.publish(joints)

    def _send(self, frames, final: bool = False) -> None:
        for motor, frame in frames:
            self.bus.send(frame, motor.wheel, final)

    def _apply_parameters(self, changed: dict) -> str | None:
        wanted = {**self.values, **changed}
        if wanted['emulate_controllers'] and wanted['interface'] != 'virtual':
            return 'emulate_controllers needs interface virtual'
        try:
            wheel_table(wanted)
        except ValueError as err:
            return str(err)
        if _emulate_problem(wanted):
            return _emulate_problem(wanted)
        self.values.update(changed)
        if self.emulator is not None and any(k.startswith('emulate.') for k in changed):
            self._emulate_conditions()
        if self.core is not None:
            for name, attribute in _LIVE.items():
                if name in changed:
                    setattr(self.core, attribute, changed[name])
        return None

    def _emulate_conditions(self) -> None:
        v = self.values
        for motor, v_in, fet, mot, open_ in zip(self.core.motors, v['emulate.v_in_v'],
                                                v['emulate.temp_fet_c'],
                                                v['emulate.temp_motor_c'],
                                                v['emulate.motor_open']):
            self.emulator.set_conditions(motor.controller_id, float(v_in), float(fet),
                                         float(mot), bool(open_))

    def _brake_and_release(self) -> None:
        if self.bus is not None and self.bus.is_open and self.core is not None:
            self._send(self.core.brake_frames(), final=True)
        self.active = False
        self._release()

    def _release(self) -> None:
        if self._control_timer is not None:
            self.destroy_timer(self._control_timer)
            self._control_timer = None
        for pub in (self._measured_pub, self._joint_pub):
            if pub is not None:
                self.destroy_lifecycle_publisher(pub)
        self._measured_pub = self._joint_pub = None
        if self.bus is not None:
            self.bus.close()
            self.bus = None
        self._bus_reported = None                       # a new bus counts from 0
        if self.emulator is not None:
            self.emulator.stop()
            self.emulator = None


def _emulated_models(core: MotorDriverCore, values: dict) -> dict:
    """One emulated VESC per wheel, configured as the driver expects the real ones."""
    config = VescConfig.from_values(values, 'vesc.')
    return {m.controller_id: VescModel(config=replace(
        config, s_pid_min_erpm=core.speed_loop_min_erpm, l_current_max=m.current_limit,
        l_current_min=-m.current_limit, si_motor_poles=2 * m.pole_pairs),
        status_rate=float(values['emulate.status_rate_hz']))
        for m in core.motors}


_EMULATE_LISTS = ('emulate.v_in_v', 'emulate.temp_fet_c', 'emulate.temp_motor_c',
                  'emulate.motor_open')


def _emulate_problem(values: dict) -> str | None:
    for name in _EMULATE_LISTS:
        if len(values[name]) != len(WHEELS):
            return f'{name} needs {len(WHEELS)} values (wheel order), got {len(values[name])}'
    return None


def main(args: list[str] | None = None) -> int:
    """Run the motor driver until Ctrl-C or SIGTERM."""
    return common.spin_node(MotorDriver, args)


if __name__ == '__main__':
    raise SystemExit(main())
