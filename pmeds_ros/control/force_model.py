"""What the supervisor needs from an EDW force model: forces, their rpm derivatives, margins.

Any object with ``forces(rpm, v_x, v_y, gap_m)`` returning an object with ``lift_n`` and
``thrust_n`` arrays works (``pmeds_ros.edw.model.EdwModel`` is the real one); the supervisor
never assumes a particular law.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

#: Step of the finite-difference rpm derivatives, rpm (small against the rpm scale of the
#: force curves, large against float noise).
DERIVATIVE_STEP_RPM = 5.0


class ForceModel(Protocol):
    """Vectorised EDW forces: lift (+z) and thrust (+x) of wheels at given rpm and state."""

    def forces(self, rpm: np.ndarray, v_x: np.ndarray, v_y: np.ndarray,
               gap_m: np.ndarray) -> Any:
        """Return an object with ``lift_n`` and ``thrust_n`` arrays shaped like ``rpm``."""


@dataclass(frozen=True)
class WheelForces:
    """Per-wheel forces at a linearisation rpm and their derivatives with respect to rpm."""

    lift: np.ndarray
    thrust: np.ndarray
    dlift_drpm: np.ndarray
    dthrust_drpm: np.ndarray
    lift_nominal: np.ndarray
    thrust_nominal: np.ndarray


def linearise(model: ForceModel, rpm: np.ndarray, rpm_nominal: np.ndarray, v_x: np.ndarray,
              v_y: np.ndarray, gap_m: np.ndarray) -> WheelForces:
    """Evaluate the four wheels at ``rpm`` (with derivatives) and at ``rpm_nominal``.

    One vectorised model call of twelve wheels; central differences keep the derivative
    accurate near the thrust peak.

    :param model: the force model.
    :param rpm: (4,) linearisation rpm (signed).
    :param rpm_nominal: (4,) nominal rpm whose forces are also wanted.
    :param v_x: (4,) plate-relative forward speed at each wheel, m/s.
    :param v_y: (4,) plate-relative lateral speed at each wheel, m/s.
    :param gap_m: (4,) air gap of each wheel, m.
    """
    h = DERIVATIVE_STEP_RPM
    rpms = np.concatenate((rpm - h, rpm + h, rpm, rpm_nominal))
    f = model.forces(rpms, np.tile(v_x, 4), np.tile(v_y, 4), np.tile(gap_m, 4))
    lift = np.asarray(f.lift_n, dtype=float).reshape(4, 4)
    thrust = np.asarray(f.thrust_n, dtype=float).reshape(4, 4)
    return WheelForces(lift[2], thrust[2], (lift[1] - lift[0]) / (2 * h),
                       (thrust[1] - thrust[0]) / (2 * h), lift[3], thrust[3])


def lift_at_rest(model: ForceModel, rpm: float, gap_m: float) -> float:
    """Return the lift of one wheel at ``rpm`` over a plate at rest, ``gap_m`` below it, N."""
    f = model.forces(np.array([rpm]), np.zeros(1), np.zeros(1), np.array([gap_m]))
    return float(np.asarray(f.lift_n).reshape(-1)[0])


def min_slip_rpm(model: ForceModel, lift_n: float, gap_m: float,
                 rpm_limit: float) -> float:
    """Return the smallest slip rpm at which one wheel at rest lifts ``lift_n`` at ``gap_m``.

    Lift grows monotonically with slip in every supported model; bisection on [0, limit].

    :param model: the force model.
    :param lift_n: lift wanted from the wheel, N.
    :param gap_m: air gap, m.
    :param rpm_limit: upper end of the search, rpm.
    :raises ValueError: when even ``rpm_limit`` does not lift ``lift_n``.
    """
    def lift(n: float) -> float:
        return lift_at_rest(model, n, gap_m)

    if lift(rpm_limit) < lift_n:
        raise ValueError(f'{rpm_limit:.0f} rpm does not lift {lift_n:.1f} N at '
                         f'{gap_m * 1000:.1f} mm')
    lo, hi = 0.0, rpm_limit
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if lift(mid) >= lift_n:
            hi = mid
        else:
            lo = mid
    return hi
