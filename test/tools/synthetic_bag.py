"""A synthetic run written as a rosbag2 bag with rosbags (no rclpy), for report tests.

The run: all wheels ramp to 3500 rpm by 5 s (front negative), the car lifts off at 600 rpm-ish
and rises from 5 to 8 mm by 4 s, drives at 0.25 m/s^2 to 1.1 m/s from 8 s, cruises, brakes at
0.2 m/s^2 from 17 s, hovers, and sinks back to 5 mm over 25-27 s.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pmeds_ros.bag.types import typestore
from pmeds_ros.bag.writer import SplitBagWriter
from pmeds_ros.conventions import HOVER_SIGN, WHEELS

RATE_HZ = 50.0
DURATION_S = 30.0
MODE_SPANS = ((0.0, 0, 'IDLE'), (1.0, 1, 'LIFTOFF'), (5.0, 2, 'HOVER'), (8.0, 3, 'DRIVE'),
              (22.5, 2, 'HOVER'), (24.0, 4, 'LANDING'), (27.0, 0, 'IDLE'))
T0_S = 100.0     # stamps start here, as sim time would after a while


def profile(t: np.ndarray) -> dict[str, np.ndarray]:
    """Return the run's truth at times ``t`` (s from the start)."""
    rpm_mag = np.interp(t, [0.0, 5.0, 24.0, 27.0], [0.0, 3500.0, 3500.0, 0.0])
    heave = np.interp(t, [0.0, 1.2, 4.0, 25.0, 27.0], [0.005, 0.005, 0.008, 0.008, 0.005])
    vx = np.interp(t, [0.0, 8.0, 8.0 + 1.1 / 0.25, 17.0, 17.0 + 1.1 / 0.2, 30.0],
                   [0.0, 0.0, 1.1, 1.1, 0.0, 0.0])
    return {'rpm': rpm_mag[:, None] * HOVER_SIGN, 'heave': heave, 'vx': vx}


def _time(store, t: float):
    sec = int(T0_S + t)
    return store.types['builtin_interfaces/msg/Time'](
        sec=sec, nanosec=int(round((T0_S + t - sec) * 1e9)) % 1_000_000_000)


def _header(store, t: float):
    return store.types['std_msgs/msg/Header'](stamp=_time(store, t), frame_id='base_link')


def write_run(path: Path, namespace: str = '/car1') -> dict[str, np.ndarray]:
    """Write the synthetic run into a new bag at ``path``; return its truth."""
    store = typestore()
    T = store.types
    t = np.arange(0.0, DURATION_S, 1.0 / RATE_HZ)
    truth = profile(t)
    truth['t'] = t
    bag = SplitBagWriter(path, store)
    vec = T['geometry_msgs/msg/Vector3']

    def put(topic: str, typename: str, i: int, msg) -> None:
        data = store.serialize_cdr(msg, typename)
        bag.write(f'{namespace}/{topic}', typename, int((T0_S + t[i]) * 1e9), bytes(data))

    mode_times = [s[0] for s in MODE_SPANS]
    for i, ti in enumerate(t):
        rpm = truth['rpm'][i]
        wheel_rpm = T['pmeds_msgs/msg/WheelRpm'](_header(store, ti), *map(float, rpm))
        put('wheel_rpm/measured', 'pmeds_msgs/msg/WheelRpm', i, wheel_rpm)
        put('wheel_rpm/command', 'pmeds_msgs/msg/WheelRpm', i, wheel_rpm)
        h = float(truth['heave'][i])
        gap = T['pmeds_msgs/msg/GapState'](_header(store, ti), h, h, h, h, h,
                                           0.0, 0.0, 0.0, 0.0, 0.0, True, 4)
        put('sim/gap_truth', 'pmeds_msgs/msg/GapState', i, gap)
        pose = T['geometry_msgs/msg/Pose'](T['geometry_msgs/msg/Point'](0.0, 0.0, h),
                                           T['geometry_msgs/msg/Quaternion'](0.0, 0.0, 0.0, 1.0))
        twist = T['geometry_msgs/msg/Twist'](vec(float(truth['vx'][i]), 0.0, 0.0),
                                             vec(0.0, 0.0, 0.0))
        odom = T['nav_msgs/msg/Odometry'](
            _header(store, ti), 'base_link',
            T['geometry_msgs/msg/PoseWithCovariance'](pose, np.zeros(36)),
            T['geometry_msgs/msg/TwistWithCovariance'](twist, np.zeros(36)))
        put('odom', 'nav_msgs/msg/Odometry', i, odom)
        if i % 5 == 0:
            k = int(np.searchsorted(mode_times, ti, side='right')) - 1
            _, mode, name = MODE_SPANS[k]
            status = T['pmeds_msgs/msg/SupervisorStatus'](
                _header(store, ti), mode, name, float(truth['vx'][i]), float(truth['vx'][i]),
                0.0, [], [])
            put('supervisor/status', 'pmeds_msgs/msg/SupervisorStatus', i, status)
    bag.close()
    truth['mode'] = np.array([MODE_SPANS[int(np.searchsorted(mode_times, ti, 'right')) - 1][1]
                              for ti in t])
    return truth


__all__ = ['write_run', 'profile', 'WHEELS']
