"""The live server and client screening without middleware: a real foxglove-sdk server on a
free port of 127.0.0.1 and a plain WebSocket client speaking the Foxglove protocol."""

from __future__ import annotations

import json
import math

import pytest

from foxglove_client import FoxgloveClient
from pmeds_ros.live import cdr
from pmeds_ros.live.channels import ClientTwists, decode_twist, served_topics
from pmeds_ros.live.server import LiveServer, ServiceSpec
from pmeds_ros.topics import CONTRACT_TOPICS


def _twist(x: float, z: float) -> bytes:
    msg = cdr.default('geometry_msgs/msg/Twist')
    msg.linear.x, msg.angular.z = x, z
    return cdr.serialize(msg, 'geometry_msgs/msg/Twist')


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def test_client_twists_only_on_cmd_vel_finite_and_rate_limited():
    got, clock = [], Clock()
    gate = ClientTwists('/car1/cmd_vel', lambda x, z: got.append((x, z)), max_rate_hz=2.0,
                        clock=clock)
    assert 'only' in gate.advertise(1, 1, '/cmd_vel', 'cdr', 'geometry_msgs/msg/Twist')
    assert 'takes' in gate.advertise(1, 2, '/car1/cmd_vel', 'cdr', 'std_msgs/msg/String')
    assert 'encoding' in gate.advertise(1, 3, '/car1/cmd_vel', 'protobuf', 'geometry_msgs/Twist')
    assert gate.advertise(1, 4, 'car1/cmd_vel', 'cdr', 'geometry_msgs/msg/Twist') is None
    assert gate.advertise(2, 4, '/car1/cmd_vel', 'json', 'geometry_msgs/Twist') is None
    assert gate.message(1, 4, _twist(0.3, -0.1))
    assert gate.message(2, 4, json.dumps({'linear': {'x': 0.2}, 'angular': {'z': 0.0}}).encode())
    assert not gate.message(1, 4, _twist(0.3, 0.0))                  # over 2 per second
    clock.t = 1.0
    for bad in (_twist(math.nan, 0.0), _twist(0.0, math.inf), b'\x00\x01\x00\x00', b'junk'):
        assert not gate.message(1, 4, bad)
    assert not gate.message(2, 4, b'{"linear": 1}')
    assert not gate.message(1, 2, _twist(0.1, 0.1))                  # a refused channel
    gate.forget_client(2)
    assert not gate.message(2, 4, _twist(0.1, 0.1))
    assert gate.message(1, 4, _twist(-0.5, 0.25))
    assert got == [(0.3, -0.1), (0.2, 0.0), (-0.5, 0.25)]
    c = gate.counts
    assert (c.twists_forwarded, c.twists_refused_invalid, c.twists_refused_rate,
            c.channels_refused, c.messages_unknown_channel) == (3, 5, 1, 3, 2)


def test_decode_twist_refuses_other_encodings():
    with pytest.raises(ValueError, match='encoding'):
        decode_twist('protobuf', b'')
    assert decode_twist('json', b'{"linear": {"x": 1}, "angular": {"z": -2}}') == (1.0, -2.0)


@pytest.fixture
def server():
    calls, twists = [], []
    gate = ClientTwists('/cmd_vel', lambda x, z: twists.append((x, z)))

    def call(name, type_name, data):
        calls.append((name, type_name, data))
        return True, f'{name} {data}'
    srv = LiveServer(served_topics(lambda t: '/' + t), gate,
                     [ServiceSpec('/supervisor/levitate', 'std_srvs/srv/SetBool'),
                      ServiceSpec('/supervisor/estop', 'std_srvs/srv/Trigger')], call,
                     port=0, client_publish=True, sim_time=True)
    srv.calls, srv.forwarded = calls, twists
    yield srv
    srv.stop()


def test_every_topic_is_served_with_its_ros2msg_schema_and_data_is_decoded(server):
    client = FoxgloveClient(server.url)
    try:
        assert client.ws.subprotocol == 'foxglove.sdk.v1'
        assert set(client.server_info['capabilities']) >= {'clientPublish', 'services', 'time'}
        assert client.pump_until(lambda: len(client.channels) == len(server.channels), 10.0)
        for name, type_name in CONTRACT_TOPICS.items():
            c = client.channel('/' + name)
            assert (c['schemaName'], c['encoding'], c['schemaEncoding']) == (
                type_name, 'cdr', 'ros2msg')
        client.subscribe('/gap', '/scene')
        assert client.pump_until(lambda: server.wanted() == {'/gap', '/scene'}, 10.0)
        from pmeds_msgs.msg import GapState
        from rclpy.serialization import serialize_message
        server.log('/gap', serialize_message(GapState(heave=0.0123, valid=True)), 42)
        server.log('/odom', b'not sent: nobody listens', 43)
        assert client.pump_until(lambda: client.received.get('/gap'), 10.0)
        (log_time, _), = client.received['/gap']
        assert log_time == 42 and client.messages('/gap')[0].heave == 0.0123
        assert '/odom' not in client.received
        server.broadcast_time(7_000_000_000)
        assert client.pump_until(lambda: client.server_time_ns == 7_000_000_000, 10.0)
    finally:
        client.close()


def test_a_client_publishes_twists_and_calls_services(server):
    client = FoxgloveClient(server.url)
    try:
        cid = client.advertise('/cmd_vel', 'geometry_msgs/msg/Twist')
        bad = client.advertise('/wheel_rpm/command', 'pmeds_msgs/msg/WheelRpm')
        client.pump(0.3)
        client.publish(cid, _twist(0.4, 0.1))
        client.publish(cid, _twist(math.nan, 0.1))
        client.publish(bad, b'\x00\x01\x00\x00' + b'\x00' * 40)
        assert client.pump_until(lambda: server.forwarded and any(
            'refused' in s['message'] for s in client.statuses), 10.0), client.statuses
        request = cdr.default('std_srvs/srv/SetBool_Request')
        request.data = True
        encoding, data = client.call_service(
            '/supervisor/levitate', cdr.serialize(request, 'std_srvs/srv/SetBool_Request'))
        answer = cdr.deserialize(data, 'std_srvs/srv/SetBool_Response')
        assert encoding == 'cdr' and answer.success and answer.message == \
            '/supervisor/levitate True'
        encoding, data = client.call_service('/supervisor/estop', cdr.serialize(
            cdr.default('std_srvs/srv/Trigger_Request'), 'std_srvs/srv/Trigger_Request'))
        assert cdr.deserialize(data, 'std_srvs/srv/Trigger_Response').message == \
            '/supervisor/estop None'
        assert client.call_service('/supervisor/estop', b'{}', encoding='json') is None
        assert client.call_service('/supervisor/levitate', b'\x00\x01') is None
        assert any('bad request' in m for m in client.service_failures.values())
    finally:
        client.close()
    assert server.forwarded == [(0.4, 0.1)]
    assert server.calls == [('/supervisor/levitate', 'std_srvs/srv/SetBool', True),
                            ('/supervisor/estop', 'std_srvs/srv/Trigger', None)]
    counts = server.twists.counts
    assert (counts.twists_forwarded, counts.twists_refused_invalid, counts.channels_refused) \
        == (1, 1, 1)


def test_without_client_publishing_no_twist_gets_through():
    twists = []
    srv = LiveServer(served_topics(lambda t: '/' + t),
                     ClientTwists('/cmd_vel', lambda x, z: twists.append((x, z))), [],
                     lambda *a: (False, ''), port=0, client_publish=False)
    try:
        client = FoxgloveClient(srv.url)
        assert 'clientPublish' not in client.server_info['capabilities']
        cid = client.advertise('/cmd_vel', 'geometry_msgs/msg/Twist')
        client.publish(cid, _twist(0.4, 0.0))
        assert client.pump_until(lambda: len(client.statuses) >= 2, 10.0), client.statuses
        assert any('clientPublish' in s['message'] for s in client.statuses)
        client.close()
    finally:
        srv.stop()
    assert twists == []


def test_a_port_in_use_is_a_clear_error(server):
    with pytest.raises(RuntimeError, match=f'{server.port}'):
        LiveServer([], ClientTwists('/cmd_vel', print), [], print, port=server.port)
