"""Malformed wheel commands, wrongly typed messages and bad parameters at the motor side.

physics_sim and motor_driver (virtual CAN bus, emulated VESCs) each get a 40-100 Hz stream of
valid wheel commands with NaN, inf, huge and just-over-the-limit commands mixed in.  Nothing
outside the limits reaches the motors (``wheel_rpm/measured`` finite, |rpm| <= 6000), every
refusal is counted by reason on ``diagnostics``, the node keeps running and keeps its rate.
A String publisher on ``wheel_rpm/command`` matches no subscription (DDS refuses the type).
Bad parameter values through ``SetParameters`` are refused and leave the value unchanged.
"""

from __future__ import annotations

import math
import time

from pmeds_msgs.msg import WheelRpm
import pytest
from std_msgs.msg import String

from graph_harness import ForeignPublisher, Graph, Observer, rpm_of

RPM_LIMIT = 6000.0
GOOD = (-1000.0, -1000.0, 1000.0, 1000.0)
BAD = {   # reason -> commands
    'nan': [(math.nan, -1000.0, 1000.0, 1000.0), (-1000.0, -1000.0, 1000.0, math.nan)],
    'inf': [(math.inf, -1000.0, 1000.0, 1000.0), (-1000.0, -math.inf, 1000.0, 1000.0)],
    'huge': [(-1e300, -1000.0, 1000.0, 1000.0), (-1000.0, -1000.0, 1e12, 1000.0),
             (-1000.0, -1000.0, 1000.0, RPM_LIMIT + 1.0)],
}


def _feed(obs: Observer, seconds: float, spacing: float = 0.01,
          period: float = 0.02) -> dict[str, int]:
    """Publish a valid command and, ``spacing`` s later, a bad one, once every ``period`` s.

    With ``spacing`` 0 the bad command arrives right behind the good one.  Returns the
    counts sent by kind.
    """
    pub = obs.publisher('wheel_rpm/command', WheelRpm)
    bad = [(kind, c) for kind, commands in BAD.items() for c in commands]
    sent = {'good': 0, **{k: 0 for k in BAD}}
    end, i = time.monotonic() + seconds, 0
    while time.monotonic() < end:
        for (kind, rpm), pause in ((('good', GOOD), spacing),
                                   (bad[i % len(bad)], period - spacing)):
            msg = WheelRpm()
            msg.left_front, msg.right_front, msg.left_rear, msg.right_rear = rpm
            pub.publish(msg)
            sent[kind] += 1
            obs.spin(pause)
        i += 1
    sent['end'] = time.monotonic()
    return sent


def _obeyed(obs: Observer, sent: dict, tolerance: float) -> None:
    """During the last second of the feed the wheels ran at the valid command."""
    late = [rpm_of(m) for w, _, m in obs.since('wheel_rpm/measured', sent['end'] - 1.0)
            if w <= sent['end']]
    assert late, 'no wheel_rpm/measured during the feed'
    for rpm in late:
        assert rpm == pytest.approx(GOOD, abs=tolerance), 'valid commands must be obeyed'


def _wrong_type_is_not_matched(obs: Observer) -> None:
    """A String on wheel_rpm/command (another participant) matches no node's reader."""
    rpm_pub = obs.publisher('wheel_rpm/command', WheelRpm)
    assert obs.spin_until(lambda: rpm_pub.get_subscription_count() >= 1, 10.0)
    foreign = ForeignPublisher('wheel_rpm/command', String)
    try:
        for _ in range(100):
            foreign.pub.publish(String(data='left_front: 6000'))
        obs.spin(1.0)
        assert foreign.matched() == 0, 'DDS matched a String publisher to a WheelRpm reader'
    finally:
        foreign.close()


def _check_measured(obs: Observer, since: float) -> int:
    measured = obs.since('wheel_rpm/measured', since)
    assert measured, 'no wheel_rpm/measured'
    for _, _, msg in measured:
        rpm = rpm_of(msg)
        assert all(math.isfinite(x) and abs(x) <= RPM_LIMIT for x in rpm), rpm
    return len(measured)


def _wait_diag(obs: Observer, name: str, key: str, value: int, timeout: float = 10.0) -> dict:
    def done() -> bool:
        kv = obs.diag.get(name, {})
        return key in kv and int(float(kv[key])) >= value
    obs.spin_until(done, timeout)
    return obs.diag.get(name, {})


def test_physics_sim_refuses_and_counts_bad_commands(ros_env, ros_context, tmp_path):
    # The motors' command timeout is not under test: at its 0.5 s a feed stalled that long on
    # an overloaded machine let the wheels ramp down (794 rpm for 1000) mid-feed.
    params = {'physics_sim': {'command_timeout_s': '5.0'}}
    with Graph(ros_env, tmp_path, params=params) as g:
        g.start('physics_sim')
        obs = Observer(ros_context)
        try:
            assert obs.spin_until(lambda: obs.latest('wheel_rpm/measured') is not None, 30.0), \
                g.logs()
            _wrong_type_is_not_matched(obs)

            start = time.monotonic()
            # 25 ms between commands (40 a second): physics_sim's reader keeps the newest
            # command only (depth 1), and one that a later one displaced before the node ran
            # is never seen.  Counts fall short of what was sent by the commands of the
            # node's stalls (on a loaded CI machine 22 % of the good ones at 10 ms apart), and
            # never exceed it; a kind left uncounted falls far short.
            sent = _feed(obs, 4.0, spacing=0.025, period=0.05)
            name = 'physics_sim: commands'
            refused = sent['nan'] + sent['inf'] + sent['huge']
            _wait_diag(obs, name, 'refused', refused, timeout=3.0)
            kv = obs.diag[name]
            for key, kind in (('refused_nan', 'nan'), ('refused_inf', 'inf'),
                              ('refused_out_of_range', 'huge'), ('accepted', 'good')):
                assert 0.5 * sent[kind] <= int(kv[key]) <= sent[kind], (key, sent, kv)
            assert int(kv['refused']) == sum(int(kv[f'refused_{k}']) for k in (
                'nan', 'inf', 'out_of_range', 'malformed')), kv
            assert obs.diag_level[name] in (0, 1)
            count = _check_measured(obs, start)
            # measured at 100 Hz of sim time, whatever the sim's pace against the wall clock
            # (a loaded machine slows a free-running sim; the soak benchmark times it)
            stamps = [s for _, s, _ in obs.since('wheel_rpm/measured', start)]
            assert count >= 0.8 * 100 * (stamps[-1] - stamps[0]), (count, stamps[-1] - stamps[0])
            _obeyed(obs, sent, 100.0)
            assert g.alive('physics_sim'), g.logs()

            # Right behind a valid command, a bad one may displace it from physics_sim's
            # depth-1 reader queue (it acts on the newest command only, as a motor controller
            # does): then few valid commands get through, the motors time out and brake.
            # Safe, but a misbehaving second publisher can stop the car this way.  How many
            # are displaced depends on the machine's load (none when the node keeps up with
            # a slow publisher); what may not depend on it: nothing counted twice, nothing
            # bad reaching the motors.
            start = time.monotonic()
            before = {k: int(obs.diag[name][k]) for k in ('accepted', 'refused')}
            sent = _feed(obs, 3.0, spacing=0.0)
            obs.spin(1.0)
            kv = obs.diag[name]
            assert int(kv['accepted']) - before['accepted'] <= sent['good'], kv
            assert int(kv['refused']) - before['refused'] <= \
                sent['nan'] + sent['inf'] + sent['huge'], kv
            _check_measured(obs, start)
            assert g.alive('physics_sim'), g.logs()
        finally:
            obs.close()


def test_motor_driver_refuses_and_counts_bad_commands(ros_env, ros_context, tmp_path):
    params = {'motor_driver': {'interface': 'virtual', 'channel': f'faults{id(tmp_path)}',
                               'emulate_controllers': 'true'}}
    with Graph(ros_env, tmp_path, params=params) as g:
        g.start('motor_driver')
        obs = Observer(ros_context)
        try:
            assert obs.spin_until(lambda: 'motor_driver: CAN bus' in obs.diag, 30.0), g.logs()
            _wrong_type_is_not_matched(obs)

            start = time.monotonic()
            sent = _feed(obs, 4.0)
            name = 'motor_driver: CAN bus'
            refused = sent['nan'] + sent['inf'] + sent['huge']
            kv = _wait_diag(obs, name, 'commands_refused', refused)
            assert int(kv['refused.nan']) == sent['nan'], kv
            assert int(kv['refused.inf']) == sent['inf'], kv
            assert int(kv['refused.out_of_range']) == sent['huge'], kv
            assert int(kv['commands_refused']) == refused, kv
            assert int(kv['commands_accepted']) == sent['good'], kv
            count = _check_measured(obs, start)
            # the feed of bad commands never stops the measured rpm; its 50 Hz on the wall
            # clock is for an idle machine, which the soak benchmark times (not this test)
            assert count >= 0.4 * 50 * 4.0, f'measured at {count / 4.0:.0f} Hz'
            _obeyed(obs, sent, 150.0)
            assert g.alive('motor_driver'), g.logs()
        finally:
            obs.close()


BAD_PARAMETERS = {
    'physics_sim': {'real_time_factor': [-1.0, math.nan, math.inf, 1e9, 'fast'],
                    'command_timeout_s': [0.0, -1.0, math.nan],
                    'timeout_action': ['explode', 3],
                    'fault.sensor_dead': [['nowhere'], ['left_front', 'bogus']],
                    'fault.sensor_bias_m': [[1.0, 0.0, 0.0, 0.0], [math.nan] * 4, [0.0]],
                    'fault.motor_cap_rpm': [[9000.0, 0.0, 0.0, 0.0], [-1.0] * 4],
                    'fault.sensor_noise_factor': [[1e6] * 4],
                    'car.mass_kg': [100.0],
                    'seed': [7]},
    'gap_estimator': {'estimator.gate_sigma': [1.0, math.nan, 'wide'],
                      'estimator.process_model': ['bogus'],
                      'estimator.sensor_timeout_s': [0.0, 5.0]},
    'motor_driver': {'command_timeout_s': [-1.0, math.nan], 'ramp_down_rpm_per_s': [math.inf],
                     'interface': ['socketcan']},
}


@pytest.mark.parametrize('node', sorted(BAD_PARAMETERS))
def test_bad_parameters_are_refused_and_change_nothing(node, ros_env, ros_context, tmp_path):
    params = {'motor_driver': {'interface': 'virtual', 'channel': f'params{id(tmp_path)}',
                               'emulate_controllers': 'true'}}
    with Graph(ros_env, tmp_path, params=params) as g:
        g.start(node)
        obs = Observer(ros_context)
        try:
            names = list(BAD_PARAMETERS[node])
            before = obs.get_parameters(node, names, timeout=30.0)
            for name, values in BAD_PARAMETERS[node].items():
                for value in values:
                    (result,) = obs.set_parameters(node, {name: value})
                    assert not result.successful, f'{node} took {name}={value!r}'
                    assert result.reason, f'{node} refused {name}={value!r} without a reason'
            after = obs.get_parameters(node, names)
            for name in names:
                assert after[name] == before[name] or (
                    isinstance(before[name], float) and math.isnan(before[name])), name
            assert g.alive(node), g.logs()
        finally:
            obs.close()
