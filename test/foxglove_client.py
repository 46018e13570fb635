"""A plain Foxglove WebSocket protocol client for tests and benchmarks (websockets, sync API).

It knows only what the protocol says (ws-protocol spec: JSON control messages, binary data
frames with a one-byte opcode) and decodes messages from the schemas the server advertised,
through :func:`pmeds_ros.live.cdr.schema_typestore`, as a client that has nothing else would.
"""

from __future__ import annotations

import json
import struct
import time
from typing import Any

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from pmeds_ros.live.cdr import deserialize, schema_typestore

SUBPROTOCOLS = ['foxglove.sdk.v1', 'foxglove.websocket.v1']
#: Binary opcodes, server to client and client to server.
MESSAGE_DATA, TIME, SERVICE_CALL_RESPONSE = 1, 2, 3
CLIENT_MESSAGE_DATA, CLIENT_SERVICE_CALL_REQUEST = 1, 2


class FoxgloveClient:
    """One connection: what the server advertised, the messages received, the statuses."""

    def __init__(self, url: str, timeout: float = 20.0, max_size: int | None = 2 ** 26,
                 max_queue: int | None = None) -> None:
        """Connect and wait for the server's serverInfo.

        :param max_queue: frames received but not yet read that the client holds before it
            stops reading the socket (None: no limit; a small one makes a slow client).
        """
        # no keepalive pings: a client that is not read for a while (a busy test) would
        # time its own connection out
        self.ws = connect(url, subprotocols=SUBPROTOCOLS, open_timeout=timeout,
                          max_size=max_size, max_queue=max_queue, compression=None,
                          ping_interval=None).__enter__()
        self.server_info: dict[str, Any] | None = None
        self.channels: dict[int, dict[str, Any]] = {}       # channel id -> advertisement
        self.services: dict[str, dict[str, Any]] = {}       # name -> advertisement
        self.statuses: list[dict[str, Any]] = []
        self.received: dict[str, list[tuple[int, bytes]]] = {}   # topic -> [(log time, data)]
        self.service_answers: dict[int, tuple[str, bytes]] = {}  # call id -> (encoding, data)
        self.service_failures: dict[int, str] = {}               # call id -> message
        self.server_time_ns: int | None = None
        self._subscriptions: dict[int, str] = {}            # subscription id -> topic
        self._next_id = 1
        self._stores: dict[str, Any] = {}
        self.pump_until(lambda: self.server_info is not None, timeout)

    # -- receiving ---------------------------------------------------------------------------
    def pump(self, duration: float) -> None:
        """Take whatever arrives for ``duration`` seconds."""
        end = time.monotonic() + duration
        while (left := end - time.monotonic()) > 0:
            try:
                frame = self.ws.recv(timeout=left)
            except TimeoutError:
                return
            self._take(frame)

    def pump_until(self, condition, timeout: float) -> bool:
        """Take what arrives until ``condition()`` holds or ``timeout`` s pass; return it."""
        end = time.monotonic() + timeout
        while not condition():
            left = end - time.monotonic()
            if left <= 0:
                return False
            try:
                self._take(self.ws.recv(timeout=min(left, 0.2)))
            except TimeoutError:
                continue
        return True

    def _take(self, frame: str | bytes) -> None:
        if isinstance(frame, str):
            msg = json.loads(frame)
            op = msg.get('op')
            if op == 'serverInfo':
                self.server_info = msg
            elif op == 'advertise':
                self.channels.update({c['id']: c for c in msg['channels']})
            elif op == 'unadvertise':
                for cid in msg['channelIds']:
                    self.channels.pop(cid, None)
            elif op == 'advertiseServices':
                self.services.update({s['name']: s for s in msg['services']})
            elif op == 'status':
                self.statuses.append(msg)
            elif op == 'serviceCallFailure':
                self.service_failures[msg['callId']] = msg['message']
            return
        opcode = frame[0]
        if opcode == MESSAGE_DATA:
            sub_id, log_time = struct.unpack_from('<IQ', frame, 1)
            topic = self._subscriptions.get(sub_id)
            if topic is not None:
                self.received.setdefault(topic, []).append((log_time, bytes(frame[13:])))
        elif opcode == TIME:
            (self.server_time_ns,) = struct.unpack_from('<Q', frame, 1)
        elif opcode == SERVICE_CALL_RESPONSE:
            _, call_id, length = struct.unpack_from('<III', frame, 1)
            encoding = frame[13:13 + length].decode()
            self.service_answers[call_id] = (encoding, bytes(frame[13 + length:]))

    # -- asking ---------------------------------------------------------------------------------
    def channel(self, topic: str) -> dict[str, Any]:
        """Return the advertisement of ``topic``; KeyError when it was not advertised."""
        for c in self.channels.values():
            if c['topic'] == topic:
                return c
        raise KeyError(f'{topic} not advertised; have {sorted(self.topics())}')

    def topics(self) -> set[str]:
        """Return the advertised topics."""
        return {c['topic'] for c in self.channels.values()}

    def subscribe(self, *topics: str, timeout: float = 20.0) -> None:
        """Subscribe to topics, once the server advertised them all (KeyError if it does not)."""
        self.pump_until(lambda: set(topics) <= self.topics(), timeout)
        subs = []
        for topic in topics:
            sub_id = self._take_id()
            self._subscriptions[sub_id] = topic
            subs.append({'id': sub_id, 'channelId': self.channel(topic)['id']})
        self.send_json({'op': 'subscribe', 'subscriptions': subs})

    def decode(self, topic: str, data: bytes) -> Any:
        """Decode a message of ``topic`` from its advertised ``ros2msg`` schema alone."""
        c = self.channel(topic)
        assert c['encoding'] == 'cdr' and c['schemaEncoding'] == 'ros2msg', c
        name = c['schemaName']
        if name not in self._stores:
            self._stores[name] = schema_typestore(name, c['schema'])
        return deserialize(data, name, self._stores[name])

    def messages(self, topic: str, last: int | None = None) -> list[Any]:
        """Return the messages received on ``topic`` (the ``last`` ones only), decoded."""
        frames = self.received.get(topic, [])
        return [self.decode(topic, data) for _, data in frames[-last if last else 0:]]

    def advertise(self, topic: str, schema_name: str, encoding: str = 'cdr',
                  schema: str | None = None) -> int:
        """Advertise a client channel; return its id."""
        cid = self._take_id()
        channel = {'id': cid, 'topic': topic, 'encoding': encoding, 'schemaName': schema_name}
        if schema is not None:
            channel.update(schemaEncoding='ros2msg', schema=schema)
        self.send_json({'op': 'advertise', 'channels': [channel]})
        return cid

    def publish(self, channel_id: int, payload: bytes) -> None:
        """Send one message on a client channel."""
        self.ws.send(bytes([CLIENT_MESSAGE_DATA]) + struct.pack('<I', channel_id) + payload)

    def call_service(self, name: str, payload: bytes, encoding: str = 'cdr',
                     timeout: float = 20.0) -> tuple[str, bytes] | None:
        """Call an advertised service; return (encoding, response bytes), None on a failure.

        A failure's message is in :attr:`service_failures`.
        """
        call_id = self._take_id()
        service_id = self.services[name]['id']
        enc = encoding.encode()
        self.ws.send(bytes([CLIENT_SERVICE_CALL_REQUEST]) +
                     struct.pack('<III', service_id, call_id, len(enc)) + enc + payload)
        self.pump_until(lambda: call_id in self.service_answers or
                        call_id in self.service_failures, timeout)
        return self.service_answers.get(call_id)

    def send_json(self, msg: dict[str, Any]) -> None:
        """Send one JSON control message."""
        self.ws.send(json.dumps(msg))

    def _take_id(self) -> int:
        self._next_id += 1
        return self._next_id

    def drop(self) -> None:
        """Close the TCP connection at once, without the WebSocket closing handshake."""
        self.ws.close_socket()
        self.ws.recv_events_thread.join(10.0)

    def close(self) -> None:
        """Close the connection (one the server dropped is closed already)."""
        try:
            self.ws.close()
        except ConnectionClosed:
            pass
