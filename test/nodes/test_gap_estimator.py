"""gap_estimator in-process: Range messages in, GapState and diagnostics out.

The node and a probe node share one executor on the test's own Context; the probe owns the
clock (the node runs on sim time), publishes the four height topics and records what the node
publishes, so the test runs the same however loaded the machine is.
"""

from __future__ import annotations

import math
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
from pmeds_msgs.msg import GapState
import pytest
from rclpy.exceptions import InvalidParameterValueException
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.time import Time
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Range

from pmeds_ros.conventions import HEIGHT_TOPICS, plane_gap
from pmeds_ros.estimation.config import EstimatorConfig
from pmeds_ros.estimation.synthetic import ranges_of
from pmeds_ros.nodes.common import COMMAND_QOS, SENSOR_QOS
from pmeds_ros.nodes.gap_estimator import GapEstimatorNode

CONFIG = Path(__file__).resolve().parents[2] / 'config' / 'prototype.yaml'
PLANE = (0.0075, 0.004, -0.006)          # heave (m), pitch, roll (rad)


class Rig:
    """The node under test, a probe publishing Range and recording GapState/diagnostics."""

    def __init__(self, ctx, params: dict | None = None) -> None:
        overrides = [Parameter('use_sim_time', value=True)]
        overrides += [Parameter(k, value=v) for k, v in (params or {}).items()]
        self.node = GapEstimatorNode(context=ctx, parameter_overrides=overrides,
                                     cli_args=['--ros-args', '--params-file', str(CONFIG)])
        self.probe = Node('gap_probe', context=ctx)
        self.pubs = [self.probe.create_publisher(Range, t, SENSOR_QOS) for t in HEIGHT_TOPICS]
        self.clock_pub = self.probe.create_publisher(Clock, 'clock', COMMAND_QOS)
        self.t = 1.8e9 + 0.1234567                       # sim time (s), wall-clock sized
        self.sent_stamps = []
        self.gaps: list[GapState] = []
        self.diagnostics: list[DiagnosticArray] = []
        self.probe.create_subscription(GapState, 'gap', self.gaps.append, COMMAND_QOS)
        self.probe.create_subscription(DiagnosticArray, 'diagnostics', self.diagnostics.append,
                                       COMMAND_QOS)
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(self.node)
        self.executor.add_node(self.probe)
        self.config = EstimatorConfig.from_params(self.node.values)
        self._wait_for_match()
        self.advance(0.0)

    def _wait_for_match(self) -> None:
        for _ in range(200):
            if all(p.get_subscription_count() for p in self.pubs) and \
                    self.node.gap_pub.get_subscription_count():
                return
            self.executor.spin_once(timeout_sec=0.01)
        raise AssertionError('probe and node never matched')

    def advance(self, seconds: float) -> None:
        """Move the sim clock on and let the node see it (its timers may fire)."""
        self.t += seconds
        self.clock_pub.publish(Clock(clock=Time(nanoseconds=round(self.t * 1e9)).to_msg()))
        target = round(self.t * 1e9)
        for _ in range(500):
            if self.node.get_clock().now().nanoseconds >= target:
                break
            self.executor.spin_once(timeout_sec=0.002)
        self.settle()

    def settle(self) -> None:
        """Spin until nothing has happened for a few milliseconds."""
        for _ in range(8):
            self.executor.spin_once(timeout_sec=0.001)

    def send_cycle(self, ranges, skip=()) -> None:
        """Publish one reading per sensor stamped now (sim time), then spin them in."""
        stamp = Time(nanoseconds=round(self.t * 1e9) + 7).to_msg()   # odd nanoseconds
        self.sent_stamps.append((stamp.sec, stamp.nanosec))
        for i, pub in enumerate(self.pubs):
            if i in skip:
                continue
            msg = Range(radiation_type=Range.INFRARED, field_of_view=0.05, min_range=0.002,
                        max_range=0.08, range=float(ranges[i]))
            msg.header.stamp = stamp
            msg.header.frame_id = HEIGHT_TOPICS[i].replace('/', '_')
            pub.publish(msg)
        self.settle()

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.probe.destroy_node()


@pytest.fixture
def rig(ros_context):
    r = Rig(ros_context)
    yield r
    r.close()


def plane_ranges(config):
    return ranges_of(np.array([PLANE]), config)[0]


def fly(rig, cycles, skip=(), period=0.005):
    # A trace of noise (a few float32 steps: Range.range is float32): a real sensor never
    # repeats itself exactly, that would mean it is stuck.
    ranges = plane_ranges(rig.config)
    rng = np.random.default_rng(0)
    for _ in range(cycles):
        rig.send_cycle(ranges + rng.normal(0.0, 1e-8, 4), skip)
        rig.advance(period)


def test_a_plane_read_by_four_sensors_comes_out_as_gapstate_at_the_wheels(rig):
    fly(rig, 30)
    assert len(rig.gaps) >= 25                            # one GapState per sensor cycle
    g = rig.gaps[-1]
    assert g.valid and g.sensors_used == 4
    assert g.header.frame_id == 'base_link'
    # Each GapState carries its readings' exact stamp (no float rounding of the nanoseconds).
    assert [(m.header.stamp.sec, m.header.stamp.nanosec) for m in rig.gaps[-10:]] == \
        rig.sent_stamps[-10:]
    xy = rig.config.wheel_xy
    want = plane_gap(*PLANE, xy[:, 0], xy[:, 1])
    got = [g.left_front, g.right_front, g.left_rear, g.right_rear]
    assert np.allclose(got, want, atol=5e-8)
    assert (g.heave, g.pitch, g.roll) == pytest.approx(PLANE, abs=2e-7)
    assert abs(g.heave_rate) < 1e-5 and abs(g.pitch_rate) < 1e-4


def test_one_sensor_silent_carries_on_and_two_make_it_invalid(rig):
    fly(rig, 20)
    fly(rig, 20, skip=(2,))
    g = rig.gaps[-1]
    assert g.valid and g.sensors_used == 3
    fly(rig, 20, skip=(1, 2))
    assert not rig.gaps[-1].valid
    assert all(math.isfinite(getattr(rig.gaps[-1], f)) for f in ('heave', 'pitch', 'roll'))


def test_all_sensors_silent_still_publishes_an_invalid_estimate(rig):
    fly(rig, 20)
    count = len(rig.gaps)
    for _ in range(10):
        rig.advance(0.02)
    assert len(rig.gaps) > count
    assert not rig.gaps[-1].valid


def test_diagnostics_report_rejections_by_reason_and_sensor_age(rig):
    ranges = plane_ranges(rig.config)
    fly(rig, 20)
    bad = ranges.copy()
    bad[0] = math.nan
    bad[3] = math.inf
    rig.send_cycle(bad)
    rig.advance(0.005)
    fly(rig, 5)
    for _ in range(12):
        rig.advance(0.1)
    status = {s.name: {kv.key: kv.value for kv in s.values}
              for s in rig.diagnostics[-1].status}
    lf = status['gap_estimator: height/left_front']
    rr = status['gap_estimator: height/right_rear']
    assert lf['rejected no_reading'] == '1' and rr['rejected out_of_range'] == '1'
    assert float(lf['age_s']) > 0.5
    assert lf['lost'] == 'True'                   # silent for a second by now
    assert status['gap_estimator: estimate']['valid'] == 'False'


def test_bad_parameter_values_are_refused(ros_context):
    with pytest.raises(InvalidParameterValueException):
        GapEstimatorNode(context=ros_context,
                         parameter_overrides=[Parameter('estimator.gate_sigma', value=0.5)])
    with pytest.raises(ValueError, match='sensor.x_m'):
        GapEstimatorNode(context=ros_context,
                         parameter_overrides=[Parameter('sensor.x_m', value=[0.1, 0.2])])


def test_a_parameter_change_at_run_time_restarts_the_estimator(rig):
    fly(rig, 20)
    old = rig.node.core
    result = rig.node.set_parameters([Parameter('estimator.gate_sigma', value=8.0)])
    assert result[0].successful
    assert rig.node.core is not old and rig.node.core.config.gate_sigma == 8.0
    refused = rig.node.set_parameters([Parameter('sensor.x_m', value=[0.2, 0.2, 0.2, 0.2])])
    assert not refused[0].successful
