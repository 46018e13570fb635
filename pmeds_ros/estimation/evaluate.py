"""How well the estimator does: against synthetic motions and against the car simulator.

Shared by the accuracy tests and ``bench/bench_estimator.py``, which prints the figures.
Errors are counted after the start transient (``SETTLED_S``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from pmeds_ros.conventions import HOVER_SIGN
from pmeds_ros.estimation.config import EstimatorConfig
from pmeds_ros.estimation.estimator import GapEstimator, RangeReading
from pmeds_ros.estimation.synthetic import (as_arrays, corrupt, motion, ranges_of, replay,
                                            SENSOR_RATE_HZ, wheel_gaps)

SETTLED_S = 0.3
NOISE_STD_M = 1.0e-4


@dataclass(frozen=True)
class Errors:
    """RMS errors of one run: air gap per wheel (m), heave rate (m/s), share of valid."""

    gap_rms: np.ndarray
    heave_rate_rms: float
    valid_share: float
    truth_heave_rate_rms: float

    @property
    def worst_gap_rms(self) -> float:
        """Return the largest per-wheel RMS gap error (m)."""
        return float(self.gap_rms.max())


def _errors(got: np.ndarray, truth: np.ndarray, rate: np.ndarray, truth_rate: np.ndarray,
            valid: np.ndarray) -> Errors:
    return Errors(np.sqrt(np.mean((got - truth) ** 2, axis=0)),
                  float(np.sqrt(np.mean((rate - truth_rate) ** 2))), float(np.mean(valid)),
                  float(np.sqrt(np.mean(truth_rate ** 2))))


def on_synthetic(kind: str, seed: int, params: Mapping[str, Any] | None = None,
                 dead: int | None = None, outlier_rate: float = 0.01,
                 seconds: float = 3.0) -> Errors:
    """Run a named motion of :func:`~pmeds_ros.estimation.synthetic.motion` through it.

    :param kind: ``hover`` or ``accelerate``.
    :param seed: seed of the noise, outliers (1-5 mm, either sign) and nothing else.
    :param params: estimator parameters over the defaults.
    :param dead: a sensor that stops sending at 0.5 s.
    :param outlier_rate: probability of an outlier per reading.
    :param seconds: length of the run.
    """
    cfg = EstimatorConfig.from_params(params or {})
    t = np.arange(0.0, seconds, 1.0 / SENSOR_RATE_HZ)
    plane, rates = motion(kind, t)
    z = corrupt(ranges_of(plane, cfg), np.random.default_rng(seed), NOISE_STD_M, outlier_rate)
    present = np.ones_like(z, dtype=bool)
    if dead is not None:
        present[t > 0.5, dead] = False
    a = as_arrays(replay(GapEstimator(cfg), t, z, present))
    m = t > SETTLED_S
    return _errors(a['gaps'][m], wheel_gaps(plane, cfg)[m], a['heave_rate'][m], rates[m, 0],
                   a['valid'][m])


def on_simulator(values: Mapping[str, Any], seconds: float = 3.0, rear_drop_rpm: float = 0.0,
                 failed: str | None = None, fault: str = 'dead', kick_m: float = 5e-4,
                 seed: int = 1) -> Errors:
    """Fly the car simulator open loop at 3500 rpm and estimate from its height sensors.

    The car starts in hover ``kick_m`` above its equilibrium, so its nearly undamped modes
    ring; the rear wheels can slow by ``rear_drop_rpm`` over 1-2 s (the paper's acceleration).

    :param values: car, sensor and estimator parameters (e.g. ``config/prototype.yaml``).
    :param failed: a sensor given the simulator's ``fault`` (``dead``, ``stuck``...) from
        the start.
    """
    from pmeds_ros.physics.car import CarSim     # the simulator only where it is asked for

    sim = CarSim(values, seed=seed)
    hover = HOVER_SIGN * 3500.0
    sim.reset(wheel_rpm=hover)
    sim.reset(wheel_rpm=hover, heave=float(sim.state.heave) + kick_m)
    if failed is not None:
        sim.sensors.set_fault(failed, fault)
    est = GapEstimator(EstimatorConfig.from_params(values))
    steps = int(round(sim.values['car.physics_rate_hz'] / SENSOR_RATE_HZ))
    lo, hi = sim.sensors.min_range, sim.sensors.max_range
    rows = []
    for k in range(int(seconds * SENSOR_RATE_HZ)):
        t = k / SENSOR_RATE_HZ
        cmd = hover.copy()
        cmd[2:] -= rear_drop_rpm * np.clip(t - 1.0, 0.0, 1.0)
        sim.step(None, cmd, steps)
        r = sim.read_sensors()
        done = []
        for i in range(4):
            done += est.add_reading(i, RangeReading(float(r.range_m[i]), r.stamp_s, lo, hi),
                                    r.stamp_s)
        e = done[-1] if done else est.update(r.stamp_s)
        s = sim.state
        rows.append((t, *e.gaps, *s.gap_m, e.heave_rate, float(s.heave_rate), e.valid))
    a = np.array(rows)
    m = a[:, 0] > SETTLED_S
    return _errors(a[m, 1:5], a[m, 5:9], a[m, 9], a[m, 10], a[m, 11])


def _fit_sine(t: np.ndarray, y: np.ndarray, freq_hz: float) -> tuple[float, float]:
    """Return amplitude and phase (rad) of the ``freq_hz`` component of y (least squares)."""
    w = 2.0 * math.pi * freq_hz
    basis = np.column_stack((np.sin(w * t), np.cos(w * t), np.ones_like(t)))
    c = np.linalg.lstsq(basis, y, rcond=None)[0]
    return float(np.hypot(c[0], c[1])), float(np.arctan2(c[1], c[0]))


def heave_sine_response(model_hz: float, true_hz: float = 6.0, amp_m: float = 5e-4,
                        seed: int = 7) -> tuple[float, float, float, float]:
    """Return (gain, lag s) of the estimated heave, then of the heave rate, for a sine heave.

    :param model_hz: the estimator's heave frequency (its model of the car).
    :param true_hz: the frequency the heave really swings at.
    """
    cfg = EstimatorConfig.from_params({'estimator.heave_frequency_hz': model_hz})
    t = np.arange(0.0, 3.0, 1.0 / SENSOR_RATE_HZ)
    plane = np.zeros((len(t), 3))
    plane[:, 0] = 0.0073 + amp_m * np.sin(2 * math.pi * true_hz * t)
    z = corrupt(ranges_of(plane, cfg), np.random.default_rng(seed), NOISE_STD_M)
    a = as_arrays(replay(GapEstimator(cfg), t, z))
    m = t > 0.5
    w = 2.0 * math.pi * true_hz
    gain, phase = _fit_sine(t[m], a['heave'][m], true_hz)
    rate_gain, rate_phase = _fit_sine(t[m], a['heave_rate'][m], true_hz)
    return gain / amp_m, -phase / w, rate_gain / (amp_m * w), -(rate_phase - math.pi / 2) / w
