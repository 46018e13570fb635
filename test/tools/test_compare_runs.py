"""compare_runs: what makes two recorded flights the same flight."""

from __future__ import annotations

import numpy as np

from pmeds_ros.tools.compare_runs import differences, FlightTrace

MS = 1_000_000


def _trace(rpm_at_20: float = 100.0, modes=((5 * MS, 0), (10 * MS, 1), (30 * MS, 0))):
    commands = {t * MS: np.full(4, float(t)) for t in range(5, 45, 5)}
    commands[20 * MS] = np.full(4, rpm_at_20)
    return FlightTrace(commands, list(modes))


def test_the_same_commands_and_modes_are_the_same_flight():
    assert differences(_trace(), _trace()) == []


def test_a_command_off_by_more_than_the_tolerance_is_reported_with_its_stamp():
    problems = differences(_trace(), _trace(rpm_at_20=100.0 + 1e-6))
    assert len(problems) == 1 and 't=0.020 s' in problems[0]
    assert differences(_trace(), _trace(rpm_at_20=100.0 + 1e-6), tolerance_rpm=1e-5) == []


def test_other_mode_changes_or_missing_stamps_differ():
    assert any('mode changes' in p for p in differences(
        _trace(), _trace(modes=((5 * MS, 0), (15 * MS, 1), (30 * MS, 0)))))
    short = _trace()
    del short.commands[40 * MS]
    only = [p for p in differences(_trace(), short) if 'in one bag only' in p]
    assert len(only) == 1 and 'from t=0.040 s to t=0.040 s' in only[0], only


def test_until_landed_ends_at_the_first_idle_after_flying():
    trace = _trace().until_landed()
    assert max(trace.commands) == 30 * MS
    assert trace.mode_changes == [(5 * MS, 0), (10 * MS, 1), (30 * MS, 0)]
    # never landed: the whole trace
    flying = _trace(modes=((5 * MS, 0), (10 * MS, 1))).until_landed()
    assert len(flying.commands) == len(_trace().commands)
