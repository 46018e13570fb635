"""A tabulated EDW force map, so the compiled step kernel needs no model code.

Every EDW model of :mod:`pmeds_ros.edw.model` acts through the effective slip vector
``u = (s_e, s_y) = (omega r_slip - v_x, -c v_y)``: lift is ``L(|u|, g)`` and the drag (thrust,
lateral) is ``D(|u|, g) * u``.  The map tabulates L and the drag per unit slip D on a grid that
is uniform in ``asinh(|u| / 1 m/s)`` (fine near zero slip where thrust peaks, coarse at high
slip where the forces saturate) and in ``log(1 + g / R_o)`` (the forces fall as a power of
``R_o + g``, so they are nearly exponential in it; the grid reaches 10 R_o, where they are
~1e-9 of their zero-gap value), and interpolates bilinearly.  The map is
built from the model's own public ``forces()`` and checked against it at random points
(:func:`map_error`), so any model - including the paper's polynomial, clamped to its domain -
runs in the kernel unchanged.  Inputs beyond the grid are clamped to its edge.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Mapping

import numpy as np

from pmeds_ros.conventions import RPM_PER_RAD_S
from pmeds_ros.edw.model import EdwModel, PolynomialDomainWarning, make_edw_model
from pmeds_ros.jit import njit

#: Grid sizes: slip points, gap points.
N_SLIP = 400
N_GAP = 801
#: Largest tabulated |slip| (m/s); beyond it the forces are held (saturated).
MAX_SLIP_M_S = 2000.0
#: Largest tabulated gap, in outer radii.
MAX_GAP_RADII = 10.0


@dataclass(frozen=True)
class ForceMap:
    """Lift and drag-per-slip tables with the slip geometry the kernel needs.

    :ivar table: shape (2, N_SLIP, N_GAP): lift (N) and drag per slip (N s/m).
    :ivar slip_step: grid step in asinh(|u| / 1 m/s).
    :ivar gap_step: grid step in log(1 + g / gap_scale_m), the grid starting at g = 0.
    :ivar gap_scale_m: the gap scale of that coordinate, R_o (m).
    :ivar slip_radius_m: r_slip of the model.
    :ivar lateral_slip_ratio: weight c of v_y in the slip.
    """

    table: np.ndarray
    slip_step: float
    gap_step: float
    gap_scale_m: float
    slip_radius_m: float
    lateral_slip_ratio: float


def build_force_map(model: EdwModel) -> ForceMap:
    """Tabulate ``model`` (forces evaluated at zero car speed, slip from rpm alone).

    :param model: any EDW model.
    """
    r_slip = model.slip_radius_m
    slip_step = math.asinh(MAX_SLIP_M_S) / (N_SLIP - 1)
    gap_scale = model.outer_radius_m
    gap_step = math.log1p(MAX_GAP_RADII) / (N_GAP - 1)
    slip = np.sinh(np.arange(N_SLIP) * slip_step)
    slip[0] = 1e-6   # drag per slip at zero slip is the limit from just above
    gap = np.expm1(np.arange(N_GAP) * gap_step) * gap_scale
    rpm = slip / r_slip * RPM_PER_RAD_S
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', PolynomialDomainWarning)
        f = model.forces(rpm[:, None], 0.0, 0.0, gap[None, :])
    lift = np.array(f.lift_n, dtype=float)
    lift[0] = 0.0
    drag = np.array(f.thrust_n, dtype=float) / slip[:, None]
    table = np.ascontiguousarray(np.stack((lift, drag)))
    if not np.all(np.isfinite(table)):
        raise ValueError(f'EDW model {model!r} gives non-finite forces on the map grid')
    return ForceMap(table, slip_step, gap_step, gap_scale, r_slip,
                    float(model.values['edw.lateral_slip_ratio']))


@lru_cache(maxsize=8)
def _cached_map(items: tuple[tuple[str, Any], ...]) -> ForceMap:
    values = dict(items)
    values['edw.out_of_domain'] = 'warn'   # the map clamps; a raise would stop the build
    return build_force_map(make_edw_model(values))


def force_map_for(values: Mapping[str, Any]) -> ForceMap:
    """Return the (cached) force map of the EDW model that ``values`` configure.

    :param values: parameter values; only ``edw.*`` and ``plate.*`` keys matter.
    """
    items = tuple(sorted((k, tuple(v) if isinstance(v, (list, tuple, np.ndarray)) else v)
                         for k, v in values.items() if k.startswith(('edw.', 'plate.'))))
    return _cached_map(items)


@njit
def lookup(table: np.ndarray, slip_step: float, gap_step: float, gap_scale: float,
           slip_abs: float, gap: float) -> tuple[float, float]:
    """Return (lift N, drag per slip N s/m) at |slip| (m/s) and gap (m), bilinearly.

    :param table: :attr:`ForceMap.table`; the steps and scale are the map's.
    """
    n_slip = table.shape[1]
    n_gap = table.shape[2]
    a = math.asinh(slip_abs) / slip_step
    a = min(max(a, 0.0), n_slip - 1.000001)
    b = math.log1p(max(gap, 0.0) / gap_scale) / gap_step
    b = min(max(b, 0.0), n_gap - 1.000001)
    if not (a == a and b == b):   # NaN input: no force rather than NaN in the state
        return 0.0, 0.0
    i = int(a)
    j = int(b)
    fa = a - i
    fb = b - j
    w00 = (1.0 - fa) * (1.0 - fb)
    w10 = fa * (1.0 - fb)
    w01 = (1.0 - fa) * fb
    w11 = fa * fb
    lift = (w00 * table[0, i, j] + w10 * table[0, i + 1, j]
            + w01 * table[0, i, j + 1] + w11 * table[0, i + 1, j + 1])
    drag = (w00 * table[1, i, j] + w10 * table[1, i + 1, j]
            + w01 * table[1, i, j + 1] + w11 * table[1, i + 1, j + 1])
    return lift, drag


def map_forces(fmap: ForceMap, rpm: np.ndarray, v_x: np.ndarray, v_y: np.ndarray,
               gap_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return (lift, thrust, lateral) from the map, for arrays (a slow reference path).

    :param fmap: the force map.
    :param rpm: signed rpm; ``v_x``, ``v_y``: wheel-centre velocity (m/s); ``gap_m``: gap (m).
    """
    rpm, v_x, v_y, gap_m = np.broadcast_arrays(*(np.asarray(a, dtype=float)
                                                 for a in (rpm, v_x, v_y, gap_m)))
    s_e = rpm / RPM_PER_RAD_S * fmap.slip_radius_m - v_x
    s_y = -fmap.lateral_slip_ratio * v_y
    lift = np.empty(rpm.shape)
    drag = np.empty(rpm.shape)
    u = np.hypot(s_e, s_y)
    for idx in np.ndindex(rpm.shape):
        lift[idx], drag[idx] = lookup(fmap.table, fmap.slip_step, fmap.gap_step,
                                      fmap.gap_scale_m, float(u[idx]), float(gap_m[idx]))
    return lift, drag * s_e, drag * s_y


def map_error(model: EdwModel, fmap: ForceMap, samples: int = 2000,
              seed: int = 0) -> float:
    """Return the largest map-vs-model force error over random points, relative.

    The error is divided by the largest force magnitude among the points (about 1e-4 with
    the default grid, the gap interpolation at small gaps dominating).

    Points: |rpm| <= 6000, |v_x| <= 5 m/s, |v_y| <= 1 m/s, gap 3-30 mm (scaled by R_o / 50 mm).

    :param samples: number of random points.
    :param seed: seed of the points.
    """
    rng = np.random.default_rng(seed)
    scale = model.outer_radius_m / 0.05
    rpm = rng.uniform(-6000.0, 6000.0, samples)
    v_x = rng.uniform(-5.0, 5.0, samples)
    v_y = rng.uniform(-1.0, 1.0, samples)
    gap = rng.uniform(0.003, 0.030, samples) * scale
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', PolynomialDomainWarning)
        exact = model.forces(rpm, v_x, v_y, gap)
    mapped = map_forces(fmap, rpm, v_x, v_y, gap)
    scale = max(float(np.max(np.abs(e))) for e in exact[:3])
    return float(max(np.max(np.abs(m - e)) for m, e in zip(mapped, exact[:3]))) / scale
