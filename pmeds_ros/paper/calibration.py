"""Least-squares calibration of the physical EDW models to the paper's figures.

``python -m pmeds_ros.paper.calibration`` refits and rewrites the calibrated blocks of
``config/prototype.yaml`` and ``config/full_size.yaml`` and ``pmeds_ros/edw/calibrated.py``.
The two stages, the figures and where they conflict: docs/models.md.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path
from typing import Any, Callable, Collection, Mapping, Sequence

import numpy as np
from scipy.optimize import least_squares, minimize_scalar

from pmeds_ros.edw.model import EdwModel, equilibrium_gap, make_edw_model
from pmeds_ros.paper.calibration_dynamics import (DYNAMIC_TARGETS, RUNAWAY_FIGURES,
                                                  dynamic_figures)
from pmeds_ros.paper.quasi_static_car import drive_speed, ramp, STEP_S
from pmeds_ros.params import load_params_file
from pmeds_ros.params_files import CALIBRATED_BEGIN, CALIBRATED_END, KEY_LINE
from pmeds_ros.physics.car_specs import weight_share_n

PHYSICAL_MODELS = ('thin_sheet', 'finite_plate')
BEGIN, END = CALIBRATED_BEGIN, CALIBRATED_END

#: The docstring of the written defaults module.
_DEFAULTS_DOC = ('"""The prototype\'s calibrated EDW values: the defaults of their ``edw.*`` '
                 'parameters.\n\nWritten, with the calibrated block of '
                 '``config/prototype.yaml``, by\n``python -m pmeds_ros.paper.calibration``; '
                 'do not edit by hand.\n"""\n')

PROTOTYPE_KEYS = ('edw.f0_n', 'edw.slip_scale', 'edw.decay_factor', 'edw.slip_radius_m')
PROTOTYPE_START = (200.0, 1.0, 1.0, 0.042)
PROTOTYPE_BOUNDS = ((1.0, 0.05, 0.2, 0.034), (1e4, 20.0, 5.0, 0.065))
FULL_SIZE_KEYS = ('edw.f0_n', 'plate.thickness_m')
FULL_SIZE_START = (2e4, 0.05)
FULL_SIZE_BOUNDS = ((1e3, 0.002), (1e6, 0.5))

#: (name, target, scale): residual = (achieved - target) / scale.
PROTOTYPE_TARGETS: tuple[tuple[str, float, float], ...] = (
    ('liftoff_lift_over_weight', 1.0, 0.05),
    ('hover_gap_mm', 12.3, 0.5),
    ('hover_thrust_n', 4.0, 2.0),     # '~4 N' (Fig. 15b)
    ('thrust_peak_rpm', 1200.0, 200.0),
    ('cruise_speed_m_s', 1.1, 0.05),
    ('speed_at_14s_m_s', 1.1, 0.05),
    ('stop_time_s', 22.5, 0.5),
)
#: Stage 2: the static figures and the full car model's speeds (its own, not the above).
STAGE2_TARGETS = PROTOTYPE_TARGETS[:5] + DYNAMIC_TARGETS
FULL_SIZE_TARGETS: tuple[tuple[str, float, float], ...] = (
    ('lift_500rpm_40mm_kn', 10.5, 0.5),
    ('max_thrust_40mm_kn', 3.7, 0.2),
)


def thrust_peak_rpm(model: EdwModel, gap_m: float) -> tuple[float, float]:
    """Return the rpm of the static thrust peak at a gap and the peak thrust, N."""
    res = minimize_scalar(lambda n: -float(model.forces(n, 0.0, 0.0, gap_m).thrust_n),
                          bounds=(1.0, 20000.0), method='bounded',
                          options={'xatol': 1e-4})
    return float(res.x), -float(res.fun)


def prototype_figures(model: EdwModel, mass_kg: float = 9.2,
                      speeds: bool = True) -> dict[str, float]:
    """Return the model's values of the figures in :data:`PROTOTYPE_TARGETS`.

    :param speeds: False leaves out the quasi-static car's speeds (14 s, stop time).
    """
    weight = weight_share_n({'car.mass_kg': mass_kg})
    gap = float(equilibrium_gap(model, 3500.0, weight, hi_m=0.1))
    omega = 500.0 * 2 * math.pi / 60
    static = {
        'liftoff_lift_over_weight': float(model.forces(600.0, 0, 0, 0.005).lift_n) / weight,
        'hover_gap_mm': gap * 1e3,
        'hover_thrust_n': float(model.forces(3500.0, 0, 0, gap).thrust_n),
        'thrust_peak_rpm': thrust_peak_rpm(model, 0.010)[0],
        'cruise_speed_m_s': omega * model.slip_radius_m / 2.0,
    }
    if not speeds:
        return static
    front = -3500.0
    _, v42 = drive_speed(model, mass_kg, front,
                         lambda t: ramp(t, 13, 14, ramp(t, 9, 10, 3500, 3000), 4000), 9, 14, 0)
    times, v43 = drive_speed(model, mass_kg, front,
                             lambda t: ramp(t, 17, 18, 4000, 4500), 17, 25, 1.1,
                             stop_at_rest=True)
    i = int(np.argmax(v43 <= 0.0)) if np.any(v43 <= 0.0) else len(v43) - 1
    stop = times[i] if i == 0 else times[i - 1] + STEP_S * v43[i - 1] / (v43[i - 1] - v43[i])
    return {**static, 'speed_at_14s_m_s': float(v42[-1]), 'stop_time_s': float(stop)}


def full_size_figures(model: EdwModel) -> dict[str, float]:
    """Return the model's values of the figures in :data:`FULL_SIZE_TARGETS`."""
    return {
        'lift_500rpm_40mm_kn': float(model.forces(500.0, 0, 0, 0.040).lift_n) / 1e3,
        'max_thrust_40mm_kn': thrust_peak_rpm(model, 0.040)[1] / 1e3,
    }


def residuals(got: Mapping[str, float], targets: Sequence[tuple[str, float, float]],
              soft: Collection[str] = ()) -> np.ndarray:
    """Return (achieved - target) / scale for each target, its asinh for names in ``soft``."""
    r = np.array([(got[name] - target) / scale for name, target, scale in targets])
    is_soft = np.array([name in soft for name, _, _ in targets], dtype=bool)
    return np.where(is_soft, np.arcsinh(r), r)


def _fit(values: Mapping[str, Any], keys: Sequence[str], start: Sequence[float],
         bounds: tuple[Sequence[float], Sequence[float]],
         figures: Callable[[Mapping[str, Any]], dict[str, float]],
         targets: Sequence[tuple[str, float, float]], diff_step: float = 1e-6,
         tol: float = 1e-10, soft: Collection[str] = ()) -> dict[str, float]:
    def of(p: np.ndarray) -> np.ndarray:
        return residuals(figures({**values, **dict(zip(keys, p))}), targets, soft)

    res = least_squares(of, np.array(start, dtype=float), bounds=bounds,
                        x_scale=np.array(start, dtype=float), xtol=tol, ftol=tol,
                        gtol=tol, diff_step=diff_step, method='trf')
    return {k: float(f'{p:.8g}') for k, p in zip(keys, res.x)}


def fit_quasi_static(values: Mapping[str, Any]) -> dict[str, Any]:
    """Stage 1: fit the prototype to the quasi-static figures (:data:`PROTOTYPE_TARGETS`).

    :returns: ``{'edw.calibrated_model': model, name: value, ...}`` (values to 8 digits).
    """
    mass = float(values.get('car.mass_kg', 9.2))
    fitted = _fit(values, PROTOTYPE_KEYS, PROTOTYPE_START, PROTOTYPE_BOUNDS,
                  lambda v: prototype_figures(make_edw_model(v), mass), PROTOTYPE_TARGETS)
    return {'edw.calibrated_model': values['edw.model'], **fitted}


def stage2_figures(values: Mapping[str, Any]) -> dict[str, float]:
    """Return the figures of :data:`STAGE2_TARGETS`: static ones and the full car's speeds."""
    static = prototype_figures(make_edw_model(values), float(values.get('car.mass_kg', 9.2)),
                               speeds=False)
    return {**static, **dynamic_figures(values)}


def fit_dynamic(values: Mapping[str, Any], start: Mapping[str, Any]) -> dict[str, Any]:
    """Stage 2: refit from ``start`` (stage 1) to :data:`STAGE2_TARGETS` (full car model).

    :returns: ``{'edw.calibrated_model': model, name: value, ...}`` (values to 8 digits).
    """
    base = {**values, 'edw.calibrated_model': values['edw.model']}
    fitted = _fit(base, PROTOTYPE_KEYS, [start[k] for k in PROTOTYPE_KEYS], PROTOTYPE_BOUNDS,
                  stage2_figures, STAGE2_TARGETS, diff_step=1e-5, tol=1e-8,
                  soft=RUNAWAY_FIGURES)
    return {'edw.calibrated_model': values['edw.model'], **fitted}


def fit_prototype(values: Mapping[str, Any]) -> dict[str, Any]:
    """Fit the prototype's calibrated parameters for ``values['edw.model']``: both stages.

    :returns: ``{'edw.calibrated_model': model, name: value, ...}`` (values to 8 digits).
    """
    return fit_dynamic(values, fit_quasi_static(values))


def fit_full_size(values: Mapping[str, Any], prototype: Mapping[str, Any]) -> dict[str, Any]:
    """Fit the full-size car's F0 and plate thickness, the rest carried from the prototype."""
    def mean_radius(v: Mapping[str, Any]) -> float:
        return (v['edw.inner_radius_m'] + v['edw.outer_radius_m']) / 2.0

    slip_radius = mean_radius(values) * prototype['edw.slip_radius_m'] / mean_radius(prototype)
    carried = {
        'edw.slip_scale': prototype['edw.slip_scale'],
        'edw.decay_factor': prototype['edw.decay_factor'],
        'edw.slip_radius_m': float(f'{slip_radius:.8g}'),
    }
    fitted = _fit({**values, **carried}, FULL_SIZE_KEYS, FULL_SIZE_START, FULL_SIZE_BOUNDS,
                  lambda v: full_size_figures(make_edw_model(v)), FULL_SIZE_TARGETS)
    return {'edw.calibrated_model': values['edw.model'], **fitted, **carried}


def write_calibrated(path: str | Path, fitted: Mapping[str, float]) -> None:
    """Set the fitted values in the BEGIN/END calibrated block of a params file.

    Only the values change: every other line, the comments and a note after a value stay.

    :raises ValueError: when the markers are missing or a fitted key is not in the block.
    """
    path = Path(path)
    lines = path.read_text(encoding='utf-8').splitlines(keepends=True)
    starts = [i for i, line in enumerate(lines) if line.strip() == BEGIN]
    ends = [i for i, line in enumerate(lines) if line.strip() == END]
    if len(starts) != 1 or len(ends) != 1 or ends[0] < starts[0]:
        raise ValueError(f'{path}: needs exactly one {BEGIN!r} ... {END!r} block')
    missing = set(fitted)
    for i in range(starts[0] + 1, ends[0]):
        match = KEY_LINE.match(lines[i].rstrip('\n'))
        if match and match['key'] in fitted:
            indent, key, note = match['indent'], match['key'], match['note']
            value = fitted[key]
            lines[i] = (f'{indent}{key}: {value if isinstance(value, str) else repr(value)}'
                        f'{note or ""}\n')
            missing.discard(key)
    if missing:
        raise ValueError(f'{path}: the calibrated block lacks {", ".join(sorted(missing))}')
    _replace(path, ''.join(lines))


def write_defaults(path: str | Path, fitted: Mapping[str, Any]) -> None:
    """Write the prototype's fitted values as the code's defaults (``edw/calibrated.py``)."""
    items = ''.join(f'    {key!r}: {value!r},\n' for key, value in fitted.items())
    _replace(Path(path), f'{_DEFAULTS_DOC}\nPROTOTYPE_CALIBRATED = {{\n{items}}}\n')


def _replace(path: Path, text: str) -> None:
    # Others read the file while we work: write a sibling, then rename it over (atomic).
    tmp = path.with_name(f'.{path.name}.calibration.tmp')
    tmp.write_text(text, encoding='utf-8')
    os.replace(tmp, path)


def print_residuals(title: str, got: Mapping[str, float],
                    targets: Sequence[tuple[str, float, float]]) -> None:
    """Print each figure beside its target."""
    print(title)
    for name, target, scale in targets:
        print(f'  {name:26s} {got[name]:10.4f}  target {target:10.4f}  '
              f'residual {(got[name] - target) / scale:+.3f} (scale {scale})')


def main(argv: Sequence[str] | None = None) -> int:
    """Fit both configs, print residuals and write the calibrated blocks; return exit code."""
    parser = argparse.ArgumentParser(prog='python -m pmeds_ros.paper.calibration',
                                     description=__doc__.splitlines()[0])
    parser.add_argument('--prototype', default='config/prototype.yaml')
    parser.add_argument('--full-size', default='config/full_size.yaml')
    parser.add_argument('--defaults', default='pmeds_ros/edw/calibrated.py',
                        help="the code's defaults of the prototype's calibrated values")
    parser.add_argument('--model', choices=PHYSICAL_MODELS,
                        help="prototype model to fit (default: the file's edw.model)")
    parser.add_argument('--full-size-model', choices=PHYSICAL_MODELS,
                        help="full-size model to fit (default: the file's edw.model)")
    parser.add_argument('--dry-run', action='store_true', help='print, do not write')
    args = parser.parse_args(argv)
    try:
        proto_values = load_params_file(args.prototype)
        full_values = load_params_file(args.full_size)
    except (OSError, ValueError) as exc:
        print(f'calibration: {exc}', file=sys.stderr)
        return 1
    proto_values['edw.model'] = args.model or proto_values.get('edw.model', 'thin_sheet')
    full_values['edw.model'] = (args.full_size_model
                                or full_values.get('edw.model', 'finite_plate'))
    for path, values in ((args.prototype, proto_values), (args.full_size, full_values)):
        if values['edw.model'] not in PHYSICAL_MODELS:
            print(f'calibration: {path}: edw.model {values["edw.model"]!r} has nothing to '
                  f'fit; use --model', file=sys.stderr)
            return 1
    mass = float(proto_values.get('car.mass_kg', 9.2))
    quasi = fit_quasi_static(proto_values)
    print_residuals(f'prototype, stage 1, quasi-static car ({proto_values["edw.model"]}): '
                    f'{quasi}', prototype_figures(make_edw_model({**proto_values, **quasi}),
                                                  mass), PROTOTYPE_TARGETS)
    proto = fit_dynamic(proto_values, quasi)
    print_residuals(f'prototype, stage 2, full car model: {proto}',
                    stage2_figures({**proto_values, **proto}), STAGE2_TARGETS)
    full = fit_full_size(full_values, {**proto_values, **proto})
    print_residuals(f'full size ({full_values["edw.model"]}): {full}',
                    full_size_figures(make_edw_model({**full_values, **full})),
                    FULL_SIZE_TARGETS)
    if not args.dry_run:
        write_calibrated(args.prototype, proto)
        write_calibrated(args.full_size, full)
        write_defaults(args.defaults, proto)
        print(f'wrote {args.prototype}, {args.full_size} and {args.defaults}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
