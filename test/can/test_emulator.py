"""Emulated VESCs: responses to commands, own timeout, status rates (synthetic time)."""

import time
import uuid

import can
import pytest

from pmeds_ros.can import vesc
from pmeds_ros.can.emulator import EmulatedControllers, EmulatedVesc, VescModel
from pmeds_ros.can.vesc import CanPacket
from pmeds_ros.vesc_firmware import VescConfig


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


def test_set_rpm_follows_the_firmwares_ramp():
    # The firmware's default s_pid_ramp_erpms_s 25000 ERPM/s: 0 -> 24500 ERPM takes ~1 s,
    # where the old first-order emulation (tau 0.15 s) was at 63 % after 0.15 s.
    emu = EmulatedVesc(1)
    run(emu, 0.0, 0.15, command=vesc.encode_set_rpm(1, 24500))
    assert emu.erpm < 0.15 * 25000.0
    run(emu, 0.15, 0.5, command=vesc.encode_set_rpm(255, 24500))   # broadcast also obeyed
    assert 0.35 * 25000.0 < emu.erpm < 0.5 * 25000.0
    run(emu, 0.5, 3.0, command=vesc.encode_set_rpm(1, 24500))
    assert emu.erpm == pytest.approx(24500, rel=0.05)
    assert emu.timeouts == 0
    fast = EmulatedVesc(1, VescModel(config=VescConfig(s_pid_ramp_erpms_s=100000.0)))
    run(fast, 0.0, 0.5, command=vesc.encode_set_rpm(1, 24500))
    assert fast.erpm > 0.5 * 25000.0      # beyond what the default ramp allows in 0.5 s


def test_set_rpm_below_the_speed_loop_minimum_brakes_and_brake_current_stops():
    emu = EmulatedVesc(1)
    run(emu, 0.0, 3.0, command=vesc.encode_set_rpm(1, 24500))
    run(emu, 3.0, 5.0, command=vesc.encode_set_rpm(1, 0))
    assert abs(emu.erpm) < 50.0                       # ramped down, then duty 0: braked
    coast = EmulatedVesc(1)
    run(coast, 0.0, 3.0, command=vesc.encode_set_rpm(1, 24500))
    run(coast, 3.0, 8.0, command=vesc.encode_set_current_brake(1, 5.0))
    assert abs(coast.erpm) < 5.0        # duty 0 at the end: stopped, never reversed


@pytest.mark.parametrize('brake', [0.0, 5.0])
def test_own_timeout_applies_its_brake_current(brake):
    config = VescConfig(timeout_msec=1000.0, timeout_brake_current=brake)
    emu = EmulatedVesc(2, VescModel(config=config))
    run(emu, 0.0, 2.0, command=vesc.encode_set_rpm(2, 20000))
    run(emu, 2.0, 2.98)
    assert emu.timeouts == 0 and emu.erpm > 15000
    run(emu, 2.98, 3.1)
    assert emu.timeouts == 1
    run(emu, 3.1, 6.0)
    if brake == 0.0:        # the firmware's default: the motor coasts (tau 4 s on the bench)
        assert 0.3 * 20000 < emu.erpm < 0.8 * 20000 and not emu.firmware.running
    else:                   # 5 A against the rotation: well below the coasting speed
        assert emu.erpm < 0.3 * 20000


def test_status_current_is_signed_as_the_firmware_signs_it():
    # SIGN(vq * iq) * |I|: driving positive, braking negative, in reverse as well.
    emu = EmulatedVesc(1)
    frames = run(emu, 0.0, 0.5, command=vesc.encode_set_rpm(1, -20000))
    driving = [vesc.decode(f).payload for f in frames if vesc.decode(f).packet is CanPacket.STATUS]
    assert driving[-1].erpm < 0 and driving[-1].current > 0.0 and driving[-1].duty < 0.0
    frames = run(emu, 0.5, 0.6, command=vesc.encode_set_current_brake(1, 4.0))
    braking = [vesc.decode(f).payload for f in frames if vesc.decode(f).packet is CanPacket.STATUS]
    assert braking[-1].erpm < 0 and braking[-1].current == pytest.approx(-4.0, abs=0.05)


def test_a_failed_motor_coasts_while_status_keeps_coming():
    emu = EmulatedVesc(1)
    run(emu, 0.0, 3.0, command=vesc.encode_set_rpm(1, 24500))
    emu.firmware.motor_open = True
    frames = run(emu, 3.0, 4.0, command=vesc.encode_set_rpm(1, 24500))
    statuses = [vesc.decode(f).payload for f in frames
                if vesc.decode(f).packet is CanPacket.STATUS]
    assert len(statuses) == 50 and all(s.current == 0.0 for s in statuses)
    assert statuses[-1].erpm < 0.85 * 24500


def test_status_rates_and_contents():
    emu = EmulatedVesc(4, VescModel(v_in=24.7, temperature=31.5))
    run(emu, 0.0, 2.0, command=vesc.encode_set_rpm(4, -24500))
    emu._next_status = emu._next_slow = 2.0
    frames = run(emu, 2.0, 3.0, command=vesc.encode_set_rpm(4, -24500))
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
