"""A python-can bus with a receive queue, error accounting, back-off and a candump log.

python-can's Notifier calls back on its own thread; the callback only puts frames on a
thread-safe queue, which the owner (the node's executor) drains with :meth:`CanBus.drain`.
Failed sends (``can.CanError``) back off exponentially and, after many in a row, reopen the bus;
error frames (``msg.is_error_frame``, class bits in the arbitration id, linux/can/error.h) move
the reported bus state.  With ``can_log`` every frame sent and received is written in candump
format (``(time) channel ID#DATA R|T``) through python-can's ``can.Logger``.

Frames in flight: a CAN controller that gets no ACK (the motors' power off: no VESC listens)
retransmits its frame for ever, and the kernel queues what follows (``txqueuelen``) to send it
in a burst when the bus comes back: stale SET_RPM.  With ``max_frames_in_flight`` the bus
asks for its own frames back (``receive_own_messages``: SocketCAN echoes a frame once it is on
the wire) and holds new frames, dropping them, while that many have not come back; so the
kernel never holds more than one command period of frames, whatever its queue length.
"""

from __future__ import annotations

import queue
import threading
import time
from collections import Counter, deque
from dataclasses import dataclass, field
from typing import Any, Callable

import can

from pmeds_ros.params import ParamSpec

BUS_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec('interface', 'socketcan',
              'python-can interface: socketcan on the car, virtual (in-process) in tests'),
    ParamSpec('channel', 'can0', 'CAN channel: can0 on the car, any name on the virtual bus'),
    ParamSpec('bitrate', 500000,
              'bit/s for interfaces that set it themselves; on socketcan set it with '
              '`ip link set can0 type can bitrate 500000` (VESC default 500 kbit/s)',
              min=10000, max=1000000),
    ParamSpec('can_log', '', 'path of a candump-format log of all traffic (empty: no log)'),
    ParamSpec('send_backoff_min_s', 0.01, 'first wait (s) after a failed send', min=0.0, max=1.0,
              old_names=('send_backoff_min',)),
    ParamSpec('send_backoff_max_s', 0.5, 'longest wait (s) between send retries',
              min=0.0, max=10.0, old_names=('send_backoff_max',)),
    ParamSpec('reopen_after_failures', 20,
              'consecutive failed sends after which the bus is closed and reopened',
              min=1, max=100000),
    ParamSpec('max_frames_in_flight', 4,
              'frames sent but not yet seen on the wire (their echo) at which new frames are '
              'held and dropped instead of queued behind them: a bus that stops transmitting '
              '(nothing ACKs) then replays at most these when it comes back, not a queue of '
              'stale commands; 4 is one command period of the four controllers; 0: off',
              min=0, max=10000),
)

# Error classes, linux/can/error.h (the arbitration id of an error frame).
CAN_ERR_TX_TIMEOUT = 0x001
CAN_ERR_LOSTARB = 0x002
CAN_ERR_CRTL = 0x004
CAN_ERR_PROT = 0x008
CAN_ERR_TRX = 0x010
CAN_ERR_ACK = 0x020
CAN_ERR_BUSOFF = 0x040
CAN_ERR_BUSERROR = 0x080
CAN_ERR_RESTARTED = 0x100
ERROR_CLASS_NAMES = {
    CAN_ERR_TX_TIMEOUT: 'tx_timeout', CAN_ERR_LOSTARB: 'lost_arbitration',
    CAN_ERR_CRTL: 'controller', CAN_ERR_PROT: 'protocol', CAN_ERR_TRX: 'transceiver',
    CAN_ERR_ACK: 'no_ack', CAN_ERR_BUSOFF: 'bus_off', CAN_ERR_BUSERROR: 'bus_error',
    CAN_ERR_RESTARTED: 'restarted',
}
# Controller status, data[1] of a CAN_ERR_CRTL frame.
_CRTL_WARNING = 0x04 | 0x08
_CRTL_PASSIVE = 0x10 | 0x20
_CRTL_ACTIVE = 0x40

SEND_TIMEOUT = 0.001  # s: never block the executor on a full transmit queue
#: A frame still not echoed this long after frames from others were heard is taken as sent
#: with its echo lost (a full receive buffer): others heard means the bus transmits, and a
#: lost echo must not hold every later frame for good.
ECHO_LOST_S = 0.05
#: Held this long (the oldest frame in flight), the bus is reported ``not_transmitting``; a
#: Notifier thread a period late holds one tick's frames, which is no bus problem.
NOT_TRANSMITTING_S = 0.1


@dataclass
class BusStats:
    """Counters of one bus since it was opened (thread-safe copies from :meth:`CanBus.stats`)."""

    state: str = 'closed'
    sent: int = 0
    received: int = 0
    send_errors: Counter = field(default_factory=Counter)
    sends_skipped: int = 0
    error_frames: int = 0
    error_classes: Counter = field(default_factory=Counter)
    receive_errors: int = 0
    rx_dropped: int = 0
    reopened: int = 0
    last_error: str = ''
    in_flight: int = 0
    held_in_flight: int = 0
    echoes_lost: int = 0


class CanBus:
    """One CAN bus: open/close, non-blocking sends with back-off, a queue of received frames."""

    def __init__(self, interface: str, channel: str, bitrate: int = 500000,
                 can_log: str = '', send_backoff_min: float = 0.01,
                 send_backoff_max: float = 0.5, reopen_after_failures: int = 20,
                 clock: Callable[[], float] = time.monotonic, queue_size: int = 10000,
                 max_in_flight: int = 0, **bus_kwargs: Any) -> None:
        """Keep the settings; nothing is opened until :meth:`open`.

        :param max_in_flight: ``max_frames_in_flight`` (0: sends are not held).
        :param bus_kwargs: passed on to ``can.Bus``.
        """
        self.interface = interface
        self.channel = channel
        self.bitrate = int(bitrate)
        self.can_log = can_log
        self.backoff_min = send_backoff_min
        self.backoff_max = send_backoff_max
        self.reopen_after = int(reopen_after_failures)
        self._clock = clock
        self.max_in_flight = int(max_in_flight)
        if self.max_in_flight:
            bus_kwargs = {**bus_kwargs, 'receive_own_messages': True}
        self._bus_kwargs = bus_kwargs
        #: (id, data, sent at) of frames sent and not yet echoed, oldest first
        self._in_flight: deque[tuple[int, bytes, float]] = deque()
        self._heard_at = -float('inf')   # clock time a data frame from another node came
        self._holding = False
        self._queue: queue.Queue[can.Message] = queue.Queue(queue_size)
        self._lock = threading.Lock()
        self._stats = BusStats()
        self._bus: can.BusABC | None = None
        self._notifier: can.Notifier | None = None
        self._logger: can.CanutilsLogWriter | None = None
        self._failures = 0
        self._retry_at = 0.0
        self._wanted_open = False
        # The CAN controller's own state, from its error frames: re-opening the socket does not
        # restart the controller, and the kernel reports a state change once.
        self._controller = 'active'
        self._backing_off = False
        self._rx_since_error = False   # a data frame arrived since the last error frame

    @property
    def is_open(self) -> bool:
        """True while a python-can bus is open."""
        return self._bus is not None

    def open(self) -> None:
        """Open the python-can bus, its Notifier and (with ``can_log``) the candump log.

        :raises can.CanError: when python-can cannot open the interface.
        :raises ValueError: when python-can does not know the interface.
        """
        self._wanted_open = True
        if self._bus is not None:
            return
        if self.can_log and self._logger is None:
            # candump format whatever the file is called (can.Logger would go by the suffix).
            self._logger = can.CanutilsLogWriter(self.can_log, channel=self.channel)
        self._bus = can.Bus(interface=self.interface, channel=self.channel,
                            bitrate=self.bitrate, **self._bus_kwargs)
        self._notifier = can.Notifier(self._bus, [_Receiver(self)], timeout=0.05)

    def close(self) -> None:
        """Stop receiving, close the bus and the log (safe to call twice)."""
        self._wanted_open = False
        self._close_bus()
        if self._logger is not None:
            with self._lock:
                self._logger.stop()
                self._logger = None

    def send(self, msg: can.Message, tag: Any = None, final: bool = False) -> bool:
        """Send one frame now, or skip it while backing off; return whether it went out.

        :param tag: what to count a failure against (the driver passes the wheel name).
        :param final: a last word (the brake of a deactivate or shutdown) that is not held
            behind frames in flight: nothing newer will follow it.
        """
        now = self._clock()
        if self.max_in_flight and self._window_full(now) and not final:
            with self._lock:
                self._stats.held_in_flight += 1
            return False
        if self._bus is None or now < self._retry_at:
            with self._lock:
                self._stats.sends_skipped += 1
            if self._bus is None and self._wanted_open and now >= self._retry_at:
                self._try_reopen(now)
            return False
        try:
            self._bus.send(msg, timeout=SEND_TIMEOUT)
        except can.CanError as exc:
            self._on_send_error(exc, tag, now)
            return False
        msg.timestamp = time.time()
        msg.is_rx = False
        msg.channel = msg.channel if msg.channel is not None else self.channel
        with self._lock:
            if self.max_in_flight:
                self._in_flight.append((msg.arbitration_id, bytes(msg.data), now))
            self._failures = 0
            self._stats.sent += 1
            self._backing_off = False
            if self._rx_since_error:        # traffic flows both ways: the controller is fine
                self._controller = 'active'
            if self._logger is not None:
                self._logger.on_message_received(msg)
        return True

    def _window_full(self, now: float) -> bool:
        """Return True while ``max_in_flight`` frames wait for the wire (forget lost echoes)."""
        with self._lock:
            pending = self._in_flight
            while pending and pending[0][2] < self._heard_at - ECHO_LOST_S:
                pending.popleft()
                self._stats.echoes_lost += 1
            self._holding = len(pending) >= self.max_in_flight
            return self._holding

    def flush_log(self) -> None:
        """Push buffered log lines to the file (the node does so with each diagnostics)."""
        with self._lock:
            if self._logger is not None:
                self._logger.file.flush()

    def drain(self, limit: int | None = None) -> list[can.Message]:
        """Return the frames received since the last call (at most ``limit``), oldest first."""
        frames = []
        while limit is None or len(frames) < limit:
            try:
                frames.append(self._queue.get_nowait())
            except queue.Empty:
                break
        return frames

    def stats(self) -> BusStats:
        """Return a copy of the counters and the bus state."""
        with self._lock:
            s = self._stats
            return BusStats(self._state(), s.sent, s.received, Counter(s.send_errors),
                            s.sends_skipped, s.error_frames, Counter(s.error_classes),
                            s.receive_errors, s.rx_dropped, s.reopened, s.last_error,
                            len(self._in_flight), s.held_in_flight, s.echoes_lost)

    def _state(self) -> str:
        if self._bus is None:
            return 'closed'
        if self._controller != 'active':
            return self._controller
        if self._holding and self._in_flight and \
                self._clock() - self._in_flight[0][2] > NOT_TRANSMITTING_S:
            return 'not_transmitting'
        return 'backoff' if self._backing_off else 'active'

    # Called on the Notifier's thread.
    def _on_frame(self, msg: can.Message) -> None:
        with self._lock:
            if not msg.is_rx and self._in_flight and self._echoed(msg):
                return
            if self._logger is not None:
                self._logger.on_message_received(msg)
            if msg.is_error_frame:
                self._on_error_frame(msg)
                return
            self._stats.received += 1
            self._rx_since_error = True
            self._heard_at = self._clock()
        try:
            self._queue.put_nowait(msg)
        except queue.Full:
            with self._lock:
                self._stats.rx_dropped += 1

    def _echoed(self, msg: can.Message) -> bool:
        """Take our own frame back (it is on the wire; it was logged when sent).

        Echoes come in the order sent, so the frames before it lost theirs.  A frame of another
        program on this host (also not is_rx) matches none in flight and is data.
        """
        key = (msg.arbitration_id, bytes(msg.data))
        for i, pending in enumerate(self._in_flight):
            if pending[:2] == key:
                for _ in range(i + 1):
                    self._in_flight.popleft()
                self._stats.echoes_lost += i
                return True
        return False

    def _on_error_frame(self, msg: can.Message) -> None:
        self._stats.error_frames += 1
        err_class = msg.arbitration_id & 0x1FFFFFFF
        for bit, name in ERROR_CLASS_NAMES.items():
            if err_class & bit:
                self._stats.error_classes[name] += 1
        status = msg.data[1] if err_class & CAN_ERR_CRTL and len(msg.data) > 1 else 0
        self._rx_since_error = False
        if err_class & (CAN_ERR_BUSOFF | CAN_ERR_RESTARTED):
            # Off the bus nothing is sent, and a restart drops the frames that wait for their
            # echo (the kernel's can_restart flushes them): no echo will come for those.
            self._in_flight.clear()
        if err_class & CAN_ERR_BUSOFF:
            self._controller = 'bus_off'
        elif err_class & CAN_ERR_RESTARTED or status & _CRTL_ACTIVE:
            self._controller = 'active'
        elif status & _CRTL_PASSIVE:
            self._controller = 'error_passive'
        elif status & _CRTL_WARNING:
            self._controller = 'error_warning'

    def _on_receive_error(self, exc: Exception) -> None:
        with self._lock:
            self._stats.receive_errors += 1
            self._stats.last_error = f'receive: {exc}'
        time.sleep(0.01)  # a broken bus raises at once: don't spin the Notifier thread

    def _on_send_error(self, exc: Exception, tag: Any, now: float) -> None:
        with self._lock:
            self._failures += 1
            self._stats.send_errors[tag] += 1
            self._stats.last_error = f'send: {exc}'
            self._backing_off = True
            backoff = min(self.backoff_max, self.backoff_min * 2.0 ** (self._failures - 1))
            self._retry_at = now + backoff
            reopen = self._failures >= self.reopen_after
        if reopen:
            self._close_bus()
            self._try_reopen(now)

    def _try_reopen(self, now: float) -> None:
        try:
            self.open()
        except (can.CanError, OSError, ValueError) as exc:
            with self._lock:
                self._stats.last_error = f'reopen: {exc}'
                self._retry_at = now + self.backoff_max
            return
        with self._lock:
            self._stats.reopened += 1
            self._failures = 0

    def _close_bus(self) -> None:
        if self._notifier is not None:
            self._notifier.stop()
            self._notifier = None
        if self._bus is not None:
            self._bus.shutdown()
            self._bus = None
        with self._lock:
            self._in_flight.clear()     # a new socket gets no echoes of the old one's frames
            self._holding = False


class _Receiver(can.Listener):
    """Hands the Notifier's frames and receive errors to the bus."""

    def __init__(self, bus: CanBus) -> None:
        self._bus = bus

    def on_message_received(self, msg: can.Message) -> None:
        self._bus._on_frame(msg)

    def on_error(self, exc: Exception) -> None:
        self._bus._on_receive_error(exc)
