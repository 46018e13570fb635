"""VESC CAN codec: frames exact to the firmware (vedderb/bldc ``comm_can.c``, ``datatypes.h``).

A frame's 29-bit extended id is ``command << 8 | controller_id`` (255 addresses every
controller); payloads are big-endian integers with a fixed scale per field.  Plain ``struct``
rather than a DBC file: the controller id lives inside the frame id, which a DBC can only say by
listing every id, and each packet here is one or two scaled integers.

Encoding rounds to the nearest integer (the firmware's own sender truncates with a C cast,
which turns 0.29 A into 289 mA; rounding keeps what was meant).  Anything that cannot be sent
exactly as asked (NaN, infinity, a value that overflows its field, a bad controller id) raises
:class:`VescValueError`; a frame whose length is wrong for its packet raises
:class:`VescFrameError`.
"""

from __future__ import annotations

import math
import operator
import struct
from dataclasses import dataclass
from enum import IntEnum
from typing import Union

import can


class CanPacket(IntEnum):
    """The VESC ``CAN_PACKET_ID`` values this driver speaks (``datatypes.h``)."""

    SET_DUTY = 0
    SET_CURRENT = 1
    SET_CURRENT_BRAKE = 2
    SET_RPM = 3
    STATUS = 9
    STATUS_4 = 16
    PING = 17
    PONG = 18
    STATUS_5 = 27


#: Controller id that addresses every VESC on the bus.
BROADCAST_ID = 255
#: ``HW_TYPE_VESC`` in ``datatypes.h``: what a motor controller answers to a PING.
HW_TYPE_VESC = 0
#: Below this electrical rpm the VESC speed loop stops regulating and holds duty 0, which
#: brakes a running motor (``s_pid_min_erpm``, ``mcpwm_foc.c``); it does not let it coast.
SPEED_LOOP_MIN_ERPM = 900.0

# Scale of the int32 in each SET_* command (physical value x scale = integer sent).
COMMAND_SCALE = {
    CanPacket.SET_DUTY: 100000.0,
    CanPacket.SET_CURRENT: 1000.0,
    CanPacket.SET_CURRENT_BRAKE: 1000.0,
    CanPacket.SET_RPM: 1.0,
}

# Data lengths the firmware sends for each packet; any other length is a malformed frame.
# SET_CURRENT may carry an extra float16 off-delay, STATUS_5 two reserved bytes.
FRAME_LENGTHS = {
    CanPacket.SET_DUTY: (4,),
    CanPacket.SET_CURRENT: (4, 6),
    CanPacket.SET_CURRENT_BRAKE: (4,),
    CanPacket.SET_RPM: (4,),
    CanPacket.STATUS: (8,),
    CanPacket.STATUS_4: (8,),
    CanPacket.PING: (1,),
    CanPacket.PONG: (1, 2),
    CanPacket.STATUS_5: (6, 8),
}

_INT_BITS = {'i': 32, 'h': 16}


class VescError(ValueError):
    """Base of the codec's errors: a value or frame the VESC protocol cannot carry."""


class VescValueError(VescError):
    """A value that cannot be encoded exactly: NaN, infinite, or outside its integer field."""


class VescFrameError(VescError):
    """A received VESC frame whose data length does not match its packet."""


@dataclass(frozen=True)
class Status:
    """STATUS (9): electrical rpm, motor current (A) and duty cycle (-1..1)."""

    erpm: int
    current: float
    duty: float


@dataclass(frozen=True)
class Status4:
    """STATUS_4 (16): FET and motor temperatures (deg C), input current (A), PID position."""

    temp_fet: float
    temp_motor: float
    current_in: float
    pid_pos: float


@dataclass(frozen=True)
class Status5:
    """STATUS_5 (27): tachometer (commutation steps, 6 per electrical turn), input voltage."""

    tachometer: int
    v_in: float


@dataclass(frozen=True)
class Pong:
    """PONG (18): the answering controller's id and hardware type."""

    controller_id: int
    hw_type: int


@dataclass(frozen=True)
class Command:
    """A SET_* command as the controller reads it, in physical units (duty, A or ERPM)."""

    packet: CanPacket
    value: float


@dataclass(frozen=True)
class Ping:
    """PING (17): asks the addressed controller to PONG back to ``sender_id``."""

    sender_id: int


Payload = Union[Status, Status4, Status5, Pong, Command, Ping]


@dataclass(frozen=True)
class VescFrame:
    """A decoded frame: packet, the controller id in its frame id, and what it carries."""

    packet: CanPacket
    controller_id: int
    payload: Payload


def frame_id(packet: int, controller_id: int) -> int:
    """Return the 29-bit extended id ``packet << 8 | controller_id``.

    :raises VescValueError: when the controller id is not 0-255 or the packet not 0-0x1FFFFF.
    """
    cid = _check_controller_id(controller_id)
    if not 0 <= int(packet) <= 0x1FFFFF:
        raise VescValueError(f'packet {packet} does not fit the 21 bits above the controller id')
    return (int(packet) << 8) | cid


def split_id(arbitration_id: int) -> tuple[int, int]:
    """Return ``(packet number, controller id)`` of a 29-bit extended id."""
    return arbitration_id >> 8, arbitration_id & 0xFF


def scaled_int(name: str, value: float, scale: float, bits: int) -> int:
    """Return ``value * scale`` rounded to the nearest integer, checked against its field.

    :param name: what the value is, for the error message.
    :param bits: width of the signed big-endian field (16 or 32).
    :raises VescValueError: for NaN, infinity, non-numbers, or a result outside the field.
    """
    try:
        x = float(value) * scale
    except (TypeError, ValueError, OverflowError) as exc:
        raise VescValueError(f'{name}={value!r} is not a number') from exc
    if math.isnan(x):
        raise VescValueError(f'{name} is NaN')
    if math.isinf(x):
        raise VescValueError(f'{name}={value!r} is not finite (x{scale:g})')
    lo, hi = -(1 << (bits - 1)), (1 << (bits - 1)) - 1
    if not lo - 0.5 < x < hi + 0.5:
        raise VescValueError(
            f'{name}={value!r} x{scale:g} = {x:.6g} does not fit int{bits} [{lo}, {hi}]')
    n = int(math.copysign(math.floor(abs(x) + 0.5), x))
    if not lo <= n <= hi:  # x within half a unit of the edge, rounded away from zero
        raise VescValueError(f'{name}={value!r} x{scale:g} rounds to {n}, outside int{bits}')
    return n


def encode_command(packet: CanPacket, controller_id: int, value: float) -> can.Message:
    """Return the SET_* frame that commands ``value`` (duty, A or ERPM) to a controller.

    :raises VescValueError: when the value or the controller id cannot be sent exactly.
    """
    packet = CanPacket(packet)
    if packet not in COMMAND_SCALE:
        raise VescValueError(f'{packet.name} is not a SET_* command')
    n = scaled_int(packet.name, value, COMMAND_SCALE[packet], 32)
    return _message(packet, controller_id, struct.pack('>i', n))


def encode_set_duty(controller_id: int, duty: float) -> can.Message:
    """Return SET_DUTY (duty -1..1, x100000)."""
    return encode_command(CanPacket.SET_DUTY, controller_id, duty)


def encode_set_current(controller_id: int, current: float) -> can.Message:
    """Return SET_CURRENT (motor current A, x1000)."""
    return encode_command(CanPacket.SET_CURRENT, controller_id, current)


def encode_set_current_brake(controller_id: int, current: float) -> can.Message:
    """Return SET_CURRENT_BRAKE (brake current A, x1000; the firmware uses its magnitude)."""
    return encode_command(CanPacket.SET_CURRENT_BRAKE, controller_id, current)


def encode_set_rpm(controller_id: int, erpm: float) -> can.Message:
    """Return SET_RPM in **electrical** rpm (mechanical rpm x pole pairs)."""
    return encode_command(CanPacket.SET_RPM, controller_id, erpm)


def encode_ping(controller_id: int, sender_id: int) -> can.Message:
    """Return PING to ``controller_id``; it answers PONG addressed to ``sender_id``."""
    return _message(CanPacket.PING, controller_id, bytes([_check_controller_id(sender_id)]))


def encode_pong(sender_id: int, controller_id: int, hw_type: int = HW_TYPE_VESC) -> can.Message:
    """Return the PONG that ``controller_id`` sends back to the pinging ``sender_id``."""
    cid = _check_controller_id(controller_id)
    if not 0 <= hw_type <= 255:
        raise VescValueError(f'hw_type {hw_type} is not one byte')
    return _message(CanPacket.PONG, sender_id, bytes([cid, hw_type]))


def encode_status(controller_id: int, erpm: float, current: float, duty: float) -> can.Message:
    """Return STATUS (9): int32 ERPM, int16 current x10, int16 duty x1000."""
    data = struct.pack('>ihh', scaled_int('erpm', erpm, 1.0, 32),
                       scaled_int('current', current, 10.0, 16),
                       scaled_int('duty', duty, 1000.0, 16))
    return _message(CanPacket.STATUS, controller_id, data)


def encode_status_4(controller_id: int, temp_fet: float, temp_motor: float,
                    current_in: float, pid_pos: float = 0.0) -> can.Message:
    """Return STATUS_4 (16): int16 FET temp x10, motor temp x10, input current x10, pos x50."""
    data = struct.pack('>hhhh', scaled_int('temp_fet', temp_fet, 10.0, 16),
                       scaled_int('temp_motor', temp_motor, 10.0, 16),
                       scaled_int('current_in', current_in, 10.0, 16),
                       scaled_int('pid_pos', pid_pos, 50.0, 16))
    return _message(CanPacket.STATUS_4, controller_id, data)


def encode_status_5(controller_id: int, tachometer: int, v_in: float) -> can.Message:
    """Return STATUS_5 (27): int32 tachometer, int16 input voltage x10, two reserved zeros."""
    data = struct.pack('>ihh', scaled_int('tachometer', tachometer, 1.0, 32),
                       scaled_int('v_in', v_in, 10.0, 16), 0)
    return _message(CanPacket.STATUS_5, controller_id, data)


def decode(msg: can.Message) -> VescFrame | None:
    """Decode a received frame, or return None when it is not a VESC packet this codec knows.

    Standard-id, remote and error frames and unknown packet numbers give None.

    :raises VescFrameError: when a known packet has a data length the firmware never sends.
    """
    if msg.is_error_frame or msg.is_remote_frame or not msg.is_extended_id:
        return None
    number, controller_id = split_id(msg.arbitration_id)
    try:
        packet = CanPacket(number)
    except ValueError:
        return None
    data = bytes(msg.data[:msg.dlc])
    if len(data) not in FRAME_LENGTHS[packet]:
        raise VescFrameError(
            f'{packet.name} from/to id {controller_id} has {len(data)} data bytes, '
            f'expected {" or ".join(map(str, FRAME_LENGTHS[packet]))}')
    return VescFrame(packet, controller_id, _decode_payload(packet, data))


def _decode_payload(packet: CanPacket, data: bytes) -> Payload:
    if packet in COMMAND_SCALE:
        (n,) = struct.unpack_from('>i', data)
        return Command(packet, n / COMMAND_SCALE[packet])
    if packet is CanPacket.STATUS:
        erpm, current, duty = struct.unpack('>ihh', data)
        return Status(erpm, current / 10.0, duty / 1000.0)
    if packet is CanPacket.STATUS_4:
        fet, motor, current_in, pos = struct.unpack('>hhhh', data)
        return Status4(fet / 10.0, motor / 10.0, current_in / 10.0, pos / 50.0)
    if packet is CanPacket.STATUS_5:
        tach, v_in = struct.unpack_from('>ih', data)
        return Status5(tach, v_in / 10.0)
    if packet is CanPacket.PING:
        return Ping(data[0])
    # PONG without a second byte comes from old firmware, which only ran on VESC hardware.
    return Pong(data[0], data[1] if len(data) > 1 else HW_TYPE_VESC)


def _check_controller_id(controller_id: int) -> int:
    try:
        cid = operator.index(controller_id)
    except TypeError:
        cid = -1
    if isinstance(controller_id, bool) or not 0 <= cid <= 255:
        raise VescValueError(f'controller id {controller_id!r} is not an integer 0-255')
    return cid


def _message(packet: CanPacket, controller_id: int, data: bytes) -> can.Message:
    return can.Message(arbitration_id=frame_id(packet, controller_id), data=data,
                       is_extended_id=True)
