"""CanBus on python-can's virtual bus: queueing, candump log, error frames, send back-off."""

import time
import uuid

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
    from collections import Counter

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
