"""Sensor and motor faults in flight, injected through physics_sim's ``fault.*`` parameters.

One graph (physics_sim, gap_estimator, supervisor on sim time) serves every case in turn:
- one height sensor dead, a stuck one, a biased one, noise x10: the car flies on (HOVER, gap
  valid, the true heave steady);
- two and four sensors dead: the gap estimate is invalid, the supervisor goes to FAULT and
  lands under control (commands ramp down inside their limits, the car settles on its
  wheels without a hard drop), and ``levitate false`` clears it to IDLE;
- one motor coasting, or capped at half speed, while driving: the supervisor names the wheel
  in ``supervisor/status`` faults and on ``diagnostics`` and lands, every wheel at the stuck
  one's slip, without speeding the car up; the car stops.
"""

from __future__ import annotations

import math
import os
import time

import numpy as np
import pytest

from graph_harness import (DRIVE, FAULT, HOVER, IDLE, lift_off, observed_graph, Observer,
                           RESTING_GAP_M, rpm_of, set_sim_faults, to_idle, wait_mode)

FACTOR = float(os.environ.get('PMEDS_FAULTS_RTF', '1.0'))   # physics_sim real_time_factor
RPM_MAX = 6000.0
WAIT = 60.0             # wall seconds for any one phase
FLY_ON_S = 3.0          # sim seconds a fault must be flown through


@pytest.fixture(scope='module')
def car(tmp_path_factory):
    with observed_graph(tmp_path_factory.mktemp('flight'), 'physics_sim', 'gap_estimator',
                        'supervisor', real_time_factor=FACTOR, timeout=WAIT) as graph_obs:
        yield graph_obs


@pytest.fixture
def flying(car):
    """The car hovering with no fault injected (a hovering car from the last test flies on).

    Afterwards the injected faults are cleared; a car that is not hovering is reset to IDLE
    at once (``estop``), so the next test lifts off afresh.
    """
    graph, obs = car
    obs.steer(None)
    set_sim_faults(obs)
    status = obs.latest('supervisor/status')
    if status is not None and status.mode == HOVER and not status.faults:
        obs.spin_sim(1.0, WAIT)           # settle after the last fault was cleared
    else:
        to_idle(obs, WAIT, quick=True)
        lift_off(obs, WAIT)
    yield graph, obs
    obs.steer(None)
    set_sim_faults(obs)
    if obs.mode() != HOVER:
        to_idle(obs, WAIT, quick=True)
    assert not graph.dead(), graph.logs()


def _commands_safe(obs: Observer, since: float) -> np.ndarray:
    rows = np.array([rpm_of(m) for _, _, m in obs.since('wheel_rpm/command', since)])
    assert rows.size, 'no wheel_rpm/command'
    assert np.all(np.isfinite(rows)) and np.all(np.abs(rows) <= RPM_MAX), rows
    measured = np.array([rpm_of(m) for _, _, m in obs.since('wheel_rpm/measured', since)])
    assert np.all(np.isfinite(measured)) and np.all(np.abs(measured) <= RPM_MAX)
    return rows


def _truth(obs: Observer, since: float) -> np.ndarray:
    """(sim t, heave, heave_rate) of sim/gap_truth since a wall time."""
    return np.array([(t, m.heave, m.heave_rate) for _, t, m in obs.since('sim/gap_truth', since)])


def _landed_under_control(obs: Observer, since: float, sink_max: float = 0.1) -> None:
    """From ``since`` on: commands fell to rest inside limits; the car sat down gently.

    :param sink_max: fastest sink allowed (true heave rate), m/s; a free drop from the
        12.3 mm hover onto the wheels (5 mm) hits at 0.38 m/s.
    """
    def at_rest() -> bool:
        command, measured = obs.latest('wheel_rpm/command'), obs.latest('wheel_rpm/measured')
        return max(abs(x) for x in rpm_of(command)) < 1.0 and \
            max(abs(x) for x in rpm_of(measured)) < 50.0
    assert obs.spin_until(at_rest, WAIT), f'no landing: {obs.latest("wheel_rpm/command")}'
    obs.spin_sim(0.5, WAIT)     # settled on the wheels
    rows = _commands_safe(obs, since)
    assert np.all(np.abs(rows[-1]) < 1.0), f'commands not at rest: {rows[-1]}'
    truth = _truth(obs, since)
    assert abs(truth[-1, 1] - RESTING_GAP_M) < 5e-4, 'car not back on its wheels'
    assert truth[:, 2].min() > -sink_max, f'hard landing at {truth[:, 2].min():.3f} m/s'


def _flies_on(obs: Observer, since: float, sensors_used: int | None = None) -> None:
    """The car flies on through the fault for FLY_ON_S of sim time from its onset.

    :param sensors_used: the estimate's sensors once the fault acts: from the first run of
        0.2 s of estimates with that many on (by stamp: a loaded observer takes in estimates
        made before the fault for seconds after it was set, and one outlier rejected makes
        a single estimate on three), none with more.
    """
    onset = -math.inf
    if sensors_used is not None:
        def acting() -> bool:
            nonlocal onset
            run, first = 0, -math.inf
            for _, stamp, m in obs.since('gap', since):
                if m.sensors_used != sensors_used:
                    run = 0
                    continue
                first = stamp if run == 0 else first
                run += 1
                if run == 40:
                    onset = first
                    return True
            return False
        assert obs.spin_until(acting, WAIT), f'no estimates on {sensors_used} sensors'
    fault_at = obs.fault_onset(since, WAIT)
    assert obs.spin_sim_to(fault_at + FLY_ON_S, WAIT)
    modes = obs.modes_since_sim(fault_at)
    assert set(modes) <= {HOVER, DRIVE}, f'modes {modes}: {obs.latest("supervisor/status")}'
    gaps = [m for _, _, m in obs.since('gap', since + 0.5)]
    assert gaps and sum(m.valid for m in gaps) >= 0.95 * len(gaps)
    if sensors_used is not None:
        used = [(s, m.sensors_used) for _, s, m in obs.since('gap', since) if s >= onset]
        more = [(s, n) for s, n in used if n > sensors_used]
        assert used and not more, f'more sensors used after the fault acted at {onset}: {more[:5]}'
    heave = _truth(obs, since)[:, 1]
    assert heave.min() > RESTING_GAP_M + 1e-3, 'the car sank'
    _commands_safe(obs, since)


def test_one_dead_sensor_flies_on_three(flying):
    graph, obs = flying
    start = time.monotonic()
    set_sim_faults(obs, sensor_dead=['left_front'])
    _flies_on(obs, start, sensors_used=3)
    kv = obs.diag.get('gap_estimator: height/left_front', {})
    assert kv.get('lost') == 'True', kv


@pytest.mark.parametrize('fault', [{'sensor_stuck': ['right_rear']},
                                   {'sensor_bias_m': [0.0, 0.002, 0.0, 0.0]}],
                         ids=['stuck', 'biased_2mm'])
def test_degraded_sensor_flies_on(flying, fault):
    graph, obs = flying
    start = time.monotonic()
    set_sim_faults(obs, **fault)
    _flies_on(obs, start)


def test_noise_x10_flies_on_or_lands_under_control(flying):
    # 1 mm noise against the estimator's 0.1 mm (sensor.noise_std_m): its gate may reject
    # the readings as outliers; then the estimate is invalid and the supervisor lands.
    graph, obs = flying
    start = time.monotonic()
    set_sim_faults(obs, sensor_noise_factor=[10.0] * 4)
    # decided on the whole window by stamps: a loaded observer hears of a FAULT late
    fault_at = obs.fault_onset(start, WAIT)
    assert obs.spin_sim_to(fault_at + FLY_ON_S, WAIT)
    assert obs.spin_until(lambda: obs.records['supervisor/status'][-1][1] >=
                          fault_at + FLY_ON_S, WAIT)
    if FAULT in obs.modes_since_sim(fault_at):
        faults = obs.latest('supervisor/status').faults
        assert any('gap estimate' in f for f in faults), faults
        _landed_under_control(obs, start)
    else:
        _flies_on(obs, start)


@pytest.mark.parametrize('dead', [['left_front', 'right_rear'], ['left_front', 'right_front',
                                                                 'left_rear', 'right_rear']],
                         ids=['two', 'four'])
def test_dead_sensors_fault_and_land(flying, dead):
    graph, obs = flying
    start = time.monotonic()
    set_sim_faults(obs, sensor_dead=dead)
    assert wait_mode(obs, FAULT, WAIT), obs.modes_since(start)
    faults = obs.latest('supervisor/status').faults
    assert any('gap estimate' in f for f in faults), faults
    _landed_under_control(obs, start)
    assert obs.mode() == FAULT
    assert obs.levitate(True).success is False, 'lift-off must be refused in FAULT'
    assert obs.levitate(False).success, 'a landed FAULT clears with levitate false'
    assert wait_mode(obs, IDLE, WAIT)


def _steady(obs: Observer, speed: float, tol: float = 0.02, hold_s: float = 1.0) -> bool:
    """Return True once the odom speed has stayed within ``tol`` of ``speed`` for ``hold_s``.

    In sim time.  The speed loop rings after the step to 0.5 m/s (0.55 m/s and falling once,
    1 s after it first came within 0.02); a fault then meets a car still accelerating.
    """
    rows = obs.records['odom']
    if not rows:
        return False
    newest = rows[-1][1]
    for _, sim, msg in reversed(rows):               # newest first, back over hold_s
        if abs(msg.twist.twist.linear.x - speed) >= tol:
            return False
        if sim <= newest - hold_s:
            return True
    return False


# (fault, the wheel it names): both rears and a front, coasting and capped at half speed.
MOTOR_FAULTS = {
    'coasting': ({'motor_failed': ['left_rear']}, 'left_rear'),
    'capped_half': ({'motor_cap_rpm': [0.0, 1750.0, 0.0, 0.0]}, 'right_front'),
    'rear_capped_half': ({'motor_cap_rpm': [0.0, 0.0, 1750.0, 0.0]}, 'left_rear'),
    'front_coasting': ({'motor_failed': ['left_front']}, 'left_front'),
    'right_rear_coasting': ({'motor_failed': ['right_rear']}, 'right_rear'),
    'right_rear_capped_half': ({'motor_cap_rpm': [0.0, 0.0, 0.0, 1750.0]}, 'right_rear'),
}
#: How much faster than at the fault the car may get after it, m/s.  In process every wheel
#: coasting or capped while cruising gains at most 0.012 m/s (the issue's bound is 0.05;
#: test/control/test_closed_loop_faults.py); here +0.006 to +0.023 (issue 17), and the
#: graph's timing (the fault met a speed loop still ringing, once 0.32 m/s over before the
#: faster detection) gets a margin.
GRAPH_FAULT_GAIN_MAX = 0.1


@pytest.mark.parametrize('case', sorted(MOTOR_FAULTS))
def test_motor_fault_while_driving_is_named_and_landed_without_speeding_up(flying, case):
    fault, wheel = MOTOR_FAULTS[case]
    # At a steady 0.5 m/s.  (Injected while the car still accelerates, removing the
    # accelerating thrust speeds it up by up to 0.48 m/s: the core's accelerating cases,
    # docs/faults.md "Accelerating: not held".)
    graph, obs = flying
    obs.steer(0.5)
    assert obs.spin_until(lambda: _steady(obs, 0.5), WAIT), 'no steady 0.5 m/s'
    assert obs.mode() == DRIVE
    start = time.monotonic()
    at_fault = obs.latest('odom').twist.twist.linear.x
    set_sim_faults(obs, **fault)
    assert wait_mode(obs, FAULT, WAIT), obs.modes_since(start)
    faults = obs.latest('supervisor/status').faults
    assert any(wheel in f for f in faults), faults
    # its diagnostics made after the FAULT, by stamp: a loaded observer takes in older ones
    # for seconds after the FAULT status; and one stamped with the FAULT's own instant may
    # come from a timer that ran before that instant's step (seen under two busy loops)
    fault_sim = [s for _, s, mode, _ in obs.mode_changes if mode == FAULT][-1]
    assert obs.spin_until(lambda: any(s > fault_sim for _, s, m in obs.records[
        'diagnostics'] if any(x.name == 'supervisor: supervisor' for x in m.status)),
        WAIT), 'no supervisor diagnostics after the fault'
    name = 'supervisor: supervisor'
    assert obs.diag_level[name] == 2 and wheel in obs.diag_message[name], \
        (obs.diag_message[name], obs.diag[name])
    obs.steer(None)
    # The stuck wheel sets the descent (every wheel follows its decay, ~3000 rpm/s near the
    # ground): 0.06 m/s offline, and in the graph the heave ringing the fault leaves
    # (+-1 mm, +-0.04 m/s) rides on it: -0.011 to -0.085 m/s seen in 16 runs.
    _landed_under_control(obs, start, sink_max=0.15)
    # it touched down moving (0.5 m/s) and rolls out on its auxiliary wheels
    landed = obs.sim_now()
    assert obs.spin_until(lambda: abs(obs.latest('odom').twist.twist.linear.x) < 0.05, WAIT)
    assert obs.sim_now() - landed < 5.0, 'the car rolled on for more than 5 s of sim time'
    speed = [m.twist.twist.linear.x for _, _, m in obs.since('odom', start)]
    print(f'{case}: {at_fault:.3f} m/s at the fault, fastest {max(speed):.3f} m/s after it')
    assert max(speed) <= at_fault + GRAPH_FAULT_GAIN_MAX, \
        f'the car sped up after the fault from {at_fault:.3f} to {max(speed):.3f} m/s'
    assert not math.isnan(speed[-1])
