"""Synthetic chassis motions and height readings, to exercise the estimator without the sim.

The motions are what the paper's car does: a hover with the lightly damped ~6 Hz heave (and
pitch and roll modes) ringing, and a rear-rpm change that tilts the car and sets the modes
ringing again (acceleration or braking).
"""

from __future__ import annotations

import math

import numpy as np

from pmeds_ros.conventions import N_WHEELS, plane_gap
from pmeds_ros.estimation.config import EstimatorConfig
from pmeds_ros.estimation.estimator import GapEstimate, GapEstimator, RangeReading

HOVER_GAP_M = 0.0073        # the paper's suspension gap at 3500 rpm
SENSOR_RATE_HZ = 200.0


def _ringing(t: np.ndarray, amp: float, freq: float, zeta: float, t0: float = 0.0,
             phase: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Return a damped sinusoid starting at ``t0`` and its time derivative."""
    tau = np.maximum(t - t0, 0.0)
    w = 2.0 * math.pi * freq
    env = amp * np.exp(-zeta * w * tau) * (t >= t0)
    arg = w * tau + phase
    return env * np.sin(arg), env * (w * np.cos(arg) - zeta * w * np.sin(arg))


def _smoothstep(t: np.ndarray, t0: float, t1: float, size: float) -> tuple[np.ndarray, np.ndarray]:
    """Return a C1 ramp of height ``size`` from t0 to t1 and its time derivative."""
    u = np.clip((t - t0) / (t1 - t0), 0.0, 1.0)
    return size * u * u * (3.0 - 2.0 * u), size * 6.0 * u * (1.0 - u) / (t1 - t0)


def _rising_level(t: np.ndarray, t0: float, t1: float, size: float, freq: float,
                  zeta: float) -> tuple[np.ndarray, np.ndarray]:
    """Return the response of a mode whose level ramps by ``size`` (C1) and its rate.

    Integrated on a fine fixed grid and interpolated, so any instants see one trajectory.
    """
    dt = 1e-4
    grid = np.arange(0.0, max(float(np.max(t)), t1) + 2 * dt, dt)
    level, _ = _smoothstep(grid, t0, t1, size)
    w = 2.0 * math.pi * freq
    z = np.zeros_like(grid)
    v = np.zeros_like(grid)
    for k in range(len(grid) - 1):     # semi-implicit Euler: 0.06 % of a period per step
        v[k + 1] = v[k] + dt * (-w * w * (z[k] - level[k]) - 2.0 * zeta * w * v[k])
        z[k + 1] = z[k] + dt * v[k + 1]
    return np.interp(t, grid, z), np.interp(t, grid, v)


def motion(kind: str, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(plane, rates)``, each (n, 3) [heave, pitch, roll], of a named motion.

    ``hover``: 0.2 mm heave at 6 Hz, 0.3 mrad pitch at 4.5 Hz and roll at 7 Hz, all sustained
    (the undamped car).  ``accelerate``: the hover plus, over t = 0.5-1.5 s, the rear gap
    sinking 0.5 mm (pitch -1.25 mrad, heave -0.25 mm) and the modes ringing again with 0.5 mm
    and 1 mrad (zeta 0.02).  ``liftoff``: the car rising off its auxiliary wheels, the level
    of the 6 Hz heave mode (zeta 0.01) going from 5 mm to 10.5 mm over t = 0.3-0.9 s and the
    heave following it with overshoot and ringing, pitch and roll at half the hover's: up to
    ~25 mm/s, as the closed-loop lift-off in the simulator.
    """
    plane = np.zeros((len(t), 3))
    rates = np.zeros_like(plane)
    parts = [(0, *_ringing(t, 2e-4, 6.0, 0.0)), (1, *_ringing(t, 3e-4, 4.5, 0.0, phase=1.0)),
             (2, *_ringing(t, 3e-4, 7.0, 0.0, phase=2.0))]
    if kind == 'liftoff':
        parts = [(0, *_rising_level(t, 0.3, 0.9, 5.5e-3, 6.0, 0.01)),
                 (1, *_ringing(t, 1.5e-4, 4.5, 0.0, phase=1.0)),
                 (2, *_ringing(t, 1.5e-4, 7.0, 0.0, phase=2.0)),
                 (0, np.full(len(t), 5e-3 - HOVER_GAP_M), np.zeros(len(t)))]
    elif kind == 'accelerate':
        parts += [(0, *_smoothstep(t, 0.5, 1.5, -2.5e-4)),
                  (1, *_smoothstep(t, 0.5, 1.5, -1.25e-3)),
                  (0, *_ringing(t, 5e-4, 6.0, 0.02, t0=0.5)),
                  (1, *_ringing(t, 1e-3, 4.5, 0.02, t0=0.5))]
    elif kind != 'hover':
        raise ValueError(f'unknown motion {kind!r} (hover, accelerate, liftoff)')
    for axis, value, rate in parts:
        plane[:, axis] += value
        rates[:, axis] += rate
    plane[:, 0] += HOVER_GAP_M
    return plane, rates


def ranges_of(plane: np.ndarray, config: EstimatorConfig) -> np.ndarray:
    """Return the exact (n, 4) ranges the sensors read over a plane history (no noise)."""
    xs, ys = config.sensor_xy[:, 0], config.sensor_xy[:, 1]
    h, p, r = (plane[:, k:k + 1] for k in range(3))
    tilt = np.cos(p) * np.cos(r)
    return plane_gap(h, p, r, xs, ys) / tilt + config.mount_offset


def wheel_gaps(plane: np.ndarray, config: EstimatorConfig) -> np.ndarray:
    """Return the true (n, 4) air gaps at the EDWs over a plane history."""
    xw, yw = config.wheel_xy[:, 0], config.wheel_xy[:, 1]
    return plane_gap(plane[:, 0:1], plane[:, 1:2], plane[:, 2:3], xw, yw)


def corrupt(ranges: np.ndarray, rng: np.random.Generator, noise_std: float,
            outlier_rate: float = 0.0, outlier_size: tuple[float, float] = (1e-3, 5e-3),
            nan_rate: float = 0.0) -> np.ndarray:
    """Return ranges with Gaussian noise, occasional outliers of either sign, and NaNs."""
    out = ranges + rng.normal(0.0, noise_std, ranges.shape)
    hit = rng.random(ranges.shape) < outlier_rate
    size = rng.uniform(*outlier_size, ranges.shape) * rng.choice([-1.0, 1.0], ranges.shape)
    out[hit] += size[hit]
    out[rng.random(ranges.shape) < nan_rate] = math.nan
    return out


def replay(estimator: GapEstimator, t: np.ndarray, ranges: np.ndarray,
           present: np.ndarray | None = None, min_range_m: float = 0.002,
           max_range_m: float = 0.08) -> list[GapEstimate]:
    """Feed readings sample by sample as a node would; return one estimate per sample.

    :param estimator: the estimator to feed.
    :param t: (n,) sample times (s), also used as the arrival time.
    :param ranges: (n, 4) readings (m); NaN or +-inf are passed on as they are.
    :param present: (n, 4) False where a sensor sent nothing (a dead sensor or lost message).
    :param min_range_m: Range.min_range of every reading.
    :param max_range_m: Range.max_range of every reading.
    :returns: the last estimate completed at or before each sample.
    """
    out = []
    last = None
    for k, tk in enumerate(t):
        now = float(tk)
        for i in range(N_WHEELS):
            if present is None or present[k, i]:
                reading = RangeReading(float(ranges[k, i]), now, min_range_m, max_range_m)
                done = estimator.add_reading(i, reading, now)
                last = done[-1] if done else last
        polled = estimator.poll(now)            # what the node's timer does
        last = polled or last
        out.append(last if last is not None else estimator.update(now))
    return out


def as_arrays(estimates: list[GapEstimate]) -> dict[str, np.ndarray]:
    """Return the estimates' fields as arrays (gaps as (n, 4))."""
    return {'stamp': np.array([e.stamp_s for e in estimates]),
            'gaps': np.array([e.gaps for e in estimates]),
            **{name: np.array([getattr(e, name) for e in estimates])
               for name in ('heave', 'heave_rate', 'pitch', 'pitch_rate', 'roll', 'roll_rate',
                            'valid', 'sensors_used')}}
