"""supervisor node in-process: topics, services, parameters, and a lift-off over ROS.

A probe node on the test's own Context owns the sim clock, feeds the node's inputs (from the
car model, or fixed values) and records what it publishes, so the test does not depend on the
machine's speed.
"""

from __future__ import annotations

from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
import numpy as np
from pmeds_msgs.msg import GapState, SupervisorStatus, WheelRpm
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.time import Time
from rosgraph_msgs.msg import Clock
from std_srvs.srv import SetBool, Trigger

from pmeds_ros.conventions import WHEELS
from pmeds_ros.nodes.common import COMMAND_QOS, LATCHED_QOS, stamp_ns
from pmeds_ros.nodes.supervisor import SupervisorNode
from pmeds_ros.params import load_params_file
from pmeds_ros.physics.car import CarSim

CONFIG = Path(__file__).resolve().parents[2] / 'config' / 'prototype.yaml'
STEP = 0.005


class Rig:
    """The node under test and a probe that plays the rest of the car."""

    def __init__(self, ctx, params: dict | None = None, stamped: bool = False) -> None:
        overrides = [Parameter('use_sim_time', value=True)]
        overrides += [Parameter(k, value=v) for k, v in (params or {}).items()]
        self.node = SupervisorNode(context=ctx, parameter_overrides=overrides,
                                   cli_args=['--ros-args', '--params-file', str(CONFIG)])
        p = self.probe = Node('supervisor_probe', context=ctx)
        self.clock_pub = p.create_publisher(Clock, 'clock', COMMAND_QOS)
        self.gap_pub = p.create_publisher(GapState, 'gap', COMMAND_QOS)
        self.odom_pub = p.create_publisher(Odometry, 'odom', COMMAND_QOS)
        self.rpm_pub = p.create_publisher(WheelRpm, 'wheel_rpm/measured', COMMAND_QOS)
        self.twist_pub = p.create_publisher(TwistStamped if stamped else Twist, 'cmd_vel',
                                            COMMAND_QOS)
        self.commands: list[WheelRpm] = []
        self.statuses: list[SupervisorStatus] = []
        self.diagnostics: list[DiagnosticArray] = []
        p.create_subscription(WheelRpm, 'wheel_rpm/command', self.commands.append, COMMAND_QOS)
        p.create_subscription(SupervisorStatus, 'supervisor/status', self.statuses.append,
                              LATCHED_QOS)
        p.create_subscription(DiagnosticArray, 'diagnostics', self.diagnostics.append,
                              COMMAND_QOS)
        self.levitate_client = p.create_client(SetBool, 'supervisor/levitate')
        self.estop_client = p.create_client(Trigger, 'supervisor/estop')
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(self.node)
        self.executor.add_node(p)
        self.t = 1000.0
        self._wait_for_match()
        self.advance(0.0)

    def _wait_for_match(self) -> None:
        pubs = (self.clock_pub, self.gap_pub, self.odom_pub, self.rpm_pub, self.twist_pub)
        for _ in range(300):
            if all(pub.get_subscription_count() for pub in pubs) and \
                    self.node.command_pub.get_subscription_count() and \
                    self.levitate_client.service_is_ready():
                return
            self.executor.spin_once(timeout_sec=0.01)
        raise AssertionError('probe and node never matched')

    def advance(self, seconds: float) -> None:
        """Move the sim clock on; spin until the node has stepped at the new time.

        Each step's command is stamped with its instant: waiting for it (rather than for a
        few spins) keeps a loaded machine from handing the model an older command.
        """
        self.t += seconds
        target = round(self.t * 1e9)
        self.clock_pub.publish(Clock(clock=Time(nanoseconds=target).to_msg()))
        for _ in range(1000):
            if self.node.get_clock().now().nanoseconds >= target and self.commands and \
                    stamp_ns(self.commands[-1].header.stamp) >= target:
                return
            self.executor.spin_once(timeout_sec=0.002)

    def feed(self, gap=0.005, v_x=0.0, rpm=(0.0, 0.0, 0.0, 0.0), heave_rate=0.0,
             valid=True) -> None:
        """Publish one gap estimate, odometry and measured rpm."""
        g = GapState(heave=float(np.mean(gap)), heave_rate=float(heave_rate), valid=valid)
        g.left_front, g.right_front, g.left_rear, g.right_rear = (
            float(x) for x in np.broadcast_to(gap, 4))
        self.gap_pub.publish(g)
        o = Odometry()
        o.twist.twist.linear.x = float(v_x)
        self.odom_pub.publish(o)
        m = WheelRpm()
        for name, value in zip(WHEELS, rpm):
            setattr(m, name, float(value))
        self.rpm_pub.publish(m)
        # taken when the node stamped them with its clock (now): then the next step uses them
        now = self.node.get_clock().now().nanoseconds * 1e-9
        core = self.node.core
        for _ in range(1000):
            if all(i.stamp is not None and abs(i.stamp - now) < 1e-6
                   for i in (core.gap, core.odom, core.measured)):
                return
            self.executor.spin_once(timeout_sec=0.002)

    def call(self, client, request):
        future = client.call_async(request)
        for _ in range(500):
            if future.done():
                return future.result()
            self.executor.spin_once(timeout_sec=0.002)
        raise AssertionError(f'{client.srv_name} did not answer')

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.probe.destroy_node()


@pytest.fixture
def rig(ros_context):
    r = Rig(ros_context)
    yield r
    r.close()


def command_array(msgs):
    return np.array([[getattr(m, w) for w in WHEELS] for m in msgs])


def test_publishes_commands_at_200_hz_and_a_latched_status(rig, ros_context):
    start = len(rig.commands)
    for _ in range(200):
        rig.feed()
        rig.advance(STEP)
    assert 190 <= len(rig.commands) - start <= 210
    assert np.all(command_array(rig.commands) == 0.0)
    assert rig.statuses and rig.statuses[-1].mode == SupervisorStatus.IDLE
    assert rig.statuses[-1].mode_name == 'IDLE'
    late = Node('late_listener', context=ros_context)
    got = []
    late.create_subscription(SupervisorStatus, 'supervisor/status', got.append, LATCHED_QOS)
    rig.executor.add_node(late)
    for _ in range(100):
        if got:
            break
        rig.executor.spin_once(timeout_sec=0.01)
    assert got and got[0].mode == SupervisorStatus.IDLE    # transient local
    late.destroy_node()


def test_levitate_needs_fresh_inputs_then_lifts_off(rig):
    answer = rig.call(rig.levitate_client, SetBool.Request(data=True))
    assert not answer.success and 'no fresh' in answer.message
    rig.feed()
    rig.advance(STEP)
    answer = rig.call(rig.levitate_client, SetBool.Request(data=True))
    assert answer.success, answer.message
    for _ in range(40):
        rig.feed(rpm=command_array(rig.commands[-1:])[0])
        rig.advance(STEP)
    assert rig.statuses[-1].mode == SupervisorStatus.LIFTOFF
    cmds = command_array(rig.commands[-20:])
    assert np.all(cmds[:, :2] <= 0.0) and np.all(cmds[:, 2:] >= 0.0)   # front -, rear +
    assert np.abs(cmds[-1]).max() > 0.0


def test_estop_zeroes_at_once(rig):
    rig.feed()
    rig.advance(STEP)
    rig.call(rig.levitate_client, SetBool.Request(data=True))
    for _ in range(100):
        rig.feed(rpm=command_array(rig.commands[-1:])[0])
        rig.advance(STEP)
    assert np.abs(command_array(rig.commands[-1:])).max() > 100.0
    before = len(rig.commands)
    answer = rig.call(rig.estop_client, Trigger.Request())
    assert answer.success
    for _ in range(3):
        rig.advance(STEP)
    after = command_array(rig.commands[before:])
    zero = np.flatnonzero(np.all(after == 0.0, axis=1))
    # commands already in flight when the call was made may still arrive; the estop's own
    # zero command follows them at once, and nothing but zeros after it
    assert zero.size and zero[0] <= 2, after[:4]
    assert np.all(after[zero[0]:] == 0.0)
    assert rig.statuses[-1].mode == SupervisorStatus.ESTOP


def test_twists_are_ignored_and_counted_while_idle(rig):
    rig.twist_pub.publish(Twist())
    bad = Twist()
    bad.linear.x = float('nan')
    rig.twist_pub.publish(bad)
    for _ in range(250):
        rig.feed()
        rig.advance(STEP)
    values = {kv.key: kv.value for kv in rig.diagnostics[-1].status[0].values}
    assert values['twists_ignored_not_levitating'] == '2'
    assert values['mode'] == 'IDLE' and 'step mean (ms)' in values


def test_stamped_twist_parameter_switches_the_type(ros_context):
    rig = Rig(ros_context, {'use_stamped_twist': True}, stamped=True)
    try:
        rig.twist_pub.publish(TwistStamped())
        for _ in range(250):
            rig.feed()
            rig.advance(STEP)
        assert rig.node.core.status().counters['twists_ignored_not_levitating'] == 1
    finally:
        rig.close()


def test_parameters_are_checked_alone_and_together(rig):
    ok = rig.node.set_parameters([Parameter('speed_kp', value=1.5)])
    assert ok[0].successful and rig.node.core.flight.speed_loop.kp == 1.5
    out_of_range = rig.node.set_parameters([Parameter('speed_kp', value=-1.0)])
    assert not out_of_range[0].successful
    together = rig.node.set_parameters_atomically([Parameter('working_rpm', value=5900.0),
                                                   Parameter('rpm_max', value=5000.0)])
    assert not together.successful and 'below rpm_max' in together.reason
    assert rig.node.core.values['rpm_max'] == 6000.0
    assert rig.node.get_parameter('working_rpm').value == 3500.0
    fixed = rig.node.set_parameters([Parameter('car.mass_kg', value=10.0)])
    assert not fixed[0].successful and 'fixed while running' in fixed[0].reason
    descriptor = rig.node.describe_parameter('working_rpm')
    assert descriptor.description and descriptor.floating_point_range


def test_lift_off_to_hover_over_ros_with_the_car_model(ros_context):
    """The whole path: model -> gap/odom/measured topics -> node -> command topic -> model."""
    values = load_params_file(CONFIG)
    rig = Rig(ros_context, {'liftoff_ramp_rpm_per_s': 2000.0})
    sim = CarSim(values)
    try:
        def close_loop():
            s = sim.state
            rig.feed(gap=s.gap_m, v_x=s.velocity_base[0], rpm=s.wheel_rpm,
                     heave_rate=s.heave_rate)
            rig.advance(STEP)
            cmd = command_array(rig.commands[-1:])[0] if rig.commands else np.zeros(4)
            sim.step(0.001, cmd, n_steps=5)
        close_loop()
        assert rig.call(rig.levitate_client, SetBool.Request(data=True)).success
        for _ in range(int(4.0 / STEP)):
            close_loop()
        assert rig.statuses[-1].mode == SupervisorStatus.HOVER, rig.statuses[-1]
        assert sim.state.heave > values['car.resting_gap_m'] + 0.004
        assert np.allclose(np.abs(sim.state.wheel_rpm), 3500.0, atol=30.0)
        # How close the flight came to the in-flight lag and fall limits, on diagnostics:
        # the motors followed (a few rpm), far inside rpm_lag_max 200 and rpm_fall_max 50.
        values = {kv.key: kv.value for kv in rig.diagnostics[-1].status[0].values}
        for name, limit in (('rpm lag peak (rpm)', 200.0), ('rpm fall peak (rpm)', 50.0)):
            peak, wheel = values[name].split()
            assert 0.0 <= float(peak) < 0.5 * limit, values
            assert wheel.strip('()') in (WHEELS if float(peak) > 0.0 else ('none',)), values
    finally:
        rig.close()
