"""Screening a per-wheel rpm command: the one rule, and the one vocabulary of what is wrong.

physics_sim's command gate and the motor driver refuse a bad command whole; the supervisor's
last clamp corrects its own output instead.  All three name a bad value the same way, so
every node's diagnostics count the same reasons.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import numpy as np

from pmeds_ros.conventions import N_WHEELS, WHEELS

#: Why a wheel command is bad, in the order they are checked.
REASONS: tuple[str, ...] = ('malformed', 'nan', 'inf', 'out_of_range')


class Screened(NamedTuple):
    """A screened command: the rpm as a (4,) array, or why it is refused and what was seen."""

    rpm: np.ndarray | None
    reason: str | None = None
    detail: str = ''


def value_reason(rpm: float, rpm_limit: float) -> str | None:
    """Return what is wrong with one wheel's rpm ('nan', 'inf', 'out_of_range'), or None."""
    if math.isnan(rpm):
        return 'nan'
    if math.isinf(rpm):
        return 'inf'
    if abs(rpm) > rpm_limit:
        return 'out_of_range'
    return None


def screen(rpm: Sequence[float], rpm_limit: float | Sequence[float]) -> Screened:
    """Screen a command of one signed rpm per wheel (:data:`pmeds_ros.conventions.WHEELS`).

    :param rpm: the command as received.
    :param rpm_limit: the largest |rpm| allowed, one for all wheels or one per wheel.
    """
    try:
        values = np.asarray(rpm, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        return Screened(None, 'malformed', f'command {rpm!r} is not numbers')
    if values.shape != (N_WHEELS,):
        return Screened(None, 'malformed',
                        f'expected {N_WHEELS} wheel rpm, got {values.size}')
    listed = values.tolist()
    if isinstance(rpm_limit, (int, float)):
        limits = [float(rpm_limit)] * N_WHEELS
    else:
        limits = np.broadcast_to(np.asarray(rpm_limit, dtype=float), (N_WHEELS,)).tolist()
    if all(abs(v) <= lim for v, lim in zip(listed, limits)):    # NaN and inf fail this
        return Screened(values)
    found = [value_reason(value, limit) for value, limit in zip(listed, limits)]
    for reason in REASONS[1:]:                  # a NaN anywhere is named before an infinity
        if reason in found:
            wheel = found.index(reason)
            what = {'nan': 'NaN', 'inf': 'infinite',
                    'out_of_range': f'|rpm| above its limit {limits[wheel]:g}'}[reason]
            return Screened(None, reason,
                            f'{what}: {WHEELS[wheel]} {values[wheel]:g} rpm in {values.tolist()}')
    return Screened(values)
