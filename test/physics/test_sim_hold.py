"""Pacing: the simulation waits, briefly, for a gap estimate or command that trails it."""

from pmeds_ros.physics.sim_runtime import SIM_PARAMS, TrailingHold


def test_holds_while_the_stream_trails_and_lets_go_once_it_catches_up():
    hold = TrailingHold(0.1, 0.5)
    assert not hold.hold(5.0, 100.0)            # nothing heard yet: a node not started
    hold.stamped(4.95)
    assert not hold.hold(5.0, 100.0)            # 50 ms behind: fine
    assert hold.hold(5.2, 100.1)                # 250 ms behind: wait
    assert hold.hold(5.2, 100.3)
    hold.stamped(5.15)
    assert not hold.hold(5.2, 100.35)           # caught up
    assert hold.holds == 1


def test_a_dead_stream_stops_the_world_only_for_the_longest_wait():
    hold = TrailingHold(0.1, 0.5)
    hold.stamped(1.0)
    assert hold.hold(1.5, 10.0)
    assert hold.hold(1.5, 10.49)
    assert not hold.hold(1.5, 10.51)            # gave up: the world goes on
    assert not hold.hold(3.0, 12.0)             # and does not wait again...
    hold.stamped(2.95)
    assert not hold.hold(3.0, 12.1)
    assert hold.hold(3.5, 12.2)                 # ... until the stream has caught up once
    assert hold.holds == 2


def test_unset_stamps_and_zero_lag_never_hold():
    hold = TrailingHold(0.1, 0.5)
    hold.stamped(0.0)                           # a header left unset
    assert not hold.hold(10.0, 1.0)
    off = TrailingHold(0.0, 0.5)
    off.stamped(1.0)
    assert not off.hold(10.0, 1.0)
    names = {s.name for s in SIM_PARAMS}
    assert {'hold_for_lag_s', 'hold_max_s'} <= names
