"""The Foxglove WebSocket server of the live view, around ``foxglove-sdk`` (no rclpy).

Every served topic is a channel with the ROS 2 message definition as its schema
(``ros2msg``) and CDR as its encoding, as ``foxglove_bridge`` serves a graph, so Foxglove's
panels decode it as they would there.  The node hands over each message's CDR bytes
(:meth:`LiveServer.log`; skipped while no client is subscribed) and learns which topics are
wanted (:meth:`LiveServer.wanted`, and ``on_demand`` when that changes) so that it
subscribes on DDS only to what some client watches.

Clients may publish Twists on ``cmd_vel`` only when ``client_publish`` is on (without it the
server does not offer the capability and the SDK refuses every advertisement); what they send
is screened by :class:`pmeds_ros.live.channels.ClientTwists`.  The supervisor's services are
offered with their std_srvs types; a call is handed to ``call_service`` (the node's, which
asks the supervisor) on the SDK's thread and answered when it returns.

The SDK calls back from its own threads: everything here that they touch is locked.
"""

from __future__ import annotations

from dataclasses import dataclass
import threading
from typing import Callable, Iterable

import foxglove
from foxglove import Channel, Schema
from foxglove.websocket import Capability

from pmeds_ros.live import cdr
from pmeds_ros.live.channels import ChannelSpec, ClientTwists
from pmeds_ros.live.definitions import cached_definition

#: The WebSocket subprotocol of foxglove-sdk's server (it also answers foxglove.websocket.v1).
SUBPROTOCOL = 'foxglove.sdk.v1'


@dataclass(frozen=True)
class ServiceSpec:
    """One offered service: resolved name and std_srvs type (``std_srvs/srv/SetBool``)."""

    name: str
    type_name: str


#: call_service(name, type_name, request_data or None) -> (success, message)
ServiceCall = Callable[[str, str, 'bool | None'], 'tuple[bool, str]']


def _schema(name: str, text: str) -> Schema:
    return Schema(name=name, encoding='ros2msg', data=text.encode('utf-8'))


class LiveServer:
    """A running Foxglove WebSocket server for one car's graph.

    :param channels: the topics to serve.
    :param twists: the screening of client Twists (its ``twist_topic`` is the only client
        topic); used only when ``client_publish``.
    :param services: the services to offer; each call goes to ``call_service``.
    :param on_demand: called (from the SDK's threads) when the set of wanted topics changes.
    :param sim_time: offer the ``time`` capability (the node then broadcasts its clock).
    :param port: TCP port; 0 takes a free one (see :attr:`port`).
    :raises RuntimeError: when the server cannot start (the port is taken...).
    """

    def __init__(self, channels: Iterable[ChannelSpec], twists: ClientTwists,
                 services: Iterable[ServiceSpec], call_service: ServiceCall,
                 on_demand: Callable[[], None] = lambda: None, *, host: str = '127.0.0.1',
                 port: int = 8765, name: str = 'pmeds_ros', client_publish: bool = False,
                 sim_time: bool = False) -> None:
        self.twists = twists
        self.client_publish = client_publish
        self.call_service = call_service
        self.on_demand = on_demand
        self.context = foxglove.Context()
        self.specs = {c.topic: c for c in channels}
        self.channels: dict[str, Channel] = {
            c.topic: Channel(c.topic, schema=_schema(c.type_name, cached_definition(c.type_name)),
                             message_encoding='cdr', context=self.context)
            for c in self.specs.values()}
        self._lock = threading.Lock()
        self._subscribers: dict[str, set[int]] = {}     # topic -> client ids
        self.service_calls = 0
        self.service_failures = 0
        capabilities = [Capability.Services]
        if client_publish:
            capabilities.append(Capability.ClientPublish)
        if sim_time:
            capabilities.append(Capability.Time)
        try:
            self.server = foxglove.start_server(
                name=name, host=host, port=port, capabilities=capabilities,
                server_listener=self, supported_encodings=['cdr', 'json'],
                services=[self._service(s) for s in services], context=self.context)
        except Exception as err:      # noqa: BLE001 - the SDK raises its own error types
            raise RuntimeError(f'cannot serve on {host}:{port}: {err}') from err
        self.host = host

    @property
    def port(self) -> int:
        """The TCP port the server listens on."""
        return self.server.port

    @property
    def url(self) -> str:
        """The address a Foxglove app connects to."""
        return f'ws://{self.host}:{self.port}'

    # -- data out ------------------------------------------------------------------------------
    def log(self, topic: str, data: bytes, log_time_ns: int) -> None:
        """Send one message's CDR bytes on a served topic (nothing while nobody listens)."""
        channel = self.channels.get(topic)
        if channel is not None and channel.has_sinks():
            channel.log(bytes(data), log_time=max(int(log_time_ns), 0))

    def sender(self, topic: str) -> Callable[[bytes, int], None]:
        """Return ``send(data, log_time_ns)`` for one served topic: the SDK's own method.

        It is :meth:`log` without the look-ups and without asking for sinks first, for the
        node's per-message path (thousands of calls a second): the node subscribes only to
        what some client watches, and the SDK drops a message nobody listens to by itself.
        ``log_time_ns`` must be >= 0.
        """
        return self.channels[topic].base.log

    def wanted(self) -> set[str]:
        """Return the served topics some client is subscribed to."""
        with self._lock:
            return {t for t, clients in self._subscribers.items() if clients}

    def broadcast_time(self, now_ns: int) -> None:
        """Tell the clients the graph's time (sim time: Foxglove's clock follows it)."""
        self.server.broadcast_time(max(int(now_ns), 0))

    def stop(self) -> None:
        """Stop serving (clients are disconnected)."""
        self.server.stop()

    # -- the SDK's listener ---------------------------------------------------------------
    def on_subscribe(self, client, channel) -> None:
        """Note a client's subscription (SDK callback)."""
        with self._lock:
            self._subscribers.setdefault(channel.topic, set()).add(client.id)
        self.on_demand()

    def on_unsubscribe(self, client, channel) -> None:
        """Note the end of a client's subscription, or of the client (SDK callback)."""
        with self._lock:
            self._subscribers.get(channel.topic, set()).discard(client.id)
        self.on_demand()

    def on_client_advertise(self, client, channel) -> None:
        """Take or refuse a client's channel (SDK callback; only with client publishing)."""
        reason = self.twists.advertise(client.id, channel.id, channel.topic, channel.encoding,
                                       channel.schema_name)
        if reason is not None:
            self.server.publish_status(f'refused: {reason}', foxglove.StatusLevel.Warning)

    def on_client_unadvertise(self, client, client_channel_id: int) -> None:
        """Forget a client's channel (SDK callback)."""
        self.twists.unadvertise(client.id, client_channel_id)

    def on_message_data(self, client, client_channel_id: int, data: bytes) -> None:
        """Screen and forward a message a client published (SDK callback)."""
        self.twists.message(client.id, client_channel_id, data)

    # -- services ---------------------------------------------------------------------------
    def _service(self, spec: ServiceSpec) -> foxglove.Service:
        request_text, response_text = cdr.SERVICE_TYPES[spec.type_name]

        def part(suffix: str, text: str) -> foxglove.MessageSchema:
            return foxglove.MessageSchema(encoding='cdr', schema=_schema(
                f'{spec.type_name}_{suffix}', text))

        def handler(request: foxglove.ServiceRequest) -> bytes:
            return self._answer(spec, request)
        return foxglove.Service(spec.name, schema=foxglove.ServiceSchema(
            spec.type_name, request=part('Request', request_text),
            response=part('Response', response_text)), handler=handler)

    def _answer(self, spec: ServiceSpec, request: foxglove.ServiceRequest) -> bytes:
        """Decode a call (CDR: the SDK refuses the other encodings), ask the graph, answer.

        :raises ValueError: for a request that does not decode (the client is told).
        """
        with self._lock:
            self.service_calls += 1
        try:
            msg = cdr.deserialize(bytes(request.payload), f'{spec.type_name}_Request')
        except ValueError as err:
            with self._lock:
                self.service_failures += 1
            raise ValueError(f'{spec.name}: bad request: {err}') from err
        data = bool(msg.data) if hasattr(msg, 'data') else None
        success, message = self.call_service(spec.name, spec.type_name, data)
        response = cdr.default(f'{spec.type_name}_Response')
        response.success, response.message = bool(success), str(message)
        return cdr.serialize(response, f'{spec.type_name}_Response')
