"""Bad input to a flying car: a cmd_vel flood, wrongly typed topics, bad supervisor parameters.

One graph (physics_sim, gap_estimator, supervisor) hovering:
- 1,000 fuzzed Twists per second for ten seconds on ``cmd_vel`` (NaN, inf, huge, absurd,
  over the limits, rapid sign changes), from a participant of its own: every command stays
  finite, within +-rpm_max and the slew limit, the supervisor keeps its 200 Hz (sim time),
  stays airborne and counts the invalid Twists on ``diagnostics``;
- a String publisher on every input topic of the graph matches no reader (DDS compares the
  types), and every node keeps running;
- invalid supervisor parameters through ``SetParameters`` are refused; the ones that pass
  rclpy's range check and fail the supervisor's cross-checks are counted as refused requests.
"""

from __future__ import annotations

import math
import os
import random
import threading
import time

from geometry_msgs.msg import Twist
import numpy as np
import pytest
from std_msgs.msg import String

from graph_harness import (DRIVE, ForeignPublisher, HOVER, lift_off, observed_graph, Observer,
                           RESTING_GAP_M, rpm_of, set_sim_faults, stamp_s, to_idle)
from pmeds_ros.conventions import HEIGHT_TOPICS

FACTOR = float(os.environ.get('PMEDS_FAULTS_RTF', '1.0'))
RPM_MAX = 6000.0
SLEW_RPM_PER_S = 4000.0
PERIOD_S = 0.005
WAIT = 60.0
FLOOD_HZ = 1000.0
FLOOD_S = 10.0
INVALID = [math.nan, math.inf, -math.inf, 1e300, -1e300, 25.0, -25.0]   # ignored
VALID = [0.3, -0.3, 3.0, -3.0, 0.0, 1e-9]                                # clipped or taken


def _fuzz(rng: random.Random) -> tuple[Twist, bool]:
    """One fuzzed Twist and whether the supervisor must ignore it as invalid."""
    msg = Twist()
    if rng.random() < 0.5:
        msg.linear.x = rng.choice(INVALID)
        msg.angular.z = rng.choice(VALID + INVALID)
        invalid = True
    else:
        msg.linear.x = rng.choice(VALID)
        msg.angular.z = rng.choice([0.5, -0.5, 1.5, 0.0])
        invalid = False
    msg.linear.y, msg.linear.z = rng.uniform(-1e9, 1e9), math.nan   # unused fields
    return msg, invalid


class Flood(threading.Thread):
    """Publishes fuzzed Twists at FLOOD_HZ from a participant of its own."""

    def __init__(self, domain_id: int) -> None:
        super().__init__(daemon=True)
        self.pub = ForeignPublisher('cmd_vel', Twist, domain_id=domain_id)
        self.sent = {'invalid': 0, 'valid': 0}
        self.start_wall = self.end_wall = math.nan

    def run(self) -> None:
        rng = random.Random(9)
        self.start_wall = time.monotonic()
        n = 0
        while (now := time.monotonic()) < self.start_wall + FLOOD_S:
            due = int((now - self.start_wall) * FLOOD_HZ)
            while n < due:
                msg, invalid = _fuzz(rng)
                self.pub.pub.publish(msg)
                self.sent['invalid' if invalid else 'valid'] += 1
                n += 1
            time.sleep(0.002)
        self.end_wall = time.monotonic()


@pytest.fixture(scope='module')
def car(tmp_path_factory):
    with observed_graph(tmp_path_factory.mktemp('input'), 'physics_sim', 'gap_estimator',
                        'supervisor', real_time_factor=FACTOR, timeout=WAIT) as (graph, obs):
        set_sim_faults(obs)
        yield graph, obs


def _counter(obs: Observer, key: str) -> int:
    obs.spin_until(lambda: key in obs.diag.get('supervisor: supervisor', {}), 5.0)
    return int(obs.diag['supervisor: supervisor'][key])


def _lockstep(obs: Observer) -> dict[str, str]:
    """physics_sim's latest lockstep diagnostics (participants, timeouts)."""
    assert obs.spin_until(lambda: 'timeouts' in obs.diag.get('physics_sim: lockstep', {}),
                          WAIT), sorted(obs.diag)
    return dict(obs.diag['physics_sim: lockstep'])


def _counter_reaches(obs: Observer, key: str, least: int) -> int:
    """Spin until the supervisor's diagnostics count ``key`` at ``least`` (or WAIT passes);
    return the count.  A loaded observer hears of a count seconds late: waiting a fixed
    stretch of its own sim time is not enough."""
    obs.spin_until(lambda: _counter(obs, key) >= least, WAIT)
    return _counter(obs, key)


def test_cmd_vel_flood_reaches_no_motor_outside_its_limits(car):
    graph, obs = car
    to_idle(obs, WAIT)
    lift_off(obs, WAIT)
    obs.spin_sim(1.5, WAIT)                  # a diagnostics period (1 Hz of sim time)
    ignored_before = _counter(obs, 'twists_ignored_invalid')
    lock_before = _lockstep(obs)
    flood = Flood(int(graph.env['ROS_DOMAIN_ID']))
    try:
        flood.start()
        while flood.is_alive():
            obs.spin(0.1)
        obs.spin_sim(1.5, WAIT)              # the next diagnostics (sim time)
    finally:
        flood.pub.close()
    sent = flood.sent
    # a flood: well above the supervisor's 200 Hz, though a loaded machine slows the sender
    # (886 Hz of the 1 kHz asked beside two busy loops)
    assert sum(sent.values()) >= 0.5 * FLOOD_HZ * FLOOD_S, sent

    rows = obs.since('wheel_rpm/command', flood.start_wall)
    during = [(stamp_s(m), rpm_of(m)) for w, _, m in rows if w <= flood.end_wall]
    t = np.array([x[0] for x in during])
    rpm = np.array([x[1] for x in during])
    assert np.all(np.isfinite(rpm)) and np.all(np.abs(rpm) <= RPM_MAX), 'command out of limits'
    dt = np.diff(t)
    assert np.all(np.abs(np.diff(rpm, axis=0)) <= SLEW_RPM_PER_S * np.maximum(dt, PERIOD_S)[
        :, None] * 1.01 + 1e-6), 'slew limit broken'
    # The supervisor answers every instant: physics_sim, which waits for each command, never
    # went on without it.  (What this test process heard is no measure of that: with the
    # flood's thread holding its GIL it falls behind the commander's depth-10 writer and
    # loses commands, 1 % on a loaded CI machine, 57 % beside two busy loops.)
    lock = _lockstep(obs)
    assert lock['timeouts'] == lock_before['timeouts'], (lock_before, lock)
    assert 'wheel_rpm/command' in lock['participants'], lock
    measured = np.array([rpm_of(m) for w, _, m in obs.since('wheel_rpm/measured',
                                                            flood.start_wall)])
    assert np.all(np.isfinite(measured)) and np.all(np.abs(measured) <= RPM_MAX)

    modes = obs.modes_since(flood.start_wall)
    assert set(modes) <= {HOVER, DRIVE}, (modes, obs.latest('supervisor/status').faults)
    heave = [m.heave for w, _, m in obs.since('sim/gap_truth', flood.start_wall)]
    assert min(heave) > RESTING_GAP_M + 1e-3, 'the car sank during the flood'
    # reliable, depth 10: a lagging reader loses part of a 1 kHz flood (more than half of it
    # beside two busy loops), never invents any
    ignored = _counter_reaches(obs, 'twists_ignored_invalid',
                               ignored_before + sent['invalid'] // 10) - ignored_before
    assert 0.1 * sent['invalid'] <= ignored <= sent['invalid'], (ignored, sent)
    assert obs.diag_level['supervisor: supervisor'] == 1, 'invalid Twists must warn'
    assert not graph.dead(), graph.logs()
    obs.steer(0.0)
    obs.spin_sim(2.0, WAIT)
    obs.steer(None)
    to_idle(obs, WAIT)


INPUTS = ['cmd_vel', 'gap', 'odom', 'wheel_rpm/measured', 'wheel_rpm/command',
          *HEIGHT_TOPICS]


def test_wrongly_typed_inputs_match_no_reader(car):
    graph, obs = car
    domain = int(graph.env['ROS_DOMAIN_ID'])
    foreign = [ForeignPublisher(topic, String, domain_id=domain) for topic in INPUTS]
    try:
        for _ in range(20):
            for f in foreign:
                f.pub.publish(String(data='nan'))
            obs.spin(0.05)

        def discovered() -> bool:   # every String writer is known to the graph: no match is
            types = dict(obs.node.get_topic_names_and_types())     # DDS refusing, not absence
            return all('std_msgs/msg/String' in types.get('/' + t, []) for t in INPUTS)
        assert obs.spin_until(discovered, 20.0), dict(obs.node.get_topic_names_and_types())
        obs.spin(1.0)
        matched = {t: f.matched() for t, f in zip(INPUTS, foreign)}
        assert not any(matched.values()), matched
    finally:
        for f in foreign:
            f.close()
    obs.spin(1.0)
    assert not graph.dead(), graph.logs()
    assert obs.latest('supervisor/status') is not None


BAD_SUPERVISOR = [   # (name, value, caught by the supervisor's own cross-checks)
    ('rpm_max', 1e9, False), ('slew_rpm_per_s', math.nan, False), ('working_rpm', 'fast', False),
    ('cmd_vel_timeout_s', -1.0, False), ('rate_hz', 50.0, False), ('car.mass_kg', 100.0, False),
    ('rpm_max', 3000.0, True), ('liftoff_check_rpm', 4000.0, True),
    ('max_speed_m_s', 30.0, True), ('working_rpm', 700.0, True),
]


def test_bad_supervisor_parameters_refused_and_counted(car):
    graph, obs = car
    names = sorted({n for n, _, _ in BAD_SUPERVISOR})
    before = obs.get_parameters('supervisor', names, timeout=30.0)
    refused_before = _counter(obs, 'requests_refused')
    for name, value, _ in BAD_SUPERVISOR:
        (result,) = obs.set_parameters('supervisor', {name: value})
        assert not result.successful, f'took {name}={value!r}'
        assert result.reason
    cross = sum(1 for _, _, c in BAD_SUPERVISOR if c)
    refused = _counter_reaches(obs, 'requests_refused', refused_before + cross) - refused_before
    assert refused >= cross, f'{refused} refusals counted, {cross} cross-check refusals made'
    assert obs.get_parameters('supervisor', names) == before
    (good,) = obs.set_parameters('supervisor', {'working_rpm': 3600.0})
    assert good.successful, good.reason
    (back,) = obs.set_parameters('supervisor', {'working_rpm': before['working_rpm']})
    assert back.successful
    assert not graph.dead(), graph.logs()
