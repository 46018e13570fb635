"""The lockstep's pure parts: who physics_sim waits for, and a participant's wait for its input."""

from __future__ import annotations

import pytest

from pmeds_ros.sim.lockstep import COMMANDER, InstantWait, JOIN_STREAK, WorldLock

MS = 1_000_000


def _lock(wait_for=(), timeout_s: float = 0.5) -> WorldLock:
    return WorldLock(wait_for, timeout_s, start_timeout_s=10.0, created_wall_s=0.0)


def test_the_world_starts_once_everyone_named_said_ready_or_the_start_timeout_passed():
    lock = _lock(['gap_estimator', COMMANDER])
    assert not lock.may_start(1.0)
    lock.on_ready('gap_estimator', False, 0.9)
    assert lock.missing() == [COMMANDER] and not lock.may_start(1.0)
    lock.on_ready(COMMANDER, True, 1.0)
    assert not lock.may_start(1.0)          # a READY of each after the last came up
    lock.on_ready('gap_estimator', False, 1.05)
    assert not lock.may_start(1.05)
    lock.on_ready(COMMANDER, True, 1.1)
    assert lock.may_start(1.1)
    assert _lock(['scenario']).may_start(10.5)              # gave up waiting: starts anyway


def test_a_ready_said_before_the_last_node_came_up_is_not_enough():
    # The recorder said READY before the supervisor existed; once the supervisor is up, the
    # recorder says it again only when it has matched the supervisor's publishers too.
    lock = _lock(['recorder', COMMANDER])
    for t in (0.1, 0.2, 0.3):
        lock.on_ready('recorder', True, t)
    lock.on_ready(COMMANDER, True, 0.35)
    assert not lock.may_start(0.38)                  # still unmatched: no READY since
    lock.on_ready(COMMANDER, True, 0.45)
    assert not lock.may_start(0.45)
    lock.on_ready('recorder', True, 0.5)
    assert lock.may_start(0.5)


def test_ready_answerers_are_waited_for_from_the_first_instant_the_others_not():
    lock = _lock(['gap_estimator', COMMANDER])
    lock.on_ready('gap_estimator', False, 0.5)
    lock.on_ready(COMMANDER, True, 0.5)
    lock.published(5 * MS, wall_s=1.0)
    assert lock.waiting_for() == [COMMANDER] and not lock.may_advance(1.1)
    lock.on_answer(COMMANDER, 5 * MS)
    assert lock.may_advance(1.1)
    lock.published(10 * MS, wall_s=1.2)
    lock.on_answer(COMMANDER, 5 * MS)                        # an old answer is no answer
    assert not lock.may_advance(1.3)


def test_a_silent_participant_holds_the_world_for_the_timeout_then_is_dropped_and_rejoins():
    lock = _lock(timeout_s=0.5)
    for k in range(1, JOIN_STREAK + 1):                      # answers the instants in a row
        lock.published(k * 5 * MS, wall_s=float(k))
        assert lock.may_advance(float(k))                    # not yet a participant
        lock.on_answer('scenario', k * 5 * MS)
    assert 'scenario' in lock.joined
    lock.published(100 * MS, wall_s=10.0)
    assert not lock.may_advance(10.5)                        # held...
    assert lock.may_advance(10.51)                           # ...for lockstep_timeout_s
    assert lock.timeouts == 1 and lock.last_dropped == ('scenario',) and not lock.joined
    lock.published(105 * MS, wall_s=10.6)
    assert lock.may_advance(10.6)                            # no longer waited for


def test_a_commander_slower_than_the_instants_never_joins():
    lock = _lock()
    for k in range(1, 41):
        lock.published(k * 5 * MS, wall_s=k * 0.005)
        if k % 4 == 0:                                       # 50 Hz against 200 Hz instants
            lock.on_answer(COMMANDER, k * 5 * MS)
        assert lock.may_advance(k * 0.005)
    assert not lock.joined


def test_answers_from_the_future_or_unstamped_are_ignored():
    lock = _lock()
    lock.published(5 * MS, 0.0)
    lock.on_answer(COMMANDER, 0)
    lock.on_answer(COMMANDER, 10 * MS)
    assert not lock._streak and not lock.joined


def test_bad_timeouts_are_refused():
    with pytest.raises(ValueError):
        WorldLock((), 0.0, 1.0, 0.0)


def test_a_step_waits_for_its_input_and_gives_up_once_then_no_longer_waits():
    wait = InstantWait(0.2)
    wait.due(5 * MS, wall_s=0.0)
    assert wait.take(0.1) is None                            # no gap estimate of 5 ms yet
    wait.input(5 * MS)
    assert wait.take(0.1) == 5 * MS and wait.take(0.1) is None
    wait.due(10 * MS, wall_s=1.0)
    assert wait.take(1.1) is None and wait.take(1.21) == 10 * MS   # gave up after 0.2 s
    assert wait.gave_up == 1
    wait.due(15 * MS, wall_s=2.0)
    assert wait.take(2.0) == 15 * MS                         # the input is not back: no wait
    wait.input(15 * MS)
    wait.due(20 * MS, wall_s=3.0)
    assert wait.take(3.0) is None                            # back: waited for again


def test_an_input_from_a_restarted_clock_is_taken_as_the_newest():
    wait = InstantWait(0.2)
    wait.input(50_000 * MS)
    wait.input(5 * MS)                                       # the simulator started again
    wait.due(5 * MS, wall_s=0.0)
    assert wait.take(0.0) == 5 * MS


def test_zero_wait_never_waits():
    wait = InstantWait(0.0)
    wait.due(5 * MS, wall_s=0.0)
    assert wait.take(0.0) == 5 * MS


def test_an_instant_whose_work_ran_is_not_due_again():
    wait = InstantWait(0.2)
    wait.input(5 * MS)
    wait.due(5 * MS, wall_s=0.0)
    assert wait.take(0.0) == 5 * MS
    wait.due(5 * MS, wall_s=0.1)           # the clock of an instant the estimate already ran
    assert wait.take(0.1) is None and wait.taken_ns == 5 * MS


def test_after_a_clock_restart_the_instants_of_the_new_time_line_are_due():
    # A supervisor that outlives its simulator: the old world ran to 50 s, the new one
    # starts at 0.  Its instants must run at once, not once it passes 50 s.
    wait = InstantWait(0.2)
    wait.input(50_000 * MS)
    wait.due(50_000 * MS, wall_s=0.0)
    assert wait.take(0.0) == 50_000 * MS
    wait.due(5 * MS, wall_s=1.0)                             # the new clock, before its input
    assert wait.take(1.0) is None                            # waits for the new input...
    wait.input(5 * MS)
    assert wait.take(1.0) == 5 * MS                          # ...and runs on it
    wait.due(10 * MS, wall_s=1.01)
    wait.input(10 * MS)
    assert wait.take(1.01) == 10 * MS


def test_work_done_outside_take_is_not_due_again_on_either_time_line():
    wait = InstantWait(0.2)
    wait.ran(50_000 * MS)                                    # an e-stop step at 50 s
    wait.due(50_000 * MS, wall_s=0.0)
    assert wait.take(0.0) is None
    wait.ran(5 * MS)                                         # an e-stop on a restarted clock
    assert wait.taken_ns == 5 * MS
    wait.due(5 * MS, wall_s=1.0)
    assert wait.take(1.0) is None
    wait.due(10 * MS, wall_s=1.0)
    wait.input(10 * MS)
    assert wait.take(1.0) == 10 * MS


def test_a_recorder_that_has_not_heard_every_other_participant_holds_the_start():
    # Beside busy loops the recorder discovered the supervisor 2 s after the supervisor's
    # READY, its own READYs all along: the bag lost the flight's first second of commands.
    lock = _lock(['recorder', COMMANDER, 'gap_estimator'])
    lock.on_ready('gap_estimator', False, 0.1)
    lock.on_ready(COMMANDER, True, 0.1)
    lock.on_ready('recorder', True, 0.1, heard=['gap_estimator'])
    for t in (0.2, 0.3, 0.4):                        # READY again, all of them
        lock.on_ready('gap_estimator', False, t)
        lock.on_ready(COMMANDER, True, t)
        lock.on_ready('recorder', True, t, heard=['gap_estimator'])
        assert not lock.may_start(t)                 # the recorder has not heard the commander
    lock.on_ready('recorder', True, 0.5, heard=['gap_estimator', COMMANDER])
    assert lock.may_start(0.5)
    late = _lock(['recorder'])
    late.on_ready('recorder', True, 0.1, heard=[])
    late.on_ready('recorder', True, 0.2, heard=[])
    assert late.may_start(0.2)                       # nobody else: nothing to hear
    assert not _lock(['recorder', 'scenario']).may_start(9.0)
    held = _lock(['recorder', 'scenario'])
    held.on_ready('scenario', True, 0.1)
    held.on_ready('recorder', True, 0.1, heard=[])
    assert not held.may_start(9.9) and held.may_start(10.5)   # the start timeout still ends it
