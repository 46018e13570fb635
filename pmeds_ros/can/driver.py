"""Motor-driver logic, free of ROS and of any bus: commands in, VESC frames out, status in.

The owner calls :meth:`MotorDriverCore.command` with each ``wheel_rpm/command``,
:meth:`MotorDriverCore.tick` at ``command_rate_hz`` and sends what it returns, and hands every
received frame to :meth:`MotorDriverCore.handle_frame`.

- Commands that are malformed, not finite or beyond a wheel's ``rpm_limit`` are refused
  and counted by reason (:func:`pmeds_ros.wheel_commands.screen`); the last valid command
  stays in force.
- Every tick re-sends a frame to every controller, so the VESCs' own timeouts never trip.
- No valid command for ``command_timeout_s`` s: every wheel's |rpm| ramps down at
  ``ramp_down_rpm_per_s`` (a controlled landing, not an instant drop).  Below
  ``speed_loop_min_erpm`` the VESC speed loop stops regulating (duty 0 brakes the motor), so
  a wheel whose set-point falls below it gets SET_CURRENT_BRAKE instead.
- A controller in alarm (input voltage, temperature: :mod:`pmeds_ros.can.alarms`) has its
  wheel measured as NaN; a wheel off its set-point while STATUS comes is named.  Both reach
  the supervisor's FAULT with the reason through ``diagnostics``.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import can
import numpy as np

from pmeds_ros.can import vesc
from pmeds_ros.can.alarms import ALARM_PARAMS, AlarmMonitor
from pmeds_ros.can.wheels import WheelMotor, wheel_table
from pmeds_ros.conventions import N_WHEELS, WHEELS
from pmeds_ros.params import ParamSpec, merged
from pmeds_ros.vesc_firmware import PROTOTYPE_SETTINGS, vesc_param_specs
from pmeds_ros.wheel_commands import screen

#: Firmware settings the driver has under names of its own: s_pid_min_erpm is
#: ``speed_loop_min_erpm``, l_current_max / -l_current_min each wheel's ``current_limit``,
#: si_motor_poles twice its ``motor_pole_pairs``.
VESC_NAMED_ELSEWHERE = ('s_pid_min_erpm', 'l_current_max', 'l_current_min', 'si_motor_poles')
DRIVER_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec('command_rate_hz', 100.0,
              'Hz at which every controller gets a frame; keep it >= 50 Hz so the VESC '
              'command timeout (0.5-1 s) never trips', min=10.0, max=1000.0,
              old_names=('command_rate',)),
    ParamSpec('command_timeout_s', 0.5,
              's without a valid wheel_rpm/command before the wheels ramp down',
              min=0.01, max=60.0, old_names=('command_timeout',)),
    ParamSpec('ramp_down_rpm_per_s', 1000.0,
              'rpm/s at which every |wheel rpm| falls after a command timeout',
              min=1.0, max=100000.0, old_names=('ramp_down_rate',)),
    ParamSpec('speed_loop_min_erpm', vesc.SPEED_LOOP_MIN_ERPM,
              'ERPM below which the VESC speed loop stops regulating and brakes a running '
              'motor with duty 0, up to its current limit (its s_pid_min_erpm); below it the '
              'driver sends SET_CURRENT_BRAKE at the wheel\'s brake_current instead of SET_RPM',
              min=0.0, max=100000.0),
    ParamSpec('status_timeout_s', 0.2,
              's without STATUS from a controller before it is reported silent',
              min=0.01, max=60.0, old_names=('status_timeout',)),
    ParamSpec('host_id', 254, 'our own CAN id, to which the controllers answer PING',
              min=0, max=254),
) + ALARM_PARAMS + vesc_param_specs('vesc.', VESC_NAMED_ELSEWHERE, PROTOTYPE_SETTINGS)

#: Tachometer steps per electrical revolution (VESC counts commutation steps).
TACHO_STEPS_PER_EREV = 6


@dataclass
class WheelStatus:
    """What one controller last reported, with the monotonic times it arrived."""

    status: vesc.Status | None = None
    status_time: float = -math.inf
    status_count: int = 0
    status_4: vesc.Status4 | None = None
    status_4_time: float = -math.inf
    status_5: vesc.Status5 | None = None
    status_5_time: float = -math.inf
    malformed: int = 0
    ponged: bool = False


class MotorDriverCore:
    """Per-wheel set-points, command timeout with ramp-down, and the controllers' status."""

    def __init__(self, motors: Sequence[WheelMotor], command_rate: float = 100.0,
                 command_timeout: float = 0.5, ramp_down_rate: float = 1000.0,
                 speed_loop_min_erpm: float = vesc.SPEED_LOOP_MIN_ERPM,
                 status_timeout: float = 0.2, host_id: int = 254,
                 alarms: AlarmMonitor | None = None) -> None:
        """Set up a driver for four wheel motors (in wheel order); it starts idle (braking)."""
        if len(motors) != N_WHEELS:
            raise ValueError(f'need {N_WHEELS} wheel motors {WHEELS}, got {len(motors)}')
        self.motors = tuple(motors)
        self.command_rate = command_rate
        self.command_timeout = command_timeout
        self.ramp_down_rate = ramp_down_rate
        self.speed_loop_min_erpm = speed_loop_min_erpm
        self.status_timeout = status_timeout
        self.host_id = host_id
        self.alarms = alarms or AlarmMonitor()
        self._by_id = {m.controller_id: i for i, m in enumerate(self.motors)}
        self.wheel_status = [WheelStatus() for _ in self.motors]
        self.commands_accepted = 0
        self.refusals: Counter = Counter()
        self.last_refusal = ''
        self.unknown_frames = 0
        self.ignored_frames = 0
        self.timeouts = 0
        self.start(-math.inf)

    @classmethod
    def from_params(cls, values: Mapping[str, Any]) -> 'MotorDriverCore':
        """Build from flat parameter values (DRIVER_PARAMS and WHEEL_PARAMS names)."""
        p = merged(DRIVER_PARAMS, values)
        return cls(wheel_table(values), p['command_rate_hz'], p['command_timeout_s'],
                   p['ramp_down_rpm_per_s'], p['speed_loop_min_erpm'], p['status_timeout_s'],
                   int(p['host_id']), AlarmMonitor.from_params(p))

    def start(self, now: float) -> None:
        """Forget any command: idle (braking) until the first valid command arrives."""
        self.mode = 'idle'
        self.setpoint = np.zeros(N_WHEELS)
        self._last_command = -math.inf
        self._last_tick = now

    def command(self, rpm: Sequence[float], now: float) -> bool:
        """Take a signed per-wheel rpm command; return False (and count why) if refused."""
        screened = screen(rpm, [motor.rpm_limit for motor in self.motors])
        if screened.reason is not None:
            return self._refuse(screened.reason, screened.detail)
        self.setpoint = screened.rpm
        self._last_command = now
        self.commands_accepted += 1
        self.mode = 'running'
        return True

    def tick(self, now: float) -> list[tuple[WheelMotor, can.Message]]:
        """Advance the timeout and ramp to ``now``; return one frame per controller to send."""
        dt = max(0.0, now - self._last_tick)
        self._last_tick = now
        if self.mode == 'running' and now - self._last_command > self.command_timeout:
            self.mode = 'ramp_down'
            self.timeouts += 1
            dt = now - (self._last_command + self.command_timeout)  # ramp from the timeout on
        if self.mode == 'ramp_down':
            magnitude = np.maximum(0.0, np.abs(self.setpoint) - self.ramp_down_rate * dt)
            self.setpoint = np.sign(self.setpoint) * magnitude
        frames = []
        on_rpm = []
        for motor, rpm in zip(self.motors, self.setpoint):
            erpm = motor.erpm(rpm)
            brake = self.mode in ('idle', 'braked') or abs(erpm) < self.speed_loop_min_erpm
            if brake:
                frames.append((motor, vesc.encode_set_current_brake(motor.controller_id,
                                                                    motor.brake_current)))
            else:
                frames.append((motor, vesc.encode_set_rpm(motor.controller_id, erpm)))
            on_rpm.append(not brake)
        braking = on_rpm.count(False)
        self.alarms.track(now, self.setpoint.tolist(), self._status_rpm(now).tolist(), on_rpm,
                          [m.pole_pairs for m in self.motors])
        if self.mode == 'ramp_down' and braking == N_WHEELS:
            self.mode = 'braked'
            self.setpoint = np.zeros(N_WHEELS)
        return frames

    def brake_frames(self) -> list[tuple[WheelMotor, can.Message]]:
        """Return SET_CURRENT_BRAKE for every controller (deactivate, shutdown)."""
        return [(m, vesc.encode_set_current_brake(m.controller_id, m.brake_current))
                for m in self.motors]

    def ping_frames(self) -> list[tuple[WheelMotor, can.Message]]:
        """Return a PING to every controller; their PONGs mark them present."""
        return [(m, vesc.encode_ping(m.controller_id, self.host_id)) for m in self.motors]

    def handle_frame(self, msg: can.Message, now: float) -> None:
        """Take one received frame: store status, or count it as unknown or malformed."""
        try:
            frame = vesc.decode(msg)
        except vesc.VescFrameError:
            index = self._by_id.get(msg.arbitration_id & 0xFF)
            if index is None:
                self.unknown_frames += 1
            else:
                self.wheel_status[index].malformed += 1
            return
        if frame is None:
            self.unknown_frames += 1
            return
        if frame.packet is vesc.CanPacket.PONG and frame.controller_id == self.host_id:
            index = self._by_id.get(frame.payload.controller_id)
        else:
            index = self._by_id.get(frame.controller_id)
        if index is None:
            self.unknown_frames += 1
            return
        ws = self.wheel_status[index]
        payload = frame.payload
        if isinstance(payload, vesc.Status):
            ws.status, ws.status_time = payload, now
            ws.status_count += 1
        elif isinstance(payload, vesc.Status4):
            ws.status_4, ws.status_4_time = payload, now
        elif isinstance(payload, vesc.Status5):
            ws.status_5, ws.status_5_time = payload, now
        elif isinstance(payload, vesc.Pong) and frame.controller_id == self.host_id:
            ws.ponged = True
        else:
            self.ignored_frames += 1  # another node's command to our controllers

    def status_age(self, now: float) -> np.ndarray:
        """Return seconds since each controller's last STATUS (inf if none yet)."""
        return np.array([now - ws.status_time for ws in self.wheel_status])

    def silent(self, now: float) -> list[str]:
        """Return the wheels whose controller has sent no STATUS for ``status_timeout_s``."""
        ages = self.status_age(now)
        return [m.wheel for m, age in zip(self.motors, ages) if age > self.status_timeout]

    def measured_rpm(self, now: float) -> np.ndarray:
        """Return each wheel's signed rpm from its last STATUS; NaN if silent or in alarm.

        In alarm: input voltage or a temperature out of range (:mod:`pmeds_ros.can.alarms`).
        """
        out = self._status_rpm(now)
        for i, ws in enumerate(self.wheel_status):
            if self.alarms.controller(ws.status_4, ws.status_5):
                out[i] = math.nan
        return out

    def alarm_reasons(self) -> list[list[str]]:
        """Return, per wheel, why its controller is in alarm or its wheel off its command."""
        return [self.alarms.controller(ws.status_4, ws.status_5) + self.alarms.off_command[i]
                for i, ws in enumerate(self.wheel_status)]

    def alarm_state(self) -> tuple:
        """Return what changes when an alarm starts or ends (not a stuck wheel's figures)."""
        return tuple((tuple(self.alarms.controller(ws.status_4, ws.status_5)),
                      bool(self.alarms.off_command[i]))
                     for i, ws in enumerate(self.wheel_status))

    def _status_rpm(self, now: float) -> np.ndarray:
        out = np.full(N_WHEELS, math.nan)
        for i, (motor, ws) in enumerate(zip(self.motors, self.wheel_status)):
            if ws.status is not None and now - ws.status_time <= self.status_timeout:
                out[i] = motor.wheel_rpm(ws.status.erpm)
        return out

    def wheel_angle(self) -> np.ndarray:
        """Return each wheel's angle (rad, our sign) from its tachometer; NaN before STATUS_5."""
        out = np.full(N_WHEELS, math.nan)
        for i, (motor, ws) in enumerate(zip(self.motors, self.wheel_status)):
            if ws.status_5 is not None:
                turns = ws.status_5.tachometer / (TACHO_STEPS_PER_EREV * motor.pole_pairs)
                out[i] = 2.0 * math.pi * turns * motor.direction
        return out

    def _refuse(self, reason: str, text: str) -> bool:
        self.refusals[reason] += 1
        self.last_refusal = text
        return False
