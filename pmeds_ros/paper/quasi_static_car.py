"""The calibration's quasi-static car: wheel pairs at their balanced gaps, m dv/dt = thrusts.

Stage 1 of :mod:`pmeds_ros.paper.calibration` flies the paper's schedules 4.2 and 4.3 with it:
cheap (RK4 at 50 ms) and smooth in the EDW parameters, but blind to the pitch of the real car.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from pmeds_ros.edw.model import EdwModel
from pmeds_ros.physics.car_specs import weight_share_n

STEP_S = 0.05


def ramp(t: float, t0: float, t1: float, a: float, b: float) -> float:
    """Return a value going linearly from a to b over [t0, t1], constant outside."""
    return a + (b - a) * min(max((t - t0) / (t1 - t0), 0.0), 1.0)


def balanced_gaps(model: EdwModel, rpm: np.ndarray, v_x: float, lift_n: float,
                  gaps: np.ndarray, min_gap_m: float = 0.0) -> np.ndarray:
    """Return the gaps at which each wheel's lift is ``lift_n`` (warm-started Newton steps).

    Lift goes nearly as (R_o + g)^-n with n = 2 (P + 1) d, so Newton steps in ln(R_o + g) are
    exact in one step for the thin sheet and converge fast for the finite plate.  Wheels that
    cannot lift ``lift_n`` above ``min_gap_m`` (resting on the auxiliary wheels) stay there.
    """
    v = model.values
    r_o = model.outer_radius_m
    n = 2.0 * (v['edw.pole_pairs'] + 1.0) * v['edw.decay_factor']
    u = np.log(r_o + np.maximum(gaps, min_gap_m))
    for _ in range(2):
        lift = model.forces(rpm, v_x, 0.0, np.exp(u) - r_o).lift_n
        u = u + (np.log(np.maximum(lift, 1e-12)) - np.log(lift_n)) / n
        u = np.clip(u, np.log(r_o + min_gap_m), np.log(r_o + 1.0))
    return np.exp(u) - r_o


def drive_speed(model: EdwModel, mass_kg: float, front_rpm: float,
                rear_rpm: Callable[[float], float], t0: float, t1: float,
                v0: float, min_gap_m: float = 0.005,
                stop_at_rest: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Integrate the quasi-static car speed m dv/dt = 2 T(front) + 2 T(rear) (RK4, 50 ms).

    Each wheel pair sits at the gap where its lift carries a quarter of the weight per wheel
    (centred mass, no pitch moment from the thrust): a pair that slows sinks and pulls harder.

    :param model: EDW model.
    :param mass_kg: car mass, kg.
    :param front_rpm: signed front-wheel rpm (negative in hover).
    :param rear_rpm: signed rear-wheel rpm as a function of time, s.
    :param t0: start time, s.
    :param t1: end time, s.
    :param v0: speed at t0, m/s.
    :param min_gap_m: resting gap on the auxiliary wheels, m.
    :param stop_at_rest: end the run at the first step where the speed is <= 0.
    :returns: times and speeds.
    """
    weight = weight_share_n({'car.mass_kg': mass_kg})
    gaps = np.full(2, 0.01)

    def accel(t: float, v: float) -> float:
        nonlocal gaps
        rpm = np.array([front_rpm, rear_rpm(t)])
        gaps = balanced_gaps(model, rpm, v, weight, gaps, min_gap_m)
        thrust = model.forces(rpm, v, 0.0, gaps).thrust_n
        return 2.0 * float(thrust[0] + thrust[1]) / mass_kg

    n = int(round((t1 - t0) / STEP_S))
    times = t0 + STEP_S * np.arange(n + 1)
    speeds = np.empty(n + 1)
    speeds[0] = v = v0
    for i in range(n):
        t = times[i]
        k1 = accel(t, v)
        k2 = accel(t + STEP_S / 2, v + STEP_S / 2 * k1)
        k3 = accel(t + STEP_S / 2, v + STEP_S / 2 * k2)
        k4 = accel(t + STEP_S, v + STEP_S * k3)
        v += STEP_S / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        speeds[i + 1] = v
        if stop_at_rest and v <= 0.0:
            return times[:i + 2], speeds[:i + 2]
    return times, speeds
