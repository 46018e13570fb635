"""A rosbag2 bag of one car as numpy time series (rosbags; no rclpy).

Topics are found by their contract name, with or without a namespace (``gap``, ``/gap``,
``/car1/gap``).  Times are seconds from the first message read: a message's header stamp
when it has a non-zero one, else the time the bag logged it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pmeds_ros import topics
from pmeds_ros.conventions import WHEELS

#: What the report reads: series name -> contract topic.
SERIES_TOPICS: dict[str, str] = {
    'gap': topics.GAP,
    'gap_truth': topics.GAP_TRUTH,
    'rpm_command': topics.WHEEL_RPM_COMMAND,
    'rpm_measured': topics.WHEEL_RPM_MEASURED,
    'odom': topics.ODOM,
    'status': topics.SUPERVISOR_STATUS,
    'cmd_vel': topics.CMD_VEL,
}


@dataclass
class Series:
    """One topic's samples: times ``t`` (s, shape (T,)) and named columns of length T."""

    topic: str
    t: np.ndarray
    columns: dict[str, np.ndarray] = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        """Return one column."""
        return self.columns[name]

    def wheels(self) -> np.ndarray:
        """Return the four per-wheel columns as a (T, 4) array (LF, RF, LR, RR)."""
        return np.column_stack([self.columns[w] for w in WHEELS]) if len(self.t) else \
            np.zeros((0, len(WHEELS)))

    def __len__(self) -> int:
        """Return the number of samples."""
        return len(self.t)


@dataclass
class BagSeries:
    """Every series the bag holds (missing topics are simply absent), and the bag's topics."""

    path: Path
    series: dict[str, Series]
    topic_types: dict[str, str]
    t0_s: float

    def get(self, name: str) -> Series | None:
        """Return a series, or None when the bag does not carry it (or it is empty)."""
        s = self.series.get(name)
        return s if s is not None and len(s) else None


def _stamp_s(msg, log_ns: int) -> float:
    header = getattr(msg, 'header', None)
    if header is not None:
        ns = int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)
        if ns > 0:
            return ns * 1e-9
    return log_ns * 1e-9


def _row(kind: str, msg) -> dict[str, float]:
    if kind in ('gap', 'gap_truth'):
        row = {w: getattr(msg, w) for w in WHEELS}
        row.update({k: getattr(msg, k) for k in ('heave', 'heave_rate', 'pitch', 'roll')})
        row['valid'] = float(msg.valid)
        return row
    if kind in ('rpm_command', 'rpm_measured'):
        return {w: getattr(msg, w) for w in WHEELS}
    if kind == 'odom':
        tw, pose = msg.twist.twist, msg.pose.pose
        return {'vx': tw.linear.x, 'vy': tw.linear.y, 'wz': tw.angular.z,
                'x': pose.position.x, 'y': pose.position.y, 'z': pose.position.z}
    if kind == 'status':
        return {'mode': float(msg.mode), 'target_speed': msg.target_speed,
                'measured_speed': msg.measured_speed, 'target_yaw_rate': msg.target_yaw_rate,
                'faults': float(len(msg.faults))}
    return {'linear_x': msg.linear.x, 'angular_z': msg.angular.z}   # cmd_vel


def match_topic(names: list[str], contract_topic: str, namespace: str = '') -> str | None:
    """Return the bag topic that is ``contract_topic`` (in ``namespace`` if given)."""
    if namespace:
        want = f'/{namespace.strip("/")}/{contract_topic}'
        return want if want in names else None
    for name in sorted(names, key=len):
        if name.lstrip('/') == contract_topic or name.endswith('/' + contract_topic):
            return name
    return None


def read_bag(path: str | Path, namespace: str = '') -> BagSeries:
    """Read the report's topics of a bag into series.

    :param path: the bag folder (rosbag2, mcap or sqlite3).
    :param namespace: pick the car of this namespace when the bag holds several.
    :raises FileNotFoundError: when there is no bag at ``path``.
    """
    from rosbags.highlevel import AnyReader
    from pmeds_ros.bag.types import typestore

    path = Path(path)
    if not (path / 'metadata.yaml').is_file():
        raise FileNotFoundError(f'{path} is not a rosbag2 bag (no metadata.yaml)')
    rows: dict[str, list[tuple[float, dict[str, float]]]] = {k: [] for k in SERIES_TOPICS}
    mode_names: dict[int, str] = {}
    with AnyReader([path], default_typestore=typestore()) as reader:
        names = [c.topic for c in reader.connections]
        types = {c.topic: c.msgtype for c in reader.connections}
        wanted = {}
        for kind, topic in SERIES_TOPICS.items():
            name = match_topic(names, topic, namespace)
            if name is not None:
                wanted[name] = kind
        conns = [c for c in reader.connections if c.topic in wanted]
        for conn, log_ns, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            kind = wanted[conn.topic]
            rows[kind].append((_stamp_s(msg, log_ns), _row(kind, msg)))
            if kind == 'status':
                mode_names[int(msg.mode)] = str(msg.mode_name)
    starts = [r[0][0] for r in rows.values() if r]
    t0 = min(starts) if starts else 0.0
    series = {}
    for kind, samples in rows.items():
        topic = next((n for n, k in wanted.items() if k == kind), SERIES_TOPICS[kind])
        samples.sort(key=lambda s: s[0])
        t = np.array([s[0] - t0 for s in samples])
        cols = {}
        if samples:
            cols = {k: np.array([s[1][k] for s in samples], dtype=float) for k in samples[0][1]}
        series[kind] = Series(topic, t, cols)
    result = BagSeries(path, series, types, t0)
    result.mode_names = mode_names
    return result


def interp(series: Series, column: str, t: np.ndarray) -> np.ndarray:
    """Return a column linearly interpolated at times ``t`` (held outside the series)."""
    return np.interp(t, series.t, series[column])
