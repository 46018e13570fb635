"""live_view: the car's graph served live to the Foxglove app, with the car as a 3D scene.

A thin node around :class:`pmeds_ros.live.server.LiveServer` (foxglove-sdk's WebSocket
server): every contract topic with its ROS 2 message definition and CDR bytes as
``foxglove_bridge`` serves them, the scene of :mod:`pmeds_ros.live.scene` on ``scene`` and
``tf``, the supervisor's ``levitate`` and ``estop`` services, and (``client_publish``) a
client's Twists on ``cmd_vel``.  It subscribes on DDS only to the topics some client watches
(raw: the bytes go out as they came, in a burst every :data:`INBOX_PERIOD_S`), and never
takes part in the lockstep: a viewer holds up nothing.

Those subscriptions belong to a second node of the process, ``<name>_taps``, that no executor
spins: the inbox timer drains them every :data:`INBOX_PERIOD_S`.  Through the executor each of
the graph's ~1,500 messages a second was an event of its own, returning to the spin loop;
drained, they cost a take each (docs/performance.md, live_view).

The SDK calls back from its own threads; what must happen on ROS (publish a Twist, call a
service, change subscriptions) is queued and done by a wall-clock timer of the node's own.
"""

from __future__ import annotations

from collections import deque
import logging
import re
import struct
import threading
import time
from typing import Any, Callable

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription
from rclpy.time import Time
from std_srvs.srv import SetBool, Trigger

from pmeds_ros import topics
from pmeds_ros.live.cdr import STAMP_BE, STAMP_LE
from pmeds_ros.live.channels import ClientTwists, served_topics
from pmeds_ros.live.definitions import leading_stamp
from pmeds_ros.live.params import LIVE_VIEW_PARAMS
from pmeds_ros.live.scene import CarGeometry, SCENE_INPUTS, SceneBuilder, SceneFeed
from pmeds_ros.live.server import LiveServer, ServiceSpec
from pmeds_ros.nodes.common import (check_on_set, COMMAND_QOS, declare_specs, diagnostic_array,
                                    diagnostic_status, LATCHED_QOS, OK, spin_node, WARN)
from pmeds_ros.topics import message_class

#: Wall seconds between runs of the queue of work the SDK's threads hand over, and between
#: two drains of the messages that came in from DDS (:meth:`LiveView._drain`).
INBOX_PERIOD_S = 0.02
#: Messages a tap holds between two drains: a 200 Hz topic fills it in 0.3 s (a node held
#: off that long by a busy machine loses the oldest, as a viewer should).
TAP_DEPTH = 64
#: A viewer's subscriptions: best effort matches every publisher and never holds one back.
VIEW_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=TAP_DEPTH,
                      reliability=ReliabilityPolicy.BEST_EFFORT)
#: The latched status: a viewer that subscribes late still gets the current mode.
VIEW_LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=TAP_DEPTH,
                              reliability=LATCHED_QOS.reliability,
                              durability=LATCHED_QOS.durability)
SERVICES = {topics.LEVITATE_SERVICE: 'std_srvs/srv/SetBool',
            topics.ESTOP_SERVICE: 'std_srvs/srv/Trigger'}
#: The SDK's Python loggers (it logs through Python's logging).
SDK_LOGGERS = ('foxglove_py', 'foxglove')


class SdkLog(logging.Handler):
    """The SDK's log lines into the node's log, each kind at most once per ``period_s``.

    The SDK logs every message it fails to send: a client gone without a goodbye made 1,800
    lines of one kind in a second.  A kind is the line with its numbers (addresses, ports)
    taken out; the next line of a kind says how many were held back.
    """

    #: Kinds remembered at most (then forgotten at once): bounded memory whatever is logged.
    MAX_KINDS = 1000

    def __init__(self, logger: Any, period_s: float = 5.0) -> None:
        super().__init__(logging.INFO)
        self.logger, self.period_s = logger, period_s
        self._last: dict[str, tuple[float, int]] = {}     # kind -> (when said, held back)

    def emit(self, record: logging.LogRecord) -> None:
        """Say a line of the SDK's, unless its kind was said within the period."""
        text = record.getMessage()
        kind = re.sub(r'\d+', '#', text)[:80]
        now = time.monotonic()
        if len(self._last) >= self.MAX_KINDS:     # a client's garbage quoted in each line
            self._last.clear()
        said, held = self._last.get(kind, (-1e9, 0))
        if now - said < self.period_s:
            self._last[kind] = (said, held + 1)
            return
        self._last[kind] = (now, 0)
        line = f'foxglove-sdk: {text}' + (f' ({held} more like it held back)' if held else '')
        # one call site per severity: rclpy refuses a call site that changes its severity
        if record.levelno >= logging.ERROR:
            self.logger.error(line)
        elif record.levelno >= logging.WARNING:
            self.logger.warning(line)
        else:
            self.logger.info(line)


class LiveView(Node):
    """Serve the graph and the scene over the Foxglove WebSocket protocol."""

    def __init__(self, **kwargs: Any) -> None:
        """Declare parameters, start the server, wire publishers, clients and timers."""
        super().__init__('live_view', **kwargs)
        self.values = declare_specs(self, LIVE_VIEW_PARAMS)
        check_on_set(self, LIVE_VIEW_PARAMS, self._apply_parameters)
        self.sdk_log = SdkLog(self.get_logger())
        for name in SDK_LOGGERS:
            sdk = logging.getLogger(name)
            sdk.addHandler(self.sdk_log)
            sdk.setLevel(logging.INFO)
            sdk.propagate = False
        self.on_sim_time = bool(self.get_parameter('use_sim_time').value)
        self.wall = Clock(clock_type=ClockType.STEADY_TIME)

        self.specs = {c.topic: c for c in served_topics(self.resolve_topic_name)}
        self.scene_topic = self.resolve_topic_name(topics.SCENE)
        self.tf_topic = self.resolve_topic_name(topics.SCENE_TF)
        self.scene_inputs = {self.resolve_topic_name(t): t for t in SCENE_INPUTS}
        self.clock_topic = self.resolve_topic_name(topics.CLOCK)
        self.graph_ns = [0]                 # on sim time: the latest /clock stamp, ns
        if self.on_sim_time:
            self._drop_rclpy_clock_subscription()
        self.feed = SceneFeed(SceneBuilder(CarGeometry.from_params(self.values),
                                           self.values['gap_magnification'],
                                           self.values['spin_scale']), period_ns=0)

        self.cmd_vel_pub = self.create_publisher(Twist, topics.CMD_VEL, COMMAND_QOS)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS,
                                                     COMMAND_QOS)
        self.service_clients = {
            self.resolve_topic_name(topics.LEVITATE_SERVICE): self.create_client(
                SetBool, topics.LEVITATE_SERVICE),
            self.resolve_topic_name(topics.ESTOP_SERVICE): self.create_client(
                Trigger, topics.ESTOP_SERVICE)}

        self.inbox: deque[Callable[[], None]] = deque()
        self._pending: list[tuple[Any, threading.Event, dict, float, Any]] = []
        self._demand_changed = threading.Event()
        # never spun: its subscriptions are drained by the inbox timer (_drain)
        self.taps = Node(f'{self.get_name()}_taps', context=self.context,
                         namespace=self.get_namespace(), use_global_arguments=False,
                         enable_rosout=False, start_parameter_services=False)
        self.subs: dict[str, Subscription] = {}      # each one's callback is its forwarder
        self.forwarded = 0
        self.scenes = 0
        self._told_time = 0
        self.twists = ClientTwists(self.resolve_topic_name(topics.CMD_VEL), self._queue_twist,
                                   max_rate_hz=self.values['client_twist_rate_hz'])
        try:
            self.server = LiveServer(
                self.specs.values(), self.twists,
                [ServiceSpec(self.resolve_topic_name(n), t) for n, t in SERVICES.items()],
                self._call_service, on_demand=self._demand_changed.set,
                host=self.values['address'], port=self.values['port'],
                name=f'pmeds_ros {self.get_fully_qualified_name()}',
                client_publish=self.values['client_publish'], sim_time=self.on_sim_time)
        except RuntimeError as err:
            raise OSError(f'live_view: {err}') from err

        if self.on_sim_time:
            self._subscribe_wanted()        # the clock, from the start
        self.create_timer(INBOX_PERIOD_S, self._run_inbox, clock=self.wall)
        self.create_timer(1.0 / self.values['scene_rate_hz'], self._publish_scene,
                          clock=self.wall)
        self.create_timer(1.0 / self.values['diagnostics_rate_hz'], self._publish_diagnostics,
                          clock=self.wall)
        publish = 'on' if self.values['client_publish'] else 'off'
        self.get_logger().info(
            f'serving {len(self.specs)} topics and {len(SERVICES)} services on '
            f'{self.server.url} (client publishing {publish})')

    def _apply_parameters(self, changed: dict[str, Any]) -> str | None:
        builder = self.feed.builder
        builder.magnification = changed.get('gap_magnification', builder.magnification)
        builder.spin_scale = changed.get('spin_scale', builder.spin_scale)
        return None

    # -- from the SDK's threads ------------------------------------------------------------
    def _queue_twist(self, linear_x: float, angular_z: float) -> None:
        msg = Twist()
        msg.linear.x, msg.angular.z = linear_x, angular_z
        self.inbox.append(lambda: self.cmd_vel_pub.publish(msg))

    def _call_service(self, name: str, type_name: str, data: bool | None) -> tuple[bool, str]:
        """Ask the supervisor on the node's thread; wait for its answer (a client's call)."""
        done, result = threading.Event(), {}

        def send() -> None:
            client = self.service_clients[name]
            if not client.service_is_ready():
                result['answer'] = (False, f'{name} is not available (no supervisor?)')
                done.set()
                return
            request = SetBool.Request(data=bool(data)) if data is not None else \
                Trigger.Request()
            self._pending.append((client.call_async(request), done, result,
                                  time.monotonic() + self.values['service_timeout_s'], client))
        self.inbox.append(send)
        if not done.wait(self.values['service_timeout_s']):
            return False, f'{name}: no answer in {self.values["service_timeout_s"]} s'
        return result['answer']

    # -- on the node's thread ---------------------------------------------------------------
    def _drain(self) -> None:
        """Hand what each tap holds to the SDK (at most :data:`TAP_DEPTH`: a flood waits).

        One message at a time, each woke the SDK's sending thread for itself (1,800 wake-ups
        a second); in a burst it sends them all at one wake-up.  A viewer sees the data at
        most :data:`INBOX_PERIOD_S` later.
        """
        taken_now = 0
        for sub in self.subs.values():
            forward, handle, msg_type = sub.callback, sub.handle, sub.msg_type
            with handle:
                for _ in range(TAP_DEPTH):
                    taken = handle.take_message(msg_type, True)
                    if taken is None:
                        break
                    forward(taken[0])
                    taken_now += 1
        self.forwarded += taken_now

    def _run_inbox(self) -> None:
        self._drain()
        for _ in range(len(self.inbox)):
            self.inbox.popleft()()
        now = time.monotonic()
        for entry in [p for p in self._pending if p[0].done() or p[3] < now]:
            future, done, result, _, client = entry
            self._pending.remove(entry)
            if future.done():
                answer = future.result()
                result['answer'] = (bool(answer.success), str(answer.message))
                done.set()
            else:                       # the caller has given up on it (service_timeout_s)
                client.remove_pending_request(future)
        if self._demand_changed.is_set():
            self._demand_changed.clear()
            self._subscribe_wanted()
        if self.on_sim_time:
            now = self.graph_ns[0]
            if now > 0 and now != self._told_time:      # 0: no clock message yet
                self.get_clock().set_ros_time_override(
                    Time(nanoseconds=now, clock_type=ClockType.ROS_TIME))
                self.server.broadcast_time(now)
                self._told_time = now

    def _drop_rclpy_clock_subscription(self) -> None:
        """On sim time, follow the clock from live_view's own raw subscription, not rclpy's.

        rclpy's time source takes every clock message as a Python message object and moves
        the node's clock with it: at the graph's 200 Hz that cost live_view 2.5-4 % of a core
        with no client at all (docs/performance.md, live_view).  Its subscription is
        destroyed; the raw one (:meth:`_forwarder`) reads the stamp from the bytes, and each
        run of the inbox sets the node's clock (still on ROS time) from it.
        """
        for sub in list(self.subscriptions):
            if sub.topic_name == self.clock_topic:     # nothing else is subscribed yet
                self.destroy_subscription(sub)

    def _subscribe_wanted(self) -> None:
        """Subscribe to what clients watch (the scene's inputs for the scene), drop the rest."""
        wanted = self.server.wanted()
        if wanted & {self.scene_topic, self.tf_topic}:
            wanted |= set(self.scene_inputs)
        if self.on_sim_time:
            wanted.add(self.clock_topic)    # the node's own time (broadcast to the clients)
        wanted &= {t for t, c in self.specs.items() if c.contract_name in topics.CONTRACT_TOPICS}
        for topic in set(self.subs) - wanted:
            self.taps.destroy_subscription(self.subs.pop(topic))
        for topic in sorted(wanted - set(self.subs)):
            spec = self.specs[topic]
            qos = VIEW_LATCHED_QOS if spec.contract_name == topics.SUPERVISOR_STATUS else VIEW_QOS
            self.subs[topic] = self.taps.create_subscription(
                message_class(spec.type_name), topic, self._forwarder(topic), qos, raw=True)
        self.get_logger().debug(f'subscribed to {sorted(self.subs)}')

    def _forwarder(self, topic: str) -> Callable[[bytes], None]:
        """Return what takes one topic's raw message: its bytes to the server as they came.

        A message that begins with a stamp (a header, a clock: every contract topic but
        cmd_vel) is logged at that stamp, read from the bytes: on sim time that is the instant
        the data is of, and reading it costs less than the clock; the rest at the node's clock.
        This runs for every message of every watched topic (some 1,500 a second), so it
        looks nothing up and hands the bytes on in the drain's burst (:meth:`_drain`).
        """
        log = self.server.sender(topic)
        latest = self.feed.latest
        key = self.scene_inputs.get(topic)
        if not leading_stamp(self.specs[topic].type_name):
            clock = self.get_clock()

            def forward_now(data: bytes) -> None:
                log(data, clock.now().nanoseconds)
            return forward_now
        little, big = STAMP_LE.unpack_from, STAMP_BE.unpack_from
        if topic == self.clock_topic:
            graph = self.graph_ns

            def forward_clock(data: bytes) -> None:
                try:
                    sec, nanosec = (little if data[1] else big)(data, 4)
                except (IndexError, struct.error):
                    return
                if sec >= 0:
                    graph[0] = sec * 1_000_000_000 + nanosec
                    log(data, graph[0])
            return forward_clock

        def forward(data: bytes) -> None:
            try:
                sec, nanosec = (little if data[1] else big)(data, 4)
            except (IndexError, struct.error):     # too short to hold a stamp
                sec = nanosec = 0
            log(data, sec * 1_000_000_000 + nanosec if sec >= 0 else 0)
            if key is not None:
                latest[key] = data
        return forward

    def _publish_scene(self) -> None:
        if not self.feed.latest or not (self.scene_topic in self.server.wanted()
                                        or self.tf_topic in self.server.wanted()):
            return
        now = self.get_clock().now().nanoseconds
        markers, tf = self.feed.build(now)
        self.server.log(self.scene_topic, markers, now)
        self.server.log(self.tf_topic, tf, now)
        self.scenes += 1

    def _publish_diagnostics(self) -> None:
        counts = self.twists.counts
        values = {'url': self.server.url, 'client_publish': self.values['client_publish'],
                  'topics watched': len(self.server.wanted()), 'subscriptions': len(self.subs),
                  'messages forwarded': self.forwarded, 'scenes': self.scenes,
                  'service calls': self.server.service_calls,
                  'service calls refused': self.server.service_failures,
                  'scene inputs not decoded': self.feed.decode_errors, **counts.as_dict()}
        refused = counts.twists_refused_invalid + counts.twists_refused_rate + \
            counts.channels_refused
        level, text = (WARN, f'refused {refused} client publications') if refused else \
            (OK, 'serving')
        status = diagnostic_status(f'{self.get_name()}: server', level, text, values)
        self.diagnostics_pub.publish(diagnostic_array(self, [status]))

    def destroy_node(self) -> None:
        """Stop the server before the node goes (clients see the connection close)."""
        server = getattr(self, 'server', None)
        if server is not None:
            server.stop()
            self.server = None
            self.get_logger().info(f'stopped serving: {self.forwarded} messages forwarded')
        for name in SDK_LOGGERS:
            logging.getLogger(name).removeHandler(self.sdk_log)
        taps = getattr(self, 'taps', None)
        if taps is not None:
            taps.destroy_node()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Run live_view until Ctrl-C or SIGTERM."""
    return spin_node(LiveView, args)


if __name__ == '__main__':
    raise SystemExit(main())
