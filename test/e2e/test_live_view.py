"""End to end: ``bringup live_view:=true`` watched and driven by a plain Foxglove client.

One simulated car (physics_sim, gap_estimator, supervisor, in lockstep) with two live_view
servers on free ports of 127.0.0.1: bringup's, with client publishing on, and a second one
started beside it with client publishing off.  The test speaks only the Foxglove WebSocket
protocol (:mod:`foxglove_client`): everything it checks of the graph (gaps, scene, modes,
the supervisor's and physics_sim's diagnostics) comes decoded from the schemas the server
advertised.
"""

from __future__ import annotations

import math
import os
import random
import socket
import time

import pytest
from websockets.exceptions import ConnectionClosed

from foxglove_client import FoxgloveClient
from pmeds_ros.live import cdr
from pmeds_ros.live.scene import MODE_COLOURS
from rosproc import NodeProcess
from test_bringup_sim import Bringup, marked_env, marked_processes

WAIT = 60.0
TWIST_COUNTERS = ('twists_accepted', 'twists_clipped', 'twists_ignored_invalid',
                  'twists_ignored_not_levitating')


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def _connect(url: str, alive, timeout: float = WAIT) -> FoxgloveClient:
    """Connect once the server is up (a cold start first imports rclpy and the SDK)."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            return FoxgloveClient(url)
        except OSError:
            assert alive() and time.monotonic() < deadline, f'{url} never came up'
            time.sleep(0.3)


def _twist(x: float, z: float = 0.0) -> bytes:
    msg = cdr.default('geometry_msgs/msg/Twist')
    msg.linear.x, msg.angular.z = x, z
    return cdr.serialize(msg, 'geometry_msgs/msg/Twist')


def _request(type_name: str, **fields) -> bytes:
    msg = cdr.default(f'{type_name}_Request')
    for k, v in fields.items():
        setattr(msg, k, v)
    return cdr.serialize(msg, f'{type_name}_Request')


class Car:
    """The graph of one car as the Foxglove client sees it."""

    def __init__(self, client: FoxgloveClient) -> None:
        self.client = client
        self._diag_seen = 0

    def diagnostics(self) -> dict[str, dict[str, str]]:
        """Return the latest values of every diagnostic status received, by name."""
        found: dict[str, dict[str, str]] = {}
        for array in self.client.messages('/diagnostics', last=60):
            for status in array.status:
                found[status.name] = {kv.key: kv.value for kv in status.values}
        return found

    def diag(self, name: str, key: str) -> str | None:
        """Return one diagnostic value, None while it has not come."""
        return self.diagnostics().get(name, {}).get(key)

    def twists_heard(self) -> int | None:
        """Return how many Twists the supervisor took in, of any verdict (None: not yet)."""
        values = self.diagnostics().get('supervisor: supervisor', {})
        if not all(k in values for k in TWIST_COUNTERS):
            return None
        return sum(int(values[k]) for k in TWIST_COUNTERS)

    def mode(self) -> str | None:
        """Return the supervisor's latest mode name."""
        statuses = self.client.messages('/supervisor/status', last=1)
        return statuses[-1].mode_name if statuses else None

    def until(self, condition, timeout: float = WAIT) -> bool:
        """Read the server until ``condition()`` holds."""
        return self.client.pump_until(condition, timeout)


@pytest.fixture(scope='module')
def graph(tmp_path_factory):
    """bringup with live_view (client publishing on) and a second live_view (off)."""
    env = marked_env({**os.environ, 'PYTHONUNBUFFERED': '1'})
    port_on, port_off = _free_port(), _free_port()
    bringup = Bringup(['live_view:=true', f'live_port:={port_on}', 'client_publish:=true'],
                      env)
    watcher_off = NodeProcess('live_view', ['--ros-args', '-r', '__node:=live_view_off', '-p',
                                            f'port:={port_off}', '-p', 'use_sim_time:=true'],
                              env=env, cwd=str(tmp_path_factory.mktemp('live')))
    try:
        bringup.wait_started({'physics_sim', 'gap_estimator', 'supervisor', 'live_view'})
        alive = lambda: bringup.proc.poll() is None     # noqa: E731
        client = _connect(f'ws://127.0.0.1:{port_on}', alive)
        car = Car(client)
        client.subscribe('/gap', '/scene', '/tf', '/supervisor/status', '/diagnostics')
        assert car.until(lambda: car.mode() == 'IDLE' and len(client.received.get(
            '/gap', [])) > 5), bringup.output[-3000:]
        yield bringup, car, port_on, port_off, watcher_off, env
        client.close()
    finally:
        watcher_off.stop()
        bringup.kill_all()


def test_gap_and_scene_are_decoded_from_the_advertised_schemas(graph):
    bringup, car, port_on, *_ = graph
    client = car.client
    gap = client.channel('/gap')
    assert (gap['schemaName'], gap['encoding'], gap['schemaEncoding']) == (
        'pmeds_msgs/msg/GapState', 'cdr', 'ros2msg')
    assert 'float64 heave_rate' in gap['schema']
    assert client.channel('/odom')['schemaName'] == 'nav_msgs/msg/Odometry'
    assert client.channel('/scene')['schemaName'] == 'visualization_msgs/msg/MarkerArray'
    assert {'/supervisor/levitate', '/supervisor/estop'} <= set(client.services)
    assert 'time' in client.server_info['capabilities']           # sim time
    assert car.until(lambda: len(client.received.get('/scene', [])) >= 2 and
                     client.received.get('/tf'))
    # the estimate settles within its first updates: then every one is valid, near the rest gap
    assert car.until(lambda: all(g.valid and 0.002 < g.heave < 0.02
                                 for g in client.messages('/gap', last=3))), \
        client.messages('/gap', last=1)
    # each message is logged at the stamp its bytes begin with (sim time: the data's instant)
    (log_time, data), = client.received['/gap'][-1:]
    stamp = client.decode('/gap', data).header.stamp
    assert log_time == stamp.sec * 1_000_000_000 + stamp.nanosec > 0

    def by_ns() -> dict[str, list]:
        found: dict[str, list] = {}
        for m in client.messages('/scene', last=1)[0].markers:
            found.setdefault(m.ns, []).append(m)
        return found

    def idle_colour() -> bool:                 # once the (latched) status is in the scene
        (chassis,) = by_ns()['chassis']
        return (chassis.color.r, chassis.color.g, chassis.color.b) == pytest.approx(
            MODE_COLOURS['IDLE'][:3])
    assert car.until(idle_colour), by_ns()['chassis']
    markers = by_ns()
    assert len(markers['wheels']) == len(markers['gaps']) == 4
    assert all(t.text.endswith('mm') for t in markers['gap_labels'])
    assert 'IDLE' in markers['label'][0].text
    tf = client.messages('/tf', last=1)[0].transforms[0]
    assert (tf.header.frame_id, tf.child_frame_id) == ('odom', 'base_link')
    assert car.until(lambda: (client.server_time_ns or 0) > 0)       # sim time, from /clock

    def own_diagnostics_stamp() -> int | None:   # live_view's clock: sim time, kept moving
        for array in client.messages('/diagnostics', last=20)[::-1]:
            if any(s.name == 'live_view: server' for s in array.status):
                return array.header.stamp.sec * 1_000_000_000 + array.header.stamp.nanosec
        return None
    assert car.until(lambda: (own_diagnostics_stamp() or 0) > 0)   # 0: before any clock
    first = own_diagnostics_stamp()
    assert first < 3600 * 10**9                       # sim time since the start, not the wall's
    assert car.until(lambda: own_diagnostics_stamp() > first)
    assert abs(own_diagnostics_stamp() - client.server_time_ns) < 2 * 10**9


def test_a_client_twist_reaches_the_supervisor_and_services_fly_the_car(graph):
    bringup, car, port_on, port_off, watcher_off, env = graph
    client = car.client
    assert 'clientPublish' in client.server_info['capabilities']
    assert car.until(lambda: car.twists_heard() is not None)
    before = car.twists_heard()
    channel = client.advertise('/cmd_vel', 'geometry_msgs/msg/Twist')
    client.pump(0.2)
    client.publish(channel, _twist(0.3))
    client.publish(channel, _twist(math.nan))                   # refused by live_view
    assert car.until(lambda: (car.twists_heard() or 0) >= before + 1), car.diagnostics()
    assert car.until(lambda: car.diag('live_view: server', 'client twists_refused_invalid')
                     == '1'), car.diagnostics().get('live_view: server')

    # with client publishing off the same Twist is refused: the supervisor hears only the
    # next one sent through the first server
    off = _connect(f'ws://127.0.0.1:{port_off}', watcher_off.alive)
    try:
        assert 'clientPublish' not in off.server_info['capabilities']
        refused = off.advertise('/cmd_vel', 'geometry_msgs/msg/Twist')
        for _ in range(5):
            off.publish(refused, _twist(0.3))
        assert off.pump_until(lambda: any('clientPublish' in s['message']
                                          for s in off.statuses), WAIT), off.statuses
    finally:
        off.close()
    heard = car.twists_heard()
    client.publish(channel, _twist(0.2))
    assert car.until(lambda: (car.twists_heard() or 0) >= heard + 1)
    car.client.pump(2.5)                     # two more supervisor diagnostics (1 Hz sim time)
    assert car.twists_heard() == heard + 1, car.diagnostics().get('supervisor: supervisor')

    # lift-off and e-stop as service calls through the server (refused until fresh inputs)
    deadline = time.monotonic() + WAIT
    while True:
        encoding, data = client.call_service(
            '/supervisor/levitate', _request('std_srvs/srv/SetBool', data=True))
        answer = cdr.deserialize(data, 'std_srvs/srv/SetBool_Response')
        if answer.success:
            break
        assert time.monotonic() < deadline, answer.message
        client.pump(0.5)
    assert car.until(lambda: car.mode() in ('LIFTOFF', 'HOVER')), car.mode()
    encoding, data = client.call_service('/supervisor/estop',
                                         _request('std_srvs/srv/Trigger'))
    assert cdr.deserialize(data, 'std_srvs/srv/Trigger_Response').success
    assert car.until(lambda: car.mode() == 'ESTOP'), car.mode()
    assert car.until(lambda: any(
        m.ns == 'chassis' and m.color.r == pytest.approx(MODE_COLOURS['ESTOP'][0])
        for m in client.messages('/scene', last=1)[0].markers))


def _lockstep_timeouts(car: Car) -> int | None:
    value = car.diag('physics_sim: lockstep', 'timeouts')
    return None if value is None else int(value)


def test_bad_clients_neither_stop_the_server_nor_hold_up_the_control_loop(graph):
    """Garbage frames, a huge message, unknown channels, a NaN flood and 50 clients at once.

    The control loop's period is physics_sim's lockstep: it waits for the supervisor's
    command of every 5 ms instant (sim time) and counts an instant it had to give up
    (``timeouts``, after 2 s of wall time).  The count is the same before and after: no
    command was missing, however slow the machine ran meanwhile.
    """
    bringup, car, port_on, *_ = graph
    url = f'ws://127.0.0.1:{port_on}'
    assert car.until(lambda: _lockstep_timeouts(car) is not None), car.diagnostics()
    timeouts = _lockstep_timeouts(car)
    refused_before = int(car.diag('live_view: server', 'client twists_refused_invalid'))
    rng = random.Random(20)
    bad = FoxgloveClient(url)
    try:
        for _ in range(50):                                     # garbage, both kinds
            bad.ws.send(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 64))))
            bad.ws.send(''.join(chr(rng.randrange(32, 127)) for _ in range(40)))
        bad.send_json({'op': 'subscribe', 'subscriptions': [
            {'id': i, 'channelId': 10_000 + i} for i in range(200)]})
        bad.send_json({'op': 'unsubscribe', 'subscriptionIds': list(range(500, 600))})
        bad.send_json({'op': 'nonsense', 'x': [1] * 1000})
        channel = bad.advertise('/cmd_vel', 'geometry_msgs/msg/Twist')
        nan_sent = 0
        for i in range(500):                                   # a NaN flood, all refused
            bad.publish(channel, _twist(math.nan if i % 2 else math.inf, 0.1))
            nan_sent += 1
        bad.pump(0.5)
        assert any('Unknown channel' in s['message'] for s in bad.statuses), bad.statuses[:5]
    finally:
        bad.close()
    huge = FoxgloveClient(url)
    try:
        huge.ws.send(b'\x01' + b'\x00' * (48 * 2 ** 20))       # 48 MB on no channel
        huge.pump(1.0)
    except (OSError, ConnectionClosed):
        pass                                                   # the server may drop it
    finally:
        huge.close()
    crowd = []
    try:
        for _ in range(50):                             # 50 at once, none reading (slow)
            c = FoxgloveClient(url, max_queue=4)
            c.send_json({'op': 'subscribe', 'subscriptions': [
                {'id': cid, 'channelId': cid} for cid in list(c.channels) or range(1, 19)]})
            crowd.append(c)
            car.client.pump(0.01)
        car.client.pump(2.0)
    finally:
        for c in crowd:                                 # gone without a word, as a crash
            c.drop()

    # the server still serves a new client, and refused every non-finite Twist
    fresh = FoxgloveClient(url)
    try:
        fresh.subscribe('/gap')
        assert fresh.pump_until(lambda: len(fresh.received.get('/gap', [])) >= 5, WAIT)
    finally:
        fresh.close()
    assert car.until(lambda: int(car.diag('live_view: server', 'client twists_refused_invalid')
                                 or 0) >= refused_before + nan_sent), \
        car.diagnostics().get('live_view: server')
    assert int(car.diag('live_view: server', 'client twists_refused_invalid')) == \
        refused_before + nan_sent
    sim_before = car.client.server_time_ns
    assert car.until(lambda: (car.client.server_time_ns or 0) > sim_before + 2e9)
    assert _lockstep_timeouts(car) == timeouts, car.diagnostics().get('physics_sim: lockstep')
    assert 'wheel_rpm/command' in car.diag('physics_sim: lockstep', 'participants')
    assert bringup.proc.poll() is None and 'exited' not in bringup.output, bringup.output


def test_ctrl_c_stops_live_view_cleanly(graph):
    bringup, car, port_on, port_off, watcher_off, env = graph
    pids = bringup.pids()
    bringup.ctrl_c()
    assert bringup.wait(WAIT) == 0, bringup.output[-3000:]
    assert f'live_view (pid {pids["live_view"]}) exited with code 0' in bringup.output
    assert 'serving 16 topics and 2 services on ws://127.0.0.1:' in bringup.output
    assert 'Traceback' not in bringup.output, bringup.output[-5000:]
    print('\n'.join(line.rstrip() for line in bringup.lines if '[live_view]' in line))
    assert watcher_off.stop() == 0, watcher_off.output
    assert marked_processes(env) == []
