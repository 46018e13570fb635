"""The messages physics_sim publishes, filled from a car snapshot (one object per topic, reused).

Reusing one message per topic and serialising the clock by hand keep a 1 kHz publisher cheap;
both are plain conversions, kept here so that the node itself is only wiring and timing.
"""

from __future__ import annotations

import struct

from builtin_interfaces.msg import Time
from nav_msgs.msg import Odometry
from pmeds_msgs.msg import GapState, WheelRpm
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState, Range

from pmeds_ros import conventions as cv
from pmeds_ros.physics.sensors import HeightSensors
from pmeds_ros.sim.snapshot import Snapshot


def stamp_of(t_ns: int) -> Time:
    """Return the ROS time of ``t_ns`` nanoseconds."""
    sec, nanosec = divmod(t_ns, 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


class ClockEncoder:
    """``rosgraph_msgs/Clock`` messages, serialised by hand (3x cheaper) where that is exact.

    The hand encoding is used only if it gives the middleware's own bytes for a probe message;
    otherwise :meth:`encode` returns message objects.
    """

    def __init__(self) -> None:
        self._struct = struct.Struct('<iI')
        probe = serialize_message(Clock(clock=Time(sec=123456, nanosec=987654321)))
        header = probe[:4]
        exact = (header == b'\x00\x01\x00\x00'
                 and probe == header + self._struct.pack(123456, 987654321))
        self._header = header if exact else None

    def encode(self, t_ns: int) -> bytes | Clock:
        """Return the clock message of sim time ``t_ns`` (serialised bytes or a message)."""
        if self._header is None:
            return Clock(clock=stamp_of(t_ns))
        return self._header + self._struct.pack(*divmod(t_ns, 1_000_000_000))


class SimMessages:
    """One reusable message per state topic, filled from a :class:`Snapshot`.

    :param sensors: the car's height sensors (their field of view, range and noise).
    """

    def __init__(self, sensors: HeightSensors) -> None:
        self.heights = []
        for wheel in cv.WHEELS:
            msg = Range(radiation_type=Range.INFRARED, field_of_view=sensors.field_of_view,
                        min_range=sensors.min_range, max_range=sensors.max_range,
                        variance=sensors.noise_std ** 2)
            msg.header.frame_id = f'height_{wheel}'
            self.heights.append(msg)
        self._odom = Odometry()
        self._odom.header.frame_id = 'odom'
        self._odom.child_frame_id = 'base_link'
        self._truth = GapState(valid=True, sensors_used=cv.N_WHEELS)
        self._truth.header.frame_id = 'base_link'
        self._measured = WheelRpm()
        self._joints = JointState(name=list(cv.JOINT_NAMES))

    def measured(self, snap: Snapshot, stamp: Time) -> WheelRpm:
        """Return ``wheel_rpm/measured``: the motors' signed rpm."""
        m = self._measured
        m.header.stamp = stamp
        m.left_front, m.right_front, m.left_rear, m.right_rear = snap.wheel_rpm
        return m

    def odom(self, snap: Snapshot, stamp: Time) -> Odometry:
        """Return ``odom``: ground-truth pose in odom, twist in base_link."""
        o = self._odom
        o.header.stamp = stamp
        pose, twist = o.pose.pose, o.twist.twist
        pose.position.x, pose.position.y, pose.position.z = snap.position
        q = pose.orientation
        q.x, q.y, q.z, q.w = snap.quaternion_xyzw
        twist.linear.x, twist.linear.y, twist.linear.z = snap.velocity_base
        w = twist.angular
        w.x, w.y, w.z = snap.angular_velocity_base
        return o

    def gap_truth(self, snap: Snapshot, stamp: Time) -> GapState:
        """Return ``sim/gap_truth``: the true gaps and chassis attitude."""
        g = self._truth
        g.header.stamp = stamp
        g.left_front, g.right_front, g.left_rear, g.right_rear = snap.gap_m
        g.heave, g.heave_rate = snap.heave, snap.heave_rate
        g.pitch, g.pitch_rate = snap.pitch, snap.pitch_rate
        g.roll, g.roll_rate = snap.roll, snap.roll_rate
        return g

    def joint_states(self, snap: Snapshot, stamp: Time) -> JointState:
        """Return ``joint_states``: wheel angles, speeds (rad/s) and motor torques."""
        j = self._joints
        j.header.stamp = stamp
        j.position = snap.wheel_angle_rad
        j.velocity = [rpm / cv.RPM_PER_RAD_S for rpm in snap.wheel_rpm]
        j.effort = snap.motor_torque_nm
        return j

    def ranges(self, readings: list[float], stamp: Time) -> list[Range]:
        """Return the four ``height/<wheel>`` messages of one sample, LF RF LR RR."""
        for msg, value in zip(self.heights, readings):
            msg.header.stamp = stamp
            msg.range = value
        return self.heights
