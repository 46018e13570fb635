"""ros2msg definitions from the installed .msg files, and CDR through rosbags (no middleware)."""

from __future__ import annotations

import pytest

from pmeds_ros.live import cdr
from pmeds_ros.live.definitions import (DefinitionError, field_types, leading_stamp,
                                        message_definition, SEPARATOR)
from pmeds_ros.topics import CONTRACT_TOPICS


def test_field_types_skip_comments_constants_primitives_and_bounds():
    text = ('# a comment naming geometry_msgs/Point\nuint8 IDLE=0\nstring FOO = "a#b"\n'
            'std_msgs/Header header\nVector3[] linear  # same package\nfloat64[4] x\n'
            'string<=8 name\ngeometry_msgs/msg/Pose[<=3] poses\nVector3 again\n')
    assert field_types(text, 'geometry_msgs') == [
        'std_msgs/msg/Header', 'geometry_msgs/msg/Vector3', 'geometry_msgs/msg/Pose']


def test_a_definition_is_the_file_then_each_dependency_once_after_a_separator():
    files = {'a/msg/Top': 'b/Mid m\nb/Mid again\nLeaf l\n', 'b/msg/Mid': 'a/Leaf x\n',
             'a/msg/Leaf': 'float64 v\n'}
    text = message_definition('a/Top', read=files.get)
    assert text == (f'b/Mid m\nb/Mid again\nLeaf l\n{SEPARATOR}\nMSG: b/Mid\na/Leaf x\n'
                    f'{SEPARATOR}\nMSG: a/Leaf\nfloat64 v\n')
    with pytest.raises(DefinitionError, match='c/msg/Gone'):
        message_definition('a/Top', read={'a/msg/Top': 'c/Gone g\n'}.get)


@pytest.mark.parametrize('type_name', sorted(set(CONTRACT_TOPICS.values())))
def test_every_contract_type_has_a_definition_its_schema_decodes(type_name):
    """The schema alone (what a Foxglove client gets) decodes the bytes rclpy sends."""
    from rclpy.serialization import serialize_message
    from pmeds_ros.topics import message_class
    text = message_definition(type_name)
    assert 'builtin_interfaces/Time' in text or type_name.endswith('Twist')
    msg = message_class(type_name)()
    decoded = cdr.deserialize(serialize_message(msg), type_name,
                              cdr.schema_typestore(type_name, text))
    assert decoded.__msgtype__ == type_name


def test_scene_types_have_ros2_definitions_without_ros1_time():
    for type_name in ('visualization_msgs/msg/MarkerArray', 'tf2_msgs/msg/TFMessage'):
        text = message_definition(type_name)
        assert not any(line.startswith(('time ', 'duration ')) for line in text.splitlines())
        cdr.schema_typestore(type_name, text)


def test_odometry_round_trip_from_rclpy_bytes():
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message
    msg = Odometry()
    msg.pose.pose.position.x = 1.25
    msg.twist.twist.angular.z = -0.5
    msg.header.frame_id = 'odom'
    store = cdr.schema_typestore('nav_msgs/msg/Odometry',
                                 message_definition('nav_msgs/msg/Odometry'))
    back = cdr.deserialize(serialize_message(msg), 'nav_msgs/msg/Odometry', store)
    assert (back.pose.pose.position.x, back.twist.twist.angular.z, back.header.frame_id) == \
        (1.25, -0.5, 'odom')


def test_service_parts_encode_as_rclpy_decodes_them():
    from rclpy.serialization import deserialize_message
    from std_srvs.srv import SetBool
    request = cdr.default('std_srvs/srv/SetBool_Request')
    request.data = True
    assert deserialize_message(cdr.serialize(request, 'std_srvs/srv/SetBool_Request'),
                               SetBool.Request).data is True
    response = cdr.default('std_srvs/srv/SetBool_Response')
    response.success, response.message = True, 'lifting off'
    back = deserialize_message(cdr.serialize(response, 'std_srvs/srv/SetBool_Response'),
                               SetBool.Response)
    assert back.success and back.message == 'lifting off'


@pytest.mark.parametrize('data', [b'', b'\x00\x01\x00\x00', b'\xff' * 3, b'\x00\x01\x00\x00\x01'])
def test_bytes_that_are_not_the_type_raise_value_error(data):
    with pytest.raises(ValueError):
        cdr.deserialize(data, 'geometry_msgs/msg/Twist')


def test_stamps_are_read_from_the_bytes_of_stamped_types_only():
    from rclpy.serialization import serialize_message
    from pmeds_msgs.msg import GapState
    from rosgraph_msgs.msg import Clock
    stamped = {name: leading_stamp(t) for name, t in CONTRACT_TOPICS.items()}
    assert not stamped['cmd_vel'] and all(v for k, v in stamped.items() if k != 'cmd_vel')
    gap = GapState()
    gap.header.stamp.sec, gap.header.stamp.nanosec = 12, 345
    assert cdr.stamp_ns(serialize_message(gap)) == 12_000_000_345
    clock = Clock()
    clock.clock.sec = -3                                       # before the epoch: not a time
    assert cdr.stamp_ns(serialize_message(clock)) == 0 and cdr.stamp_ns(b'\x00\x01') == 0
