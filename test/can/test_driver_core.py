"""Driver logic with synthetic time: commands, refusals, timeout ramp-down, received frames."""

import math

import can
import numpy as np
import pytest

from pmeds_ros.can import vesc
from pmeds_ros.can.driver import MotorDriverCore
from pmeds_ros.can.vesc import CanPacket

HOVER = [-3500.0, -3500.0, 3500.0, 3500.0]


@pytest.fixture
def core():
    driver = MotorDriverCore.from_params({'command_timeout_s': 0.5, 'ramp_down_rpm_per_s': 1000.0})
    driver.start(0.0)
    return driver


def sent(frames):
    """(controller id, packet, value) of each frame as the firmware would read it."""
    out = []
    for _, msg in frames:
        f = vesc.decode(msg)
        out.append((f.controller_id, f.packet, f.payload.value))
    return out


def test_idle_driver_brakes_every_controller(core):
    assert sent(core.tick(0.01)) == [(i, CanPacket.SET_CURRENT_BRAKE, 5.0) for i in (1, 2, 3, 4)]
    assert core.mode == 'idle'


def test_command_becomes_set_rpm_in_each_motor_sense(core):
    assert core.command(HOVER, 0.0)
    assert sent(core.tick(0.01)) == [(1, CanPacket.SET_RPM, -24500.0),
                                     (2, CanPacket.SET_RPM, 24500.0),
                                     (3, CanPacket.SET_RPM, 24500.0),
                                     (4, CanPacket.SET_RPM, -24500.0)]


def test_command_is_resent_every_tick_until_the_timeout(core):
    core.command(HOVER, 0.0)
    for k in range(1, 50):
        assert [p for _, p, _ in sent(core.tick(k * 0.01))] == [CanPacket.SET_RPM] * 4
    assert core.mode == 'running' and core.timeouts == 0


@pytest.mark.parametrize('bad, reason', [
    ([math.nan, 0, 0, 0], 'nan'),
    ([0, math.inf, 0, 0], 'inf'),
    ([0, 0, -6000.5, 0], 'out_of_range'),
    ([0, 0, 0], 'malformed'),
    (['a', 0, 0, 0], 'malformed'),
])
def test_bad_commands_are_refused_counted_and_the_last_valid_kept(core, bad, reason):
    core.command(HOVER, 0.0)
    assert not core.command(bad, 0.1)
    assert core.refusals[reason] == 1 and core.commands_accepted == 1
    assert core.last_refusal
    np.testing.assert_array_equal(core.setpoint, HOVER)
    # A refused command does not keep the wheels up: the timeout counts from the last valid one.
    core.tick(0.4)
    core.tick(0.51)
    assert core.mode == 'ramp_down'


def test_timeout_ramps_down_at_the_rate_then_brakes(core):
    core.command(HOVER, 0.0)
    core.tick(0.5)
    assert core.mode == 'running'
    core.tick(0.6)                      # 0.6 s after the last command: timed out
    assert core.mode == 'ramp_down' and core.timeouts == 1
    t, magnitudes = 0.6, []
    while core.mode == 'ramp_down':
        t += 0.01
        frames = sent(core.tick(t))
        magnitudes.append(abs(core.setpoint[0]))
        if all(p is CanPacket.SET_RPM for _, p, _ in frames):
            # Signs stay those of the command, in each motor's sense.
            assert [math.copysign(1, v) for _, _, v in frames] == [-1, 1, 1, -1]
    steps = -np.diff(magnitudes[:-1])
    np.testing.assert_allclose(steps, 10.0, atol=1e-6)   # 1000 rpm/s x 10 ms
    # The ramp starts at the timeout (0.5 s) and brakes below 900 ERPM (128.6 rpm at 7 pole
    # pairs), 3.37 s later.
    assert t == pytest.approx(0.5 + (3500 - 900 / 7) / 1000, abs=0.011)
    brakes = [(i, CanPacket.SET_CURRENT_BRAKE, 5.0) for i in (1, 2, 3, 4)]
    assert sent(core.tick(t + 0.01)) == brakes
    assert core.mode == 'braked'


def test_a_new_command_during_the_ramp_takes_over(core):
    core.command(HOVER, 0.0)
    core.tick(0.6)
    core.tick(1.0)
    assert core.mode == 'ramp_down'
    core.command([-1000, -1000, 1000, 1000], 1.0)
    assert sent(core.tick(1.01))[0] == (1, CanPacket.SET_RPM, -7000.0)
    assert core.mode == 'running'


def test_speeds_below_the_speed_loop_minimum_are_braked_not_released(core):
    core.command([0.0, 100.0, -130.0, 3500.0], 0.0)
    assert [p for _, p, _ in sent(core.tick(0.01))] == [
        CanPacket.SET_CURRENT_BRAKE, CanPacket.SET_CURRENT_BRAKE, CanPacket.SET_RPM,
        CanPacket.SET_RPM]


def status(cid, erpm):
    return vesc.encode_status(cid, erpm, 1.5, 0.2)


def test_measured_rpm_from_status_with_direction_and_pole_pairs(core):
    for cid, erpm in zip((1, 2, 3, 4), (-24500, 24500, 24500, -24500)):
        core.handle_frame(status(cid, erpm), 1.0)
    np.testing.assert_allclose(core.measured_rpm(1.05), HOVER)
    np.testing.assert_allclose(core.status_age(1.05), 0.05)


def test_silent_controller_is_reported_and_measured_as_nan(core):
    for t in np.arange(0.0, 1.0, 0.02):
        for cid in (1, 2, 3):
            core.handle_frame(status(cid, 7000), t)
    assert core.silent(1.0) == ['right_rear']
    m = core.measured_rpm(1.0)
    assert np.isnan(m[3]) and np.all(np.isfinite(m[:3]))
    assert core.silent(1.3) == ['left_front', 'right_front', 'left_rear', 'right_rear']


def test_unknown_ids_and_foreign_frames_are_ignored_and_counted(core):
    core.handle_frame(status(9, 1000), 0.0)                                   # not our controller
    core.handle_frame(can.Message(arbitration_id=0x101, data=b'\x00' * 8,
                                  is_extended_id=False), 0.0)                # standard id
    core.handle_frame(can.Message(arbitration_id=0x1C01, data=b'\x00'), 0.0)  # unknown packet
    core.handle_frame(vesc.encode_set_rpm(2, 1000), 0.0)                     # someone else's
    assert core.unknown_frames == 3 and core.ignored_frames == 1
    assert all(ws.status is None for ws in core.wheel_status)


def test_malformed_frames_are_counted_per_wheel(core):
    core.handle_frame(can.Message(arbitration_id=0x0903, data=b'\x00' * 5), 0.0)
    core.handle_frame(can.Message(arbitration_id=0x1B03, data=b'\x00' * 3), 0.0)
    core.handle_frame(can.Message(arbitration_id=0x0909, data=b'\x00' * 5), 0.0)
    assert [ws.malformed for ws in core.wheel_status] == [0, 0, 2, 0]
    assert core.unknown_frames == 1
    assert core.wheel_status[2].status is None


def test_status_4_5_and_pong_are_kept(core):
    core.handle_frame(vesc.encode_status_4(3, 41.0, 55.0, 2.5), 2.0)
    core.handle_frame(vesc.encode_status_5(3, 6 * 7 * 10, 24.2), 2.0)
    core.handle_frame(vesc.encode_pong(254, 3), 2.0)
    core.handle_frame(vesc.encode_pong(17, 4), 2.0)      # a PONG for another host
    ws = core.wheel_status[2]
    assert (ws.status_4.temp_motor, ws.status_5.v_in, ws.ponged) == (55.0, 24.2, True)
    assert not core.wheel_status[3].ponged
    # 10 mechanical turns of the left-rear wheel (direction +1).
    assert core.wheel_angle()[2] == pytest.approx(20 * math.pi)
    assert np.isnan(core.wheel_angle()[0])


def test_ping_and_brake_frames_address_every_controller(core):
    assert [(m.arbitration_id, bytes(m.data)) for _, m in core.ping_frames()] == [
        (0x1100 | i, b'\xfe') for i in (1, 2, 3, 4)]
    assert {p for _, p, _ in sent(core.brake_frames())} == {CanPacket.SET_CURRENT_BRAKE}
