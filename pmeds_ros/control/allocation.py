"""Allocate a wanted wrench [lift, thrust, yaw, pitch, roll] to four wheel rpms.

Each wheel's lift and thrust depend on its own rpm only, so the force model's Jacobian is two
per-wheel derivatives; the wrench is a fixed linear map of the eight wheel forces.  Around the
linearisation point ``n_lin`` the allocation is the bounded least-squares problem

    min_n || W (f(n_lin) + J (n - n_lin) - wanted) ||^2 + lambda^2 || n - n_nom ||^2
          + mu^2 || n - n_lin ||^2 + nu^2 (1' (n - n_lin))^2
    s.t.  lo <= n <= hi                   (rpm, slew and lift-margin limits),

solved by a tiny active-set method (four unknowns: a few 4x4 normal-equation solves, no
scipy call per step; checked against scipy's ``lsq_linear(method='bvls')`` in the tests).  The
regularisation pulls the free direction(s) toward the nominal (re-synchronised) rpm; the
optional rate terms damp step-to-step changes of the command (mu) and of its signed sum
(nu), which pitches the car through the motors' reaction torque.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Wrench components in order: vertical force (N), forward force (N), yaw moment about z,
#: pitch moment about y and roll moment about x (N m, REP-103 signs).
WRENCH_NAMES: tuple[str, ...] = ('lift', 'thrust', 'yaw', 'pitch', 'roll')
N_WRENCH = len(WRENCH_NAMES)


def lift_map(positions: np.ndarray) -> np.ndarray:
    """Return the (5, 4) map from per-wheel lift (N, +z) to the wrench.

    :param positions: (4, 2) wheel x, y in base_link, m.
    """
    x, y = positions[:, 0], positions[:, 1]
    zeros = np.zeros(4)
    # r x F for F = (0, 0, L) at (x, y, 0): (y L, -x L, 0).
    return np.vstack((np.ones(4), zeros, zeros, -x, y))


def thrust_map(positions: np.ndarray) -> np.ndarray:
    """Return the (5, 4) map from per-wheel thrust (N, +x) to the wrench.

    :param positions: (4, 2) wheel x, y in base_link, m.
    """
    y = positions[:, 1]
    zeros = np.zeros(4)
    # r x F for F = (T, 0, 0) at (x, y, 0): (0, 0, -y T); moments of thrust about the
    # centre-of-mass height are left to the pitch damping loop.
    return np.vstack((zeros, np.ones(4), -y, zeros, zeros))


def wrench(lift: np.ndarray, thrust: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """Return the wrench [lift, thrust, yaw, pitch, roll] of four wheels' forces.

    :param lift: (4,) per-wheel lift, N.
    :param thrust: (4,) per-wheel thrust, N.
    :param positions: (4, 2) wheel x, y in base_link, m.
    """
    return lift_map(positions) @ lift + thrust_map(positions) @ thrust


def wrench_jacobian(dlift_drpm: np.ndarray, dthrust_drpm: np.ndarray,
                    positions: np.ndarray) -> np.ndarray:
    """Return the (5, 4) derivative of the wrench with respect to the four signed rpms.

    :param dlift_drpm: (4,) d(lift)/d(rpm) of each wheel, N/rpm.
    :param dthrust_drpm: (4,) d(thrust)/d(rpm) of each wheel, N/rpm.
    :param positions: (4, 2) wheel x, y in base_link, m.
    """
    return lift_map(positions) * dlift_drpm + thrust_map(positions) * dthrust_drpm


def bounded_lsq(a: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                max_iter: int = 32) -> tuple[np.ndarray, int]:
    """Solve ``min ||a x - b||^2`` subject to ``lo <= x <= hi`` (Lawson-Hanson active set).

    Meant for a handful of unknowns with ``a`` of full column rank.

    :param a: (m, n) matrix.
    :param b: (m,) right-hand side.
    :param lo: (n,) lower bounds (``lo <= hi``).
    :param hi: (n,) upper bounds.
    :param max_iter: safety bound on active-set changes.
    :return: the solution (always within bounds) and the number of iterations used.
    """
    n = a.shape[1]
    # Normal equations: a few 4x4 solves are far cheaper than repeated lstsq calls; the
    # allocation's regularisation keeps them well conditioned.
    ata = a.T @ a
    atb = a.T @ b
    # Usual case in flight: the unconstrained optimum is inside the bounds.
    if np.all(lo < hi):
        x = np.linalg.solve(ata, atb)
        if np.all(x >= lo) and np.all(x <= hi):
            return x, 1
    x = np.clip(np.zeros(n), lo, hi)
    # -1: held at lo, +1: held at hi, 0: free.
    state = np.where(x <= lo, -1, np.where(x >= hi, 1, 0))
    state[lo == hi] = -1
    for iteration in range(1, max_iter + 1):
        free = state == 0
        if free.any():
            rhs = atb[free] - ata[np.ix_(free, ~free)] @ x[~free]
            z = np.linalg.solve(ata[np.ix_(free, free)], rhs)
            z_lo, z_hi = lo[free], hi[free]
            if np.any(z < z_lo) or np.any(z > z_hi):
                # Step from x toward z until the first free variable meets its bound.
                xf = x[free]
                step = z - xf
                with np.errstate(divide='ignore', invalid='ignore'):
                    alpha_lo = np.where(step < 0, (z_lo - xf) / step, np.inf)
                    alpha_hi = np.where(step > 0, (z_hi - xf) / step, np.inf)
                alpha = np.minimum(alpha_lo, alpha_hi)
                k = int(np.argmin(alpha))
                xf = xf + max(0.0, min(1.0, alpha[k])) * step
                idx = np.flatnonzero(free)
                x[idx] = np.clip(xf, z_lo, z_hi)
                state[idx[k]] = -1 if alpha_lo[k] <= alpha_hi[k] else 1
                x[idx[k]] = lo[idx[k]] if state[idx[k]] < 0 else hi[idx[k]]
                continue
            x[free] = z
        # Optimal for this active set: release a bound whose multiplier has the wrong sign.
        grad = ata @ x - atb
        wrong = np.where(state < 0, -grad, np.where(state > 0, grad, 0.0))
        wrong[lo == hi] = 0.0
        k = int(np.argmax(wrong))
        if wrong[k] <= 1e-12 * (1.0 + np.abs(grad).max()):
            return x, iteration
        state[k] = 0
    return np.clip(x, lo, hi), max_iter


@dataclass(frozen=True)
class Allocation:
    """Result of :func:`allocate`."""

    rpm: np.ndarray
    predicted: np.ndarray
    residual: np.ndarray
    iterations: int


def allocate(f_lin: np.ndarray, jacobian: np.ndarray, wanted: np.ndarray,
             weights: np.ndarray, n_lin: np.ndarray, n_nom: np.ndarray,
             regularisation: float, lo: np.ndarray, hi: np.ndarray,
             rate_weight: float = 0.0, sum_rate_weight: float = 0.0) -> Allocation:
    """Return the rpms whose linearised wrench is closest to ``wanted`` inside the bounds.

    :param f_lin: (5,) wrench at the linearisation rpm ``n_lin``.
    :param jacobian: (5, 4) wrench derivative at ``n_lin``, per rpm.
    :param wanted: (5,) wanted wrench.
    :param weights: (5,) weight of each wrench row (1 / acceptable error).
    :param n_lin: (4,) linearisation rpm.
    :param n_nom: (4,) nominal rpm the free directions are pulled toward.
    :param regularisation: weight per rpm of the pull toward ``n_nom``.
    :param lo: (4,) lower rpm bounds.
    :param hi: (4,) upper rpm bounds.
    :param rate_weight: weight per rpm of staying at ``n_lin`` (the last command).
    :param sum_rate_weight: weight per rpm of keeping the signed sum of the four rpm where
        ``n_lin`` has it.  Changing that sum (the front/rear thrust difference) makes all
        four motors' reaction torques pitch the chassis the same way; changes of the other
        combinations (lift, yaw, roll) cancel in pitch.
    """
    eye = np.eye(4)
    a = np.vstack((weights[:, None] * jacobian, regularisation * eye, rate_weight * eye,
                   sum_rate_weight * np.ones((1, 4))))
    b = np.concatenate((weights * (wanted - f_lin), regularisation * (n_nom - n_lin),
                        np.zeros(5)))
    delta, iterations = bounded_lsq(a, b, lo - n_lin, hi - n_lin)
    predicted = f_lin + jacobian @ delta
    return Allocation(n_lin + delta, predicted, wanted - predicted, iterations)
