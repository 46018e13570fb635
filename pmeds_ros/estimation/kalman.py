"""Kalman filter of the chassis plane (heave, pitch, roll) with two process models.

State ``x = [heave, pitch, roll, heave_rate, pitch_rate, roll_rate, t_heave, t_pitch, t_roll]``
where the third state of each axis depends on the model:

- :func:`oscillator`: the level the axis swings about.  The EDW suspension is a stiff spring
  (about 2 k lift, 6 Hz) with almost no damping, so a model that knows the mode follows it
  without lag and averages the sensor noise over several periods.
- :func:`constant_acceleration`: the acceleration, driven by white jerk.  It knows nothing of
  the car, follows anything, and filters less.

Readings enter one at a time as scalar updates (they are independent), so each one is gated on
its own innovation and readings taken at different instants are applied at their own time.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from scipy.linalg import expm

from pmeds_ros.estimation.kernels import (COMPILED, gated_update_in_place, health,
                                          predict_in_place, warm_up)

N_STATES = 9
#: Slices of the state vector.
PLANE = slice(0, 3)


def constant_acceleration(jerk_psd: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """Return the continuous ``(A, Qc)`` of three triple integrators driven by white jerk.

    The third state of each axis is its acceleration.

    :param jerk_psd: spectral density of the jerk of heave (m^2/s^5), pitch and roll
        (rad^2/s^5).
    """
    a = np.zeros((N_STATES, N_STATES))
    i = np.arange(3)
    a[i, i + 3] = 1.0
    a[i + 3, i + 6] = 1.0
    qc = np.zeros((N_STATES, N_STATES))
    qc[i + 6, i + 6] = jerk_psd
    return a, qc


def oscillator(freq_hz: Sequence[float], zeta: Sequence[float], acc_psd: Sequence[float],
               level_psd: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """Return the continuous ``(A, Qc)`` of three lightly damped modes about moving levels.

    Per axis ``z'' = -w^2 (z - e) - 2 zeta w z' + noise`` with the level ``e`` a random walk:
    the EDW suspension is a spring (stiffness about 2 k lift) with almost no damping, whose
    rest level moves as the rpm change.  The third state of each axis is its level ``e``.

    :param freq_hz: natural frequency of heave, pitch and roll (Hz).
    :param zeta: damping ratio of each mode.
    :param acc_psd: spectral density of the unmodelled acceleration of each axis.
    :param level_psd: spectral density of the rate of each level.
    """
    a = np.zeros((N_STATES, N_STATES))
    qc = np.zeros((N_STATES, N_STATES))
    for i, (f, z, qa, qe) in enumerate(zip(freq_hz, zeta, acc_psd, level_psd)):
        w = 2.0 * np.pi * f
        a[i, i + 3] = 1.0
        a[i + 3, i] = -w * w
        a[i + 3, i + 3] = -2.0 * z * w
        a[i + 3, i + 6] = w * w
        qc[i + 3, i + 3] = qa
        qc[i + 6, i + 6] = qe
    return a, qc


#: (A, Qc, dt) -> (F, Q) of every filter of the process, so that a campaign's hundredth
#: flight builds no matrix exponential: scipy's ``expm`` wakes its BLAS's thread, which then
#: spins for about 0.1 s of another core's time (an in-process flight's CPU was 13 % above
#: its wall time).  The arrays are shared: read, never written.
_DISCRETISED: dict[tuple[bytes, bytes, float], tuple[np.ndarray, np.ndarray]] = {}
_DISCRETISED_MAX = 1024


def discretise(a: np.ndarray, qc: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Return the exact discrete ``(F, Q)`` of ``x' = A x + w``, ``E[w w^T] = Qc``, over dt.

    Van Loan's method: one matrix exponential of the block matrix [[-A, Qc], [0, A^T]] dt.
    The result is remembered for the process (:data:`_DISCRETISED`); treat it as read-only.
    """
    a, qc = np.ascontiguousarray(a, dtype=float), np.ascontiguousarray(qc, dtype=float)
    key = (a.tobytes(), qc.tobytes(), float(dt))
    found = _DISCRETISED.get(key)
    if found is None:
        if len(_DISCRETISED) >= _DISCRETISED_MAX:
            _DISCRETISED.clear()
        found = _DISCRETISED[key] = _van_loan(a, qc, float(dt))
    return found


def _van_loan(a: np.ndarray, qc: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    n = a.shape[0]
    m = np.zeros((2 * n, 2 * n))
    m[:n, :n] = -a
    m[:n, n:] = qc
    m[n:, n:] = a.T
    e = expm(m * dt)
    f = e[n:, n:].T
    q = f @ e[:n, n:]
    return f, 0.5 * (q + q.T)


class PlaneFilter:
    """Kalman filter of the chassis plane with scalar measurement updates.

    The predict and the scalar update run as compiled kernels
    (:mod:`~pmeds_ros.estimation.kernels`) when numba is there, else as numpy; the numpy
    path (``compiled=False``) is the reference the kernels are tested against.
    """

    def __init__(self, a: np.ndarray, qc: np.ndarray, compiled: bool | None = None) -> None:
        """Create an uninitialised filter of the continuous model ``x' = A x + w``.

        :param a: 9x9 system matrix, e.g. from :func:`oscillator`.
        :param qc: 9x9 spectral density of the process noise ``w``.
        :param compiled: use the compiled kernels (default: when they are available).
        """
        self._a = np.asarray(a, dtype=float)
        self._qc = np.asarray(qc, dtype=float)
        self._cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self._back: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        #: ``(lo, hi, (F, Q))`` of the two keys of :meth:`matrices` used last, newest first.
        self._recent: list[tuple[float, float, tuple[np.ndarray, np.ndarray]]] = []
        self.compiled = COMPILED if compiled is None else bool(compiled and COMPILED)
        if self.compiled:
            warm_up()               # compile now, not at the first reading (once a process)
        else:                       # the instance's methods shadow the compiled ones
            self.predict = self._predict_numpy
            self.gated_update = self._gated_update_numpy
            self.health = self._health_numpy
        self.x = np.zeros(N_STATES)
        self.P = np.eye(N_STATES)
        #: Innovation of the last gated reading in its standard deviations (signed).
        self.last_z = 0.0

    def reset(self, x: np.ndarray, cov: np.ndarray) -> None:
        """Restart from state ``x`` with covariance ``cov``."""
        # Fresh C-contiguous float arrays: the kernels update them in place.
        self.x = np.array(x, dtype=float)
        self.P = np.array(cov, dtype=float)

    def matrices(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Return ``(F, Q)`` of a step of ``dt`` > 0 seconds.

        Sensors run at a steady rate: F and Q are built once per distinct interval, which is
        rounded to 10 us (a negligible error in where the prediction lands).
        """
        # round() alone costs a microsecond here: the two keys used last (the steady rate,
        # or a cycle's spread and its rest) are recognised by a range that surely rounds to
        # them (1 % inside the key's half-width of 5 us), with no rounding at all.
        recent = self._recent
        for lo, hi, fq in recent:
            if lo < dt < hi:
                return fq
        key = round(dt, 5)
        fq = self._cache.get(key)
        if fq is None:
            if len(self._cache) > 256:
                self._cache.clear()
                recent.clear()          # a key seen again is built again, as it was
            fq = self._cache[key] = discretise(self._a, self._qc, dt)
        recent.insert(0, (key - 4.95e-6, key + 4.95e-6, fq))
        del recent[2:]
        return fq

    def predict(self, dt: float) -> None:
        """Advance the state by ``dt`` seconds (no-op for dt <= 0)."""
        if dt > 0.0:
            predict_in_place(*self.matrices(dt), self.x, self.P)

    def _predict_numpy(self, dt: float) -> None:
        if dt <= 0.0:
            return
        f, q = self.matrices(dt)
        self.x = f @ self.x
        self.P = f @ self.P @ f.T + q

    def retrodiction(self, delay: float) -> tuple[np.ndarray, np.ndarray]:
        """Return ``(B, Q)``: the state ``delay`` seconds ago is ``B x`` give or take ``Q``.

        For a reading that arrives after newer ones were fused (out of sequence): it measures
        ``h B x`` with the process noise of the interval added to its own noise (the usual
        one-step approximation; the correlation of that noise with the state is dropped).
        """
        key = round(delay, 5)
        bq = self._back.get(key)
        if bq is None:
            if len(self._back) > 256:
                self._back.clear()
            f, q = discretise(self._a, self._qc, key)
            bq = self._back[key] = (np.linalg.inv(f), q)
        return bq

    def gated_update(self, h: np.ndarray, noise_var: float, innovation: float,
                     gate2: float) -> bool:
        """Apply one scalar reading of the plane unless its innovation fails the gate.

        :param h: the reading's Jacobian with respect to [heave, pitch, roll], or to the
            whole state (9 values: a late reading, through :meth:`retrodiction`).
        :param noise_var: the reading's noise variance.
        :param innovation: reading minus its prediction.
        :param gate2: squared gate in standard deviations of the innovation.
        :returns: True when the reading was applied, False when it was gated out.
        """
        if type(h) is not np.ndarray:
            h = np.asarray(h, dtype=float)
        self.last_z, applied = gated_update_in_place(self.x, self.P, h, noise_var,
                                                     innovation, gate2)
        return applied

    def _gated_update_numpy(self, h: np.ndarray, noise_var: float, innovation: float,
                            gate2: float) -> bool:
        if len(h) == N_STATES:
            ph = self.P @ h
            s = float(ph @ h) + noise_var
        else:
            ph = self.P[:, PLANE] @ h
            s = float(ph[PLANE] @ h) + noise_var
        self.last_z = innovation / s ** 0.5
        if innovation * innovation > gate2 * s:
            return False
        gain = ph / s
        self.x += gain * innovation
        self.P -= gain[:, None] * ph
        return True

    def health(self) -> tuple[float, float, float, float]:
        """Return the sum of all of x and P, and the variances of heave, pitch and roll.

        The sum is not finite when any entry is not.
        """
        return health(self.x, self.P)

    def _health_numpy(self) -> tuple[float, float, float, float]:
        p = self.P
        return (float(self.x.sum()) + float(p.sum()), float(p[0, 0]), float(p[1, 1]),
                float(p[2, 2]))
