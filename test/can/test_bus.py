"""CanBus on python-can's virtual bus: queueing, candump log, error frames, send back-off."""

import queue
import time
import uuid
from collections import Counter

import can
import pytest

from pmeds_ros.can import bus as canbus
from pmeds_ros.can import vesc
from pmeds_ros.can.bus import CanBus


@pytest.fixture
def channel():
    return f'test-{uuid.uuid4().hex[:8]}'


@pytest.fixture
def peer(channel):
    other = can.Bus(interface='virtual', channel=channel)
    yield other
    other.shutdown()


def wait_for(predicate, timeout=2.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.002)
    return predicate()


class FakeClock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


def test_frames_go_both_ways_and_are_queued(channel, peer):
    bus = CanBus('virtual', channel)
    bus.open()
    try:
        assert bus.send(vesc.encode_set_rpm(1, 24500), 'left_front')
        got = peer.recv(1.0)
        assert (got.arbitration_id, bytes(got.data)) == (0x301, bytes.fromhex('00005FB4'))
        for erpm in range(5):
            peer.send(vesc.encode_status(2, erpm, 0.0, 0.0))
        assert wait_for(lambda: bus.stats().received == 5)
        assert [vesc.decode(m).payload.erpm for m in bus.drain(limit=3)] == [0, 1, 2]
        assert [vesc.decode(m).payload.erpm for m in bus.drain()] == [3, 4]
        assert bus.drain() == []
        assert bus.stats().sent == 1 and bus.stats().state == 'active'
    finally:
        bus.close()
    assert not bus.is_open and bus.stats().state == 'closed'
    assert not bus.send(vesc.encode_set_rpm(1, 0))     # closed on purpose: not reopened


def test_candump_log_holds_all_traffic_exactly(channel, peer, tmp_path):
    path = tmp_path / 'traffic.log'
    bus = CanBus('virtual', channel, can_log=str(path))
    bus.open()
    bus.send(vesc.encode_set_rpm(1, -24500))
    bus.send(vesc.encode_set_current_brake(4, 5.0))
    assert peer.recv(1.0) is not None
    peer.send(vesc.encode_status(2, 24500, 12.3, 0.35))
    assert wait_for(lambda: bus.stats().received == 1)
    peer.send(can.Message(arbitration_id=canbus.CAN_ERR_BUSOFF, is_error_frame=True,
                          data=bytes(8)))
    assert wait_for(lambda: bus.stats().error_frames == 1)
    bus.close()
    lines = path.read_text().splitlines()
    stamps = [float(line.split()[0].strip('()')) for line in lines]
    assert stamps == sorted(stamps) and stamps[0] > 1e9            # wall-clock seconds
    assert [line.split(' ', 1)[1] for line in lines] == [
        f'{channel} 00000301#FFFFA04C T',
        f'{channel} 00000204#00001388 T',
        f'{channel} 00000902#00005FB4007B015E R',
        # python-can 4.6 logs every error frame with class CAN_ERR_BUSERROR; the real class
        # is in the counters (bus.stats().error_classes).
        f'{channel} 20000080#0000000000000000',
    ]
    # python-can reads its own log back to the same frames.
    back = list(can.CanutilsLogReader(str(path)))
    assert [(m.arbitration_id, bytes(m.data)) for m in back[:3]] == [
        (0x301, bytes.fromhex('FFFFA04C')), (0x204, bytes.fromhex('00001388')),
        (0x902, bytes.fromhex('00005FB4007B015E'))]


@pytest.mark.parametrize('frames, state, classes', [
    ([(canbus.CAN_ERR_BUSOFF, 0)], 'bus_off', {'bus_off': 1}),
    ([(canbus.CAN_ERR_BUSOFF, 0), (canbus.CAN_ERR_RESTARTED, 0)], 'active',
     {'bus_off': 1, 'restarted': 1}),
    ([(canbus.CAN_ERR_CRTL, 0x20)], 'error_passive', {'controller': 1}),
    ([(canbus.CAN_ERR_CRTL, 0x08)], 'error_warning', {'controller': 1}),
    ([(canbus.CAN_ERR_ACK | canbus.CAN_ERR_TX_TIMEOUT, 0)], 'active',
     {'no_ack': 1, 'tx_timeout': 1}),
])
def test_error_frames_are_counted_and_move_the_state(channel, peer, frames, state, classes):
    bus = CanBus('virtual', channel)
    bus.open()
    try:
        for err_class, status in frames:
            peer.send(can.Message(arbitration_id=err_class, is_error_frame=True,
                                  data=bytes([0, status, 0, 0, 0, 0, 0, 0])))
        assert wait_for(lambda: bus.stats().error_frames == len(frames))
        stats = bus.stats()
        assert stats.state == state and dict(stats.error_classes) == classes
        assert stats.received == 0 and bus.drain() == []     # not handed on as data
    finally:
        bus.close()


def test_failed_sends_back_off_exponentially_and_recover(channel, peer, monkeypatch):
    clock = FakeClock()
    bus = CanBus('virtual', channel, send_backoff_min=0.01, send_backoff_max=0.05,
                 reopen_after_failures=100, clock=clock)
    bus.open()
    real_send = bus._bus.send

    def broken(msg, timeout=None):
        raise can.CanOperationError('Transmit buffer full')

    monkeypatch.setattr(bus._bus, 'send', broken)
    msg = vesc.encode_set_rpm(3, 1000)
    assert not bus.send(msg, 'left_rear')
    assert bus.stats().state == 'backoff'
    clock.now += 0.009
    assert not bus.send(msg, 'left_rear')          # still backing off: skipped, not tried
    assert bus.stats().sends_skipped == 1 and bus.stats().send_errors['left_rear'] == 1
    waits = []
    for _ in range(4):                             # 0.01, 0.02, 0.04, then capped at 0.05
        start = clock.now
        while not bus._retry_at <= clock.now:
            clock.now += 0.001
        waits.append(round(clock.now - start + (0.009 if not waits else 0.0), 3))
        assert not bus.send(msg, 'left_rear')
    assert waits == [0.01, 0.02, 0.04, 0.05]
    monkeypatch.setattr(bus._bus, 'send', real_send)
    clock.now += 1.0
    assert bus.send(msg, 'left_rear')
    stats = bus.stats()
    assert stats.state == 'active' and stats.send_errors['left_rear'] == 5
    assert 'Transmit buffer full' in stats.last_error
    assert peer.recv(1.0).arbitration_id == 0x303
    bus.close()


def test_many_failures_in_a_row_reopen_the_bus(channel, peer):
    clock = FakeClock()
    bus = CanBus('virtual', channel, send_backoff_min=0.0, reopen_after_failures=3, clock=clock)
    bus.open()
    first = bus._bus
    first.shutdown()                               # the interface goes away under us
    msg = vesc.encode_set_rpm(1, 1000)
    for _ in range(3):
        assert not bus.send(msg, 'left_front')
    stats = bus.stats()
    assert stats.reopened == 1 and stats.send_errors['left_front'] == 3
    assert bus._bus is not first
    assert bus.send(msg, 'left_front')
    assert peer.recv(1.0).arbitration_id == 0x301
    bus.close()


def _error_frame(err_class: int, status: int = 0) -> can.Message:
    return can.Message(arbitration_id=err_class, is_error_frame=True,
                       data=bytes([0, status, 0, 0, 0, 0, 0, 0]))


def test_bus_off_stays_through_a_reopen_and_shows_each_time(channel, peer):
    """Re-opening the socket does not restart the controller: bus-off is still bus-off.

    The kernel reports bus-off once; only a restart (``restart-ms``: CAN_ERR_RESTARTED) or
    traffic in both directions again clears it.  A second bus-off shows as the first did.
    """
    from pmeds_ros.can.driver import MotorDriverCore
    from pmeds_ros.can.health import bus_health, ERROR

    core = MotorDriverCore.from_params({})
    clock = FakeClock()
    bus = CanBus('virtual', channel, send_backoff_min=0.0, reopen_after_failures=3, clock=clock)
    bus.open()
    try:
        for round_ in range(2):
            peer.send(_error_frame(canbus.CAN_ERR_BUSOFF))
            assert wait_for(lambda: bus.stats().state == 'bus_off')
            first = bus._bus
            first.shutdown()                           # sends now fail: the bus is reopened
            for _ in range(3):
                assert not bus.send(vesc.encode_set_rpm(1, 1000), 'left_front')
            stats = bus.stats()
            assert bus._bus is not first and stats.reopened == round_ + 1
            assert stats.state == 'bus_off', stats     # not 'active' after the re-open
            assert bus_health(core, stats, 'socketcan', 'can0').level == ERROR
            assert stats.error_classes == Counter({'bus_off': round_ + 1})
            peer.send(vesc.encode_set_rpm(2, 1000))    # traffic both ways again
            assert wait_for(lambda: bus.stats().received == round_ + 1)
            assert bus.send(vesc.encode_set_rpm(1, 1000), 'left_front')
            assert bus.stats().state == 'active'
    finally:
        bus.close()


@pytest.mark.parametrize('status, state', [(0x08, 'error_warning'), (0x20, 'error_passive')])
def test_error_warning_and_passive_clear_once_traffic_flows(channel, peer, status, state):
    bus = CanBus('virtual', channel)
    bus.open()
    try:
        peer.send(_error_frame(canbus.CAN_ERR_CRTL, status))
        assert wait_for(lambda: bus.stats().state == state)
        assert bus.send(vesc.encode_set_rpm(1, 1000), 'left_front')
        assert bus.stats().state == state               # sent, but nothing heard yet
        peer.send(vesc.encode_set_rpm(2, 1000))
        assert wait_for(lambda: bus.stats().received == 1)
        assert bus.send(vesc.encode_set_rpm(1, 1000), 'left_front')
        assert bus.stats().state == 'active'
    finally:
        bus.close()


def test_unknown_interface_is_a_clear_error(channel):
    with pytest.raises((ValueError, can.CanInterfaceNotImplementedError)):
        CanBus('no_such_interface', channel).open()


class KernelQueue(can.BusABC):
    """A SocketCAN socket as the driver sees it, with the kernel's transmit queue behind it.

    ``send`` queues a frame (``txqueuelen`` long: then ENOBUFS, python-can's "Transmit buffer
    full"); :meth:`transmit` puts the queued frames on the wire while something ACKs, each
    echoed back to the socket as SocketCAN does (``receive_own_messages``: is_rx False).
    """

    def __init__(self, txqueuelen: int, clock, **kwargs) -> None:
        self.queue: list[tuple[can.Message, float]] = []
        self.echoes: 'queue.Queue[can.Message]' = queue.Queue()
        self.wire: list[tuple[can.Message, float, float]] = []   # frame, queued at, on wire at
        self.txqueuelen, self.clock = txqueuelen, clock
        self.receive_own = kwargs.get('receive_own_messages', False)
        super().__init__(channel='kq')

    def send(self, msg, timeout=None):
        if len(self.queue) >= self.txqueuelen:
            raise can.CanOperationError('Failed to transmit: No buffer space available')
        self.queue.append((msg, self.clock()))

    def transmit(self):
        for msg, queued in self.queue:
            self.wire.append((msg, queued, self.clock()))
            if self.receive_own:
                echo = can.Message(arbitration_id=msg.arbitration_id, data=msg.data,
                                   is_extended_id=True, is_rx=False)
                self.echoes.put(echo)
        self.queue.clear()

    def _recv_internal(self, timeout):
        try:
            return self.echoes.get(timeout=timeout), False
        except queue.Empty:
            return None, False

    def shutdown(self):
        super().shutdown()


@pytest.mark.parametrize('window', [4, 0])
def test_a_bus_that_stops_transmitting_replays_no_stale_commands(monkeypatch, window):
    """The motors' power goes off for 2 s (no ACK), the driver commands on at 100 Hz.

    Every frame handed to the socket is the set-point of its own tick.  With the window
    (max_frames_in_flight 4) the kernel holds only the first period's frames of the outage,
    so the bus comes back with at most those; without it, txqueuelen 1000 holds 2 s of
    stale commands and sends them in a burst (the issue this guards against).
    """
    from pmeds_ros.can.driver import MotorDriverCore

    clock = FakeClock()
    sockets = []

    def make_bus(**kwargs):
        sockets.append(KernelQueue(1000, clock, **kwargs))
        return sockets[-1]

    monkeypatch.setattr(canbus.can, 'Bus', make_bus)
    bus = CanBus('socketcan', 'can0', clock=clock, max_in_flight=window,
                 reopen_after_failures=100000)
    bus.open()
    core = MotorDriverCore.from_params({})
    core.start(clock.now)
    period, start = 0.01, clock.now
    sent_at = {}                                   # ERPM of a tick's left-front frame -> tick
    try:
        for step in range(400):                    # 4 s: the power is off from 1 s to 3 s
            clock.now = start + step * period
            rpm = -3500.0 + step                   # a new set-point each tick
            core.command([rpm, -3500.0, 3500.0, 3500.0], clock.now)
            for motor, frame in core.tick(clock.now):
                if bus.send(frame, motor.wheel) and motor.wheel == 'left_front':
                    sent_at[vesc.decode(frame).payload.value] = clock.now
            powered = not 1.0 <= step * period < 3.0
            if powered:
                sockets[0].transmit()
                if window:
                    assert wait_for(lambda: bus.stats().in_flight == 0)
            if step == 200 and window:
                stats = bus.stats()
                assert stats.state == 'not_transmitting' and stats.in_flight == 4
        comeback = start + 3.0
        burst = [(m, queued) for m, queued, on_wire in sockets[0].wire
                 if abs(on_wire - comeback) < 1e-9]
        stale = [m for m, queued in burst if queued < comeback - period]
        stats = bus.stats()
        if window:
            assert len(stale) == 4                       # one frame per controller, 2 s old
            # held: 199 ticks of the outage after its first, and the tick the power came back
            # in (its frames came before the wire moved again)
            assert stats.held_in_flight == 200 * 4 and stats.send_errors == Counter()
            assert stats.state == 'active' and stats.in_flight == 0
        else:
            assert len(stale) == 199 * 4                 # 2 s of stale commands at once
        # Whatever reached the socket carried the set-point of the tick that sent it.
        for m, queued, _ in sockets[0].wire:
            if m.arbitration_id == 0x301:
                assert sent_at[vesc.decode(m).payload.value] == queued
    finally:
        bus.close()


def test_a_lost_echo_holds_nothing_for_good_once_others_are_heard(channel, peer):
    clock = FakeClock()
    bus = CanBus('virtual', channel, clock=clock, max_in_flight=2)
    bus.open()
    lost = [(0x301, bytes(4), clock.now)] * 2                # two echoes that never came
    try:
        bus._in_flight.extend(lost)
        assert not bus.send(vesc.encode_set_rpm(1, 1000), 'left_front')
        assert bus.stats().state == 'active'          # held, but not yet for long
        clock.now += 1.0
        assert bus.stats().state == 'not_transmitting'
        # A last word (the brake of a deactivate) is never held.  Its echo comes back, and
        # echoes come in order: the two before it were lost.
        assert bus.send(vesc.encode_set_current_brake(1, 5.0), 'left_front', final=True)
        assert peer.recv(1.0).arbitration_id == 0x201
        assert wait_for(lambda: bus.stats().in_flight == 0)
        assert bus.stats().echoes_lost == 2 and bus.stats().received == 0
        # Lost with nothing sent after them: forgotten once others are heard a while later.
        bus._in_flight.extend([(0x301, bytes(4), clock.now)] * 2)
        clock.now += 1.0
        assert not bus.send(vesc.encode_set_rpm(1, 1000), 'left_front')   # nobody heard yet
        peer.send(vesc.encode_status(2, 0, 0.0, 0.0))                     # the bus works
        assert wait_for(lambda: bus.stats().received == 1)
        assert bus.send(vesc.encode_set_rpm(1, 1000), 'left_front')
        assert wait_for(lambda: bus.stats().in_flight == 0)               # its own echo back
        stats = bus.stats()
        assert stats.echoes_lost == 4 and stats.held_in_flight == 2 and stats.state == 'active'
        assert stats.received == 1                   # echoes are not data
        assert peer.recv(1.0).arbitration_id == 0x301
        # Bus-off: the kernel drops what was queued, so no echo will come for it.
        bus._in_flight.extend(lost)
        peer.send(_error_frame(canbus.CAN_ERR_BUSOFF))
        assert wait_for(lambda: bus.stats().in_flight == 0)
    finally:
        bus.close()
