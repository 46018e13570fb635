"""gap_estimator: four height sensors (sensor_msgs/Range) in, air gaps and attitude out.

Subscribes ``height/<wheel>`` (sensor data QoS), publishes ``gap`` (pmeds_msgs/GapState) once
per complete sensor cycle and ``diagnostics`` at 1 Hz: per sensor its age, whether it is lost
and its rejected readings by reason; overall the validity, restarts and the process model.
The estimation itself is :mod:`pmeds_ros.estimation` (no ROS in it).
"""

from __future__ import annotations

from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from pmeds_msgs.msg import GapState
from rclpy.node import Node
from rclpy.time import Time
from sensor_msgs.msg import Range

from pmeds_ros.conventions import HEIGHT_TOPICS, WHEELS
from pmeds_ros.estimation.config import EstimatorConfig, SPECS
from pmeds_ros.estimation.estimator import (GapEstimate, GapEstimator, MESSAGE_FIELDS,
                                            RangeReading, REASONS, warm_up)
from pmeds_ros.nodes.common import (check_on_set, COMMAND_QOS, declare_specs,
                                    diagnostic_array, diagnostic_status, ERROR, LockstepReady, OK,
                                    SENSOR_QOS, spin_node, stamp_s, WARN)
from pmeds_ros.topics import DIAGNOSTICS, GAP

FRAME_ID = 'base_link'


class GapEstimatorNode(Node):
    """Feed Range messages to the estimator core; publish what it completes."""

    def __init__(self, **kwargs) -> None:
        super().__init__('gap_estimator', **kwargs)
        self.values = declare_specs(self, SPECS)
        config = EstimatorConfig.from_params(self.values)
        warm_up(config)                 # before READY: the world's first estimate is on time
        self.core = GapEstimator(config)
        check_on_set(self, SPECS, self._reconfigure)

        self.gap_pub = self.create_publisher(GapState, GAP, COMMAND_QOS)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS, COMMAND_QOS)
        height_subs = [self.create_subscription(Range, topic,
                                                lambda msg, i=index: self._on_range(i, msg),
                                                SENSOR_QOS)
                       for index, topic in enumerate(HEIGHT_TOPICS)]
        # starts the world only once the heights and the gap are matched; answers nothing
        self.lockstep = LockstepReady(self, 'gap_estimator', False,
                                      [*height_subs, self.gap_pub])
        # Silent sensors complete no cycle: this timer still publishes the (invalid) estimate.
        self.create_timer(self.core.config.sensor_timeout, self._on_quiet)
        self.create_timer(1.0, self._publish_diagnostics)
        self.published = 0
        self.last: GapEstimate | None = None
        # A GapState carries its readings' exact header stamp: float seconds lose the last
        # hundreds of nanoseconds of a wall-clock time, and subscribers match stamps.
        self._stamps: dict[float, Any] = {}
        self._rejected_before = [0] * len(WHEELS)
        self._clock_jumps = 0

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_range(self, index: int, msg: Range) -> None:
        reading = RangeReading(msg.range, stamp_s(msg.header.stamp), msg.min_range,
                               msg.max_range)
        self._stamps[reading.stamp_s] = msg.header.stamp
        if len(self._stamps) > 64:
            del self._stamps[next(iter(self._stamps))]
        for estimate in self.core.add_reading(index, reading, self._now()):
            self._publish(estimate)

    def _on_quiet(self) -> None:
        estimate = self.core.poll(self._now())
        if estimate is not None:
            self._publish(estimate)

    def _publish(self, estimate: GapEstimate) -> None:
        msg = GapState()
        stamp = self._stamps.get(estimate.stamp_s)
        msg.header.stamp = stamp if stamp is not None else \
            Time(nanoseconds=round(estimate.stamp_s * 1e9)).to_msg()
        msg.header.frame_id = FRAME_ID
        for name in MESSAGE_FIELDS:
            setattr(msg, name, getattr(estimate, name))
        self.gap_pub.publish(msg)
        self.published += 1
        self.last = estimate

    def _reconfigure(self, changed: dict[str, Any]) -> str | None:
        """Restart the estimator with changed parameters (refuse a bad combination)."""
        values = {**self.values, **changed}
        try:
            config = EstimatorConfig.from_params(values)
        except ValueError as err:
            return str(err)
        self.values = values
        self.core = GapEstimator(config)
        self._rejected_before = [0] * len(WHEELS)
        self._clock_jumps = 0
        self.get_logger().info(f'estimator restarted with {", ".join(sorted(changed))}')
        return None

    def _publish_diagnostics(self) -> None:
        now = self._now()
        core = self.core
        lost = core.sensors_lost(now)
        ages = core.sensor_age(now)
        statuses = []
        for i, wheel in enumerate(WHEELS):
            counts = {f'rejected {r}': core.rejections[r][i] for r in REASONS}
            values = {'age_s': f'{ages[i]:.3f}', 'lost': lost[i], **counts}
            rejected = sum(counts.values())
            fresh = rejected > self._rejected_before[i]      # since the last report
            self._rejected_before[i] = rejected
            level, message = ((ERROR, 'lost') if lost[i] else
                              (WARN, 'readings rejected') if fresh else (OK, 'ok'))
            statuses.append(diagnostic_status(f'{self.get_name()}: {HEIGHT_TOPICS[i]}', level,
                                              message, values, hardware_id=wheel))
        if core.clock.count != self._clock_jumps:
            self._clock_jumps = core.clock.count
            self.get_logger().warning('clock jumped back (restarted simulator?): started afresh')
        valid = self.last is not None and self.last.valid
        summary = {'valid': valid, 'sensors_lost': sum(lost), 'restarts': core.restarts,
                   'starts_refused_not_a_plane': core.not_a_plane,
                   'published': self.published, 'clock_jumps_back': core.clock.count,
                   'process_model': core.config.process_model,
                   'mode_frequency_hz': ' '.join(f'{f:.2f}' for f in
                                                 core.config.mode_frequency_hz)}
        level = OK if valid else ERROR
        statuses.append(diagnostic_status(f'{self.get_name()}: estimate', level,
                                          'valid' if valid else 'invalid', summary))
        self.diagnostics_pub.publish(diagnostic_array(self, statuses))


def main(args: list[str] | None = None) -> int:
    """Run the gap estimator until Ctrl-C or SIGTERM."""
    return spin_node(GapEstimatorNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
