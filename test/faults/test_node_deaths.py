"""Each node killed (SIGKILL) in flight and restarted: the car ends safe, the graph recovers.

One graph (physics_sim, gap_estimator, supervisor, recorder with splitting) for all cases:
- supervisor killed while driving: physics_sim's command timeout brakes the motors (no
  runaway, the car sits down and rolls to a stop); a restarted supervisor comes up IDLE and
  the car flies again without restarting anything else;
- gap_estimator killed in hover: the supervisor faults on the stale gap and lands; after a
  restart the gap is valid again, the fault clears and the car flies again;
- physics_sim killed in hover (the motor side and the clock): the supervisor stops commanding
  (its timers run on the dead clock); the restarted simulator starts at rest with its clock
  back at 0: the supervisor and gap_estimator notice the jump and drop what they held, the
  supervisor faults without spinning the new car up, and flies again once cleared;
- recorder killed: flight goes on untouched; its finished bag parts are readable.
"""

from __future__ import annotations

import os
import time

import numpy as np
import pytest
from rosbags.rosbag2 import Reader

from graph_harness import (FAULT, HOVER, IDLE, lift_off, observed_graph, Observer,
                           restart_dead, RESTING_GAP_M, rpm_of, set_sim_faults, stamp_s,
                           to_idle, wait_mode)

FACTOR = float(os.environ.get('PMEDS_FAULTS_RTF', '1.0'))
RPM_MAX = 6000.0
WAIT = 60.0


@pytest.fixture(scope='module')
def car(tmp_path_factory):
    work = tmp_path_factory.mktemp('deaths')
    params = {'recorder': {'max_bag_duration': '2.0', 'output': str(work / 'bag')}}
    with observed_graph(work, 'physics_sim', 'gap_estimator', 'supervisor', 'recorder',
                        real_time_factor=FACTOR, params=params, timeout=WAIT) as graph_obs:
        yield graph_obs


def _settled(obs: Observer) -> bool:
    gap = obs.latest('gap')
    return gap is not None and gap.valid and abs(gap.heave_rate) < 0.005 and \
        abs(gap.pitch_rate) < 0.02 and abs(gap.roll_rate) < 0.02


@pytest.fixture
def flying(car):
    """The car in a settled hover (each kill lands in steady flight, not the lift-off swing)."""
    graph, obs = car
    restart_dead(graph, obs, WAIT)  # a failed case leaves its node dead: one failure stays one
    obs.steer(None)
    set_sim_faults(obs)
    to_idle(obs, WAIT, quick=True)
    lift_off(obs, WAIT)
    obs.spin_sim(1.0, WAIT)
    assert obs.spin_until(lambda: _settled(obs), WAIT), f'no settled hover: {obs.latest("gap")}'
    yield graph, obs
    obs.steer(None)


def _bounded(obs: Observer, since: float) -> None:
    for topic in ('wheel_rpm/command', 'wheel_rpm/measured'):
        rows = np.array([rpm_of(m) for _, _, m in obs.since(topic, since)])
        if rows.size:
            assert np.all(np.isfinite(rows)) and np.all(np.abs(rows) <= RPM_MAX), topic


def _wheels_stop(obs: Observer, since: float, braked_after_s: float | None = None) -> None:
    """The motors come to rest, no wheel far beyond what it was last told, none speeding up
    once braked.

    Each wheel's reference is the largest of its first measured rpm and every command from
    0.2 s before the loss on: a car still accelerating keeps spinning up toward its last
    command, and a torque-limited speed loop catching up from far below overshoots it (by
    310 rpm on 3766 in CI), so up to a fifth beyond it is a motor, not a runaway.

    :param braked_after_s: sim seconds after physics_sim first reported its commands timed
        out (the motor side has taken over) from which no wheel may speed up.  Dated by that
        report's stamp: a loaded observer takes in a second of flight from before the loss,
        and the last commands of a SIGKILLed supervisor may never arrive.
    """
    assert obs.spin_until(lambda: max(abs(x) for x in rpm_of(
        obs.latest('wheel_rpm/measured'))) < 50.0, WAIT), obs.latest('wheel_rpm/measured')
    records = obs.since('wheel_rpm/measured', since)
    measured = np.abs(np.array([rpm_of(m) for _, _, m in records]))
    commanded = [rpm_of(m) for _, _, m in obs.since('wheel_rpm/command', since - 0.2)]
    bound = 1.2 * np.max(np.abs([measured[0], *commanded]), axis=0) + 100.0
    rose = np.flatnonzero(np.any(measured > bound, axis=1))
    assert not rose.size, (
        f'an rpm rose after the loss: runaway: {measured[rose[0]]} at sim '
        f'{records[rose[0]][1]:.2f} s (bound {bound}, first {measured[0]} at '
        f'{records[0][1]:.2f} s); modes {obs.modes_since(since)}; {obs.diag_find("supervisor")}')
    if braked_after_s is not None:
        sim = np.array([r[1] for r in records])
        timed_out = [s for _, s, m in obs.since('diagnostics', since) if any(
            x.name == 'physics_sim: commands' and any(
                kv.key == 'mode' and kv.value == 'timed_out' for kv in x.values)
            for x in m.status)]
        assert timed_out, 'physics_sim never reported its commands timed out'
        braked = measured[sim >= timed_out[0] + braked_after_s]
        lowest = np.minimum.accumulate(braked, axis=0)
        # (150 rpm: a coasting wheel is dragged toward the rolling car's plate speed)
        sped_up = np.flatnonzero(np.any(braked > lowest + 150.0, axis=1))
        assert not sped_up.size, \
            f'a braked wheel sped up: {braked[sped_up[0]]} after {lowest[sped_up[0]]}'
    _bounded(obs, since)


def _on_wheels(obs: Observer) -> None:
    obs.spin_sim(1.0, WAIT)
    assert abs(obs.heave() - RESTING_GAP_M) < 5e-4, obs.heave()


def test_supervisor_killed_while_driving(flying):
    graph, obs = flying
    obs.steer(0.5)
    assert obs.spin_until(lambda: obs.latest('odom').twist.twist.linear.x > 0.3, WAIT)
    killed = time.monotonic()
    graph.kill('supervisor')
    obs.steer(None)
    _wheels_stop(obs, killed, braked_after_s=0.1)
    kv = obs.diag.get('physics_sim: commands', {})
    assert kv.get('mode') == 'timed_out', kv
    assert obs.spin_until(lambda: abs(obs.latest('odom').twist.twist.linear.x) < 0.05, WAIT), \
        'the car kept rolling'
    _on_wheels(obs)
    truth = np.array([m.heave_rate for _, _, m in obs.since('sim/gap_truth', killed)])
    assert truth.min() > -0.25, f'drop at {truth.min():.3f} m/s'

    restarted = time.monotonic()
    graph.start('supervisor')
    assert obs.spin_until(lambda: obs.records['supervisor/status'][-1][0] > restarted
                          and obs.mode() == IDLE, WAIT), graph.logs()
    lift_off(obs, WAIT)                      # flies again, nothing else restarted
    assert graph.nodes['physics_sim'].starts == 1


def test_gap_estimator_killed_in_hover(flying):
    graph, obs = flying
    killed = time.monotonic()
    graph.kill('gap_estimator')
    assert wait_mode(obs, FAULT, WAIT)
    assert 'gap estimate stale' in obs.latest('supervisor/status').faults
    _wheels_stop(obs, killed)
    _on_wheels(obs)
    graph.start('gap_estimator')
    assert obs.spin_until(lambda: obs.latest('gap').valid and
                          obs.records['gap'][-1][0] > time.monotonic() - 0.5, WAIT), \
        (obs.latest('gap'), obs.diag_find('gap_estimator'), graph.output('gap_estimator'))
    to_idle(obs, WAIT)
    lift_off(obs, WAIT)


def test_physics_sim_killed_in_hover(flying):
    graph, obs = flying
    killed = time.monotonic()
    graph.kill('physics_sim')
    # The supervisor steps on sim time: with the clock dead, its commands must stop.  Judged
    # by arrival once the backlog is in (a loaded observer takes in the flight's last
    # seconds after the kill: 594 commands a second late under two busy loops); the state
    # messages still queued in the dead process are lost, so their stamps cannot date it.
    quiet_s = 1.5

    def commands_stopped() -> bool:
        return time.monotonic() - obs.records['wheel_rpm/command'][-1][0] >= quiet_s
    assert obs.spin_until(commands_stopped, WAIT), \
        'the supervisor kept commanding without a clock'
    stamps = [stamp_s(m) for _, _, m in obs.since('wheel_rpm/command', killed)]
    assert len(stamps) == len(set(stamps)), 'the supervisor re-commanded a frozen instant'
    restarted = time.monotonic()
    graph.start('physics_sim')
    assert obs.spin_until(lambda: obs.records['sim/gap_truth']
                          and obs.records['sim/gap_truth'][-1][0] > restarted, WAIT)
    obs.spin_sim(5.0, WAIT)
    # the new simulator starts at rest: nothing may lift it without a request
    measured = np.array([rpm_of(m) for _, _, m in obs.since('wheel_rpm/measured', restarted)])
    truth = np.array([m.heave for _, _, m in obs.since('sim/gap_truth', restarted)])
    # the supervisor notices the clock going back and descends from what the new motors
    # report (at rest); it may have sent its old command for one measured-rpm period
    assert np.abs(measured).max() < 500.0, \
        f'the restarted car was spun up to {np.abs(measured).max():.0f} rpm unasked'
    assert truth.max() < RESTING_GAP_M + 1e-3, 'the restarted car lifted off by itself'
    status = obs.latest('supervisor/status')
    assert status.mode == FAULT and any('clock jumped back' in f for f in status.faults), status
    assert obs.spin_until(lambda: obs.diag.get('gap_estimator: estimate', {}).get(
        'clock_jumps_back') == '1', WAIT), obs.diag.get('gap_estimator: estimate')
    _bounded(obs, restarted)
    to_idle(obs, WAIT)
    lift_off(obs, WAIT)


def test_recorder_killed_in_flight(flying, car):
    graph, obs = car
    bag = graph.workdir / 'bag'
    assert obs.spin_until(lambda: (bag / 'metadata.yaml').exists(), WAIT), graph.logs()
    killed = time.monotonic()
    graph.kill('recorder')
    obs.spin_sim(3.0, WAIT)
    assert obs.modes_since(killed) == [HOVER], obs.modes_since(killed)
    with Reader(bag) as reader:
        assert sum(1 for _ in reader.messages()) == reader.message_count > 0
        assert '/supervisor/status' in reader.topics
    graph.nodes['recorder'].command[-1] = f'output:={graph.workdir / "bag_after"}'
    graph.start('recorder')
    obs.spin(3.0)
    assert graph.alive('recorder'), graph.output('recorder')
