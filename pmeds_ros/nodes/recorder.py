"""recorder: writes chosen topics into a rosbag2 bag (MCAP by default) with the rosbags library.

Subscriptions are raw, so each message is stored exactly as it arrived (CDR bytes); the bag
carries the message definitions of our own pmeds_msgs types so any rosbag2 tool can read it.
SIGINT/SIGTERM close the bag cleanly.  Topics of the contract that nobody publishes simply do
not appear in the bag.  With ``scene`` (the default) it also writes the car's 3D scene
(``scene``, ``tf``: :mod:`pmeds_ros.live.scene`, as ``live_view`` draws it) from the latest
odom, gap, measured rpm and status, at ``scene_rate_hz`` of its clock, so that a recorded
run opened in Foxglove shows the car.
"""

from __future__ import annotations

from datetime import datetime
from pathlib import Path
import time

from diagnostic_msgs.msg import DiagnosticArray
from pmeds_msgs.msg import LockstepAck
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg

from pmeds_ros.bag.types import typestore
from pmeds_ros.bag.writer import SplitBagWriter, STORAGES
from pmeds_ros.live.params import RECORDER_SCENE_PARAMS
from pmeds_ros.live.scene import (CarGeometry, MARKER_ARRAY, SCENE_INPUTS, SceneBuilder,
                                  SceneFeed, TF_MESSAGE)
from pmeds_ros.nodes.common import (COMMAND_QOS, declare_specs, diagnostic_array,
                                    diagnostic_status, LATCHED_QOS, LOCKSTEP_QOS,
                                    LockstepReady, OK,
                                    SENSOR_QOS, spin_node, stamp_ns, WARN)
from pmeds_ros.params import ParamSpec, view_type
from pmeds_ros.topics import (CONTRACT_TOPICS, DIAGNOSTICS, LOCKSTEP, message_class, SCENE,
                              SCENE_TF, SUPERVISOR_STATUS)

RECORDER_PARAMS = (
    ParamSpec('output', '', 'bag folder to create (refused if it exists); empty: '
              'pmeds_<date>_<time> in the working directory', read_only=True),
    ParamSpec('storage', 'mcap', 'rosbag2 storage format', choices=tuple(STORAGES),
              read_only=True),
    ParamSpec('max_bag_size', 0, 'split into a new file after this many bytes (0: never)',
              min=0, max=2**40, read_only=True),
    ParamSpec('max_bag_duration', 0.0, 'split into a new file after this many seconds '
              '(0: never)', min=0.0, max=86400.0, read_only=True),
    ParamSpec('discovery_period_s', 1.0, 'seconds between looks at the graph for the types of '
              'requested topics that are not in the contract', min=0.05, max=60.0,
              old_names=('discovery_period',)),
    ParamSpec('silence_warn_s', 5.0, 'diagnostics turn WARN when no message has arrived for '
              'this many wall-clock seconds (a recorder that hears nothing records nothing)',
              min=0.5, max=3600.0),
) + RECORDER_SCENE_PARAMS
RecorderParams = view_type(RECORDER_PARAMS, 'RecorderParams')


#: Wall seconds from discovering physics_sim's clock publisher to the recorder's READY in
#: lockstep: time to discover the simulator's other publishers and match them.
READY_SETTLE_S = 1.0
#: Wall seconds from hearing another participant's READY to naming it as heard (its
#: publishers discovered with its READY's, then matched).
HEARD_SETTLE_S = 0.3
#: The recorder's name as a lockstep participant.
PARTICIPANT = 'recorder'
#: Reliable with a deep queue: a recorder that falls behind for a moment must not drop data.
RECORD_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                        reliability=ReliabilityPolicy.RELIABLE)
#: The latched supervisor status, as deep: with LATCHED_QOS's one-message queue a recorder
#: held up for two statuses (a mode change 5 ms before the periodic one) lost the change.
RECORD_LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                                reliability=ReliabilityPolicy.RELIABLE,
                                durability=LATCHED_QOS.durability)


def qos_for(topic: str) -> QoSProfile:
    """Subscribe with a QoS that every publisher of that topic can match."""
    if topic.startswith('height/'):
        return SENSOR_QOS
    if topic == SUPERVISOR_STATUS:
        return RECORD_LATCHED_QOS
    return RECORD_QOS


class Recorder(Node):
    """Record topics to a bag; one raw subscription per topic."""

    def __init__(self, **kwargs) -> None:
        super().__init__('recorder', **kwargs)
        self.values = declare_specs(self, RECORDER_PARAMS)
        self.p = RecorderParams.of(self.values)
        requested = self.declare_parameter(
            'topics', Parameter.Type.STRING_ARRAY,
            ParameterDescriptor(description='topics to record, relative or absolute; unset: '
                                'every contract topic', read_only=True)).value
        self.wanted = list(requested) if requested else list(CONTRACT_TOPICS)

        output = self.p.output or datetime.now().strftime('pmeds_%Y%m%d_%H%M%S')
        self.bag = SplitBagWriter(
            Path(output), typestore(), storage=self.p.storage,
            max_bytes=self.p.max_bag_size,
            max_duration_ns=int(self.p.max_bag_duration * 1e9))
        self.counts: dict[str, int] = {}
        self.scene = self._scene_feed() if self.p.scene else None
        self.subscribed: dict[str, str] = {}   # resolved topic -> type name
        self._raw_subscriptions = []
        self._subscribe_known()
        # In lockstep the world starts once these match every publisher known: a recorder
        # that came up late would miss the flight's first instants.  It answers each instant
        # too: a world run as fast as possible could outrun a recorder held up on a loaded
        # machine (CI's bag lacked 82 of 9009 commands, and nothing said so).
        self._clock_topic = self.resolve_topic_name('/clock')
        self._world_seen: float | None = None
        self._heard: dict[str, float] = {}     # participant -> when its READY was first heard
        self._lockstep_sub = None
        self.lockstep = LockstepReady(self, PARTICIPANT, True, self._raw_subscriptions,
                                      at_least_one=False, ready_when=self._knows_the_world,
                                      heard=self._participants_heard)
        if self.lockstep.on_sim_time:
            self.create_subscription(ClockMsg, self._clock_topic, self._on_clock, COMMAND_QOS)
            # (until the world starts: then every participant's DONE comes here too)
            self._lockstep_sub = self.create_subscription(LockstepAck, LOCKSTEP,
                                                          self._on_lockstep, LOCKSTEP_QOS)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS, COMMAND_QOS)
        self._diagnostics_topic = self.resolve_topic_name(DIAGNOSTICS)
        self.create_timer(self.p.discovery_period_s, self._discover)
        self._last_arrival = time.monotonic()
        self._silent = False
        # Wall time: a recorder that hears nothing gets no /clock either, and must still say so.
        self.create_timer(1.0, self._publish_diagnostics,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f'recording {len(self.wanted)} topics to {self.bag.path} '
            f'({self.p.storage})')

    def _scene_feed(self) -> SceneFeed:
        """Return the scene's feed, its inputs and outputs resolved in the node's namespace."""
        self._scene_inputs = {self.resolve_topic_name(t): t for t in SCENE_INPUTS}
        self._scene_topics = (self.resolve_topic_name(SCENE), self.resolve_topic_name(SCENE_TF))
        builder = SceneBuilder(CarGeometry.from_params(self.values),
                               self.p.gap_magnification, self.p.spin_scale)
        return SceneFeed(builder, int(1e9 / self.p.scene_rate_hz))

    def _knows_the_world(self) -> bool:
        """Whether physics_sim's publishers are known (their matching is checked beside).

        Up before physics_sim, the recorder matched every publisher it knew, and said so,
        before the simulator's were among them (a bag began 0.72 s into the flight).  The
        clock's publisher is physics_sim's; the rest of its publishers are discovered with
        it, given :data:`READY_SETTLE_S`.
        """
        if not self.count_publishers(self._clock_topic):
            self._world_seen = None
            return False
        now = time.monotonic()
        if self._world_seen is None:
            self._world_seen = now
        return now - self._world_seen >= READY_SETTLE_S

    def _on_lockstep(self, msg: LockstepAck) -> None:
        if msg.kind == LockstepAck.READY and msg.participant != PARTICIPANT:
            self._heard.setdefault(msg.participant, time.monotonic())

    def _participants_heard(self) -> list[str]:
        """Return the participants whose READY came at least :data:`HEARD_SETTLE_S` ago.

        Its READY heard, a participant's publishers are discovered (they come with it) and,
        given the settle, matched: only then may the world start (physics_sim waits for
        this list to name every other participant).
        """
        now = time.monotonic()
        return sorted(name for name, first in self._heard.items()
                      if now - first >= HEARD_SETTLE_S)

    def _on_clock(self, msg: ClockMsg) -> None:
        """Say DONE for an instant once its clock message is taken.

        Messages are taken in the order they arrived, so by then everything sent before the
        instant is in the bag: the world waits for a recorder that lags, and a recorder more
        than an instant behind never has to drop what its queues hold.
        """
        if self._lockstep_sub is not None:           # the world runs: READY is over
            self.destroy_subscription(self._lockstep_sub)
            self._lockstep_sub = None
        self.lockstep.done(stamp_ns(msg.clock))

    def _subscribe(self, topic: str, type_name: str) -> None:
        resolved = self.resolve_topic_name(topic)
        if resolved in self.subscribed:
            return
        self.subscribed[resolved] = type_name
        sub = self.create_subscription(
            message_class(type_name), topic,
            lambda data, t=resolved, m=type_name: self._on_message(t, m, data),
            qos_for(topic), raw=True)
        self._raw_subscriptions.append(sub)

    def _subscribe_known(self) -> None:
        for topic in self.wanted:
            key = topic.lstrip('/') if topic.lstrip('/') in CONTRACT_TOPICS else topic
            if key in CONTRACT_TOPICS:
                self._subscribe(topic, CONTRACT_TOPICS[key])

    def _discover(self) -> None:
        """Find the types of requested topics that are not in the contract once they exist."""
        pending = {self.resolve_topic_name(t): t for t in self.wanted
                   if self.resolve_topic_name(t) not in self.subscribed}
        if not pending:
            return
        for name, types in self.get_topic_names_and_types():
            if name in pending and types:
                try:
                    self._subscribe(pending[name], types[0])
                except ValueError as err:
                    self.get_logger().error(f'cannot record {name}: {err}')
                    self.subscribed[name] = types[0]

    def _on_message(self, topic: str, type_name: str, data: bytes) -> None:
        now = self.get_clock().now().nanoseconds
        self.bag.write(topic, type_name, now, data)
        self.counts[topic] = self.counts.get(topic, 0) + 1
        if self.scene is not None and topic in self._scene_inputs:
            self.scene.take(self._scene_inputs[topic], data)
            if self.scene.due(now):
                markers, tf = self.scene.build(now)
                self.bag.write(self._scene_topics[0], MARKER_ARRAY, now, markers)
                self.bag.write(self._scene_topics[1], TF_MESSAGE, now, tf)
        if topic != self._diagnostics_topic:    # our own diagnostics come back to us
            self._last_arrival = time.monotonic()

    def _publish_diagnostics(self) -> None:
        silence = time.monotonic() - self._last_arrival
        silent = silence > self.p.silence_warn_s
        if silent and not self._silent:
            self.get_logger().warning(f'nothing received for {silence:.0f} s')
        elif self._silent and not silent:
            self.get_logger().info('receiving again')
        self._silent = silent
        values = {'bag': str(self.bag.path), 'messages': self.bag.message_count,
                  'files_closed': len(self.bag.parts_done), 'silent_s': f'{silence:.1f}'}
        values.update({f'count {t}': n for t, n in sorted(self.counts.items())})
        level, text = (WARN, f'nothing received for {silence:.0f} s') if silent else \
            (OK, 'recording')
        status = diagnostic_status(f'{self.get_name()}: bag', level, text, values)
        self.diagnostics_pub.publish(diagnostic_array(self, [status]))

    def finish(self, executor: Executor, quiet_s: float = 0.25, max_s: float = 5.0) -> None:
        """Take what the DDS still holds for the bag before it closes (called on Ctrl-C).

        Ctrl-C or SIGTERM comes while messages are queued whenever the recorder lags (a load
        spike at the end of a flight): spin until nothing arrived for ``quiet_s``, at most
        ``max_s``.
        """
        end = time.monotonic() + max_s
        count, quiet_since = self.bag.message_count, time.monotonic()
        while time.monotonic() < end and time.monotonic() - quiet_since < quiet_s:
            executor.spin_once(timeout_sec=0.02)
            if self.bag.message_count != count:
                count, quiet_since = self.bag.message_count, time.monotonic()
        self.get_logger().info(f'stopping: {self.bag.message_count} messages taken')

    def destroy_node(self) -> None:
        """Close the bag before the node goes (runs on SIGINT, SIGTERM and normal exit)."""
        if getattr(self, 'bag', None) is not None:
            self.bag.close()
            self.get_logger().info(
                f'closed {self.bag.path}: {self.bag.message_count} messages on '
                f'{len(self.counts)} topics')
            self.bag = None
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Run the recorder until Ctrl-C or SIGTERM."""
    return spin_node(Recorder, args)


if __name__ == '__main__':
    raise SystemExit(main())
