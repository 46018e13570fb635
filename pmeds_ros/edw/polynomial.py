"""The paper's fitted force polynomials Fl(x, y) and Fd(x, y) (Section 3, lines ~59-60).

``x`` is the EDW's (relative) speed in rpm and ``y`` the air gap in mm; forces in N.

The printed text reached us with every minus sign lost, both in the coefficients' signs and in
their powers of ten ("2.23 x 10 5").  We restore a '-' wherever no '+' is printed and read every
power of ten as negative (positive powers would give forces of 1e10 N).  So read, Fl is
plausible (rises fast, saturates above ~2000 rpm, ~26 N at 3500 rpm and 12.3 mm) but Fd turns
negative above ~2000 rpm at 5 mm and is negative everywhere at 10-15 mm, against the paper's own
text (thrust peaks near 1200 rpm and stays positive).  Both fits are valid only inside the FEM
domain 0-6000 rpm, 5-15 mm; :func:`clamp_to_domain` says whether a point lies outside it.
"""

from __future__ import annotations

import numpy as np

#: FEM domain of the fits (paper Section 3): rpm and gap in mm.
RPM_RANGE: tuple[float, float] = (0.0, 6000.0)
GAP_MM_RANGE: tuple[float, float] = (5.0, 15.0)

#: Lift coefficients as (i, j, p_ij) of p_ij x^i y^j, signs and powers of ten restored.
LIFT_TERMS: tuple[tuple[int, int, float], ...] = (
    (1, 0, 0.13), (2, 0, -2.23e-5), (1, 1, -0.02), (3, 0, 1.39e-9), (2, 1, 2.78e-6),
    (1, 2, 1.35e-3), (3, 1, -1.43e-10), (2, 2, -1.28e-7), (1, 3, -4.65e-5),
    (3, 2, 4.01e-12), (2, 3, 2.12e-9), (1, 4, 6.63e-7),
)

#: Driving-force (thrust) coefficients as (i, j, p_ij), signs and powers of ten restored.
THRUST_TERMS: tuple[tuple[int, int, float], ...] = (
    (1, 0, 0.13), (2, 0, -6.14e-5), (1, 1, -0.02), (3, 0, 1.16e-8), (2, 1, 5.90e-6),
    (1, 2, 8.48e-4), (4, 0, -9.44e-13), (3, 1, -7.67e-10), (2, 2, -2.00e-7),
    (1, 3, -1.97e-5), (5, 0, 2.31e-17), (4, 1, 3.63e-14), (3, 2, 1.17e-11),
    (2, 3, 2.52e-9), (1, 4, 1.37e-7),
)


def _over_x(terms: tuple[tuple[int, int, float], ...], x: np.ndarray,
            y: np.ndarray) -> np.ndarray:
    # Every term has i >= 1, so F/x is itself a polynomial: no division at x = 0.
    total = np.zeros(np.broadcast(x, y).shape)
    for i, j, p in terms:
        total = total + p * x ** (i - 1) * y ** j
    return total


def lift_n(x_rpm: np.ndarray | float, y_mm: np.ndarray | float) -> np.ndarray:
    """Return the paper's lift fit Fl(x, y) in N (no clamping, no sign handling).

    :param x_rpm: relative wheel speed, rpm (>= 0 inside the domain).
    :param y_mm: air gap, mm.
    """
    x = np.asarray(x_rpm, dtype=float)
    return x * _over_x(LIFT_TERMS, x, np.asarray(y_mm, dtype=float))


def thrust_over_x(x_rpm: np.ndarray | float, y_mm: np.ndarray | float) -> np.ndarray:
    """Return Fd(x, y) / x in N/rpm, finite at x = 0 (no clamping).

    :param x_rpm: relative wheel speed, rpm.
    :param y_mm: air gap, mm.
    """
    return _over_x(THRUST_TERMS, np.asarray(x_rpm, dtype=float), np.asarray(y_mm, dtype=float))


def thrust_n(x_rpm: np.ndarray | float, y_mm: np.ndarray | float) -> np.ndarray:
    """Return the paper's driving-force fit Fd(x, y) in N (no clamping, no sign handling).

    :param x_rpm: relative wheel speed, rpm.
    :param y_mm: air gap, mm.
    """
    x = np.asarray(x_rpm, dtype=float)
    return x * thrust_over_x(x, y_mm)


def clamp_to_domain(x_rpm: np.ndarray, y_mm: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
    """Clamp (x, y) into the fits' domain and say whether any point was outside it.

    :param x_rpm: relative wheel speed magnitude, rpm.
    :param y_mm: air gap, mm.
    :returns: clamped x, clamped y, and True when some input lay outside the domain.
    """
    x = np.nan_to_num(np.asarray(x_rpm, dtype=float), nan=0.0, posinf=RPM_RANGE[1])
    y = np.nan_to_num(np.asarray(y_mm, dtype=float), nan=GAP_MM_RANGE[0],
                      posinf=GAP_MM_RANGE[1], neginf=GAP_MM_RANGE[0])
    xc = np.clip(x, *RPM_RANGE)
    yc = np.clip(y, *GAP_MM_RANGE)
    outside = bool(np.any(xc != x) or np.any(yc != y))
    return xc, yc, outside
