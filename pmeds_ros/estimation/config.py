"""Parameters of the gap estimator: sensor geometry, noise, process model and fault handling."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from pmeds_ros.conventions import as_wheel_array, N_WHEELS, wheel_positions
from pmeds_ros.edw.model import EDW_PARAMS, equilibrium_gap, make_edw_model
from pmeds_ros.estimation.kalman import constant_acceleration, oscillator
from pmeds_ros.params import check_values, merged, ParamSpec, view_type
from pmeds_ros.physics.car_specs import CAR_PARAMS, weight_share_n
from pmeds_ros.physics.sensors import SENSOR_PARAMS

_SHARED = {s.name: s for s in CAR_PARAMS + SENSOR_PARAMS}
_CAR_AND_SENSORS = ('car.wheelbase_m', 'car.track_m', 'car.mass_kg', 'car.gravity_m_s2',
                    'car.inertia_xx_kg_m2', 'car.inertia_yy_kg_m2', 'sensor.x_m', 'sensor.y_m',
                    'sensor.mount_offset_m', 'sensor.noise_std_m')

#: Every parameter the estimator reads: the car's, the sensors' and the EDW model's (their
#: owners' specs, so the simulator and the estimator read one truth), then its own.
SPECS: tuple[ParamSpec, ...] = (
    *(_SHARED[n] for n in _CAR_AND_SENSORS),
    *EDW_PARAMS,
    ParamSpec('estimator.process_model', 'oscillator',
              'Chassis motion model: lightly damped modes about moving levels, or generic '
              'constant acceleration', choices=('oscillator', 'constant_acceleration')),
    ParamSpec('estimator.heave_frequency_hz', 0.0,
              'Natural frequency of the heave mode (oscillator model); 0: from the EDW force '
              'model, hovering at estimator.hover_rpm', 0.0, 100.0),
    ParamSpec('estimator.hover_rpm', 3500.0,
              'Wheel speed magnitude of the hover the heave frequency is taken at (rpm)',
              100.0, 20000.0),
    ParamSpec('estimator.pitch_frequency_hz', 0.0,
              'Natural frequency of the pitch mode (oscillator model); 0: from the heave '
              'frequency, mass and pitch inertia, the wheels sharing the weight', 0.0, 100.0),
    ParamSpec('estimator.roll_frequency_hz', 0.0,
              'Natural frequency of the roll mode (oscillator model); 0: from the heave '
              'frequency, mass and roll inertia', 0.0, 100.0),
    ParamSpec('estimator.damping_ratio', 0.05,
              'Damping ratio of the three modes (oscillator model)', 0.0, 2.0),
    ParamSpec('estimator.acc_psd', 3.0e-4,
              'Oscillator model: spectral density of the unmodelled acceleration of a wheel\'s '
              'gap (m^2/s^3); pitch and roll get the same at the wheels', 1.0e-12, 1.0e6),
    ParamSpec('estimator.level_psd', 1.0e-8,
              'Oscillator model: spectral density of the rate of the levels the modes swing '
              'about (m^2/s); larger follows rpm changes faster', 1.0e-15, 1.0),
    ParamSpec('estimator.jerk_psd', 10.0,
              'Constant-acceleration model: spectral density of the jerk of a wheel\'s gap '
              '(m^2/s^5); larger follows faster and filters less', 1.0e-9, 1.0e8),
    ParamSpec('estimator.gate_sigma', 5.0,
              'A reading whose innovation exceeds this many standard deviations is an outlier',
              2.0, 100.0),
    ParamSpec('estimator.sensor_timeout_s', 0.025,
              'A sensor without an accepted reading for this long counts as lost (s)',
              0.001, 1.0),
    ParamSpec('estimator.late_window_s', 0.05,
              'A reading older than what the filter already used by up to this is still fused, '
              'at its own time through the process model (DDS delivers the four topics late, '
              'in bursts, out of order); older ones are rejected as stale (s)', 0.0, 1.0),
    ParamSpec('estimator.max_delivery_delay_s', 0.15,
              'How far the newest reading\'s stamp may trail the node clock before the sensors '
              'count as silent on that clock (a late executor or DDS delivery is not a lost '
              'sensor; one sensor lost among flowing ones is judged on the readings\' own '
              'time) (s)', 0.001, 10.0),
    ParamSpec('estimator.reset_after_updates', 3,
              'Restart the filter from the readings after this many successive updates in '
              'which two or more sensors failed the gate (the motion left the model)', 1, 1000),
    ParamSpec('estimator.stuck_after_repeats', 20,
              'A sensor repeating the very same reading this many times is stuck and its '
              'readings are rejected until they change (0: never; a noisy sensor never '
              'repeats itself exactly)', 0, 100000),
    ParamSpec('estimator.settle_updates', 10,
              'Updates after a (re)start before the estimate is reported valid', 0, 1000),
)
#: Typed view of them: ``EstimatorParams.of(values).estimator.gate_sigma``.
EstimatorParams = view_type(SPECS, 'EstimatorParams')

#: Below this the filter would trust a reading without bound (a noiseless simulated sensor).
_MIN_NOISE_STD_M = 1.0e-6


@dataclass(frozen=True)
class EstimatorConfig:
    """Checked estimator parameters, geometry as arrays in wheel order."""

    sensor_xy: np.ndarray          # (4, 2) sensor positions in base_link (m)
    wheel_xy: np.ndarray           # (4, 2) EDW centre positions in base_link (m)
    mount_offset: np.ndarray       # (4,) sensor face above the magnets' lowest surface (m)
    noise_std: float
    process_model: str
    mode_frequency_hz: tuple[float, float, float]
    damping_ratio: float
    acc_psd: float
    level_psd: float
    jerk_psd: float
    gate_sigma: float
    sensor_timeout: float
    late_window: float
    max_delivery_delay: float
    reset_after_updates: int
    stuck_after_repeats: int
    settle_updates: int

    @classmethod
    def from_params(cls, values: Mapping[str, Any] | None = None) -> 'EstimatorConfig':
        """Build a config from ``{name: value}`` (missing names take their defaults).

        :param values: parameter values, e.g. from ``load_params_file`` or a node.
        :raises ValueError: naming every bad value.
        """
        p = merged(SPECS, values or {})
        problems = check_values(SPECS, p)
        arrays = {}
        for name in ('sensor.x_m', 'sensor.y_m', 'sensor.mount_offset_m'):
            try:
                arr = as_wheel_array(p[name])
            except (TypeError, ValueError) as err:
                problems.append(f'{name}: {err}')
                continue
            if not np.all(np.isfinite(arr)):
                problems.append(f'{name} must be finite, got {list(arr)}')
            arrays[name] = arr
        if not problems:
            sensor_xy = np.column_stack((arrays['sensor.x_m'], arrays['sensor.y_m']))
            # With one sensor lost the other three must still fix heave, pitch and roll.
            if any(_plane_rank(np.delete(sensor_xy, i, axis=0)) < 3 for i in range(N_WHEELS)):
                problems.append('three of the sensor positions are collinear: without the '
                                'fourth they cannot fix pitch and roll')
        if problems:
            raise ValueError('bad estimator parameters: ' + '; '.join(problems))
        q = EstimatorParams.of(p)
        wheel_xy = wheel_positions(q.car.wheelbase_m, q.car.track_m)
        return cls(sensor_xy=sensor_xy, wheel_xy=wheel_xy,
                   mount_offset=arrays['sensor.mount_offset_m'],
                   noise_std=max(float(q.sensor.noise_std_m), _MIN_NOISE_STD_M),
                   process_model=q.estimator.process_model,
                   mode_frequency_hz=_mode_frequencies(p, wheel_xy),
                   damping_ratio=float(q.estimator.damping_ratio),
                   acc_psd=float(q.estimator.acc_psd),
                   level_psd=float(q.estimator.level_psd),
                   jerk_psd=float(q.estimator.jerk_psd),
                   gate_sigma=float(q.estimator.gate_sigma),
                   sensor_timeout=float(q.estimator.sensor_timeout_s),
                   late_window=float(q.estimator.late_window_s),
                   max_delivery_delay=float(q.estimator.max_delivery_delay_s),
                   reset_after_updates=int(q.estimator.reset_after_updates),
                   stuck_after_repeats=int(q.estimator.stuck_after_repeats),
                   settle_updates=int(q.estimator.settle_updates))

    def lever_arms(self) -> np.ndarray:
        """Return how far a unit of heave, pitch and roll moves a wheel's gap (1, x_w, y_w)."""
        return np.array([1.0, abs(self.wheel_xy[0, 0]), abs(self.wheel_xy[0, 1])])

    def process(self) -> tuple[np.ndarray, np.ndarray]:
        """Return the continuous ``(A, Qc)`` of the configured process model.

        Noise densities are given for a wheel's gap; pitch and roll take theirs divided by the
        squared lever arm, so each axis may move a wheel's gap alike.
        """
        scale = 1.0 / np.square(self.lever_arms())
        if self.process_model == 'constant_acceleration':
            return constant_acceleration(self.jerk_psd * scale)
        return oscillator(self.mode_frequency_hz, (self.damping_ratio,) * 3,
                          self.acc_psd * scale, self.level_psd * scale)


def _mode_frequencies(p: Mapping[str, Any], wheel_xy: np.ndarray) -> tuple[float, float, float]:
    """Return the heave, pitch and roll frequencies, filling the unset (0) angular ones.

    Four equal wheel springs k carry the car: heave m w^2 = 4 k, pitch I_yy w^2 = 4 k x_w^2,
    roll I_xx w^2 = 4 k y_w^2, so ``w_pitch = w_heave sqrt(m x_w^2 / I_yy)``.
    """
    q = EstimatorParams.of(p)
    m = float(q.car.mass_kg)
    heave = float(q.estimator.heave_frequency_hz) or _edw_heave_frequency(p)
    out = [heave]
    for given, arm, inertia in (
            (q.estimator.pitch_frequency_hz, wheel_xy[0, 0], q.car.inertia_yy_kg_m2),
            (q.estimator.roll_frequency_hz, wheel_xy[0, 1], q.car.inertia_xx_kg_m2)):
        out.append(float(given) if given > 0.0 else heave * math.sqrt(m * arm * arm / inertia))
    return tuple(out)


def _edw_heave_frequency(p: Mapping[str, Any]) -> float:
    """Return the heave frequency of the car hovering on the EDW force model (Hz).

    Each wheel carries a quarter of the weight at its equilibrium gap, where its lift falls
    with the gap at a rate k (the wheel's stiffness, about 2 k lift): ``m w^2 = 4 k``.

    :raises ValueError: when the model lifts nothing there (no hover, no frequency).
    """
    model = make_edw_model(p)
    q = EstimatorParams.of(p)
    m, rpm = float(q.car.mass_kg), float(q.estimator.hover_rpm)
    share = weight_share_n(p)
    gap = equilibrium_gap(model, rpm, share, lo_m=1e-4, hi_m=0.2)
    stiffness = -float(model.d_forces_d_gap(rpm, gap_m=gap).lift_n)
    if not stiffness > 0.0:
        raise ValueError(f'the {model.name} EDW model gives no hover stiffness at {rpm} rpm: '
                         'set estimator.heave_frequency_hz')
    return math.sqrt(4.0 * stiffness / m) / (2.0 * math.pi)


def _plane_rank(xy: np.ndarray) -> int:
    """Return the rank of the plane-fit matrix of points; 3 means they fix a plane."""
    h = np.column_stack((np.ones(len(xy)), xy))
    scale = max(1.0, float(np.max(np.abs(xy))))
    return int(np.linalg.matrix_rank(h, tol=1e-6 * scale))
