"""Force models of a permanent-magnet electrodynamic wheel (EDW) over a conducting plate.

One wheel's lift, thrust and lateral force from its signed rpm, the plate-relative velocity of
its centre and its air gap; ``edw.model`` picks polynomial, thin_sheet or finite_plate.  The
laws and their slip are explained in docs/models.md.
"""

from __future__ import annotations

import math
import warnings
from typing import Any, Callable, Mapping, NamedTuple

import numpy as np

from pmeds_ros.conventions import RPM_PER_RAD_S
from pmeds_ros.edw import polynomial
from pmeds_ros.edw.calibrated import PROTOTYPE_CALIBRATED as _CALIBRATED
from pmeds_ros.jit import jitable
from pmeds_ros.params import ParamSpec, check_values, merged, view_type

MU0 = 4e-7 * math.pi
MODELS: tuple[str, ...] = ('polynomial', 'thin_sheet', 'finite_plate')

#: Input clipping that keeps every force finite (no physical meaning beyond it).
_MAX_SLIP_M_S = 1e6
_MAX_GAP_M = 1e3

EDW_PARAMS: tuple[ParamSpec, ...] = (
    # The defaults are the calibrated prototype's (config/prototype.yaml lists the same).
    ParamSpec('edw.model', 'thin_sheet', 'EDW force model: ' + ' | '.join(MODELS),
              choices=MODELS),
    ParamSpec('edw.pole_pairs', 4, 'Pole pairs P of the Halbach ring', 1, 64),
    ParamSpec('edw.remanence_t', 1.42, 'Magnet remanence Br, T (for the record: the calibrated '
              'edw.f0_n contains it; forces scale as Br^2)', 0.1, 2.0),
    ParamSpec('edw.inner_radius_m', 0.034, 'Inner radius R_i of the ring, m', 1e-3, 5.0),
    ParamSpec('edw.outer_radius_m', 0.050, 'Outer radius R_o of the ring, m', 1e-3, 5.0),
    ParamSpec('edw.width_m', 0.035, 'Axial width W of the ring, m', 1e-3, 5.0),
    ParamSpec('plate.thickness_m', 0.010, 'Conductor plate thickness b, m', 1e-4, 1.0),
    ParamSpec('plate.conductivity_s_per_m', 3.8e7, 'Plate conductivity sigma, S/m', 1e5, 1e8),
    ParamSpec('plate.width_m', 0.100, 'Plate (lane) width, m', 1e-3, 100.0),
    ParamSpec('edw.f0_n', _CALIBRATED['edw.f0_n'], 'Calibrated force amplitude F0 at zero '
              'gap, N (saturated lift)', 1e-6, 1e9),
    ParamSpec('edw.slip_scale', _CALIBRATED['edw.slip_scale'], 'Calibrated slip-speed scale: '
              'the physical sigma is divided by it (3-D end effects cut the effective '
              'conductivity)', 1e-3, 1e3),
    ParamSpec('edw.decay_factor', _CALIBRATED['edw.decay_factor'], 'Calibrated multiplier on '
              'the 2-D gap decay exponent 2 (P + 1)', 0.1, 10.0),
    ParamSpec('edw.slip_radius_m', _CALIBRATED['edw.slip_radius_m'], 'Calibrated radius whose '
              'surface speed sets the slip, m (between R_i and 1.3 R_o)', 1e-3, 10.0),
    ParamSpec('edw.lateral_slip_ratio', 1.1, 'Weight c of lateral velocity in the effective '
              'slip (~ pi R_o / (P W))', 0.0, 10.0),
    ParamSpec('edw.calibrated_model', _CALIBRATED['edw.calibrated_model'], 'Model the '
              'calibrated values were fitted for (written by the calibration; refit with '
              '--model after switching edw.model)', choices=('none',) + MODELS),
    ParamSpec('edw.out_of_domain', 'warn', 'What the polynomial model does outside its '
              '0-6000 rpm, 5-15 mm domain: warn | raise', choices=('warn', 'raise')),
)


#: Typed view of them: ``EdwParams.of(values).edw.f0_n``.
EdwParams = view_type(EDW_PARAMS, 'EdwParams')


class PolynomialDomainWarning(UserWarning):
    """The polynomial model was evaluated outside its 0-6000 rpm, 5-15 mm domain."""


class EdwForces(NamedTuple):
    """Forces on one or many EDWs (arrays of the broadcast input shape), N and m/s."""

    lift_n: np.ndarray
    thrust_n: np.ndarray
    lateral_n: np.ndarray
    slip_speed_m_s: np.ndarray


@jitable
def slip_vector(rpm: np.ndarray, v_x: np.ndarray, v_y: np.ndarray, slip_radius_m: float,
                lateral_slip_ratio: float) -> tuple[np.ndarray, np.ndarray]:
    """Return the effective slip ``(s_e, s_y) = (omega r_slip - v_x, -c v_y)``, m/s.

    Speeds beyond 1e6 m/s are clipped so that the forces stay finite for any input.

    :param rpm: signed wheel rpm (conventions: positive pushes the car forward).
    :param v_x: plate-relative forward velocity of the wheel centre, m/s.
    :param v_y: plate-relative lateral velocity of the wheel centre, m/s.
    :param slip_radius_m: radius whose surface speed sets the slip, m.
    :param lateral_slip_ratio: weight c of the lateral velocity.
    """
    lim = _MAX_SLIP_M_S
    s_e = (np.minimum(np.maximum(rpm / RPM_PER_RAD_S * slip_radius_m, -lim), lim)
           - np.minimum(np.maximum(v_x, -lim), lim))
    return s_e, -lateral_slip_ratio * np.minimum(np.maximum(v_y, -lim), lim)


@jitable
def clipped_gap(gap_m: np.ndarray) -> np.ndarray:
    """Return the gap the laws take, m: clipped to [0, 1 km] (finite forces for any input)."""
    return np.minimum(np.maximum(gap_m, 0.0), _MAX_GAP_M)


@jitable
def amplitude_n(gap_m: np.ndarray, f0_n: float, pole_pairs: float, outer_radius_m: float,
                decay_factor: float) -> np.ndarray:
    """Return F0(g) = f0 (R_o / (R_o + g))^(2 (P + 1) d), N (gap clipped to >= 0).

    :param gap_m: air gap, m.
    :param f0_n: amplitude at zero gap, N.
    :param pole_pairs: pole pairs P.
    :param outer_radius_m: ring outer radius R_o, m.
    :param decay_factor: multiplier d on the 2-D decay exponent.
    """
    g = clipped_gap(gap_m)
    return f0_n * (outer_radius_m / (outer_radius_m + g)) ** (2.0 * (pole_pairs + 1.0)
                                                              * decay_factor)


def thin_sheet_kernel(rpm: np.ndarray, v_x: np.ndarray, v_y: np.ndarray, gap_m: np.ndarray,
                      pole_pairs: float, outer_radius_m: float, slip_radius_m: float,
                      f0_n: float, decay_factor: float, lateral_slip_ratio: float,
                      sheet_speed_m_s: float) -> tuple[np.ndarray, ...]:
    """Return (lift, thrust, lateral, s_e) of Reitz's thin-sheet law, w = sheet_speed_m_s.

    Arithmetic, ufuncs and the laws above only, so ``numba.njit`` compiles it as is.
    """
    s_e, s_y = slip_vector(rpm, v_x, v_y, slip_radius_m, lateral_slip_ratio)
    f0 = amplitude_n(gap_m, f0_n, pole_pairs, outer_radius_m, decay_factor)
    s2 = s_e * s_e + s_y * s_y
    denom = s2 + sheet_speed_m_s * sheet_speed_m_s
    drag_per_slip = f0 * sheet_speed_m_s / denom
    return f0 * s2 / denom, drag_per_slip * s_e, drag_per_slip * s_y, s_e


def finite_plate_kernel(rpm: np.ndarray, v_x: np.ndarray, v_y: np.ndarray, gap_m: np.ndarray,
                        pole_pairs: float, outer_radius_m: float, slip_radius_m: float,
                        f0_n: float, decay_factor: float, lateral_slip_ratio: float,
                        mu_sigma: float, thickness_m: float) -> tuple[np.ndarray, ...]:
    """Return (lift, thrust, lateral, s_e) over a plate of finite thickness.

    ``mu_sigma`` is mu0 times the effective conductivity, s/m^2.  With q = gamma / k,
    q^2 = 1 + j x, x = mu_sigma |u| / k: R = j x tanh(k b q) / ((2 + j x) tanh(k b q) + 2 q),
    evaluated as R / x (finite at zero slip) and with an overflow-free tanh.  Arithmetic,
    ufuncs and the laws above only, so ``numba.njit`` compiles it as is.
    """
    s_e, s_y = slip_vector(rpm, v_x, v_y, slip_radius_m, lateral_slip_ratio)
    f0 = amplitude_n(gap_m, f0_n, pole_pairs, outer_radius_m, decay_factor)
    k = pole_pairs / (outer_radius_m + clipped_gap(gap_m))
    x = mu_sigma * np.sqrt(s_e * s_e + s_y * s_y) / k
    q = np.sqrt(1.0 + 1j * x)
    e = np.exp(-2.0 * k * thickness_m * q)   # Re q > 0: |e| <= 1
    t = (1.0 - e) / (1.0 + e)
    r_over_x = 1j * t / ((2.0 + 1j * x) * t + 2.0 * q)
    drag_per_slip = f0 * (mu_sigma / k) * r_over_x.imag
    return f0 * x * r_over_x.real, drag_per_slip * s_e, drag_per_slip * s_y, s_e


def polynomial_kernel(rpm: np.ndarray, v_x: np.ndarray, v_y: np.ndarray, gap_m: np.ndarray,
                      slip_radius_m: float, lateral_slip_ratio: float) -> tuple[np.ndarray, ...]:
    """Return (lift, thrust, lateral, s_e) of the paper's fits, inputs clamped to the domain.

    The fits take the relative rpm ``|u| / r_slip`` (equal to |rpm| at rest) and the gap in mm.
    """
    s_e, s_y = slip_vector(rpm, v_x, v_y, slip_radius_m, lateral_slip_ratio)
    u = np.sqrt(s_e * s_e + s_y * s_y)
    x = u * RPM_PER_RAD_S / slip_radius_m
    xc, yc, _ = polynomial.clamp_to_domain(x, np.asarray(gap_m, dtype=float) * 1e3)
    lift = np.maximum(polynomial.lift_n(xc, yc), 0.0)
    # drag along u: Fd(xc) u / |u| = (Fd/x)(xc) * (xc / x) * x * u / |u|, finite at u = 0
    ratio = np.where(x > 0.0, xc / np.where(x > 0.0, x, 1.0), 1.0)
    drag_per_slip = polynomial.thrust_over_x(xc, yc) * ratio * RPM_PER_RAD_S / slip_radius_m
    return lift, drag_per_slip * s_e, drag_per_slip * s_y, s_e


class EdwModel:
    """An EDW force model with its parameters bound; vectorised over any input shape.

    ``kernel(rpm, v_x, v_y, gap_m, *kernel_args)`` is the plain-float kernel, for users who JIT
    or tabulate it.
    """

    def __init__(self, name: str, kernel: Callable[..., tuple[np.ndarray, ...]],
                 kernel_args: tuple[float, ...], values: Mapping[str, Any]) -> None:
        """Bind a kernel and its float arguments; ``values`` are the checked parameters."""
        self.name = name
        self.kernel = kernel
        self.kernel_args = kernel_args
        self.values = dict(values)
        self.outer_radius_m = float(values['edw.outer_radius_m'])
        self.slip_radius_m = float(values['edw.slip_radius_m'])
        self._raise_outside = values['edw.out_of_domain'] == 'raise'
        #: False when the calibrated values belong to another physical model.
        self.calibrated = name == 'polynomial' or values['edw.calibrated_model'] == name

    def __repr__(self) -> str:
        """Show the model name and its kernel arguments."""
        return f'EdwModel({self.name!r}, {self.kernel_args})'

    def forces(self, rpm: np.ndarray | float, v_x: np.ndarray | float = 0.0,
               v_y: np.ndarray | float = 0.0,
               gap_m: np.ndarray | float = 0.010) -> EdwForces:
        """Return lift (>= 0), thrust and lateral force, N, and the slip speed s_e, m/s.

        Inputs broadcast together (e.g. (1000, 4) cars x wheels).

        :param rpm: signed wheel rpm (positive pushes the car forward).
        :param v_x: plate-relative forward velocity of the wheel centre in base_link, m/s.
        :param v_y: plate-relative lateral velocity of the wheel centre in base_link, m/s.
        :param gap_m: air gap, m.
        :raises ValueError: polynomial model outside its domain with ``edw.out_of_domain:
            raise``.
        """
        rpm, v_x, v_y, gap_m = np.broadcast_arrays(*(np.asarray(a, dtype=float)
                                                     for a in (rpm, v_x, v_y, gap_m)))
        if self.name == 'polynomial':
            self._check_domain(rpm, v_x, v_y, gap_m)
        return EdwForces(*self.kernel(rpm, v_x, v_y, gap_m, *self.kernel_args))

    def _check_domain(self, rpm: np.ndarray, v_x: np.ndarray, v_y: np.ndarray,
                      gap_m: np.ndarray) -> None:
        s_e, s_y = slip_vector(rpm, v_x, v_y, self.slip_radius_m,
                               self.values['edw.lateral_slip_ratio'])
        x = np.hypot(s_e, s_y) * RPM_PER_RAD_S / self.slip_radius_m
        if not polynomial.clamp_to_domain(x, gap_m * 1e3)[2]:
            return
        message = (f'polynomial EDW model used outside its domain {polynomial.RPM_RANGE} rpm, '
                   f'{polynomial.GAP_MM_RANGE} mm: inputs clamped to it')
        if self._raise_outside:
            raise ValueError(message)
        warnings.warn(message, PolynomialDomainWarning, stacklevel=3)

    def d_forces_d_rpm(self, rpm: np.ndarray | float, v_x: np.ndarray | float = 0.0,
                       v_y: np.ndarray | float = 0.0, gap_m: np.ndarray | float = 0.010,
                       step_rpm: float = 0.5) -> EdwForces:
        """Return the central-difference derivatives of the forces by rpm, N/rpm.

        :param step_rpm: half-width of the difference, rpm.
        """
        with warnings.catch_warnings():
            warnings.simplefilter('ignore', PolynomialDomainWarning)
            hi = self.forces(np.asarray(rpm) + step_rpm, v_x, v_y, gap_m)
            lo = self.forces(np.asarray(rpm) - step_rpm, v_x, v_y, gap_m)
        return EdwForces(*((a - b) / (2.0 * step_rpm) for a, b in zip(hi, lo)))

    def d_forces_d_gap(self, rpm: np.ndarray | float, v_x: np.ndarray | float = 0.0,
                       v_y: np.ndarray | float = 0.0, gap_m: np.ndarray | float = 0.010,
                       step_m: float = 1e-5) -> EdwForces:
        """Return the central-difference derivatives of the forces by gap, N/m.

        :param step_m: half-width of the difference, m.
        """
        with warnings.catch_warnings():
            warnings.simplefilter('ignore', PolynomialDomainWarning)
            hi = self.forces(rpm, v_x, v_y, np.asarray(gap_m) + step_m)
            lo = self.forces(rpm, v_x, v_y, np.asarray(gap_m) - step_m)
        return EdwForces(*((a - b) / (2.0 * step_m) for a, b in zip(hi, lo)))


def make_edw_model(values: Mapping[str, Any], model: str | None = None) -> EdwModel:
    """Build the EDW model chosen by ``edw.model`` (or ``model``) from parameter values.

    Missing keys take their defaults from :data:`EDW_PARAMS`; unknown keys are ignored.

    :param values: flat ``{name: value}`` parameters (e.g. from ``load_params_file``).
    :param model: overrides ``edw.model`` when given.
    :raises ValueError: on a value out of its range, or inconsistent radii.
    """
    v = merged(EDW_PARAMS, values)
    if model is not None:
        v['edw.model'] = model
    problems = check_values(EDW_PARAMS, v)
    p = EdwParams.of(v)
    r_i, r_o, r_s = p.edw.inner_radius_m, p.edw.outer_radius_m, p.edw.slip_radius_m
    if not r_i < r_o:
        problems.append(f'edw.inner_radius_m={r_i} must be below edw.outer_radius_m={r_o}')
    if not r_i <= r_s <= 1.3 * r_o:
        problems.append(f'edw.slip_radius_m={r_s} must lie between edw.inner_radius_m={r_i} '
                        f'and 1.3 edw.outer_radius_m={1.3 * r_o:.4g}')
    if problems:
        raise ValueError('; '.join(problems))
    name = p.edw.model
    lateral = float(p.edw.lateral_slip_ratio)
    if name == 'polynomial':
        return EdwModel(name, polynomial_kernel, (float(r_s), lateral), v)
    common = (float(p.edw.pole_pairs), float(r_o), float(r_s), float(p.edw.f0_n),
              float(p.edw.decay_factor), lateral)
    mu_sigma = MU0 * p.plate.conductivity_s_per_m / p.edw.slip_scale
    if name == 'thin_sheet':
        return EdwModel(name, thin_sheet_kernel,
                        common + (2.0 / (mu_sigma * p.plate.thickness_m),), v)
    return EdwModel(name, finite_plate_kernel,
                    common + (float(mu_sigma), float(p.plate.thickness_m)), v)


def equilibrium_gap(model: EdwModel, rpm: np.ndarray | float, lift_n: np.ndarray | float,
                    v_x: np.ndarray | float = 0.0, lo_m: float = 0.0,
                    hi_m: float = 1.0, iterations: int = 60) -> np.ndarray:
    """Return the gap at which one wheel's lift equals ``lift_n`` (vectorised bisection), m.

    Lift falls with gap, so the answer is clipped to [lo_m, hi_m]: ``lo_m`` where even the
    smallest gap lifts too little, ``hi_m`` where the largest still lifts too much.

    :param model: the EDW model.
    :param rpm: signed wheel rpm.
    :param lift_n: wanted lift per wheel, N.
    :param v_x: plate-relative forward velocity of the wheel centre, m/s.
    """
    rpm, lift_n, v_x = np.broadcast_arrays(*(np.asarray(a, dtype=float)
                                             for a in (rpm, lift_n, v_x)))
    lo = np.full(rpm.shape, lo_m)
    hi = np.full(rpm.shape, hi_m)
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', PolynomialDomainWarning)
        for _ in range(iterations):
            mid = 0.5 * (lo + hi)
            too_high = model.forces(rpm, v_x, 0.0, mid).lift_n < lift_n
            hi = np.where(too_high, mid, hi)
            lo = np.where(too_high, lo, mid)
    return 0.5 * (lo + hi)
