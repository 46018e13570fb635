"""The calibration's second stage: the paper's open-loop speeds flown by the full car model.

The quasi-static car of :mod:`pmeds_ros.paper.calibration` (each wheel pair at its balanced
gap, m dv/dt = sum of thrusts) misses what the 6-DOF car does: thrust acting below the CG and
the motors' reaction torques pitch the car, move load between the axles and, since thrust goes
with lift, change the net thrust (nose-up while accelerating: the rear pulls harder).  Above the
thrust peak the open-loop cruise and the static hover are unstable equilibria (the paper's
runaway), so a small overshoot at 14 s grows instead of settling, and a car that is not at rest
when the rear comes back to 3500 rpm drifts away.  :func:`dynamic_figures` flies schedule 4.3
(which contains 4.2) with :class:`pmeds_ros.physics.car.CarSim`, held to :data:`END_S` after
its last step so that the drift has time to show, and returns the speeds the fit holds to the
paper: 1.1 m/s at 14 s and steady after it, at rest from 23.5 s (the end of the second
adjustment) and still at rest at the end.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from pmeds_ros.paper.schedules import get_schedule
from pmeds_ros.physics.car import CarSim, CarState

#: Schedule 4.3 ends at 27 s; the fit watches the static hover until here.
END_S = 30.0
_RECORD_HZ = 100.0

#: (name, target, scale): residual = (achieved - target) / scale.  The final speed is scaled
#: finest: an open-loop hover that drifts is the one figure the paper states without a number.
DYNAMIC_TARGETS: tuple[tuple[str, float, float], ...] = (
    ('speed_at_14s_m_s', 1.1, 0.05),
    ('cruise_drift_14_17s_m_s', 0.0, 0.02),
    ('speed_at_23_5s_m_s', 0.0, 0.02),
    ('speed_at_end_m_s', 0.0, 0.01),
)
#: Speeds that run away grow exponentially with a parameter's error, and a car that sticks on
#: its auxiliary wheels makes them all zero: the fit takes asinh of these residuals (their
#: logarithm when large), so a runaway costs less than a car that never moves.
RUNAWAY_FIGURES = frozenset({'cruise_drift_14_17s_m_s', 'speed_at_23_5s_m_s',
                             'speed_at_end_m_s'})


def fly_schedule(values: Mapping[str, Any], name: str = '4.3',
                 end_s: float = END_S) -> tuple[np.ndarray, CarState]:
    """Fly schedule ``name`` open loop from rest to ``end_s`` (rpm held after its last step).

    :param values: parameter values of the car (``car.*``, ``motor.*``, ``edw.*``, ...).
    :param name: '4.1', '4.2' or '4.3'.
    :param end_s: end time, s.
    :returns: times (s) and the car's states there, at 100 Hz (forward speed:
        ``state.velocity_base[:, 0]``).
    """
    schedule = get_schedule(name)
    sim = CarSim(values)
    dt = sim.dt_s
    n_steps = int(round(end_s / dt))
    every = max(1, int(round(1.0 / (_RECORD_HZ * dt))))
    return sim.play(dt, schedule.rpm(np.arange(n_steps) * dt), every)


def dynamic_figures(values: Mapping[str, Any]) -> dict[str, float]:
    """Return the full car model's values of the figures in :data:`DYNAMIC_TARGETS`.

    :param values: parameter values of the car.
    """
    times, state = fly_schedule(values)
    v_x = state.velocity_base[:, 0]

    def at(t: float) -> float:
        return float(np.interp(t, times, v_x))

    return {
        'speed_at_14s_m_s': at(14.0),
        'cruise_drift_14_17s_m_s': at(17.0) - at(14.0),
        'speed_at_23_5s_m_s': at(23.5),
        'speed_at_end_m_s': float(v_x[-1]),
    }
