"""Emulated VESCs: responses to commands, own timeout, status rates (synthetic time)."""

import math
import time
import uuid

import can
import pytest

from pmeds_ros.can import vesc
from pmeds_ros.can.emulator import EmulatedControllers, EmulatedVesc, VescModel
from pmeds_ros.can.vesc import CanPacket


def run(emu, t0, t1, dt=0.002, command=None):
    """Advance from t0 to t1, re-sending ``command`` every 10 ms; return the frames sent."""
    out, t, next_cmd = [], t0, t0
    while t < t1 - 1e-12:
        if command is not None and t >= next_cmd:
            emu.receive(command, t)
            next_cmd += 0.01
        out += emu.advance(t)
        t += dt
    return out


def test_ping_is_answered_with_pong_to_the_sender():
    emu = EmulatedVesc(3)
    (pong,) = emu.receive(vesc.encode_ping(3, 254), 0.0)
    assert (pong.arbitration_id, bytes(pong.data)) == (0x12FE, b'\x03\x00')
    assert emu.receive(vesc.encode_ping(4, 254), 0.0) == []     # not addressed to it


def test_set_rpm_is_a_first_order_response():
    model = VescModel(speed_time_constant=0.15)
    emu = EmulatedVesc(1, model)
    run(emu, 0.0, 0.15, command=vesc.encode_set_rpm(1, 24500))
    assert emu.erpm == pytest.approx(24500 * (1 - math.exp(-1)), rel=0.03)
    run(emu, 0.15, 1.5, command=vesc.encode_set_rpm(255, 24500))   # broadcast also obeyed
    assert emu.erpm == pytest.approx(24500, rel=1e-3)
    assert emu.timeouts == 0


def test_set_rpm_below_the_speed_loop_minimum_coasts_and_brake_stops():
    emu = EmulatedVesc(1)
    run(emu, 0.0, 1.5, command=vesc.encode_set_rpm(1, 24500))
    run(emu, 1.5, 2.5, command=vesc.encode_set_rpm(1, 0))
    coasting = emu.erpm
    assert 0.6 * 24500 < coasting < 0.9 * 24500         # released, friction only (tau 4 s)
    run(emu, 2.5, 4.5, command=vesc.encode_set_current_brake(1, 5.0))
    assert emu.erpm == 0.0


def test_own_timeout_brakes_when_commands_stop():
    emu = EmulatedVesc(2, VescModel(timeout=1.0))
    run(emu, 0.0, 1.5, command=vesc.encode_set_rpm(2, 20000))
    run(emu, 1.5, 2.49)
    assert emu.timeouts == 0 and emu.erpm > 15000
    run(emu, 2.49, 2.6)
    assert emu.timeouts == 1 and emu.mode is CanPacket.SET_CURRENT_BRAKE
    run(emu, 2.6, 5.0)
    assert emu.erpm == 0.0


def test_status_rates_and_contents():
    emu = EmulatedVesc(4, VescModel(v_in=24.7, temperature=31.5))
    frames = run(emu, 0.0, 1.0, command=vesc.encode_set_rpm(4, -24500))
    decoded = [vesc.decode(f) for f in frames]
    counts = {p: sum(d.packet is p for d in decoded) for p in CanPacket}
    assert (counts[CanPacket.STATUS], counts[CanPacket.STATUS_4],
            counts[CanPacket.STATUS_5]) == (50, 5, 5)
    assert {d.controller_id for d in decoded} == {4}
    last = [d.payload for d in decoded if d.packet is CanPacket.STATUS][-1]
    assert last.erpm < -24000 and -1.0 < last.duty < 0.0
    s5 = [d.payload for d in decoded if d.packet is CanPacket.STATUS_5][-1]
    assert s5.v_in == 24.7 and s5.tachometer < 0
    s4 = [d.payload for d in decoded if d.packet is CanPacket.STATUS_4][-1]
    assert s4.temp_fet == 31.5


def test_malformed_or_unknown_frames_change_nothing():
    emu = EmulatedVesc(1)
    assert emu.receive(can.Message(arbitration_id=0x301, data=b'\x00\x01'), 0.0) == []
    assert emu.receive(can.Message(arbitration_id=0x301, data=b'\0' * 4,
                                   is_extended_id=False), 0.0) == []
    assert emu.commands == 0


def test_threaded_controllers_answer_on_the_virtual_bus_except_the_silent_one():
    channel = f'emu-{uuid.uuid4().hex[:8]}'
    host = can.Bus(interface='virtual', channel=channel)
    try:
        with EmulatedControllers(channel, [1, 2, 3, 4], silent=[3]):
            for cid in (1, 2, 3, 4):
                host.send(vesc.encode_ping(cid, 254))
            seen, pongs = set(), set()
            end = time.monotonic() + 0.5
            while time.monotonic() < end:
                msg = host.recv(0.05)
                if msg is None:
                    continue
                f = vesc.decode(msg)
                if f.packet is CanPacket.PONG:
                    pongs.add(f.payload.controller_id)
                else:
                    seen.add(f.controller_id)
        assert pongs == {1, 2, 4} and seen == {1, 2, 4}
    finally:
        host.shutdown()
