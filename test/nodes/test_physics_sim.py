"""physics_sim in-process: topics and rates, command timeout, bad commands, faults, NaN guard.

Each test runs the node and a probe node in one executor on the test's own Context; the sim
runs at real_time_factor 10 so a few sim seconds take a fraction of a second.
"""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from nav_msgs.msg import Odometry
import numpy as np
from pmeds_msgs.msg import GapState, LockstepAck, WheelRpm
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState, Range

from pmeds_ros import conventions as cv
from pmeds_ros.nodes.common import COMMAND_QOS, LOCKSTEP_QOS, SENSOR_QOS
from pmeds_ros.nodes.physics_sim import PhysicsSim
from pmeds_ros.sim.lockstep import COMMANDER

CONFIG = Path(__file__).resolve().parents[2] / 'config' / 'prototype.yaml'
HOVER = [-3500.0, -3500.0, 3500.0, 3500.0]
DEEP = 500   # probe queue depth: keep every message between two spins
TYPES = {'clock': Clock, 'wheel_rpm/measured': WheelRpm, 'odom': Odometry,
         'sim/gap_truth': GapState, 'joint_states': JointState,
         'diagnostics': DiagnosticArray, **{t: Range for t in cv.HEIGHT_TOPICS}}
TOPICS = ('wheel_rpm/measured', 'odom', 'joint_states', 'diagnostics')


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


class Harness:
    """A PhysicsSim node spinning in a thread of its own and a probe recording its output.

    Parameters are set through the node's parameter services, as ``ros2 param set`` does, so
    every change runs on the node's executor thread.
    """

    def __init__(self, ctx, factor: float = 5.0, params: dict | None = None,
                 topics: tuple[str, ...] = TOPICS) -> None:
        # a long command timeout unless a test is about it: the probe, sharing this process's
        # GIL with the sim, may stall for longer than 0.5 s of sim time on a loaded machine
        params = {'command_timeout_s': 5.0, **(params or {})}
        overrides = [Parameter('real_time_factor', value=factor)]
        overrides += [Parameter(k, value=v) for k, v in params.items()]
        self.sim = PhysicsSim(context=ctx, parameter_overrides=overrides,
                              cli_args=['--ros-args', '--params-file', str(CONFIG)])
        self.sim_executor = SingleThreadedExecutor(context=ctx)
        self.sim_executor.add_node(self.sim)
        self.probe = Node('sim_probe', context=ctx)
        self.got: dict[str, list] = {}
        for topic in set(topics) | {'sim/gap_truth'}:
            msg_type, qos = TYPES[topic], DEEP
            if topic.startswith('height/'):
                qos = QoSProfile(depth=DEEP, reliability=SENSOR_QOS.reliability)
            self.got[topic] = []
            self.probe.create_subscription(msg_type, topic, self.got[topic].append, qos)
        self.cmd_pub = self.probe.create_publisher(WheelRpm, 'wheel_rpm/command', COMMAND_QOS)
        self.param_client = AsyncParameterClient(self.probe, 'physics_sim')
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(self.probe)
        self.thread = threading.Thread(target=self.sim_executor.spin, daemon=True)
        self.thread.start()

    def sim_now(self) -> float:
        """The node's own sim time (s), ahead of what the probe has received."""
        return self.sim.now_ns * 1e-9

    @property
    def now(self) -> float:
        """Sim time of the newest gap truth received (s)."""
        truth = self.got['sim/gap_truth']
        return _ns(truth[-1].header.stamp) * 1e-9 if truth else 0.0

    def command(self, rpm) -> None:
        """Publish one wheel command."""
        self.cmd_pub.publish(WheelRpm(left_front=float(rpm[0]), right_front=float(rpm[1]),
                                      left_rear=float(rpm[2]), right_rear=float(rpm[3])))

    def run(self, sim_s: float, command=None, rate_hz: float = 50.0,
            wall_limit: float = 30.0) -> None:
        """Spin for ``sim_s`` of sim time, publishing ``command`` at ``rate_hz`` if given."""
        deadline = time.monotonic() + wall_limit
        while not self.got['sim/gap_truth'] and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)
        target, next_cmd = self.now + sim_s, self.now
        while self.now < target:
            assert time.monotonic() < deadline, f'sim stuck at {self.now:.3f} s'
            if command is not None and self.now >= next_cmd:
                self.command(command)
                next_cmd = self.now + 1.0 / rate_hz
            self.executor.spin_once(timeout_sec=0.01)

    def set(self, **params) -> list:
        """Set parameters (``fault__x`` spells ``fault.x``); return the results."""
        assert self.param_client.wait_for_services(timeout_sec=10.0)
        future = self.param_client.set_parameters(
            [Parameter(k.replace('__', '.'), value=v) for k, v in params.items()])
        self.executor.spin_until_future_complete(future, timeout_sec=10.0)
        return future.result().results

    def statuses(self, since: float = 0.0) -> list[DiagnosticStatus]:
        """Every diagnostics status stamped at or after sim time ``since``."""
        return [s for a in self.got['diagnostics'] if _ns(a.header.stamp) * 1e-9 >= since
                for s in a.status]

    def last_status(self, suffix: str) -> DiagnosticStatus | None:
        """The newest status whose name ends with ``suffix``."""
        found = [s for s in self.statuses() if s.name.endswith(suffix)]
        return found[-1] if found else None

    def at(self, topic: str, t: float):
        """The newest message of ``topic`` stamped at or before sim time ``t``."""
        found = [m for m in self.got[topic] if _ns(m.header.stamp) * 1e-9 <= t]
        assert found, f'no {topic} message before {t:.3f} s'
        return found[-1]

    def ranges(self, wheel: str, since: float, count: int = 0) -> np.ndarray:
        """Readings of one height sensor stamped at or after ``since``.

        With ``count``, spin until that many arrived (best effort: they lag the rest).
        """
        def found() -> np.ndarray:
            return np.array([m.range for m in self.got[f'height/{wheel}']
                             if _ns(m.header.stamp) * 1e-9 >= since])
        deadline = time.monotonic() + 20.0
        while len(found()) < count and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)
        return found()

    def close(self) -> None:
        """Stop the sim's thread, destroy the nodes."""
        self.sim_executor.shutdown()
        self.thread.join(timeout=5.0)
        self.executor.shutdown()
        self.sim.destroy_node()
        self.probe.destroy_node()


@pytest.fixture
def harness(ros_context):
    made = []

    def make(**kwargs) -> Harness:
        made.append(Harness(ros_context, **kwargs))
        return made[-1]
    yield make
    for h in made:
        h.close()


def _values(status: DiagnosticStatus) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


def _levitate(h: Harness) -> None:
    """Command hover until the car floats (heave well above its resting gap)."""
    h.run(4.0, HOVER)
    assert h.got['sim/gap_truth'][-1].heave > 0.007, 'car did not lift off'


def test_topics_rates_frames_and_units(harness):
    h = harness(topics=tuple(TYPES))
    h.run(2.0)
    t0 = 0.5   # count over whole seconds of sim time, after discovery
    stamps = {t: [_ns(m.header.stamp) * 1e-9 for m in msgs] for t, msgs in h.got.items()
              if t not in ('clock', 'diagnostics')}
    for topic in ('odom', 'sim/gap_truth', 'wheel_rpm/measured', 'joint_states'):
        n = sum(t0 <= s < t0 + 1.0 for s in stamps[topic])   # reliable: every message
        assert abs(n - 100) <= 1, f'{topic}: {n} messages per sim second, wanted 100'
    for topic in cv.HEIGHT_TOPICS:   # best effort: a loaded probe may lose some
        ns = np.array([_ns(m.header.stamp) for m in h.got[topic]])
        assert np.all(ns % 5_000_000 == 0) and np.median(np.diff(ns)) == 5_000_000, topic
        assert sum(t0 <= s < t0 + 1.0 for s in stamps[topic]) > 100, topic
    clocks = np.array([_ns(m.clock) for m in h.got['clock']])
    # every 5 ms of sim time, on the sensor instants (the probe may miss a few)
    assert np.all(clocks % 5_000_000 == 0) and np.all(np.diff(clocks) > 0)
    assert np.median(np.diff(clocks)) == 5_000_000
    for wheel in cv.WHEELS:
        r = h.got[f'height/{wheel}'][-1]
        assert r.header.frame_id == f'height_{wheel}'
        assert r.radiation_type == Range.INFRARED
        assert r.min_range < r.range < r.max_range and r.field_of_view > 0 and r.variance > 0
        # at rest the sensor sees the resting gap plus its mount offset (0.02 m)
        assert r.range == pytest.approx(0.025, abs=0.002)
    odom = h.got['odom'][-1]
    assert (odom.header.frame_id, odom.child_frame_id) == ('odom', 'base_link')
    assert odom.pose.pose.orientation.w == pytest.approx(1.0)
    truth = h.got['sim/gap_truth'][-1]
    assert truth.valid and truth.sensors_used == 4
    assert truth.heave == pytest.approx(0.005, abs=3e-4)
    assert truth.left_front == pytest.approx(truth.heave, abs=3e-4)
    joints = h.got['joint_states'][-1]
    assert list(joints.name) == list(cv.JOINT_NAMES)
    # idle before the first command: motors released at 0 rpm
    assert h.got['wheel_rpm/measured'][-1].left_front == 0.0
    assert _values(h.last_status(': commands'))['mode'] == 'idle'


def test_hover_signs_measured_rpm_and_joint_velocity(harness):
    h = harness()
    _levitate(h)
    m = h.got['wheel_rpm/measured'][-1]
    measured = np.array([m.left_front, m.right_front, m.left_rear, m.right_rear])
    np.testing.assert_allclose(measured, HOVER, rtol=0.02)
    j = h.got['joint_states'][-1]
    np.testing.assert_allclose(j.velocity, cv.rpm_to_rad_s(measured), rtol=0.02)
    assert abs(h.got['odom'][-1].twist.twist.linear.x) < 0.05, 'balanced hover must not drive'


@pytest.mark.parametrize('action', ['brake', 'coast'])
def test_command_timeout_lands_on_aux_wheels(harness, action):
    h = harness(params={'timeout_action': action, 'command_timeout_s': 0.5})
    _levitate(h)
    h.run(1.0)    # past the timeout; on a loaded machine commands still arrive meanwhile
    last = h.sim.gate.last_valid_s   # sim time of the last command the node took
    h.run(max(0.0, last + 4.5 - h.now))
    assert h.at('sim/gap_truth', last + 0.45).heave > 0.007, 'must float until the timeout'
    effort = np.array(h.at('joint_states', last + 0.8).effort)
    if action == 'coast':
        assert np.all(effort == 0.0), 'coasting motors have no torque'
    else:
        assert np.all(np.abs(effort) > 0.1), 'braking motors apply torque'
    landed = h.at('sim/gap_truth', last + 4.5)
    assert landed.heave == pytest.approx(0.005, abs=3e-4), 'not settled on the aux wheels'
    assert abs(landed.heave_rate) < 1e-3
    status = h.last_status(': commands')
    assert status.level == DiagnosticStatus.WARN and action in status.message
    assert _values(status)['mode'] == 'timed_out'
    if action == 'brake':
        m = h.at('wheel_rpm/measured', last + 4.5)
        assert max(map(abs, (m.left_front, m.right_front, m.left_rear, m.right_rear))) < 50


def test_bad_commands_refused_counted_last_valid_kept(harness):
    h = harness()
    h.run(0.5, HOVER)
    for i, bad in enumerate(([math.nan, -3500, 3500, 3500], [-3500, -math.inf, 3500, 3500],
                             [-3500, -3500, 7000, 3500])):
        h.command(bad)   # one at a time: the node acts on the newest command only
        deadline = time.monotonic() + 5.0
        while h.sim.gate.refused_total <= i and time.monotonic() < deadline:
            h.executor.spin_once(timeout_sec=0.01)
    h.run(3.0, HOVER, rate_hz=5.0)   # sparse good commands: the last valid one must hold
    values = _values(h.last_status(': commands'))
    assert (values['refused_nan'], values['refused_inf'], values['refused_out_of_range']) \
        == ('1', '1', '1')
    assert values['refused'] == '3'
    warned = [s for s in h.statuses() if s.name.endswith(': commands')
              and s.level == DiagnosticStatus.WARN and 'refused' in s.message]
    assert warned, 'a refusal must raise a WARN on diagnostics'
    m = h.got['wheel_rpm/measured'][-1]
    np.testing.assert_allclose([m.left_front, m.right_front, m.left_rear, m.right_rear],
                               HOVER, rtol=0.02)
    for msgs in h.got.values():
        assert all(math.isfinite(getattr(m, 'heave', 0.0)) for m in msgs)


def test_nan_state_is_never_published(harness):
    h = harness()
    h.run(0.3)
    h.sim.sim.x[0, 7] = math.nan   # corrupt the physics state behind the node's back
    h.run(0.5)
    for m in h.got['odom']:
        assert math.isfinite(m.pose.pose.position.z) and math.isfinite(m.twist.twist.linear.x)
    assert all(math.isfinite(m.heave) for m in h.got['sim/gap_truth'])
    status = h.last_status(': simulation')
    assert status.level == DiagnosticStatus.ERROR and _values(status)['diverged'] == '1'
    assert h.got['sim/gap_truth'][-1].heave == pytest.approx(0.005, abs=3e-4)


def _fault_status(h: Harness, name: str, since: float) -> DiagnosticStatus | None:
    found = [s for s in h.statuses(since) if s.name.endswith(name)]
    return found[-1] if found else None


def test_sensor_faults_dead_stuck_biased_noisy(harness):
    h = harness(topics=('diagnostics', *cv.HEIGHT_TOPICS))
    h.run(1.0)
    before = {w: h.ranges(w, 0.3, 50) for w in cv.WHEELS}
    t_set = h.sim_now()
    assert all(r.successful for r in h.set(
        fault__sensor_dead=['left_front'], fault__sensor_stuck=['right_front'],
        fault__sensor_bias_m=[0.0, 0.0, 0.01, 0.0],
        fault__sensor_noise_factor=[1.0, 1.0, 1.0, 30.0]))
    since = h.sim_now() + 0.01
    h.run(since + 1.0 - h.now)
    assert np.all(np.isnan(h.ranges('left_front', since, 50)))
    assert np.ptp(h.ranges('right_front', since, 50)) == 0.0, 'stuck sensor must repeat itself'
    assert np.median(h.ranges('left_rear', since, 50)) - np.median(before['left_rear']) \
        == pytest.approx(0.01, abs=3e-4)
    assert np.std(h.ranges('right_rear', since, 50)) > 10 * np.std(before['right_rear'])
    for name in ('height sensor left_front dead', 'height sensor right_front stuck',
                 'height sensor left_rear biased', 'height sensor right_rear noisy'):
        status = _fault_status(h, f'fault {name}', t_set)
        assert status is not None and status.level == DiagnosticStatus.WARN, name
    t_set = h.sim_now()
    assert all(r.successful for r in h.set(fault__sensor_dead=[], fault__sensor_stuck=[],
                                           fault__sensor_bias_m=[0.0] * 4,
                                           fault__sensor_noise_factor=[1.0] * 4))
    cleared = h.sim_now() + 0.01
    h.run(cleared + 0.6 - h.now)
    assert np.all(np.isfinite(h.ranges('left_front', cleared, 30)))
    assert np.ptp(h.ranges('right_front', cleared, 30)) > 0.0
    assert h.statuses(t_set), 'a fault change is reported at once'
    assert not [s for s in h.got['diagnostics'][-1].status if ': fault ' in s.name]


def test_bad_fault_parameters_are_refused(harness):
    h = harness()
    for params in ({'fault__sensor_dead': ['front_left']},
                   {'fault__sensor_bias_m': [0.0, 0.0, 0.0]},
                   {'fault__motor_cap_rpm': [0.0, 0.0, 0.0, -5.0]},
                   {'fault__push_impulse_ns': [math.nan, 0.0]},
                   {'car__mass_kg': 20.0}, {'timeout_action': 'explode'},
                   {'real_time_factor': -1.0}):
        assert not h.set(**params)[0].successful, params
    assert h.sim.world.faults.active() == []
    # one fault per sensor: a second kind on a dead sensor is refused, the first one stays
    assert h.set(fault__sensor_dead=['left_rear'])[0].successful
    assert not h.set(fault__sensor_stuck=['left_rear'])[0].successful
    assert [name for name, _ in h.sim.world.faults.active()] == \
        ['fault height sensor left_rear dead']


def test_motor_failed_and_capped(harness):
    h = harness()
    _levitate(h)
    since = h.sim_now()
    assert all(r.successful for r in h.set(fault__motor_failed=['left_front'],
                                           fault__motor_cap_rpm=[0.0, 0.0, 0.0, 2000.0]))
    h.run(since + 2.5 - h.now, HOVER)
    m = h.at('wheel_rpm/measured', since + 2.5)
    assert abs(m.left_front) < 1500, 'a failed motor coasts down under the EDW drag'
    assert m.right_front == pytest.approx(-3500, rel=0.02)
    assert m.left_rear == pytest.approx(3500, rel=0.02)
    assert m.right_rear == pytest.approx(2000, abs=30), 'capped motor holds its cap'
    assert h.got['joint_states'][-1].effort[0] == 0.0
    for name in ('fault motor left_front failed', 'fault motor right_rear capped'):
        status = _fault_status(h, name, since)
        assert status is not None and status.level == DiagnosticStatus.WARN, name


def test_push_impulse_applied_once_then_reset(harness):
    h = harness()
    h.run(0.5)
    # From the node's own clock before the push (the probe's lags it, more so on a loaded
    # machine), to an odom stamped a full second after it.
    start = h.sim_now()
    assert h.set(fault__push_impulse_ns=[4.6, 0.0])[0].successful
    h.run(1.0)
    deadline = time.monotonic() + 30.0
    while _ns(h.got['odom'][-1].header.stamp) * 1e-9 < start + 1.0:
        assert time.monotonic() < deadline, 'no odom a second after the push'
        h.executor.spin_once(timeout_sec=0.01)
    vx = [m.twist.twist.linear.x for m in h.got['odom']
          if start < _ns(m.header.stamp) * 1e-9 <= start + 1.0]
    # 4.6 N s on 9.2 kg is 0.5 m/s; the idle EDWs' eddy drag (several m/s^2 at a 5 mm gap)
    # takes some off within the 10 ms between odom samples
    assert max(vx) == pytest.approx(0.5, rel=0.15)
    assert vx[-1] < 0.5 * max(vx), 'eddy drag and rolling friction slow the car again'
    assert list(h.sim.get_parameter('fault.push_impulse_ns').value) == [0.0, 0.0]
    x_after = h.got['odom'][-1].pose.pose.position.x
    h.run(1.5)
    assert h.got['odom'][-1].pose.pose.position.x - x_after < 0.5 * max(vx), 'pushed twice'
    assert h.got['odom'][-1].pose.pose.position.x > 0.1


def test_hand_serialised_clock_is_the_middleware_encoding():
    from pmeds_ros.nodes.sim_messages import ClockEncoder
    t_ns = 1_234_567_891_000_000
    data = ClockEncoder().encode(t_ns)
    assert isinstance(data, bytes), 'the CDR layout check fell back to messages'
    msg = deserialize_message(data, Clock)
    assert (msg.clock.sec, msg.clock.nanosec) == (1_234_567, 891_000_000)


def test_real_time_factor_paces_sim_time_and_changes_at_run_time(harness):
    h = harness(factor=1.0)
    h.run(0.2)   # started and discovered

    pacer = h.sim.pacer

    def pace(wall_s: float, factor: float) -> None:
        """Sim time run in a window: never more than asked, the rest dropped or still due."""
        w0 = time.monotonic()
        t0, lost0, due0 = h.sim_now(), pacer.lost_sim_s, pacer.behind(w0) * pacer.step_s
        while time.monotonic() - w0 < wall_s:
            h.executor.spin_once(timeout_sec=0.01)
        w1 = time.monotonic()
        run = h.sim_now() - t0
        asked = factor * (w1 - w0)
        assert run <= asked + due0 + 0.02, 'ran faster than the factor'
        assert run > 0.1 * asked, 'hardly ran'
        dropped, due = pacer.lost_sim_s - lost0, pacer.behind(w1) * pacer.step_s
        assert run + dropped + due - due0 == pytest.approx(asked, rel=0.03, abs=0.02)

    pace(0.8, 1.0)
    assert h.set(real_time_factor=4)[0].successful   # an integer is taken too
    pace(0.8, 4.0)


def test_lockstep_holds_each_instant_until_the_commander_answers_it(harness):
    """The world starts on the commander's READY, then waits for its command of each instant;
    a commander that falls silent holds it for lockstep_timeout_s, then it runs on, reported."""
    h = harness(factor=0.0, params={'lockstep_wait_for': COMMANDER, 'lockstep_timeout_s': 0.3},
                topics=TOPICS + ('clock',))
    ack_pub = h.probe.create_publisher(LockstepAck, 'sim/lockstep', LOCKSTEP_QOS)
    answered: list[int] = []
    late: list[tuple[int, int]] = []

    def answer(msg: Clock) -> None:
        t = _ns(msg.clock)
        if answered and len(answered) < 200 and t != answered[-1] + 5_000_000:
            late.append((answered[-1], t))       # the world moved on without our answer
        if len(answered) < 200:
            cmd = WheelRpm()
            cmd.header.stamp = msg.clock
            h.cmd_pub.publish(cmd)
            answered.append(t)
    h.probe.create_subscription(Clock, 'clock', answer, QoSProfile(depth=DEEP))
    deadline = time.monotonic() + 1.0
    while time.monotonic() < deadline:
        h.executor.spin_once(timeout_sec=0.01)
    assert not h.got['clock'], 'the world started before the commander was READY'
    deadline = time.monotonic() + 30.0
    while len(answered) < 200 and time.monotonic() < deadline:
        if not answered:
            ack_pub.publish(LockstepAck(participant=COMMANDER, kind=LockstepAck.READY,
                                        answers_each_instant=True))
        h.executor.spin_once(timeout_sec=0.01)
    assert answered[:3] == [5_000_000, 10_000_000, 15_000_000] and len(answered) == 200
    assert not late
    deadline = time.monotonic() + 0.15
    while time.monotonic() < deadline:
        h.executor.spin_once(timeout_sec=0.01)
    assert h.sim.now_ns == answered[-1] + 5_000_000, 'did not wait for the answer'
    h.run(1.0, wall_limit=10.0)                 # after lockstep_timeout_s it runs on, free
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline and (h.last_status(': lockstep') is None or _values(
            h.last_status(': lockstep'))['timeouts'] != '1'):
        h.executor.spin_once(timeout_sec=0.01)
    assert _values(h.last_status(': lockstep'))['timeouts'] == '1'


def test_can_in_the_loop_flies_on_the_measured_speeds_and_leaves_them_to_the_driver(harness):
    """A motor_driver's wheel_rpm/measured turns the wheels; commands are not physics_sim's."""
    h = harness(factor=1.0, params={'can_in_the_loop': True, 'lockstep': False},
                topics=('joint_states', 'diagnostics'))
    driver = h.probe.create_publisher(WheelRpm, 'wheel_rpm/measured', COMMAND_QOS)
    h.run(0.5, [6000.0] * 4)                  # commands alone move nothing
    assert h.got['sim/gap_truth'][-1].heave < 0.006
    deadline = h.now + 3.0
    while h.now < deadline:
        driver.publish(WheelRpm(left_front=HOVER[0], right_front=HOVER[1],
                                left_rear=HOVER[2], right_rear=HOVER[3]))
        h.run(0.02)
    assert h.got['sim/gap_truth'][-1].heave > 0.007, 'the measured speeds did not lift it'
    assert h.got['joint_states'] == []        # the motor_driver's, not ours
    assert [info.node_name for info in
            h.probe.get_publishers_info_by_topic('wheel_rpm/measured')] == ['sim_probe']
    # CAN runs on the wall clock: neither faster nor slower than real time
    result, = h.set(real_time_factor=2.0)
    assert not result.successful and 'real time' in result.reason


def test_can_in_the_loop_refuses_lockstep(ros_context):
    with pytest.raises(ValueError, match='lockstep:=false and real_time_factor:=1.0'):
        PhysicsSim(context=ros_context, parameter_overrides=[
            Parameter('can_in_the_loop', value=True)],
            cli_args=['--ros-args', '--params-file', str(CONFIG)])
