"""The whole CAN path on a virtual bus: driver logic + CanBus + four emulated VESCs."""

import time
import uuid

import can
import numpy as np
import pytest

from pmeds_ros.can import vesc
from pmeds_ros.can.bus import CanBus
from pmeds_ros.can.driver import MotorDriverCore
from pmeds_ros.can.emulator import EmulatedControllers
from pmeds_ros.can.vesc import CanPacket

HOVER = [-3500.0, -3500.0, 3500.0, 3500.0]


def drive(core, bus, duration, command=None, rate=100.0):
    """Run the driver loop as the node does: drain, command, tick, send."""
    start = next_tick = time.monotonic()
    while time.monotonic() - start < duration:
        now = time.monotonic()
        for msg in bus.drain():
            core.handle_frame(msg, now)
        if command is not None:
            core.command(command, now)
        for motor, frame in core.tick(now):
            bus.send(frame, motor.wheel)
        next_tick += 1.0 / rate
        time.sleep(max(0.0, next_tick - time.monotonic()))


@pytest.fixture
def setup(tmp_path, request):
    silent = getattr(request, 'param', ())
    channel = f'loop-{uuid.uuid4().hex[:8]}'
    core = MotorDriverCore.from_params({'command_timeout_s': 0.2, 'ramp_down_rpm_per_s': 10000.0})
    bus = CanBus('virtual', channel, can_log=str(tmp_path / 'can.log'))
    emu = EmulatedControllers(channel, [m.controller_id for m in core.motors], silent=silent)
    emu.start()
    bus.open()
    core.start(time.monotonic())
    yield core, bus, emu, tmp_path / 'can.log'
    bus.close()
    emu.stop()


def test_commanded_rpm_is_reached_and_measured(setup):
    core, bus, emu, _ = setup
    for motor, frame in core.ping_frames():
        bus.send(frame, motor.wheel)
    drive(core, bus, 2.5, command=HOVER)
    now = time.monotonic()
    # The firmware's ramp (25000 ERPM/s) brings them there in ~1 s; its default speed PID
    # gains overshoot a few per cent and settle slowly.
    np.testing.assert_allclose(core.measured_rpm(now), HOVER, rtol=0.05)
    assert all(ws.ponged for ws in core.wheel_status)
    # 50 Hz STATUS from each (ages and counts loose: the test machine may be busy).
    assert np.all(core.status_age(now) < 0.5)
    assert all(ws.status_count > 30 for ws in core.wheel_status)
    # Re-sent at 100 Hz, the controllers' own 1 s timeout never tripped.
    assert all(c.timeouts == 0 for c in emu.controllers.values())
    stats = bus.stats()
    assert stats.sent > 4 * 100 and sum(stats.send_errors.values()) == 0
    assert core.unknown_frames == 0 and sum(ws.malformed for ws in core.wheel_status) == 0


@pytest.mark.parametrize('setup', [(4,)], indirect=True)
def test_a_silent_controller_is_detected(setup):
    core, bus, _, _ = setup
    drive(core, bus, 0.5, command=HOVER)
    now = time.monotonic()
    assert 'right_rear' in core.silent(now) and core.wheel_status[3].status_count == 0
    assert np.isnan(core.measured_rpm(now)[3])
    assert all(ws.status_count > 10 for ws in core.wheel_status[:3])


def test_timeout_ramps_down_then_brakes_in_the_log(setup):
    core, bus, emu, log = setup
    drive(core, bus, 0.6, command=HOVER)
    drive(core, bus, 4.0)              # no more commands: 0.2 s timeout, 10000 rpm/s ramp
    assert core.mode == 'braked' and core.timeouts == 1
    # 5 A of brake current stops the bench rotor (2.5e-3 kg m^2) from ~13000 ERPM in ~3 s.
    assert all(abs(c.erpm) < 20.0 for c in emu.controllers.values())
    bus.close()
    lines = log.read_text().splitlines()
    sent = [line for line in lines if line.endswith(' T')]
    assert len(sent) == bus.stats().sent
    frames = [can.Message(arbitration_id=int(f.split('#')[0], 16),
                          data=bytes.fromhex(f.split('#')[1]))
              for f in (line.split()[2] for line in sent)]
    to_lf = [vesc.decode(m) for m in frames if m.arbitration_id & 0xFF == 1]
    rpm_values = [f.payload.value for f in to_lf if f.packet is CanPacket.SET_RPM]
    assert rpm_values[0] == -24500.0
    # After the timeout the set-point shrinks step by step (no instant drop), then brakes.
    ramp = [v for v in rpm_values if v != -24500.0]
    assert len(ramp) >= 5 and all(b > a for a, b in zip(ramp, ramp[1:]))
    assert abs(ramp[-1]) >= 900
    packets = [f.packet for f in to_lf]
    last_rpm = len(packets) - 1 - packets[::-1].index(CanPacket.SET_RPM)
    assert set(packets[last_rpm + 1:]) == {CanPacket.SET_CURRENT_BRAKE}
    assert len(packets[last_rpm + 1:]) > 100
    assert {f.payload.value for f in to_lf[last_rpm + 1:]} == {5.0}
    # Every received line is a status frame of one of the four controllers.
    received = [line.split()[2] for line in lines if line.endswith(' R')]
    assert received and {int(r.split('#')[0], 16) & 0xFF for r in received} == {1, 2, 3, 4}
