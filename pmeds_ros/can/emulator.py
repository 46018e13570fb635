"""Emulated VESC controllers on a python-can virtual bus, for testing the whole CAN path.

Each :class:`EmulatedVesc` answers as the firmware would, through the firmware's own motor
model (:mod:`pmeds_ros.vesc_firmware`, its defaults unless configured): SET_RPM through the
speed PID behind the set-point ramp (duty 0 braking below ``s_pid_min_erpm``), braking under
SET_CURRENT_BRAKE, torque under SET_CURRENT, duty under SET_DUTY, PONG to PING, and the
firmware's command timeout (``timeout_brake_current`` after ``timeout_msec``, default 0 A: the
motor coasts).  It sends STATUS at 50 Hz and STATUS_4 / STATUS_5 at 5 Hz with what the model
says.  Input voltage, temperatures and a failed motor (no torque, STATUS still coming) are set
per controller.  :class:`EmulatedControllers` runs four of them on one virtual-bus connection in
a background thread; ``silent`` ids never transmit.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import Iterable, Mapping, Sequence

import can

from pmeds_ros.can import vesc
from pmeds_ros.vesc_firmware import Rotor, VescConfig, VescFirmware

#: A rotor with its Halbach ring on the bench (no plate): bearings and air, coasting down
#: with a 4 s time constant (J / b).
BENCH_ROTOR = Rotor(inertia_kg_m2=2.5e-3, friction_nm_s=2.5e-3 / 4.0)


@dataclass
class VescModel:
    """What the emulation runs: the firmware's configuration, the rotor, the surroundings."""

    config: VescConfig = field(default_factory=VescConfig)
    rotor: Rotor = BENCH_ROTOR
    v_in: float = 24.0                    # V
    temperature: float = 30.0             # deg C, FET and motor
    status_rate: float = 50.0             # Hz, STATUS
    slow_status_rate: float = 5.0         # Hz, STATUS_4 and STATUS_5


_COMMANDS = {vesc.CanPacket.SET_RPM: 'set_rpm', vesc.CanPacket.SET_CURRENT: 'set_current',
             vesc.CanPacket.SET_CURRENT_BRAKE: 'set_brake_current',
             vesc.CanPacket.SET_DUTY: 'set_duty'}


class EmulatedVesc:
    """One controller's state; :meth:`receive` and :meth:`advance` return frames to send."""

    def __init__(self, controller_id: int, model: VescModel | None = None) -> None:
        """Start at rest, motor off, with the status schedule starting at the first advance."""
        self.controller_id = controller_id
        self.model = model or VescModel()
        self.firmware = VescFirmware(self.model.config, self.model.rotor, self.model.v_in,
                                     self.model.temperature)
        self.mode: vesc.CanPacket | None = None
        self.value = 0.0
        self.commands = 0
        self._time: float | None = None
        self._next_status = 0.0
        self._next_slow = 0.0

    @property
    def erpm(self) -> float:
        """The rotor's electrical rpm."""
        return self.firmware.erpm

    @property
    def timeouts(self) -> int:
        """How many times the firmware's command timeout tripped."""
        return self.firmware.timeouts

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
        if isinstance(payload, vesc.Command) and payload.packet in _COMMANDS:
            self.advance_model(now)
            self.mode, self.value = payload.packet, payload.value
            getattr(self.firmware, _COMMANDS[payload.packet])(payload.value, now)
            self.commands += 1
        return []

    def advance_model(self, now: float) -> None:
        """Run the firmware's control cycles up to ``now``."""
        self.firmware.advance(now)

    def advance(self, now: float) -> list[can.Message]:
        """Integrate the motor up to ``now``; return the status frames that fall due."""
        if self._time is None:
            self._time = self._next_status = self._next_slow = now
        self._time = max(self._time, now)
        self.advance_model(now)
        m = self.model
        frames = []
        s = self.firmware.status()
        if now >= self._next_status:
            self._next_status = max(self._next_status + 1.0 / m.status_rate, now)
            frames.append(vesc.encode_status(self.controller_id, round(s.erpm), s.current,
                                             s.duty))
        if now >= self._next_slow:
            self._next_slow = max(self._next_slow + 1.0 / m.slow_status_rate, now)
            frames.append(vesc.encode_status_4(self.controller_id, s.temp_fet, s.temp_motor,
                                               s.current_in))
            frames.append(vesc.encode_status_5(self.controller_id, s.tachometer, s.v_in))
        return frames

    @property
    def duty(self) -> float:
        """The duty cycle STATUS reports."""
        return self.firmware.status().duty


class EmulatedControllers:
    """Four (or any number of) emulated VESCs on one virtual-bus channel, in a thread."""

    def __init__(self, channel: str, controller_ids: Iterable[int],
                 silent: Sequence[int] = (),
                 model: VescModel | Mapping[int, VescModel] | None = None,
                 period: float = 0.002) -> None:
        """Prepare the controllers; :meth:`start` connects and runs them.

        :param silent: ids that receive and act but never transmit (a dead status line).
        :param model: one model for all, or one per controller id.
        """
        self.channel = channel
        self.controllers = {cid: EmulatedVesc(cid, model.get(cid) if isinstance(model, Mapping)
                                              else model)
                            for cid in controller_ids}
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

    def set_conditions(self, controller_id: int, v_in: float | None = None,
                       temp_fet: float | None = None, temp_motor: float | None = None,
                       motor_open: bool | None = None) -> None:
        """Change one controller's surroundings (a sagging battery, heat, a failed motor)."""
        with self.lock:
            fw = self.controllers[controller_id].firmware
            for name, value in (('v_in', v_in), ('temp_fet', temp_fet),
                                ('temp_motor', temp_motor), ('motor_open', motor_open)):
                if value is not None:
                    setattr(fw, name, value)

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
