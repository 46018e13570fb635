"""Scenario files and the sequencer, without any middleware."""

from __future__ import annotations

import numpy as np
import pytest

from pmeds_ros.paper.schedules import get_schedule
from pmeds_ros.tools.scenario_steps import (load_scenario, MODES, named_scenarios,
                                            parse_scenario, ScenarioError)
from pmeds_ros.tools.sequencer import holds, Observed, progress_line, Sequencer

HOVER, IDLE = MODES['HOVER'], MODES['IDLE']


def test_every_named_scenario_loads():
    names = set(named_scenarios())
    assert {'paper_4_1', 'paper_4_2', 'paper_4_3', 'paper_closed_loop', 'turn'} <= names
    for name in names:
        scenario = load_scenario(name)
        assert scenario.steps and scenario.name == name
    assert not load_scenario('paper_4_2').needs_supervisor
    assert load_scenario('paper_4_2').bringup == {'supervisor': False}
    assert load_scenario('paper_closed_loop').needs_supervisor


@pytest.mark.parametrize('steps, words', [
    ([{'hop': 1}], 'step 1: needs exactly one of'),
    ([{'wait': -1}], 'step 1.wait: expected a number >= 0'),
    ([{'wait': 1}, {'wait_until': {'mode': 'FLYING'}}],
     "step 2.wait_until.mode: unknown mode 'FLYING'"),
    ([{'wait_until': {'altitude': 3}}], "unknown condition 'altitude'"),
    ([{'twist': {'linear_x': 1.0}}], 'needs either duration or until'),
    ([{'twist': {'linear_y': 1.0}, 'duration': 1}], 'twist takes linear_x'),
    ([{'rpm': {'to': [1, 2, 3]}}], 'rpm.to needs 4 values'),
    ([{'rpm': {'points': [[1, 0, 0, 0, 0], [0, 1, 1, 1, 1]]}}], 'not decrease'),
    ([{'rpm': {'schedule': '9.9'}}], "unknown schedule '9.9'"),
    ([{'levitate': 'yes'}], 'levitate must be true or false'),
    ([{'wait': 1, 'colour': 'red'}], "unknown keys ['colour']"),
])
def test_bad_steps_are_refused_with_the_step_named(steps, words):
    with pytest.raises(ScenarioError, match='demo') as err:
        parse_scenario({'steps': steps}, 'demo')
    assert words in str(err.value)


def test_unknown_name_lists_the_named_ones():
    with pytest.raises(ScenarioError, match='paper_closed_loop'):
        load_scenario('no_such_scenario')


def test_conditions():
    seen = Observed(mode=HOVER, speed=1.06, heave=0.009)
    assert holds({'mode': (HOVER,), 'speed_ge': 1.05}, seen)
    assert not holds({'mode_not': (HOVER,)}, seen)
    assert not holds({'speed_le': 1.0}, seen)
    assert holds({'abs_speed_le': 0.03}, Observed(speed=-0.02))
    assert not holds({'heave_ge': 0.006}, Observed(mode=HOVER))   # unseen never holds
    assert holds({'heave_le': 0.01, 'heave_ge': 0.008}, seen)


def _closed_loop_run(refuse_land: bool = False):
    """Drive the closed-loop scenario against a crude car model; return the log."""
    seq = Sequencer(load_scenario('paper_closed_loop'))
    seen = Observed(mode=IDLE, speed=0.0, heave=0.005)
    levitating, log, target = False, [], 0.0
    t = 0.0
    while t < 200.0:
        out = seq.update(t, seen)
        for call in out.calls:
            if call.service == 'levitate':
                ok = not (refuse_land and call.value is False)
                seq.answer(call.id, ok, '' if ok else 'not while driving')
                levitating = call.value if ok else levitating
        if out.done or out.failure:
            return seq, out, log
        target = out.twist[0] if out.twist else 0.0
        seen.speed += float(np.clip(target - seen.speed, -0.02, 0.02))   # 0.4 m/s^2 at 20 Hz
        seen.mode = (HOVER if levitating else IDLE) if t > 3.0 else IDLE
        log.append((t, out.step, target, seen.speed))
        t += 0.05
    raise AssertionError('the scenario never ended')


def test_closed_loop_sequence_lifts_drives_brakes_and_lands():
    seq, out, log = _closed_loop_run()
    assert out.done and out.failure is None and out.fraction == 1.0
    speeds = np.array([r[3] for r in log])
    assert speeds.max() >= 1.05                       # reached 1.1 m/s before cruising
    cruise = [r for r in log if seq.steps[min(r[1], len(seq.steps) - 1)].label == 'cruise']
    assert 4.9 <= cruise[-1][0] - cruise[0][0] <= 5.1 and all(r[2] == 1.1 for r in cruise)
    assert abs(speeds[-1]) <= 0.03                   # braked to rest before landing
    assert seq.twist is None                         # landing clears the target


def test_refused_service_fails_the_scenario_with_the_reason():
    _, out, _ = _closed_loop_run(refuse_land=True)
    assert out.failure and 'step 9 (land)' in out.failure and 'not while driving' in out.failure


def test_wait_until_timeout_reports_what_was_seen():
    seq = Sequencer(parse_scenario({'steps': [{'wait_until': {'mode': 'HOVER'},
                                               'timeout': 5}]}))
    assert seq.update(0.0, Observed(mode=IDLE)).failure is None
    out = seq.update(5.0, Observed(mode=IDLE, speed=0.0))
    assert 'not reached within 5 s' in out.failure and 'mode IDLE' in out.failure


def test_rpm_schedule_is_the_physics_cores_and_is_held_then_ramped():
    seq = Sequencer(load_scenario('paper_4_3'))
    sched = get_schedule('4.3')
    for t in (0.0, 3.0, 9.5, 13.7, 17.5, 22.0, 23.0):
        np.testing.assert_allclose(seq.update(t, Observed()).rpm, sched.rpm(t), atol=1e-6)
    end = sched.duration_s
    held = seq.update(end, Observed()).rpm
    np.testing.assert_allclose(held, sched.rpm(end))
    half = seq.update(end + 4.0, Observed())            # ramp to zero over 8 s: halfway
    assert half.label == 'ramp down and land'
    np.testing.assert_allclose(half.rpm, held / 2.0, atol=1e-6)
    np.testing.assert_allclose(seq.update(end + 8.0, Observed()).rpm, 0.0, atol=1e-9)
    assert seq.update(end + 10.0, Observed()).done


def test_points_and_progress_line():
    seq = Sequencer(parse_scenario({'steps': [
        {'rpm': {'points': [[0, 0, 0, 0, 0], [2, -1000, -1000, 1000, 2000]]}}]}))
    seq.update(0.0, Observed())                         # a step's time starts when it does
    out = seq.update(1.0, Observed())
    np.testing.assert_allclose(out.rpm, [-500, -500, 500, 1000])
    line = progress_line(out, 1.0, 1)
    assert '50.0%' in line and 'step 1/1' in line


def test_estop_call_and_zeroed_twist():
    seq = Sequencer(parse_scenario({'steps': [
        {'twist': {'linear_x': 0.5}, 'duration': 1.0}, 'estop', {'wait': 1.0}]}))
    assert seq.update(0.0, Observed()).twist == (0.5, 0.0)
    out = seq.update(1.0, Observed())
    (call,) = out.calls
    assert call.service == 'estop' and out.twist == (0.5, 0.0)
    seq.answer(call.id, True)
    out = seq.update(1.1, Observed())
    assert out.twist is None and out.step == 2


def test_refused_call_is_retried_within_retry_for():
    seq = Sequencer(parse_scenario({'steps': [{'levitate': True, 'retry_for': 2.0}]}))
    out = seq.update(0.0, Observed())
    (first,) = out.calls
    seq.answer(first.id, False, 'no fresh gap estimate')
    assert seq.update(0.1, Observed()).calls == [] and seq.failure is None
    out = seq.update(0.6, Observed())                  # asked again after 0.5 s
    (second,) = out.calls
    assert second.id != first.id and second.value is True
    seq.answer(second.id, True)
    assert seq.update(0.7, Observed()).done


def test_refusals_past_retry_for_fail():
    seq = Sequencer(parse_scenario({'steps': [{'land': True, 'retry_for': 1.0}]}))
    t, out = 0.0, seq.update(0.0, Observed())
    while not out.failure:
        for call in out.calls:
            assert call.value is False
            seq.answer(call.id, False, 'busy')
        t += 0.1
        out = seq.update(t, Observed())
        assert t < 5.0
    assert 'refused: busy' in out.failure and t <= 1.2
    with pytest.raises(ScenarioError, match='retry_for belongs to'):
        parse_scenario({'steps': [{'wait': 1, 'retry_for': 2}]})


def test_fault_mode_aborts_unless_awaited():
    seq = Sequencer(parse_scenario({'steps': [{'wait': 10.0}]}))
    seq.update(0.0, Observed(mode=IDLE))
    out = seq.update(1.0, Observed(mode=MODES['FAULT'], faults=('gap estimate invalid',)))
    assert out.failure == ('step 1 (wait 10.0s): the supervisor went to FAULT '
                           '(faults: gap estimate invalid)')
    awaited = Sequencer(parse_scenario({'steps': [{'wait_until': {'mode': 'FAULT'}}]}))
    assert awaited.update(0.0, Observed(mode=MODES['FAULT'])).done
    relaxed = Sequencer(parse_scenario({'abort_on': [], 'steps': [{'wait': 1.0}]}))
    assert relaxed.update(0.0, Observed(mode=MODES['FAULT'])).failure is None
    estop = parse_scenario({'abort_on': ['FAULT', 'ESTOP'], 'steps': [{'wait': 1.0}]})
    assert estop.abort_on == (MODES['FAULT'], MODES['ESTOP'])


def test_faults_are_set_once_at_their_time_in_order():
    tree = {'steps': [{'wait': 5.0}],
            'faults': [{'at': 3.0, 'set': {'fault.motor_failed': ['left_rear']}},
                       {'at': 1.0, 'set': {'fault.sensor_bias_m': [0.0, 0.002, 0.0, 0.0]}}]}
    seq = Sequencer(parse_scenario(tree))
    sent = [(t, seq.update(t, Observed()).faults) for t in (0.0, 0.995, 1.0, 2.0, 3.0, 4.0)]
    assert [(t, f) for t, f in sent if f] == [
        (1.0, [{'fault.sensor_bias_m': [0.0, 0.002, 0.0, 0.0]}]),
        (3.0, [{'fault.motor_failed': ['left_rear']}])]


@pytest.mark.parametrize('faults, words', [
    ({'at': 1.0}, 'faults must be a list'),
    ([{'at': 1.0}], 'expected {at'),
    ([{'at': -1.0, 'set': {'fault.motor_failed': ['left_rear']}}], 'faults[1].at'),
    ([{'at': 1.0, 'set': {'fault.motor_faild': ['left_rear']}}], 'unknown fault.motor_faild'),
    ([{'at': 1.0, 'set': {'fault.motor_failed': ['left_middle']}}], "unknown wheel 'left_m"),
    ([{'at': 1.0, 'set': {'fault.sensor_bias_m': [1.0, 0, 0, 0]}}], 'outside'),
])
def test_bad_faults_are_refused_with_the_entry_named(faults, words):
    with pytest.raises(ScenarioError) as err:
        parse_scenario({'steps': [{'wait': 1.0}], 'faults': faults}, 'bad')
    assert words in str(err.value), str(err.value)
