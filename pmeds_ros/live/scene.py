"""The car as a 3D scene: visualization_msgs/MarkerArray on ``scene`` and TF on ``tf`` (no rclpy).

Frames: ``odom`` (z = 0 on the plate's top surface) and ``base_link``, moved by ``odom``'s
x, y and yaw; its height, pitch and roll are the gap estimate's heave, pitch and roll, with
every gap drawn ``gap_magnification`` times its size (the prototype's 12 mm hover gap is hard
to see beside a 100 mm wheel).  In ``base_link`` z = 0 is the wheels' lowest magnet surface.

Drawn: the plate (a ``plate.width_m`` strip under each row of wheels, around the car, with a
line every :data:`PLATE_TICK_M` so that motion shows), the chassis coloured by the
supervisor's mode, four wheels each turning at its measured rpm times ``spin_scale`` (at the
scene's rate a wheel at 3500 rpm would only flicker) with a spoke to show the turning, each
wheel's gap as a bar from the plate up to the wheel with its value in mm, and a label of
mode, speed and faults.  Wheel order and signs are
:mod:`pmeds_ros.conventions`': positive rpm turns a wheel about +y.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Any, Sequence

import numpy as np

from pmeds_ros.conventions import (N_WHEELS, plane_gap, rpm_to_rad_s, WHEELS,
                                   wheel_positions)
from pmeds_ros.live import cdr, scene_cdr
from pmeds_ros.live.scene_cdr import MarkerSpec

MARKER_ARRAY = 'visualization_msgs/msg/MarkerArray'
TF_MESSAGE = 'tf2_msgs/msg/TFMessage'
ODOM_FRAME = 'odom'
BASE_FRAME = 'base_link'
#: Spacing of the lines across the plate (m).
PLATE_TICK_M = 0.1
#: Length of plate drawn around the car (m); it is re-centred in whole ticks as the car moves.
PLATE_LENGTH_M = 4.0
CHASSIS_HEIGHT_M = 0.02
#: RGBA of the chassis by supervisor mode name; any other mode is drawn white.
MODE_COLOURS: dict[str, tuple[float, float, float, float]] = {
    'IDLE': (0.6, 0.6, 0.6, 0.8), 'LIFTOFF': (0.95, 0.8, 0.1, 0.8),
    'HOVER': (0.2, 0.75, 0.3, 0.8), 'DRIVE': (0.2, 0.45, 0.95, 0.8),
    'LANDING': (0.95, 0.55, 0.1, 0.8), 'FAULT': (0.9, 0.1, 0.1, 0.9),
    'ESTOP': (0.8, 0.1, 0.8, 0.9)}
UNKNOWN_COLOUR = (1.0, 1.0, 1.0, 0.8)
_WHEEL = (0.15, 0.15, 0.18, 1.0)
_SPOKE = (0.95, 0.95, 0.95, 1.0)
_PLATE = (0.75, 0.77, 0.8, 1.0)
_TICK = (0.35, 0.37, 0.4, 1.0)
_GAP = (0.1, 0.8, 0.95, 1.0)
_TEXT = (1.0, 1.0, 1.0, 1.0)


@dataclass(frozen=True)
class CarGeometry:
    """What the scene draws to scale (m); the car params file's values."""

    wheelbase: float = 0.40
    track: float = 0.26
    outer_radius: float = 0.050
    wheel_width: float = 0.035
    plate_width: float = 0.100
    plate_thickness: float = 0.010

    @classmethod
    def from_params(cls, values: dict[str, Any]) -> 'CarGeometry':
        """Build from parameter values (``car.wheelbase_m``, ``edw.outer_radius_m``...)."""
        return cls(wheelbase=float(values['car.wheelbase_m']), track=float(values['car.track_m']),
                   outer_radius=float(values['edw.outer_radius_m']),
                   wheel_width=float(values['edw.width_m']),
                   plate_width=float(values['plate.width_m']),
                   plate_thickness=float(values['plate.thickness_m']))


@dataclass
class CarState:
    """What the scene shows of the car at one instant (SI units, rpm, REP-103)."""

    stamp_ns: int = 0
    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0
    speed: float = 0.0
    gaps: Sequence[float] | None = None
    heave: float = 0.0
    pitch: float = 0.0
    roll: float = 0.0
    rpm: Sequence[float] = field(default_factory=lambda: [0.0] * N_WHEELS)
    mode_name: str = ''
    faults: Sequence[str] = ()


def yaw_of(qx: float, qy: float, qz: float, qw: float) -> float:
    """Return the yaw (rad, about z) of a quaternion (ZYX convention)."""
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def quaternion(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """Return the (x, y, z, w) quaternion of ZYX angles (REP-103)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy)


def _finite(value: float, fallback: float = 0.0) -> float:
    return float(value) if math.isfinite(value) else fallback


class SceneBuilder:
    """Build the scene of successive car states; it keeps each drawn wheel's angle.

    :param gap_magnification: how many times its size a gap is drawn (>= 1).
    :param spin_scale: the drawn wheels turn at this fraction of their measured rpm.
    """

    def __init__(self, geometry: CarGeometry, gap_magnification: float = 5.0,
                 spin_scale: float = 0.01) -> None:
        self.geometry = geometry
        self.magnification = float(gap_magnification)
        self.spin_scale = float(spin_scale)
        self.angles = np.zeros(N_WHEELS)            # drawn wheel angles about +y (rad)
        self._last_ns: int | None = None
        self._wheels_xy = wheel_positions(geometry.wheelbase, geometry.track)

    def drawn_gaps(self, state: CarState) -> np.ndarray:
        """Return each wheel's gap as drawn (m): the state's gaps, magnified, never negative."""
        if state.gaps is not None:
            gaps = np.array([_finite(v) for v in state.gaps], dtype=float)
        else:
            gaps = np.array([plane_gap(_finite(state.heave), _finite(state.pitch),
                                       _finite(state.roll), x, y) for x, y in self._wheels_xy])
        return np.maximum(gaps * self.magnification, 0.0)

    def spin(self, state: CarState) -> np.ndarray:
        """Advance each drawn wheel by its rpm over the time since the last state; return them.

        A clock that went back (a restarted simulation) restarts the integration.
        """
        if self._last_ns is not None and state.stamp_ns > self._last_ns:
            dt = (state.stamp_ns - self._last_ns) * 1e-9
            rate = np.array([_finite(r) for r in state.rpm], dtype=float)
            self.angles = np.mod(self.angles + rpm_to_rad_s(rate) * self.spin_scale * dt,
                                 2.0 * math.pi)
        self._last_ns = state.stamp_ns
        return self.angles

    def base_pose(self, state: CarState) -> tuple[tuple[float, float, float],
                                                  tuple[float, float, float, float]]:
        """Return base_link's drawn position and orientation in odom (gaps magnified)."""
        m = self.magnification
        z = max(_finite(state.heave) * m, 0.0)
        pitch = math.atan(m * math.tan(_finite(state.pitch)))
        roll = math.atan(m * math.tan(_finite(state.roll)))
        orientation = quaternion(roll, pitch, _finite(state.yaw))
        return (_finite(state.x), _finite(state.y), z), orientation

    # -- messages -----------------------------------------------------------------------------
    def transforms(self, state: CarState) -> Any:
        """Return the tf2_msgs/TFMessage odom -> base_link of ``state`` (rosbags message)."""
        (x, y, z), (qx, qy, qz, qw) = self.base_pose(state)
        tf = cdr.default('geometry_msgs/msg/TransformStamped')
        _stamp(tf.header, state.stamp_ns, ODOM_FRAME)
        tf.child_frame_id = BASE_FRAME
        t, r = tf.transform.translation, tf.transform.rotation
        t.x, t.y, t.z = x, y, z
        r.x, r.y, r.z, r.w = qx, qy, qz, qw
        msg = cdr.default(TF_MESSAGE)
        msg.transforms.append(tf)
        return msg

    def draw(self, state: CarState) -> list[MarkerSpec]:
        """Return the markers of ``state`` (advances the wheels)."""
        g = self.geometry
        angles = self.spin(state)
        gaps = self.drawn_gaps(state)
        out: list[MarkerSpec] = []
        add = out.append

        # plate, in odom: a strip under each row of wheels (left, right), re-centred in whole
        # ticks around the car, with lines across it
        centre = round(_finite(state.x) / PLATE_TICK_M) * PLATE_TICK_M
        n = int(PLATE_LENGTH_M / PLATE_TICK_M / 2)
        for side, row_y in enumerate((g.track / 2, -g.track / 2)):
            add(MarkerSpec(ODOM_FRAME, 'plate', side, CUBE,
                           (centre, row_y, -g.plate_thickness / 2), _LEVEL,
                           (PLATE_LENGTH_M, g.plate_width, g.plate_thickness), _PLATE))
            y0, y1 = row_y - g.plate_width / 2, row_y + g.plate_width / 2
            points = [v for k in range(-n, n + 1)
                      for v in (centre + k * PLATE_TICK_M, y0, 0.0005,
                                centre + k * PLATE_TICK_M, y1, 0.0005)]
            add(MarkerSpec(ODOM_FRAME, 'plate_lines', side, LINE_LIST, (0.0, 0.0, 0.0),
                           _LEVEL, (0.003, 0.0, 0.0), _TICK, points))

        # chassis and label, in base_link
        colour = MODE_COLOURS.get(state.mode_name, UNKNOWN_COLOUR)
        body_z = 2 * g.outer_radius + CHASSIS_HEIGHT_M / 2
        add(MarkerSpec(BASE_FRAME, 'chassis', 0, CUBE, (0.0, 0.0, body_z), _LEVEL,
                       (g.wheelbase + 2 * g.outer_radius, g.track + g.wheel_width,
                        CHASSIS_HEIGHT_M), colour))
        label = f'{state.mode_name or "?"}  {_finite(state.speed):+.2f} m/s'
        if state.faults:
            label += '\n' + '; '.join(state.faults)
        add(MarkerSpec(BASE_FRAME, 'label', 0, TEXT_VIEW_FACING, (0.0, 0.0, body_z + 0.08),
                       _LEVEL, (0.0, 0.0, 0.04), _TEXT, text=label))

        # wheels: a cylinder about y, a spoke at the drawn angle, the rpm
        for i in range(N_WHEELS):
            wx, wy = self._wheels_xy[i]
            centre_z = g.outer_radius
            add(MarkerSpec(BASE_FRAME, 'wheels', i, CYLINDER, (wx, wy, centre_z), _ON_SIDE,
                           (2 * g.outer_radius, 2 * g.outer_radius, g.wheel_width), _WHEEL))
            add(MarkerSpec(BASE_FRAME, 'spokes', i, CUBE, (wx, wy, centre_z),
                           quaternion(0.0, float(angles[i]), 0.0),
                           (2 * g.outer_radius * 0.95, g.wheel_width * 1.05,
                            g.outer_radius * 0.15), _SPOKE))
            add(MarkerSpec(BASE_FRAME, 'wheel_labels', i, TEXT_VIEW_FACING,
                           (wx, wy + math.copysign(g.wheel_width, wy), 2.3 * g.outer_radius),
                           _LEVEL, (0.0, 0.0, 0.025), _TEXT,
                           text=f'{_finite(state.rpm[i]):+.0f} rpm'))

        # gaps, in odom: a bar from the plate up to each wheel's drawn height
        (x, y, _), _ = self.base_pose(state)
        yaw = _finite(state.yaw)
        c, s = math.cos(yaw), math.sin(yaw)
        raw = None if state.gaps is None else [_finite(v) for v in state.gaps]
        for i in range(N_WHEELS):
            wx, wy = self._wheels_xy[i]
            px, py = x + c * wx - s * wy, y + s * wx + c * wy
            height = float(gaps[i])
            add(MarkerSpec(ODOM_FRAME, 'gaps', i, CYLINDER, (px, py, height / 2), _LEVEL,
                           (0.006, 0.006, max(height, 1e-4)), _GAP))
            out_y = math.copysign(0.06, wy)          # beside the wheel, away from the car
            value = raw[i] if raw is not None else height / self.magnification
            add(MarkerSpec(ODOM_FRAME, 'gap_labels', i, TEXT_VIEW_FACING,
                           (px - s * out_y, py + c * out_y, 0.01), _LEVEL, (0.0, 0.0, 0.02),
                           _GAP, text=f'{value * 1e3:.1f} mm'))
        return out

    def markers(self, state: CarState) -> Any:
        """Return the visualization_msgs/MarkerArray of ``state`` as a rosbags message.

        The reference of :meth:`messages` (and what tests read); advances the wheels.
        """
        ma = cdr.default(MARKER_ARRAY)
        ma.markers.extend(_marker(state.stamp_ns, spec) for spec in self.draw(state))
        return ma

    def messages(self, state: CarState) -> tuple[bytes, bytes]:
        """Return the CDR bytes of (MarkerArray, TFMessage) for ``state`` (advances the wheels).

        Written by :mod:`pmeds_ros.live.scene_cdr`: the bytes of :meth:`markers` and
        :meth:`transforms` serialized, at a tenth of the cost.
        """
        (x, y, z), rotation = self.base_pose(state)
        return (scene_cdr.marker_array(self.draw(state), state.stamp_ns),
                scene_cdr.tf_message(state.stamp_ns, ODOM_FRAME, BASE_FRAME, (x, y, z),
                                     rotation))


# Marker types (visualization_msgs/Marker constants)
CUBE, CYLINDER, LINE_LIST, TEXT_VIEW_FACING = 1, 3, 5, 9
_LEVEL = (0.0, 0.0, 0.0, 1.0)                      # no rotation
_ON_SIDE = quaternion(math.pi / 2, 0.0, 0.0)       # a cylinder's axis from z to y


def _stamp(header: Any, stamp_ns: int, frame: str) -> None:
    header.stamp.sec, header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
    header.frame_id = frame


def _marker(stamp_ns: int, spec: MarkerSpec) -> Any:
    """Return ``spec`` as a rosbags visualization_msgs/Marker."""
    m = cdr.default('visualization_msgs/msg/Marker')
    _stamp(m.header, stamp_ns, spec.frame)
    m.ns, m.id, m.type, m.action = spec.ns, spec.ident, spec.kind, 0
    p, q = m.pose.position, m.pose.orientation
    p.x, p.y, p.z = spec.position
    q.x, q.y, q.z, q.w = spec.orientation
    m.scale.x, m.scale.y, m.scale.z = spec.scale
    m.color.r, m.color.g, m.color.b, m.color.a = spec.colour
    for k in range(0, len(spec.points), 3):
        point = cdr.default('geometry_msgs/msg/Point')
        point.x, point.y, point.z = spec.points[k:k + 3]
        m.points.append(point)
    m.text = spec.text
    return m


#: The inputs of the scene: topic (contract name) -> message type.
SCENE_INPUTS = {'odom': 'nav_msgs/msg/Odometry', 'gap': 'pmeds_msgs/msg/GapState',
                'wheel_rpm/measured': 'pmeds_msgs/msg/WheelRpm',
                'supervisor/status': 'pmeds_msgs/msg/SupervisorStatus'}


class SceneFeed:
    """The latest CDR bytes of each scene input, turned into a scene at a steady rate.

    :meth:`take` only keeps the bytes (it runs for every message, at the graph's rates);
    :meth:`due` and :meth:`build` decode the latest of each at the scene's rate.

    :param period_ns: shortest time between two scenes on the caller's clock.
    """

    def __init__(self, builder: SceneBuilder, period_ns: int) -> None:
        self.builder = builder
        self.period_ns = int(period_ns)
        self.latest: dict[str, bytes] = {}
        self.decode_errors = 0
        self._last_ns: int | None = None

    def take(self, topic: str, data: bytes) -> None:
        """Keep the bytes of a scene input (``topic`` as in :data:`SCENE_INPUTS`)."""
        self.latest[topic] = data

    def due(self, now_ns: int) -> bool:
        """Return True (and count it as built) when a scene is due at ``now_ns``.

        None is due before any input arrived; a clock that went back restarts the pacing.
        """
        if not self.latest:
            return False
        if self._last_ns is not None and 0 <= now_ns - self._last_ns < self.period_ns:
            return False
        self._last_ns = now_ns
        return True

    def state(self, stamp_ns: int) -> CarState:
        """Decode the latest inputs into a :class:`CarState` stamped ``stamp_ns``.

        An input that does not decode is counted in ``decode_errors`` and left out.
        """
        state = CarState(stamp_ns=int(stamp_ns))
        odom = self._decode('odom')
        if odom is not None:
            pose, q = odom.pose.pose.position, odom.pose.pose.orientation
            state.x, state.y = pose.x, pose.y
            state.yaw = yaw_of(q.x, q.y, q.z, q.w)
            state.speed = odom.twist.twist.linear.x
        gap = self._decode('gap')
        if gap is not None:
            state.gaps = [getattr(gap, w) for w in WHEELS]
            state.heave, state.pitch, state.roll = gap.heave, gap.pitch, gap.roll
        rpm = self._decode('wheel_rpm/measured')
        if rpm is not None:
            state.rpm = [getattr(rpm, w) for w in WHEELS]
        status = self._decode('supervisor/status')
        if status is not None:
            state.mode_name, state.faults = status.mode_name, list(status.faults)
        return state

    def build(self, stamp_ns: int) -> tuple[bytes, bytes]:
        """Return the CDR bytes of (MarkerArray, TFMessage) of the latest inputs."""
        return self.builder.messages(self.state(stamp_ns))

    def _decode(self, topic: str) -> Any:
        data = self.latest.get(topic)
        if data is None:
            return None
        try:
            return cdr.deserialize(data, SCENE_INPUTS[topic])
        except ValueError:
            self.decode_errors += 1
            del self.latest[topic]
            return None
