"""Property tests: whatever commands arrive, the driver only ever sends valid frames."""

import math

from hypothesis import given, settings, strategies as st

from pmeds_ros.can import vesc
from pmeds_ros.can.driver import MotorDriverCore
from pmeds_ros.can.vesc import CanPacket

anything = st.floats(width=64) | st.integers(-10**12, 10**12)
event = st.tuples(st.floats(0.0, 2.0), st.none() | st.lists(anything, min_size=0, max_size=5))


@settings(max_examples=100, deadline=None)
@given(st.lists(event, max_size=40))
def test_any_command_sequence_gives_valid_bounded_frames(events):
    core = MotorDriverCore.from_params({'command_timeout_s': 0.5, 'ramp_down_rpm_per_s': 2000.0})
    core.start(0.0)
    now, last_accepted = 0.0, -math.inf
    for dt, command in events:
        now += dt
        if command is not None:
            accepted = core.command(command, now)
            assert accepted == (len(command) == 4 and all(
                math.isfinite(x) and abs(x) <= 6000.0 for x in command))
            last_accepted = now if accepted else last_accepted
        frames = core.tick(now)
        assert [m.controller_id for m, _ in frames] == [1, 2, 3, 4]
        for motor, msg in frames:
            f = vesc.decode(msg)
            assert f.controller_id == motor.controller_id
            if f.packet is CanPacket.SET_RPM:
                assert 900.0 <= abs(f.payload.value) <= 6000.0 * motor.pole_pairs + 0.5
            else:
                assert (f.packet, f.payload.value) == (CanPacket.SET_CURRENT_BRAKE, 5.0)
        # Never commanded after the timeout plus the time a full ramp takes.
        if now - last_accepted > 0.5 + 6000.0 / 2000.0 + 1e-9:
            assert core.mode in ('idle', 'braked')
