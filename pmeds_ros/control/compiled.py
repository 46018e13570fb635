"""The flight step's arithmetic in one compiled kernel: linearise the EDWs, allocate the wrench.

:func:`.force_model.linearise` and :func:`.allocation.allocate` (numpy) are the reference;
this is the same computation as scalar loops that numba compiles, because on four wheels
numpy's per-call cost (a few microseconds per ufunc, a dozen 4x4 solves) was 80 % of a
supervisor step.  Used when the force model is one of the physical EDW laws
(:data:`LAWS`) and numba is installed; ``test/control/test_compiled.py`` holds the two
paths to each other.

The normal equations of the allocation are built directly (no stacked least-squares matrix)
and solved by the same Lawson-Hanson active set as :func:`.allocation.bounded_lsq`, with
Gaussian elimination on the free unknowns.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pmeds_ros.conventions import FRONT_REAR, HOVER_SIGN, plate_rpm
from pmeds_ros.edw.model import finite_plate_kernel, thin_sheet_kernel
from pmeds_ros.jit import HAVE_NUMBA, njit

from .allocation import N_WRENCH
from .force_model import DERIVATIVE_STEP_RPM

#: EDW laws the kernel evaluates, by :attr:`EdwModel.name` -> law code.
LAWS = {'thin_sheet': 0, 'finite_plate': 1}

_thin_sheet = njit(thin_sheet_kernel)
_finite_plate = njit(finite_plate_kernel)


def law_of(model: Any) -> tuple[int, np.ndarray] | None:
    """Return (law code, kernel arguments) when ``model`` can run compiled, else None."""
    if not HAVE_NUMBA or getattr(model, 'name', None) not in LAWS or \
            getattr(model, 'kernel', None) not in (thin_sheet_kernel, finite_plate_kernel):
        return None
    return LAWS[model.name], np.array(model.kernel_args, dtype=float)


@njit
def _edw(law: int, args: np.ndarray, rpm: np.ndarray, v_x: np.ndarray, v_y: np.ndarray,
         gap: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    if law == 0:
        lift, thrust, _, _ = _thin_sheet(rpm, v_x, v_y, gap, args[0], args[1], args[2],
                                         args[3], args[4], args[5], args[6])
    else:
        lift, thrust, _, _ = _finite_plate(rpm, v_x, v_y, gap, args[0], args[1], args[2],
                                           args[3], args[4], args[5], args[6], args[7])
    return lift, thrust


@njit
def _solve(a: np.ndarray, b: np.ndarray, idx: np.ndarray, m: int) -> np.ndarray:
    """Solve ``a[idx, idx] z = b`` (m unknowns) by elimination with partial pivoting."""
    s = np.empty((m, m + 1))
    for r in range(m):
        for c in range(m):
            s[r, c] = a[idx[r], idx[c]]
        s[r, m] = b[r]
    for c in range(m):
        p = c
        for r in range(c + 1, m):
            if abs(s[r, c]) > abs(s[p, c]):
                p = r
        if p != c:
            for k in range(m + 1):
                s[c, k], s[p, k] = s[p, k], s[c, k]
        for r in range(c + 1, m):
            f = s[r, c] / s[c, c]
            for k in range(c, m + 1):
                s[r, k] -= f * s[c, k]
    z = np.empty(m)
    for r in range(m - 1, -1, -1):
        acc = s[r, m]
        for k in range(r + 1, m):
            acc -= s[r, k] * z[k]
        z[r] = acc / s[r, r]
    return z


@njit
def bounded_normal_lsq(ata: np.ndarray, atb: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                       x: np.ndarray, max_iter: int = 32) -> int:
    """Minimise ``x' ata x / 2 - atb' x`` on ``lo <= x <= hi`` into ``x``; return iterations.

    :func:`.allocation.bounded_lsq` on the normal equations, step for step.
    """
    n = atb.shape[0]
    all_idx = np.arange(n)
    if np.all(lo < hi):
        z = _solve(ata, atb, all_idx, n)
        if np.all(z >= lo) and np.all(z <= hi):
            x[:] = z
            return 1
    state = np.zeros(n, dtype=np.int64)       # -1 held at lo, +1 held at hi, 0 free
    for i in range(n):
        x[i] = min(max(0.0, lo[i]), hi[i])
        if x[i] <= lo[i] or lo[i] == hi[i]:
            state[i] = -1
        elif x[i] >= hi[i]:
            state[i] = 1
    free = np.empty(n, dtype=np.int64)
    for iteration in range(1, max_iter + 1):
        m = 0
        for i in range(n):
            if state[i] == 0:
                free[m] = i
                m += 1
        if m:
            rhs = np.empty(m)
            for r in range(m):
                acc = atb[free[r]]
                for j in range(n):
                    if state[j] != 0:
                        acc -= ata[free[r], j] * x[j]
                rhs[r] = acc
            z = _solve(ata, rhs, free, m)
            outside = False
            for r in range(m):
                if z[r] < lo[free[r]] or z[r] > hi[free[r]]:
                    outside = True
            if outside:
                # Step from x toward z until the first free variable meets its bound.
                k, best, k_at_lo = 0, np.inf, True
                for r in range(m):
                    i = free[r]
                    step = z[r] - x[i]
                    a_lo = (lo[i] - x[i]) / step if step < 0.0 else np.inf
                    a_hi = (hi[i] - x[i]) / step if step > 0.0 else np.inf
                    a = min(a_lo, a_hi)
                    if a < best or r == 0:
                        k, best, k_at_lo = r, a, a_lo <= a_hi
                frac = max(0.0, min(1.0, best))
                for r in range(m):
                    i = free[r]
                    x[i] = min(max(x[i] + frac * (z[r] - x[i]), lo[i]), hi[i])
                i = free[k]
                state[i] = -1 if k_at_lo else 1
                x[i] = lo[i] if k_at_lo else hi[i]
                continue
            for r in range(m):
                x[free[r]] = z[r]
        # Optimal for this active set: release a bound whose multiplier has the wrong sign.
        k, worst, scale = 0, -np.inf, 0.0
        for i in range(n):
            g = -atb[i]
            for j in range(n):
                g += ata[i, j] * x[j]
            scale = max(scale, abs(g))
            if lo[i] == hi[i] or state[i] == 0:
                w = 0.0
            else:
                w = -g if state[i] < 0 else g
            if w > worst:
                k, worst = i, w
        if worst <= 1e-12 * (1.0 + scale):
            return iteration
        state[k] = 0
    for i in range(n):
        x[i] = min(max(x[i], lo[i]), hi[i])
    return max_iter


#: Layout of the constants vector of :func:`flight_allocation` (:func:`pack_constants`).
(C_LIFT_MAP, C_THRUST_MAP, C_KEEP_NOMINAL, C_WEIGHTS, C_REGULARISATION, C_RATE_WEIGHT,
 C_SUM_RATE_WEIGHT, C_RPM_MAX, C_MIN_SLIP, C_SLIP_RADIUS, C_FRONT, C_HOVER_SIGN,
 N_CONSTANTS) = 0, 20, 40, 45, 50, 51, 52, 53, 54, 55, 56, 60, 64
#: Layout of the per-step scalars: wanted-wrench change (5), |slip| magnitude, slew step,
#: lift margin (1.0 on).
S_CHANGE, S_MAGNITUDE, S_SLEW_STEP, S_LIFT_MARGIN, N_SCALARS = 0, 5, 6, 7, 8

_plate_rpm = njit(plate_rpm)


def pack_constants(lift_map: np.ndarray, thrust_map: np.ndarray, keep_nominal: np.ndarray,
                   weights: np.ndarray, regularisation: float, rate_weight: float,
                   sum_rate_weight: float, rpm_max: float, min_slip: float,
                   slip_radius: float) -> np.ndarray:
    """Return the constants of :func:`flight_allocation` as one vector.

    One argument to pass instead of ten: numba's call costs about half a microsecond per
    argument.
    """
    c = np.empty(N_CONSTANTS)
    c[C_LIFT_MAP:C_LIFT_MAP + 20] = np.asarray(lift_map, dtype=float).reshape(-1)
    c[C_THRUST_MAP:C_THRUST_MAP + 20] = np.asarray(thrust_map, dtype=float).reshape(-1)
    c[C_KEEP_NOMINAL:C_KEEP_NOMINAL + N_WRENCH] = keep_nominal
    c[C_WEIGHTS:C_WEIGHTS + N_WRENCH] = weights
    c[C_REGULARISATION], c[C_RATE_WEIGHT], c[C_SUM_RATE_WEIGHT] = (
        regularisation, rate_weight, sum_rate_weight)
    c[C_RPM_MAX], c[C_MIN_SLIP], c[C_SLIP_RADIUS] = rpm_max, min_slip, slip_radius
    c[C_FRONT:C_FRONT + 4] = FRONT_REAR > 0
    c[C_HOVER_SIGN:C_HOVER_SIGN + 4] = HOVER_SIGN
    return c


@njit
def flight_allocation(law: int, args: np.ndarray, c: np.ndarray, command: np.ndarray,
                      wheels: np.ndarray, s: np.ndarray, out: np.ndarray) -> int:
    """Bound, linearise the four EDWs at ``command`` and allocate; return the iterations.

    :param law: :data:`LAWS` code; ``args`` the law's kernel arguments.
    :param c: constants (:func:`pack_constants`).
    :param command: last rpm command (4,).
    :param wheels: (3, 4) plate-relative forward and lateral speed (m/s) and gap (m).
    :param s: per-step scalars (``S_*``).
    :param out: (4 + 2 N_WRENCH,) receives the rpm, the predicted and the wanted wrench.

    As :meth:`.flight.FlightController._allocate`: the nominal rpm and the bounds of
    :meth:`~.flight.FlightController.bounds`, the wanted wrench ``change`` plus the nominal
    point's on the ``keep_nominal`` rows, then :func:`.force_model.linearise` and
    :func:`.allocation.allocate`.
    """
    h = DERIVATIVE_STEP_RPM
    n_nom = np.empty(4)
    lo = np.empty(4)
    hi = np.empty(4)
    step, rpm_max, min_slip = s[S_SLEW_STEP], c[C_RPM_MAX], c[C_MIN_SLIP]
    for i in range(4):
        plate = _plate_rpm(wheels[0, i], c[C_SLIP_RADIUS])
        n_nom[i] = plate + c[C_HOVER_SIGN + i] * s[S_MAGNITUDE]
        lo[i] = max(command[i] - step, -rpm_max)
        hi[i] = min(command[i] + step, rpm_max)
        if s[S_LIFT_MARGIN] > 0.0:
            if c[C_FRONT + i] > 0.0:
                hi[i] = max(min(hi[i], plate - min_slip), lo[i])
            else:
                lo[i] = min(max(lo[i], plate + min_slip), hi[i])
    rpm = np.empty(16)
    vx = np.empty(16)
    vy = np.empty(16)
    gap = np.empty(16)
    for i in range(4):
        rpm[i], rpm[4 + i] = command[i] - h, command[i] + h
        rpm[8 + i], rpm[12 + i] = command[i], n_nom[i]
        for block in range(4):
            vx[4 * block + i] = wheels[0, i]
            vy[4 * block + i] = wheels[1, i]
            gap[4 * block + i] = wheels[2, i]
    lift, thrust = _edw(law, args, rpm, vx, vy, gap)
    nw = N_WRENCH
    f_lin = np.zeros(nw)
    jac = np.zeros((nw, 4))
    wanted = np.empty(nw)
    for r in range(nw):
        f_nom = 0.0
        for i in range(4):
            lm, tm = c[C_LIFT_MAP + 4 * r + i], c[C_THRUST_MAP + 4 * r + i]
            f_lin[r] += lm * lift[8 + i] + tm * thrust[8 + i]
            f_nom += lm * lift[12 + i] + tm * thrust[12 + i]
            jac[r, i] = (lm * (lift[4 + i] - lift[i]) + tm * (thrust[4 + i] - thrust[i])) / (
                2.0 * h)
        wanted[r] = s[S_CHANGE + r] + c[C_KEEP_NOMINAL + r] * f_nom
    # Normal equations of allocate()'s stacked problem.
    reg = c[C_REGULARISATION]
    diag = reg * reg + c[C_RATE_WEIGHT] * c[C_RATE_WEIGHT]
    ss = c[C_SUM_RATE_WEIGHT] * c[C_SUM_RATE_WEIGHT]
    ata = np.empty((4, 4))
    atb = np.empty(4)
    for i in range(4):
        for j in range(4):
            acc = ss + (diag if i == j else 0.0)
            for r in range(nw):
                w = c[C_WEIGHTS + r]
                acc += w * w * jac[r, i] * jac[r, j]
            ata[i, j] = acc
        acc = reg * reg * (n_nom[i] - command[i])
        for r in range(nw):
            w = c[C_WEIGHTS + r]
            acc += w * w * jac[r, i] * (wanted[r] - f_lin[r])
        atb[i] = acc
    delta = np.empty(4)
    iterations = bounded_normal_lsq(ata, atb, lo - command, hi - command, delta)
    for i in range(4):
        out[i] = command[i] + delta[i]
    for r in range(nw):
        predicted = f_lin[r]
        for i in range(4):
            predicted += jac[r, i] * delta[i]
        out[4 + r] = predicted
        out[4 + nw + r] = wanted[r]
    return iterations
