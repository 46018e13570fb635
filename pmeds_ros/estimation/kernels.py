"""Compiled kernels of the gap estimator's hot steps (one numba call each).

On a 9-state filter each numpy call costs microseconds of dispatch for nanoseconds of
arithmetic, so the Kalman predict, the scalar update and the in-sequence height reading are
written here as loops that numba compiles.  They work in place on the filter's arrays and
repeat their references (:class:`~pmeds_ros.estimation.kalman.PlaneFilter`'s ``*_numpy``
methods, the estimator's plain-Python innovation) operation for operation, so the two agree to
float rounding (only the order of the sums may differ).

Without numba (or with ``NUMBA_DISABLE_JIT=1``) these loops would run as plain Python, far
slower than numpy: then :data:`COMPILED` is False and the references run instead.
"""

from __future__ import annotations

import math

import numpy as np

from pmeds_ros.jit import HAVE_NUMBA, njit

if HAVE_NUMBA:
    from numba import config as _numba_config
    #: True when the kernels below run as machine code.
    COMPILED = not _numba_config.DISABLE_JIT
else:   # pragma: no cover - numba is an optional dependency
    COMPILED = False


@njit
def predict_in_place(f: np.ndarray, q: np.ndarray, x: np.ndarray, p: np.ndarray) -> None:
    """Set ``x = F x`` and ``P = F P F^T + Q`` (all n x n, n-vectors; overwritten).

    Exact zeros of F are skipped: the three axes do not couple, so two thirds of F are
    zero, and leaving out a product ``0 * p`` leaves a finite sum as it is (a non-finite P
    stays non-finite: F = expm(A dt) is invertible, every entry of P reaches the result).
    """
    n = x.shape[0]
    fx = np.zeros(n)
    fp = np.zeros((n, n))
    for i in range(n):
        for k in range(n):
            fik = f[i, k]
            if fik != 0.0:
                fx[i] += fik * x[k]
                for j in range(n):
                    fp[i, j] += fik * p[k, j]
    for i in range(n):
        x[i] = fx[i]
        for j in range(n):
            acc = 0.0
            for k in range(n):
                fjk = f[j, k]
                if fjk != 0.0:
                    acc += fp[i, k] * fjk
            p[i, j] = acc + q[i, j]


@njit
def gated_update_in_place(x: np.ndarray, p: np.ndarray, h: np.ndarray, noise_var: float,
                          innovation: float, gate2: float) -> tuple[float, bool]:
    """Apply one scalar reading with Jacobian ``h`` on the first ``len(h)`` states.

    :returns: ``(z, applied)``: the innovation in its standard deviations, and False when
        it failed the gate (then ``x`` and ``P`` are left alone).
    """
    n = x.shape[0]
    m = h.shape[0]
    ph = np.empty(n)
    for i in range(n):
        acc = 0.0
        for k in range(m):
            acc += p[i, k] * h[k]
        ph[i] = acc
    s = 0.0
    for k in range(m):
        s += ph[k] * h[k]
    s += noise_var
    z = innovation / s ** 0.5
    if innovation * innovation > gate2 * s:
        return z, False
    for i in range(n):
        gain = ph[i] / s
        x[i] += gain * innovation
        for j in range(n):
            p[i, j] -= gain * ph[j]
    return z, True


@njit
def gated_height_update(x: np.ndarray, p: np.ndarray, h: np.ndarray, noise_var: float,
                        gate2: float, range_m: float, offset_m: float, base_gap: float,
                        base_heave: float, base_pitch: float,
                        base_roll: float) -> tuple[float, bool]:
    """Gate and fuse a height reading taken at the filter's time (as gated_update_in_place).

    Its innovation as the estimator's reference computes it: the vertical gap under the
    sensor (``vertical_gap``) minus its prediction, the gap ``base_gap`` under the sensor at
    the update's base plane moved on through the Jacobian ``h = (1, -x, y)``.
    """
    heave, pitch, roll = x[0], x[1], x[2]
    predicted = (base_gap + (heave - base_heave) + h[1] * (pitch - base_pitch)
                 + h[2] * (roll - base_roll))
    innovation = (range_m - offset_m) * math.cos(pitch) * math.cos(roll) - predicted
    return gated_update_in_place(x, p, h, noise_var, innovation, gate2)


@njit
def predict_gated_height_update(f: np.ndarray, q: np.ndarray, x: np.ndarray, p: np.ndarray,
                                h: np.ndarray, noise_var: float, gate2: float, range_m: float,
                                offset_m: float, base_gap: float, base_heave: float,
                                base_pitch: float, base_roll: float) -> tuple[float, bool]:
    """:func:`predict_in_place`, then :func:`gated_height_update`, in one call."""
    predict_in_place(f, q, x, p)
    return gated_height_update(x, p, h, noise_var, gate2, range_m, offset_m, base_gap,
                               base_heave, base_pitch, base_roll)


@njit
def health(x: np.ndarray, p: np.ndarray) -> tuple[float, float, float, float]:
    """Return the sum of all of ``x`` and ``P``, and the variances of heave, pitch and roll.

    The sum is not finite when any entry is not.
    """
    total = 0.0
    for i in range(x.shape[0]):
        total += x[i]
    for i in range(p.shape[0]):
        for j in range(p.shape[1]):
            total += p[i, j]
    return total, p[0, 0], p[1, 1], p[2, 2]


_warm = False


def warm_up() -> None:
    """Compile the kernels (or load them from numba's disk cache) now, not at a first reading.

    A node calls this while it starts: compiling takes seconds the first time, which must not
    land in the first sensor callback.
    """
    global _warm
    if _warm or not COMPILED:
        return
    _warm = True
    x, p, f = np.zeros(9), np.eye(9), np.eye(9)
    predict_in_place(f, np.zeros((9, 9)), x, p)
    gated_update_in_place(x, p, np.ones(3), 1.0, 0.0, 25.0)
    gated_update_in_place(x, p, np.ones(9), 1.0, 0.0, 25.0)
    gated_height_update(x, p, np.ones(3), 1.0, 25.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    predict_gated_height_update(f, np.zeros((9, 9)), x, p, np.ones(3), 1.0, 25.0, 0.0, 0.0,
                                0.0, 0.0, 0.0, 0.0)
    health(x, p)
