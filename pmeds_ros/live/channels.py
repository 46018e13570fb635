"""What the live view serves and what it takes from a client, as data and small checks (no rclpy).

- :func:`served_topics`: every contract topic (:data:`pmeds_ros.topics.CONTRACT_TOPICS`) and
  the scene's two, under their resolved names (``/gap``, ``/car1/gap``), with their types.
- :func:`decode_twist`: a client's Twist, in either encoding a Foxglove client may use
  (``cdr`` with the ros2msg schema, or ``json``).
- :class:`ClientTwists`: which client channels may publish (only ``cmd_vel``, only Twist),
  the screening of each Twist (finite, at most ``max_rate_hz``) and the counts of refusals.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import json
import math
import threading
import time
from typing import Callable

from pmeds_ros import topics
from pmeds_ros.live import cdr
from pmeds_ros.live.scene import MARKER_ARRAY, TF_MESSAGE

TWIST_TYPE = 'geometry_msgs/msg/Twist'
#: Schema names a client may give a Twist channel (ROS 2's, and ROS 1's as older apps send).
TWIST_SCHEMA_NAMES = frozenset({TWIST_TYPE, 'geometry_msgs/Twist'})
#: Message encodings a client may publish in (the server's supported encodings).
CLIENT_ENCODINGS = ('cdr', 'json')
#: The scene's topics, beside the contract's: not on DDS, only on the server and in bags.
SCENE_TOPICS = {topics.SCENE: MARKER_ARRAY, topics.SCENE_TF: TF_MESSAGE}


@dataclass(frozen=True)
class ChannelSpec:
    """One served topic: its resolved name and ROS type (``pkg/msg/Name``)."""

    topic: str
    type_name: str
    contract_name: str


def served_topics(resolve: Callable[[str], str]) -> list[ChannelSpec]:
    """Return the contract's topics and the scene's, resolved by ``resolve`` (the node's)."""
    table = {**topics.CONTRACT_TOPICS, **SCENE_TOPICS}
    return [ChannelSpec(resolve(name), type_name, name) for name, type_name in table.items()]


def decode_twist(encoding: str, data: bytes) -> tuple[float, float]:
    """Return (linear.x, angular.z) of a client's Twist.

    :raises ValueError: for an encoding other than ``cdr`` or ``json``, or bytes that are not
        a Twist in it.
    """
    if encoding == 'cdr':
        msg = cdr.deserialize(bytes(data), TWIST_TYPE)
        return float(msg.linear.x), float(msg.angular.z)
    if encoding == 'json':
        try:
            tree = json.loads(bytes(data).decode('utf-8'))
            return float(tree['linear']['x']), float(tree['angular']['z'])
        except (UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError) as err:
            raise ValueError(f'not a JSON Twist: {err}') from err
    raise ValueError(f'unsupported encoding {encoding!r}')


@dataclass
class ClientCounts:
    """What clients sent and what became of it (diagnostics' keys)."""

    twists_forwarded: int = 0
    twists_refused_invalid: int = 0
    twists_refused_rate: int = 0
    channels_refused: int = 0
    messages_unknown_channel: int = 0

    def as_dict(self) -> dict[str, int]:
        """Return the counts under their diagnostic names."""
        return {f'client {k}': v for k, v in self.__dict__.items()}


@dataclass
class ClientTwists:
    """Screen what clients publish; thread-safe (the server calls from its own threads).

    :param twist_topic: the resolved ``cmd_vel`` (the only topic a client may publish on).
    :param forward: called with (linear.x, angular.z) of each Twist let through.
    :param max_rate_hz: Twists let through per second, from all clients together (a burst of
        one second's worth is allowed); the rest are refused.
    """

    twist_topic: str
    forward: Callable[[float, float], None]
    max_rate_hz: float = 50.0
    clock: Callable[[], float] = time.monotonic
    counts: ClientCounts = field(default_factory=ClientCounts)

    def __post_init__(self) -> None:
        self._channels: dict[tuple[int, int], str] = {}    # (client, channel) -> encoding
        self._lock = threading.Lock()
        self._tokens = self.max_rate_hz
        self._refill_at = self.clock()

    def advertise(self, client: int, channel: int, topic: str, encoding: str,
                  schema_name: str) -> str | None:
        """Take a client's channel; return why it is refused, or None when it is taken."""
        with self._lock:
            reason = self._refusal(topic, encoding, schema_name)
            if reason is None:
                self._channels[(client, channel)] = encoding
            else:
                self.counts.channels_refused += 1
            return reason

    def _refusal(self, topic: str, encoding: str, schema_name: str) -> str | None:
        if '/' + topic.lstrip('/') != self.twist_topic:
            return f'clients may publish on {self.twist_topic} only, not {topic}'
        if schema_name not in TWIST_SCHEMA_NAMES:
            return f'{self.twist_topic} takes {TWIST_TYPE}, not {schema_name!r}'
        if encoding not in CLIENT_ENCODINGS:
            return f'encoding {encoding!r} is not one of {", ".join(CLIENT_ENCODINGS)}'
        return None

    def unadvertise(self, client: int, channel: int) -> None:
        """Forget a client's channel."""
        with self._lock:
            self._channels.pop((client, channel), None)

    def forget_client(self, client: int) -> None:
        """Forget every channel of a client."""
        with self._lock:
            for key in [k for k in self._channels if k[0] == client]:
                del self._channels[key]

    def message(self, client: int, channel: int, data: bytes) -> bool:
        """Screen one message from a client; return True when it was forwarded."""
        with self._lock:
            encoding = self._channels.get((client, channel))
            if encoding is None:
                self.counts.messages_unknown_channel += 1
                return False
            try:
                linear_x, angular_z = decode_twist(encoding, data)
            except ValueError:
                self.counts.twists_refused_invalid += 1
                return False
            if not (math.isfinite(linear_x) and math.isfinite(angular_z)):
                self.counts.twists_refused_invalid += 1
                return False
            if not self._take_token():
                self.counts.twists_refused_rate += 1
                return False
            self.counts.twists_forwarded += 1
        self.forward(linear_x, angular_z)
        return True

    def _take_token(self) -> bool:
        now = self.clock()
        self._tokens = min(self.max_rate_hz,
                           self._tokens + (now - self._refill_at) * self.max_rate_hz)
        self._refill_at = now
        if self._tokens >= 1.0:
            self._tokens -= 1.0
            return True
        return False
