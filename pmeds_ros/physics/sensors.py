"""Height sensors: one range finder per wheel station looking down at the plate.

Each sensor sits at body point (x, y) with its face ``mount_offset`` above the magnet plane
(the plane of the wheels' lowest magnet surfaces, z = 0 in base_link) and reads its own distance
to the flat plate along body -z.  A gap estimator recovers the gap under the sensor as
``range * cos(pitch) cos(roll) - mount_offset`` (to first order ``range - mount_offset``).

Readings follow REP 117 as sensor_msgs/Range does: NaN when there is no reading (dead sensor,
dropout), -inf below ``min_range``, +inf above ``max_range``.  Noise, outliers and dropouts come
from a seeded numpy Generator that draws the same numbers every sample whatever the faults, so
a seed fixes the whole sequence and a fault on one sensor leaves the others' noise unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Mapping

import numpy as np

from pmeds_ros.conventions import N_WHEELS, WHEELS, plane_gap
from pmeds_ros.params import ParamSpec, check_values, merged, view_type

SENSOR_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec('sensor.rate_hz', 200.0, 'height-sensor sample rate (Hz)', 1.0, 10000.0),
    ParamSpec('sensor.x_m', [0.2, 0.2, -0.2, -0.2],
              'x of each height sensor in base_link, LF RF LR RR (m)'),
    ParamSpec('sensor.y_m', [0.13, -0.13, 0.13, -0.13],
              'y of each height sensor in base_link, LF RF LR RR (m)'),
    ParamSpec('sensor.mount_offset_m', [0.02, 0.02, 0.02, 0.02],
              'height of each sensor face above the magnet plane, LF RF LR RR (m)'),
    ParamSpec('sensor.noise_std_m', 1.0e-4, 'white-noise standard deviation (m)', 0.0, 0.01),
    ParamSpec('sensor.outlier_probability', 0.002,
              'probability that a sample is an outlier', 0.0, 1.0),
    ParamSpec('sensor.outlier_magnitude_m', 0.003,
              'typical outlier error: +-(0.5 to 1.5) x this value (m)', 0.0, 0.1),
    ParamSpec('sensor.dropout_probability', 0.0,
              'probability that a sample is missing (NaN)', 0.0, 1.0),
    ParamSpec('sensor.bias_m', 0.0, 'constant error common to all sensors (m)', -0.01, 0.01),
    ParamSpec('sensor.min_range_m', 0.002, 'Range.min_range of the sensors (m)', 0.0, 1.0),
    ParamSpec('sensor.max_range_m', 0.08, 'Range.max_range of the sensors (m)', 0.001, 10.0),
    ParamSpec('sensor.field_of_view_rad', 0.05, 'Range.field_of_view (rad)', 0.0, 3.0),
)
#: Typed view of them: ``SensorParams.of(values).sensor.rate_hz``.
SensorParams = view_type(SENSOR_PARAMS, 'SensorParams')

#: Sensor fault kinds accepted by :meth:`HeightSensors.set_fault`.
SENSOR_FAULTS = ('dead', 'stuck', 'biased', 'noisy')


@dataclass(frozen=True)
class SensorReadings:
    """One sample of all height sensors.

    :ivar stamp_s: sample time (s).
    :ivar range_m: readings (m), shape (4,) or (N, 4); NaN = no reading, +-inf out of range.
    :ivar valid: True where ``range_m`` is a finite reading.
    """

    stamp_s: float
    range_m: np.ndarray
    valid: np.ndarray


def _per_sensor(values: Mapping[str, Any], name: str) -> np.ndarray:
    arr = np.asarray(values[name], dtype=float).reshape(-1)
    if arr.shape != (N_WHEELS,) or not np.all(np.isfinite(arr)):
        raise ValueError(f'{name} must be {N_WHEELS} finite numbers {WHEELS}, got {values[name]}')
    return arr


class HeightSensors:
    """The four height sensors of N cars (readings shaped (N, 4)).

    :param values: parameter values (``sensor.*``; missing keys take their defaults).
    :param rng: the Generator that makes noise, outliers and dropouts.
    :param n_cars: number of cars sampled together.
    :raises ValueError: when a parameter is out of range.
    """

    def __init__(self, values: Mapping[str, Any], rng: np.random.Generator,
                 n_cars: int = 1) -> None:
        v = merged(SENSOR_PARAMS, values)
        problems = check_values(SENSOR_PARAMS, v)
        p = SensorParams.of(v).sensor
        if p.min_range_m >= p.max_range_m:
            problems.append('sensor.min_range_m must be below sensor.max_range_m')
        if problems:
            raise ValueError('; '.join(problems))
        self.x = _per_sensor(v, 'sensor.x_m')
        self.y = _per_sensor(v, 'sensor.y_m')
        self.mount_offset = _per_sensor(v, 'sensor.mount_offset_m')
        self.noise_std = float(p.noise_std_m)
        self.outlier_probability = float(p.outlier_probability)
        self.outlier_magnitude = float(p.outlier_magnitude_m)
        self.dropout_probability = float(p.dropout_probability)
        self.bias = float(p.bias_m)
        self.min_range = float(p.min_range_m)
        self.max_range = float(p.max_range_m)
        self.field_of_view = float(p.field_of_view_rad)
        self.rate_hz = float(p.rate_hz)
        self.n_cars = int(n_cars)
        self._rng = rng
        shape = (self.n_cars, N_WHEELS)
        self._fault = np.full(shape, '', dtype=object)
        self._fault_value = np.zeros(shape)
        self._last = np.full(shape, np.nan)
        self._masks()

    def set_fault(self, sensor: int | str, kind: str | None, value: float = 0.0,
                  car: int | slice = slice(None)) -> None:
        """Inject or clear a fault on one sensor.

        :param sensor: wheel index (0-3) or name ('left_front', ...).
        :param kind: 'dead' (NaN), 'stuck' (repeats its last reading), 'biased' (adds
            ``value`` metres), 'noisy' (noise times ``value``), or None to clear.
        :param value: bias (m) or noise factor, as ``kind`` needs.
        :param car: which car(s) of the batch.
        :raises ValueError: for an unknown sensor or fault kind.
        """
        index = WHEELS.index(sensor) if isinstance(sensor, str) else int(sensor)
        if not 0 <= index < N_WHEELS:
            raise ValueError(f'sensor index {sensor} is not in 0..{N_WHEELS - 1}')
        if kind is not None and kind not in SENSOR_FAULTS:
            raise ValueError(f'unknown sensor fault {kind!r}; known: {", ".join(SENSOR_FAULTS)}')
        if not np.isfinite(value):
            raise ValueError(f'fault value must be finite, got {value}')
        self._fault[car, index] = kind or ''
        self._fault_value[car, index] = value
        self._masks()

    def _masks(self) -> None:
        """Derive per-sample factors and masks from the faults (set seldom, read 200 Hz)."""
        fault, value = self._fault, self._fault_value
        self._noise_factor = np.where(fault == 'noisy', value, 1.0)
        self._bias = self.bias + np.where(fault == 'biased', value, 0.0)
        self._stuck = fault == 'stuck'
        self._dead = fault == 'dead'
        self._any_stuck_or_dead = bool(self._stuck.any() or self._dead.any())
        # car 0's of them as plain floats, for sample_one (read 200 Hz, in scalar arithmetic)
        self._one = (list(zip(self.x.tolist(), self.y.tolist(), self.mount_offset.tolist(),
                              self._bias[0].tolist(),
                              (self.noise_std * self._noise_factor[0]).tolist(),
                              self._stuck[0].tolist(), self._dead[0].tolist())))

    def true_range(self, heave: np.ndarray, pitch: np.ndarray,
                   roll: np.ndarray) -> np.ndarray:
        """Return the exact distance of each sensor to the plate along body -z, (N, 4).

        :param heave: gap at the body origin (m), shape (N,).
        :param pitch: REP-103 pitch (rad), shape (N,).
        :param roll: REP-103 roll (rad), shape (N,).
        """
        heave, pitch, roll = (np.asarray(a, dtype=float).reshape(-1, 1)
                              for a in (heave, pitch, roll))
        tilt = np.cos(pitch) * np.cos(roll)
        height = plane_gap(heave, pitch, roll, self.x, self.y) + self.mount_offset * tilt
        return height / tilt

    def sample(self, stamp_s: float, true_range: np.ndarray) -> SensorReadings:
        """Return one noisy sample of every sensor given the true ranges (N, 4).

        :param stamp_s: time of the sample (s), copied into the readings.
        :param true_range: exact ranges, e.g. from :meth:`true_range`.
        """
        true_range = np.asarray(true_range, dtype=float).reshape(self.n_cars, N_WHEELS)
        shape = true_range.shape
        noise = self._rng.standard_normal(shape)
        # the four uniform draws in one call: the same numbers as four calls in a row
        outlier_draw, outlier_size, outlier_sign, dropout_draw = self._rng.random((4, *shape))

        reading = true_range + self._bias + self.noise_std * self._noise_factor * noise
        outlier = outlier_draw < self.outlier_probability
        if outlier.any():
            size = self.outlier_magnitude * (0.5 + outlier_size)
            reading = np.where(outlier, reading + np.where(outlier_sign < 0.5, -size, size),
                               reading)
        reading[reading < self.min_range] = -np.inf
        reading[reading > self.max_range] = np.inf
        reading[np.isnan(true_range) | (dropout_draw < self.dropout_probability)] = np.nan
        if self._any_stuck_or_dead:
            reading = np.where(self._stuck & np.isfinite(self._last), self._last, reading)
            reading[self._dead] = np.nan
        np.copyto(self._last, reading, where=np.isfinite(reading))
        return SensorReadings(float(stamp_s), reading, np.isfinite(reading))

    def sample_one(self, heave: float, pitch: float, roll: float) -> list[float]:
        """Return one sample of a single car's four sensors at a pose, as plain floats.

        ``sample(stamp, true_range(heave, pitch, roll)).range_m[0]`` to the bit, drawing the
        same numbers, in scalar arithmetic: the array path's dozen numpy calls on four values
        took a sixth of an in-process flight.  The same IEEE operations in the same order; the
        sines and cosines still come from numpy's ufuncs (which may differ from libm's in the
        last bit on some CPUs).  The physics_sim node and the in-process flight sample this way.

        :raises ValueError: for a batch of more than one car.
        """
        if self.n_cars != 1:
            raise ValueError(f'sample_one samples one car, these sensors are {self.n_cars}')
        angles = np.array((pitch, roll))
        sin_pitch, sin_roll = np.sin(angles).tolist()
        cos_pitch, cos_roll = np.cos(angles).tolist()
        tilt = cos_pitch * cos_roll
        heave = float(heave)
        # the same numbers as sample()'s (1, 4) and (4, 1, 4) draws, in the same C order
        noise = self._rng.standard_normal(N_WHEELS).tolist()
        draws = self._rng.random(4 * N_WHEELS).tolist()
        outlier_draw, outlier_size, outlier_sign, dropout_draw = \
            draws[0:4], draws[4:8], draws[8:12], draws[12:16]
        p_outlier, magnitude = self.outlier_probability, self.outlier_magnitude
        lo, hi, p_dropout = self.min_range, self.max_range, self.dropout_probability
        last = self._last[0]
        out = []
        for i, (x, y, offset, bias, noise_std, stuck, dead) in enumerate(self._one):
            true = (heave - x * sin_pitch + y * cos_pitch * sin_roll + offset * tilt) / tilt
            r = true + bias + noise_std * noise[i]
            if outlier_draw[i] < p_outlier:
                size = magnitude * (0.5 + outlier_size[i])
                r = r + (-size if outlier_sign[i] < 0.5 else size)
            if r < lo:
                r = -math.inf
            elif r > hi:
                r = math.inf
            if math.isnan(true) or dropout_draw[i] < p_dropout:
                r = math.nan
            if stuck and math.isfinite(last[i]):
                r = float(last[i])
            if dead:
                r = math.nan
            if math.isfinite(r):
                last[i] = r
            out.append(r)
        return out
