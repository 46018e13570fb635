"""Emulated VESC controllers on a python-can virtual bus, for testing the whole CAN path.

Each :class:`EmulatedVesc` answers as the firmware would: a first-order speed response to
SET_RPM (released below the speed loop's minimum ERPM, so it coasts), braking under
SET_CURRENT_BRAKE, torque under SET_CURRENT, duty under SET_DUTY, PONG to PING, and the
firmware's own command timeout (brake after ``timeout`` s without a command).  It sends STATUS
at 50 Hz and STATUS_4 / STATUS_5 at 5 Hz.  :class:`EmulatedControllers` runs four of them on
one virtual-bus connection in a background thread; ``silent`` ids never transmit.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from typing import Iterable, Sequence

import can

from pmeds_ros.can import vesc


@dataclass
class VescModel:
    """Motor and controller constants of the emulation (plausible for a small outrunner)."""

    speed_time_constant: float = 0.15     # s, speed loop + rotor
    coast_time_constant: float = 4.0      # s, friction alone
    brake_decel_per_amp: float = 4000.0   # ERPM/s per A of brake current
    accel_per_amp: float = 3000.0         # ERPM/s per A of motor current
    full_duty_erpm: float = 70000.0       # ERPM at duty 1 at the input voltage
    v_in: float = 24.0                    # V
    temperature: float = 30.0             # deg C, FET and motor
    timeout: float = 1.0                  # s, App Settings > General > Timeout
    timeout_brake_current: float = 5.0    # A
    status_rate: float = 50.0             # Hz, STATUS
    slow_status_rate: float = 5.0         # Hz, STATUS_4 and STATUS_5
    min_erpm: float = vesc.SPEED_LOOP_MIN_ERPM


class EmulatedVesc:
    """One controller's state; :meth:`receive` and :meth:`advance` return frames to send."""

    def __init__(self, controller_id: int, model: VescModel | None = None) -> None:
        """Start at rest, braked, with the status schedule starting now."""
        self.controller_id = controller_id
        self.model = model or VescModel()
        self.erpm = 0.0
        self.current = 0.0
        self.tachometer = 0.0
        self.mode = vesc.CanPacket.SET_CURRENT_BRAKE
        self.value = 0.0
        self.commands = 0
        self.timeouts = 0
        self._last_command = -math.inf
        self._timed_out = True
        self._time: float | None = None
        self._next_status = 0.0
        self._next_slow = 0.0

    def receive(self, msg: can.Message, now: float) -> list[can.Message]:
        """Take a frame from the bus as the firmware's ``decode_msg`` would."""
        try:
            frame = vesc.decode(msg)
        except vesc.VescFrameError:
            return []
        if frame is None or frame.controller_id not in (self.controller_id, vesc.BROADCAST_ID):
            return []
        payload = frame.payload
        if isinstance(payload, vesc.Ping):
            return [vesc.encode_pong(payload.sender_id, self.controller_id)]
        if isinstance(payload, vesc.Command):
            self.mode, self.value = payload.packet, payload.value
            self.commands += 1
            self._last_command = now
            self._timed_out = False
        return []

    def advance(self, now: float) -> list[can.Message]:
        """Integrate the motor up to ``now``; return the status frames that fall due."""
        if self._time is None:
            self._time = self._next_status = self._next_slow = now
        dt = max(0.0, now - self._time)
        self._time = now
        m = self.model
        if not self._timed_out and now - self._last_command > m.timeout:
            self._timed_out = True
            self.timeouts += 1
            self.mode, self.value = vesc.CanPacket.SET_CURRENT_BRAKE, m.timeout_brake_current
        self._integrate(dt)
        frames = []
        if now >= self._next_status:
            self._next_status = max(self._next_status + 1.0 / m.status_rate, now)
            frames.append(vesc.encode_status(self.controller_id, round(self.erpm),
                                             self.current, self.duty))
        if now >= self._next_slow:
            self._next_slow = max(self._next_slow + 1.0 / m.slow_status_rate, now)
            frames.append(vesc.encode_status_4(self.controller_id, m.temperature,
                                               m.temperature, self.current * abs(self.duty)))
            frames.append(vesc.encode_status_5(self.controller_id, int(self.tachometer),
                                               m.v_in))
        return frames

    @property
    def duty(self) -> float:
        """Duty cycle that sustains the present speed at the input voltage."""
        return max(-1.0, min(1.0, self.erpm / self.model.full_duty_erpm))

    def _integrate(self, dt: float) -> None:
        # Exact exponential steps: stable for any dt, and the brake stops exactly at zero.
        m = self.model
        if dt <= 0.0:
            return
        before = self.erpm
        if self.mode is vesc.CanPacket.SET_RPM and abs(self.value) >= m.min_erpm:
            self.erpm = _approach(self.erpm, self.value, dt, m.speed_time_constant)
        elif self.mode is vesc.CanPacket.SET_DUTY:
            self.erpm = _approach(self.erpm, self.value * m.full_duty_erpm, dt,
                                  m.speed_time_constant)
        elif self.mode is vesc.CanPacket.SET_CURRENT:
            self.erpm = _approach(self.erpm, self.value * m.accel_per_amp * m.coast_time_constant,
                                  dt, m.coast_time_constant)
        elif self.mode is vesc.CanPacket.SET_CURRENT_BRAKE:
            decel = (abs(self.value) * m.brake_decel_per_amp
                     + abs(self.erpm) / m.coast_time_constant)
            self.erpm = math.copysign(max(0.0, abs(self.erpm) - decel * dt), self.erpm)
        else:  # SET_RPM below the speed loop's minimum: released, it coasts
            self.erpm = _approach(self.erpm, 0.0, dt, m.coast_time_constant)
        # Motor current from the torque the speed change took (friction neglected).
        self.current = (self.erpm - before) / dt / m.accel_per_amp
        self.tachometer += 0.5 * (before + self.erpm) / 60.0 * dt * 6.0


def _approach(x: float, target: float, dt: float, time_constant: float) -> float:
    return target + (x - target) * math.exp(-dt / time_constant)


class EmulatedControllers:
    """Four (or any number of) emulated VESCs on one virtual-bus channel, in a thread."""

    def __init__(self, channel: str, controller_ids: Iterable[int],
                 silent: Sequence[int] = (), model: VescModel | None = None,
                 period: float = 0.002) -> None:
        """Prepare the controllers; :meth:`start` connects and runs them.

        :param silent: ids that receive and act but never transmit (a dead status line).
        """
        self.channel = channel
        self.controllers = {cid: EmulatedVesc(cid, model) for cid in controller_ids}
        self.silent = set(silent)
        self.period = period
        self._bus: can.BusABC | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.lock = threading.Lock()

    def start(self) -> 'EmulatedControllers':
        """Connect to the virtual channel and start answering."""
        self._bus = can.Bus(interface='virtual', channel=self.channel)
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name='emulated-vesc', daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the thread and leave the bus."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        if self._bus is not None:
            self._bus.shutdown()
            self._bus = None

    def __enter__(self) -> 'EmulatedControllers':
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _run(self) -> None:
        bus = self._bus
        while not self._stop.is_set():
            deadline = time.monotonic() + self.period
            while (msg := bus.recv(max(0.0, deadline - time.monotonic()))) is not None:
                with self.lock:
                    out = [f for c in self.controllers.values()
                           for f in c.receive(msg, time.monotonic())]
                self._send(bus, out)
                if time.monotonic() >= deadline:
                    break
            now = time.monotonic()
            with self.lock:
                out = [f for c in self.controllers.values() for f in c.advance(now)]
            self._send(bus, out)

    def _send(self, bus: can.BusABC, frames: list[can.Message]) -> None:
        for frame in frames:
            source = frame.arbitration_id & 0xFF
            if vesc.split_id(frame.arbitration_id)[0] == vesc.CanPacket.PONG:
                source = frame.data[0]
            if source not in self.silent:
                bus.send(frame)
