"""Wheel order, sign conventions and unit conversions: the one place that owns them.

Every other module imports from here; none re-derives an index, a sign or a factor.

- Wheel order is always left_front, right_front, left_rear, right_rear (LF, RF, LR, RR).
- Frames are REP-103: base_link x forward, y left, z up.
- A wheel's rpm is positive by the right-hand rule about base_link +y: positive rpm moves the
  wheel's bottom surface backward and pushes the car forward.  In hover the front wheels spin
  negative and the rear positive (paper: front counter-clockwise, rear clockwise).
- Relative (slip) rpm over the plate: ``n_rel = n - v_x * 60 / (2 pi R_o)``.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

#: Wheel names in the canonical order (message fields, topic suffixes, array indices).
WHEELS: tuple[str, ...] = ('left_front', 'right_front', 'left_rear', 'right_rear')
LF, RF, LR, RR = 0, 1, 2, 3
N_WHEELS = 4

#: Joint names published on ``joint_states`` (same order as WHEELS).
JOINT_NAMES: tuple[str, ...] = tuple(f'{w}_wheel_joint' for w in WHEELS)

#: Height-sensor topic of each wheel, relative so that a namespace applies.
HEIGHT_TOPICS: tuple[str, ...] = tuple(f'height/{w}' for w in WHEELS)

#: +1 for front wheels, -1 for rear wheels.
FRONT_REAR = np.array([1.0, 1.0, -1.0, -1.0])
#: +1 for left wheels, -1 for right wheels.
LEFT_RIGHT = np.array([1.0, -1.0, 1.0, -1.0])
#: Sign of each wheel's rpm in hover: front negative, rear positive.
HOVER_SIGN = np.array([-1.0, -1.0, 1.0, 1.0])

RPM_PER_RAD_S = 60.0 / (2.0 * math.pi)


def rpm_to_rad_s(rpm: np.ndarray | float) -> np.ndarray | float:
    """Convert wheel speed from rpm to rad/s (sign kept)."""
    return rpm / RPM_PER_RAD_S


def rad_s_to_rpm(rad_s: np.ndarray | float) -> np.ndarray | float:
    """Convert wheel speed from rad/s to rpm (sign kept)."""
    return rad_s * RPM_PER_RAD_S


def plate_rpm(v_x: np.ndarray | float, outer_radius_m: float) -> np.ndarray | float:
    """Return the rpm at which a wheel's rim speed equals the plate-relative speed v_x."""
    return v_x * RPM_PER_RAD_S / outer_radius_m


def relative_rpm(rpm: np.ndarray | float, v_x: np.ndarray | float,
                 outer_radius_m: float) -> np.ndarray | float:
    """Return the relative (slip) rpm ``n - v_x 60 / (2 pi R_o)`` of a wheel over the plate."""
    return rpm - plate_rpm(v_x, outer_radius_m)


def hover_rpm(working_rpm: float) -> np.ndarray:
    """Return the four signed rpm of static hover at a working speed (front -, rear +)."""
    return HOVER_SIGN * abs(working_rpm)


def wheel_positions(wheelbase_m: float, track_m: float) -> np.ndarray:
    """Return the (4, 2) x, y positions of the wheel centres in base_link, centre at origin."""
    return np.column_stack((FRONT_REAR * wheelbase_m / 2.0, LEFT_RIGHT * track_m / 2.0))


def as_wheel_array(values: Sequence[float]) -> np.ndarray:
    """Return four per-wheel values as a float array, refusing any other length."""
    arr = np.asarray(values, dtype=float).reshape(-1)
    if arr.shape != (N_WHEELS,):
        raise ValueError(f'expected {N_WHEELS} per-wheel values {WHEELS}, got {arr.shape[0]}')
    return arr


def wheel_dict(values: Sequence[float]) -> dict[str, float]:
    """Map four per-wheel values onto their wheel names."""
    return {name: float(v) for name, v in zip(WHEELS, as_wheel_array(values))}


def plane_gap(heave: np.ndarray | float, pitch: np.ndarray | float, roll: np.ndarray | float,
              x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray | float:
    """Return the vertical gap under body point (x, y) of a rigid chassis over a flat plate.

    ``heave`` is the gap at the body origin; pitch and roll are REP-103 (ZYX) angles, so a
    positive pitch lowers the nose and a positive roll raises the left side.  Exact for a rigid
    body (no small-angle approximation).
    """
    return heave - x * np.sin(pitch) + y * np.cos(pitch) * np.sin(roll)


def plane_jacobian(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Return the small-angle map ``gap = H @ [heave, pitch, roll]`` for points (x, y)."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    return np.column_stack((np.ones_like(x), -x, y))
