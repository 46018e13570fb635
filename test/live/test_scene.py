"""The car's scene: poses, magnified gaps, wheel spin and mode colours (no middleware)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pmeds_ros.conventions import WHEELS, wheel_positions
from pmeds_ros.live import cdr
from pmeds_ros.live.scene import (BASE_FRAME, CarGeometry, CarState, MARKER_ARRAY,
                                  MODE_COLOURS, ODOM_FRAME, quaternion, SceneBuilder,
                                  SceneFeed, TF_MESSAGE, UNKNOWN_COLOUR, yaw_of)

GEOMETRY = CarGeometry()
HOVER_RPM = [-3500.0, -3500.0, 3500.0, 3500.0]


def _by(ma, ns):
    return sorted((m for m in ma.markers if m.ns == ns), key=lambda m: m.id)


def test_quaternion_and_yaw_agree():
    for yaw in (-3.0, -0.4, 0.0, 0.7, 3.1):
        assert yaw_of(*quaternion(0.0, 0.0, yaw)) == pytest.approx(yaw)
    x, y, z, w = quaternion(0.1, -0.2, 0.3)
    assert x * x + y * y + z * z + w * w == pytest.approx(1.0)


def test_gaps_are_drawn_magnified_with_true_labels_in_mm():
    builder = SceneBuilder(GEOMETRY, gap_magnification=5.0)
    gaps = [0.010, 0.011, 0.012, 0.013]
    ma = builder.markers(CarState(stamp_ns=1, gaps=gaps, heave=0.0115, rpm=HOVER_RPM,
                                  mode_name='HOVER'))
    bars = _by(ma, 'gaps')
    assert [b.scale.z for b in bars] == pytest.approx([5 * g for g in gaps])
    assert [b.pose.position.z for b in bars] == pytest.approx([2.5 * g for g in gaps])
    assert [t.text for t in _by(ma, 'gap_labels')] == ['10.0 mm', '11.0 mm', '12.0 mm',
                                                       '13.0 mm']
    # the bars stand under the wheels (odom frame, car at the origin, yaw 0)
    xy = wheel_positions(GEOMETRY.wheelbase, GEOMETRY.track)
    assert [v for b in bars for v in (b.pose.position.x, b.pose.position.y)] == \
        pytest.approx(list(xy.ravel()))
    assert all(b.header.frame_id == ODOM_FRAME for b in bars)


def test_the_car_moves_and_turns_with_odom_and_rises_with_the_magnified_heave():
    builder = SceneBuilder(GEOMETRY, gap_magnification=4.0)
    state = CarState(stamp_ns=2_000_000_000, x=3.0, y=-0.01, yaw=0.5, heave=0.012,
                     pitch=0.001, roll=-0.002, rpm=HOVER_RPM, mode_name='DRIVE')
    tf = builder.transforms(state).transforms[0]
    assert (tf.header.frame_id, tf.child_frame_id) == (ODOM_FRAME, BASE_FRAME)
    assert (tf.header.stamp.sec, tf.header.stamp.nanosec) == (2, 0)
    t, r = tf.transform.translation, tf.transform.rotation
    assert (t.x, t.y, t.z) == pytest.approx((3.0, -0.01, 0.048))
    assert yaw_of(r.x, r.y, r.z, r.w) == pytest.approx(0.5, abs=1e-4)
    ma = builder.markers(state)
    plates, lines = _by(ma, 'plate'), _by(ma, 'plate_lines')
    for plate, row_y in zip(plates, (GEOMETRY.track / 2, -GEOMETRY.track / 2)):
        assert abs(plate.pose.position.x - 3.0) <= 0.05 + 1e-9   # the plate follows the car
        assert plate.pose.position.y == row_y                     # under a row of wheels
        assert plate.scale.y == GEOMETRY.plate_width and plate.pose.position.z < 0
    assert len(plates) == len(lines) == 2 and all(len(t.points) > 20 for t in lines)
    # gap bars in odom: under the wheels of the turned, moved car
    xy = wheel_positions(GEOMETRY.wheelbase, GEOMETRY.track)
    c, s = math.cos(0.5), math.sin(0.5)
    expect = [v for x, y in xy for v in (3.0 + c * x - s * y, -0.01 + s * x + c * y)]
    bars = _by(ma, 'gaps')
    assert [v for b in bars for v in (b.pose.position.x, b.pose.position.y)] == \
        pytest.approx(expect)


@pytest.mark.parametrize('mode', [*MODE_COLOURS, 'SOMETHING_NEW', ''])
def test_the_chassis_is_coloured_by_mode(mode):
    ma = SceneBuilder(GEOMETRY).markers(CarState(mode_name=mode))
    (chassis,) = _by(ma, 'chassis')
    colour = (chassis.color.r, chassis.color.g, chassis.color.b, chassis.color.a)
    assert colour == pytest.approx(MODE_COLOURS.get(mode, UNKNOWN_COLOUR))
    (label,) = _by(ma, 'label')
    assert (mode or '?') in label.text


def test_wheels_spin_by_their_signed_rpm_scaled_and_restart_on_a_clock_jump():
    builder = SceneBuilder(GEOMETRY, spin_scale=0.01)
    builder.spin(CarState(stamp_ns=1_000_000_000, rpm=HOVER_RPM))
    angles = builder.spin(CarState(stamp_ns=1_100_000_000, rpm=HOVER_RPM)).copy()
    step = 3500 * 2 * math.pi / 60 * 0.01 * 0.1                 # rad in 0.1 s
    assert angles == pytest.approx(np.mod([-step, -step, step, step], 2 * math.pi))
    assert builder.spin(CarState(stamp_ns=5, rpm=HOVER_RPM)) == pytest.approx(angles)
    ma = builder.markers(CarState(stamp_ns=105_000_000, rpm=[1e3, math.nan, 0.0, -2e3]))
    assert [t.text for t in _by(ma, 'wheel_labels')] == ['+1000 rpm', '+0 rpm', '+0 rpm',
                                                         '-2000 rpm']
    assert len(_by(ma, 'wheels')) == len(_by(ma, 'spokes')) == len(WHEELS)


def test_non_finite_inputs_never_reach_the_scene():
    builder = SceneBuilder(GEOMETRY)
    state = CarState(stamp_ns=1, x=math.nan, y=math.inf, yaw=math.nan, heave=math.nan,
                     gaps=[math.nan, -1.0, 0.01, math.inf], rpm=[math.nan] * 4)
    markers, tf = builder.messages(state)
    ma = cdr.deserialize(markers, MARKER_ARRAY)
    for m in ma.markers:
        p = m.pose.position
        assert all(math.isfinite(v) for v in (p.x, p.y, p.z, m.scale.x, m.scale.y, m.scale.z))
        assert m.scale.z >= 0
    t = cdr.deserialize(tf, TF_MESSAGE).transforms[0].transform.translation
    assert all(math.isfinite(v) for v in (t.x, t.y, t.z))


@pytest.mark.parametrize('state', [
    CarState(stamp_ns=1, gaps=[0.010, 0.011, 0.012, 0.013], heave=0.0115, rpm=HOVER_RPM,
             mode_name='HOVER', speed=0.31),
    CarState(stamp_ns=7_000_000_123, x=-2.345, y=0.02, yaw=2.9, pitch=0.003, roll=-0.004,
             heave=0.01, rpm=[1e3, math.nan, 0.0, -2e3], mode_name='FAULT',
             faults=['height left_front: stale', 'Höhe ±'], speed=-1.5),
    CarState(stamp_ns=2_000_000_000, x=math.nan, y=math.inf, heave=math.inf,
             gaps=[math.nan, -1.0, 0.01, math.inf], mode_name='a' * 13),
])
def test_the_written_bytes_are_those_of_the_serialized_messages(state):
    # the bytes live_view and the recorder send are written field by field (scene_cdr):
    # they must be rosbags' serialization of the same messages, to the byte, or a client
    # decoding from the advertised schema reads garbage; two builders, the same history
    fast, reference = SceneBuilder(GEOMETRY), SceneBuilder(GEOMETRY)
    for stamp in (state.stamp_ns - 50_000_000, state.stamp_ns):
        state.stamp_ns = stamp
        markers, tf = fast.messages(state)
        assert markers == cdr.serialize(reference.markers(state), MARKER_ARRAY)
        assert tf == cdr.serialize(reference.transforms(state), TF_MESSAGE)
    decoded = cdr.deserialize(markers, MARKER_ARRAY)
    assert len(decoded.markers) == 2 * 2 + 2 + 3 * 4 + 2 * 4
    assert all((m.header.stamp.sec, m.header.stamp.nanosec) == divmod(state.stamp_ns, 10**9)
               for m in decoded.markers)


def _cdr(type_name, **fields):
    from rclpy.serialization import serialize_message
    from pmeds_ros.topics import message_class
    msg = message_class(type_name)()
    for path, value in fields.items():
        target = msg
        *parents, leaf = path.split('__')
        for p in parents:
            target = getattr(target, p)
        setattr(target, leaf, value)
    return serialize_message(msg)


def test_the_feed_decodes_the_latest_inputs_at_its_rate():
    feed = SceneFeed(SceneBuilder(GEOMETRY), period_ns=100_000_000)
    assert not feed.due(0)                                  # nothing in yet
    feed.take('odom', _cdr('nav_msgs/msg/Odometry', pose__pose__position__x=1.5,
                           twist__twist__linear__x=0.4))
    feed.take('gap', _cdr('pmeds_msgs/msg/GapState', left_front=0.011, heave=0.012))
    feed.take('wheel_rpm/measured', _cdr('pmeds_msgs/msg/WheelRpm', right_rear=3600.0))
    feed.take('supervisor/status', _cdr('pmeds_msgs/msg/SupervisorStatus', mode_name='HOVER',
                                        faults=['x']))
    assert feed.due(1_000_000_000) and not feed.due(1_050_000_000)
    assert feed.due(1_100_000_000) and feed.due(5)          # a clock that went back
    state = feed.state(7)
    assert (state.x, state.speed, state.gaps[0], state.heave, state.rpm[3]) == (
        1.5, 0.4, 0.011, 0.012, 3600.0)
    assert (state.mode_name, list(state.faults)) == ('HOVER', ['x'])
    feed.take('gap', b'\x00\x01\x00\x00garbage')
    assert feed.state(8).gaps is None and feed.decode_errors == 1
    markers, tf = feed.build(9)
    assert cdr.deserialize(markers, MARKER_ARRAY).markers
