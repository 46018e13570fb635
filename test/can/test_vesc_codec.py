"""VESC codec against hand-computed frames, round trips and property tests."""

import math
import struct

import can
from hypothesis import given, settings, strategies as st
import pytest

from pmeds_ros.can import vesc
from pmeds_ros.can.vesc import CanPacket


def frame(arbitration_id, hex_data, extended=True):
    return can.Message(arbitration_id=arbitration_id, data=bytes.fromhex(hex_data),
                       is_extended_id=extended)


def test_vesc_documentation_example_set_current_51_a_to_id_23():
    msg = vesc.encode_set_current(23, 51.0)
    assert msg.arbitration_id == 0x0117
    assert msg.is_extended_id
    assert bytes(msg.data) == bytes.fromhex('0000C738')


@pytest.mark.parametrize('msg, arbitration_id, hex_data', [
    (vesc.encode_set_rpm(1, 3500 * 7), 0x0301, '00005FB4'),
    (vesc.encode_set_rpm(1, -3500 * 7), 0x0301, 'FFFFA04C'),
    (vesc.encode_set_rpm(255, 1000), 0x03FF, '000003E8'),
    (vesc.encode_set_duty(5, 0.5), 0x0005, '0000C350'),
    (vesc.encode_set_duty(5, -1.0), 0x0005, 'FFFE7960'),
    (vesc.encode_set_current_brake(4, 5.0), 0x0204, '00001388'),
    (vesc.encode_set_current(7, 0.29), 0x0107, '00000122'),  # 290 mA, not truncated to 289
    (vesc.encode_status(2, 24500, 12.3, 0.35), 0x0902, '00005FB4007B015E'),
    (vesc.encode_status_4(3, 45.6, 60.1, -2.5, 10.0), 0x1003, '01C80259FFE701F4'),
    (vesc.encode_status_5(4, -123456, 24.7), 0x1B04, 'FFFE1DC000F70000'),
    (vesc.encode_ping(1, 254), 0x1101, 'FE'),
    (vesc.encode_pong(254, 1), 0x12FE, '0100'),
])
def test_frames_match_hand_computed_bytes(msg, arbitration_id, hex_data):
    assert (msg.arbitration_id, bytes(msg.data).hex().upper()) == (arbitration_id, hex_data)
    assert msg.is_extended_id and msg.dlc == len(hex_data) // 2


def test_decode_hand_made_status_frames():
    status = vesc.decode(frame(0x0902, '00005FB4007B015E'))
    assert status == vesc.VescFrame(CanPacket.STATUS, 2, vesc.Status(24500, 12.3, 0.35))
    s4 = vesc.decode(frame(0x1003, '01C80259FFE701F4')).payload
    assert s4 == vesc.Status4(45.6, 60.1, -2.5, 10.0)
    s5 = vesc.decode(frame(0x1B04, 'FFFE1DC000F70000')).payload
    assert s5 == vesc.Status5(-123456, 24.7)
    # Older firmware sends STATUS_5 without the reserved bytes, PONG without hw type.
    assert vesc.decode(frame(0x1B04, 'FFFE1DC000F7')).payload == s5
    assert vesc.decode(frame(0x12FE, '03')).payload == vesc.Pong(3, vesc.HW_TYPE_VESC)


def test_decode_commands_in_physical_units():
    assert vesc.decode(frame(0x0117, '0000C738')).payload == vesc.Command(
        CanPacket.SET_CURRENT, 51.0)
    assert vesc.decode(frame(0x0005, '0000C350')).payload.value == 0.5
    # SET_CURRENT may carry a float16 off-delay after the current.
    assert vesc.decode(frame(0x0117, '0000C73803E8')).payload.value == 51.0


@pytest.mark.parametrize('msg', [
    frame(0x123, '00005FB4007B015E', extended=False),   # standard id
    frame(0x1C01, '00'),                                # packet 28 is not ours
    can.Message(arbitration_id=0x20000040, is_error_frame=True, data=bytes(8)),
    can.Message(arbitration_id=0x0901, is_remote_frame=True, dlc=8),
])
def test_decode_ignores_frames_that_are_not_vesc_packets(msg):
    assert vesc.decode(msg) is None


@pytest.mark.parametrize('arbitration_id, hex_data', [
    (0x0902, '00005FB4007B'),     # STATUS short
    (0x0301, '00005FB400'),       # SET_RPM long
    (0x1003, ''),                 # STATUS_4 empty
    (0x1B04, 'FFFE1DC000'),       # STATUS_5 odd length
    (0x1101, ''),                 # PING without sender
])
def test_decode_refuses_wrong_lengths(arbitration_id, hex_data):
    with pytest.raises(vesc.VescFrameError, match='data bytes'):
        vesc.decode(frame(arbitration_id, hex_data))


@pytest.mark.parametrize('call, match', [
    (lambda: vesc.encode_set_rpm(1, math.nan), 'NaN'),
    (lambda: vesc.encode_set_rpm(1, math.inf), 'not finite'),
    (lambda: vesc.encode_set_rpm(1, 2.0 ** 31), 'does not fit int32'),
    (lambda: vesc.encode_set_current(1, 2.2e6), 'does not fit int32'),
    (lambda: vesc.encode_set_duty(1, 1e300), 'does not fit int32'),
    (lambda: vesc.encode_set_duty(1, 1e305), 'not finite'),
    (lambda: vesc.encode_status(1, 0, 3277.0, 0.0), 'does not fit int16'),
    (lambda: vesc.encode_set_rpm(256, 0), 'controller id'),
    (lambda: vesc.encode_set_rpm(-1, 0), 'controller id'),
    (lambda: vesc.encode_set_rpm(True, 0), 'controller id'),
    (lambda: vesc.encode_set_rpm(1, 'fast'), 'not a number'),
])
def test_values_that_do_not_fit_raise_clear_errors(call, match):
    with pytest.raises(vesc.VescValueError, match=match):
        call()


def test_int32_edges_are_exact():
    assert bytes(vesc.encode_set_rpm(1, 2 ** 31 - 1).data) == bytes.fromhex('7FFFFFFF')
    assert bytes(vesc.encode_set_rpm(1, -2 ** 31).data) == bytes.fromhex('80000000')


def test_frame_id_and_split_id_are_inverse():
    for packet in CanPacket:
        for cid in (0, 1, 23, 254, 255):
            assert vesc.split_id(vesc.frame_id(packet, cid)) == (packet, cid)


finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
command_packets = st.sampled_from([CanPacket.SET_DUTY, CanPacket.SET_CURRENT,
                                   CanPacket.SET_CURRENT_BRAKE, CanPacket.SET_RPM])


@settings(max_examples=300, deadline=None)
@given(command_packets, st.integers(-5, 300), st.floats(width=64) | st.integers(-2**40, 2**40))
def test_no_command_input_gives_a_bad_frame_or_an_unclear_error(packet, cid, value):
    try:
        msg = vesc.encode_command(packet, cid, value)
    except vesc.VescValueError:
        return
    assert 0 <= cid <= 255 and math.isfinite(value)
    assert msg.is_extended_id and msg.dlc == 4
    assert 0 <= msg.arbitration_id < 2 ** 29
    assert vesc.split_id(msg.arbitration_id) == (packet, cid)
    # Decoding gives the value back to within half a unit of the last place.
    back = vesc.decode(msg).payload.value
    assert abs(back - value) <= 0.5 / vesc.COMMAND_SCALE[packet] + 1e-9 * abs(value)


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 255), finite, finite, finite)
def test_status_round_trip_or_clear_error(cid, erpm, current, duty):
    try:
        msg = vesc.encode_status(cid, erpm, current, duty)
    except vesc.VescValueError:
        return
    s = vesc.decode(msg).payload
    assert msg.dlc == 8
    assert abs(s.erpm - erpm) <= 0.5
    assert abs(s.current - current) <= 0.05 + 1e-12
    assert abs(s.duty - duty) <= 0.0005 + 1e-12


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 2 ** 29 - 1), st.binary(max_size=8))
def test_decoding_any_extended_frame_gives_a_frame_none_or_a_clear_error(arb_id, data):
    try:
        result = vesc.decode(can.Message(arbitration_id=arb_id, data=data, is_extended_id=True))
    except vesc.VescFrameError:
        assert len(data) not in vesc.FRAME_LENGTHS[CanPacket(arb_id >> 8)]
        return
    if result is not None:
        assert result.controller_id == arb_id & 0xFF
        assert len(data) in vesc.FRAME_LENGTHS[result.packet]


def test_status_erpm_is_signed_int32_big_endian():
    data = struct.pack('>ihh', -42000, -50, -999)
    s = vesc.decode(can.Message(arbitration_id=0x0901, data=data)).payload
    assert s == vesc.Status(-42000, -5.0, -0.999)
