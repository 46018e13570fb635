"""Least-squares calibration of the physical EDW models to the paper's figures.

Run ``python -m pmeds_ros.physics.calibration`` to refit and rewrite the block between the
``# BEGIN calibrated ...`` and ``# END calibrated`` lines of ``config/prototype.yaml`` and
``config/full_size.yaml`` (nothing else in the files changes).  The fit starts from fixed
values with fixed tolerances, so re-running reproduces the committed numbers.

Prototype (9.2 kg, four wheels; quasi-static car: each wheel pair at the gap where its lift
carries its share of the weight, m dv/dt = sum of thrusts):

- lift-off at 600 rpm from the 5 mm resting gap (4 lift = m g);
- hover gap 5 + 7.3 mm at 3500 rpm and ~4 N thrust per wheel there;
- thrust peak near 1200 rpm (10 mm gap);
- cruise: zero net thrust at front 3500 / rear 4000 rpm needs equal |slip|, so
  v* = (omega_rear - omega_front) r_slip / 2 = 1.1 m/s.  This gives r_slip = 42 mm, the ring's
  mean radius (R_i + R_o) / 2; R_o + g ~ 62 mm would give 1.63 m/s;
- schedule 4.2 (rear 3500 -> 3000 over 9-10 s, -> 4000 over 13-14 s): 1.1 m/s at 14 s
  (0.22 m/s^2 over 9-14 s);
- schedule 4.3 (rear 4000 -> 4500 over 17-18 s from 1.1 m/s): at rest at 22.5 s.

Above the thrust peak thrust falls with slip, so the open-loop cruise is an unstable
equilibrium (the paper's runaway): that is physics and the fit keeps it.

The figures conflict: in the thin-sheet law one slip scale w sets the thrust peak (s = w), the
hover thrust (W w / s) and its slope with rpm (what a 500 rpm rear change accelerates with).
A peak at 1200 rpm would give ~7 N hover thrust and ~0.3 m/s^2; the fit (scales below: the
peak is a figure reading, "~4 N" a rough one) lands at ~850 rpm, 5.5 N and 1.13 m/s at 14 s.
The finite plate's s^-1/2 tail fits the peak better but the hover thrust worse (~9 N), and it
accelerates more in the full dynamics, so the prototype config uses ``thin_sheet``.

Full size (Table 2, radii swapped): lift > 10 kN per EDW at every gap < 40 mm above 500 rpm
(binding corner: 500 rpm, 40 mm; we aim 5 % above) and a maximum thrust of 3.7 kN at 40 mm.
One harmonic's thrust peak is at least 0.30 F0 (0.47 F0 over a thin plate), so lift over 10 kN
with only 3.7 kN of thrust needs a near-semi-infinite plate: we fit F0 and the plate
thickness, and carry slip_scale, decay_factor and r_slip / mean radius over from the
prototype (same ring aspect ratio W / R_o = 0.7).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
from scipy.optimize import least_squares, minimize_scalar

from pmeds_ros.params import load_params_file
from pmeds_ros.physics.edw import EdwModel, equilibrium_gap, make_edw_model

G = 9.80665
PHYSICAL_MODELS = ('thin_sheet', 'finite_plate')
BEGIN = '# BEGIN calibrated by python -m pmeds_ros.physics.calibration'
END = '# END calibrated'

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
FULL_SIZE_TARGETS: tuple[tuple[str, float, float], ...] = (
    ('lift_500rpm_40mm_kn', 10.5, 0.5),
    ('max_thrust_40mm_kn', 3.7, 0.2),
)
_DT = 0.05


def ramp(t: float, t0: float, t1: float, a: float, b: float) -> float:
    """Return a value going linearly from a to b over [t0, t1], constant outside."""
    return a + (b - a) * min(max((t - t0) / (t1 - t0), 0.0), 1.0)


def balanced_gaps(model: EdwModel, rpm: np.ndarray, v_x: float, lift_n: float,
                  gaps: np.ndarray, min_gap_m: float = 0.0) -> np.ndarray:
    """Return the gaps at which each wheel's lift is ``lift_n`` (warm-started Newton steps).

    Lift goes nearly as (R_o + g)^-n with n = 2 (P + 1) d, so Newton steps in ln(R_o + g) are
    exact in one step for the thin sheet and converge fast for the finite plate.  Wheels that
    cannot lift ``lift_n`` above ``min_gap_m`` (resting on the auxiliary wheels) stay there.
    """
    v = model.values
    r_o = model.outer_radius_m
    n = 2.0 * (v['edw.pole_pairs'] + 1.0) * v['edw.decay_factor']
    u = np.log(r_o + np.maximum(gaps, min_gap_m))
    for _ in range(2):
        lift = model.forces(rpm, v_x, 0.0, np.exp(u) - r_o).lift_n
        u = u + (np.log(np.maximum(lift, 1e-12)) - np.log(lift_n)) / n
        u = np.clip(u, np.log(r_o + min_gap_m), np.log(r_o + 1.0))
    return np.exp(u) - r_o


def drive_speed(model: EdwModel, mass_kg: float, front_rpm: float,
                rear_rpm: Callable[[float], float], t0: float, t1: float,
                v0: float, min_gap_m: float = 0.005,
                stop_at_rest: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Integrate the quasi-static car speed m dv/dt = 2 T(front) + 2 T(rear) (RK4, 50 ms).

    Each wheel pair sits at the gap where its lift carries a quarter of the weight per wheel
    (centred mass, no pitch moment from the thrust): a pair that slows sinks and pulls harder.

    :param model: EDW model.
    :param mass_kg: car mass, kg.
    :param front_rpm: signed front-wheel rpm (negative in hover).
    :param rear_rpm: signed rear-wheel rpm as a function of time, s.
    :param t0: start time, s.
    :param t1: end time, s.
    :param v0: speed at t0, m/s.
    :param min_gap_m: resting gap on the auxiliary wheels, m.
    :param stop_at_rest: end the run at the first step where the speed is <= 0.
    :returns: times and speeds.
    """
    weight = mass_kg * G / 4.0
    gaps = np.full(2, 0.01)

    def accel(t: float, v: float) -> float:
        nonlocal gaps
        rpm = np.array([front_rpm, rear_rpm(t)])
        gaps = balanced_gaps(model, rpm, v, weight, gaps, min_gap_m)
        thrust = model.forces(rpm, v, 0.0, gaps).thrust_n
        return 2.0 * float(thrust[0] + thrust[1]) / mass_kg

    n = int(round((t1 - t0) / _DT))
    times = t0 + _DT * np.arange(n + 1)
    speeds = np.empty(n + 1)
    speeds[0] = v = v0
    for i in range(n):
        t = times[i]
        k1 = accel(t, v)
        k2 = accel(t + _DT / 2, v + _DT / 2 * k1)
        k3 = accel(t + _DT / 2, v + _DT / 2 * k2)
        k4 = accel(t + _DT, v + _DT * k3)
        v += _DT / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        speeds[i + 1] = v
        if stop_at_rest and v <= 0.0:
            return times[:i + 2], speeds[:i + 2]
    return times, speeds


def thrust_peak_rpm(model: EdwModel, gap_m: float) -> tuple[float, float]:
    """Return the rpm of the static thrust peak at a gap and the peak thrust, N."""
    res = minimize_scalar(lambda n: -float(model.forces(n, 0.0, 0.0, gap_m).thrust_n),
                          bounds=(1.0, 20000.0), method='bounded',
                          options={'xatol': 1e-4})
    return float(res.x), -float(res.fun)


def prototype_figures(model: EdwModel, mass_kg: float = 9.2) -> dict[str, float]:
    """Return the model's values of the figures in :data:`PROTOTYPE_TARGETS`."""
    weight = mass_kg * G / 4.0
    gap = float(equilibrium_gap(model, 3500.0, weight, hi_m=0.1))
    front = -3500.0
    _, v42 = drive_speed(model, mass_kg, front,
                         lambda t: ramp(t, 13, 14, ramp(t, 9, 10, 3500, 3000), 4000), 9, 14, 0)
    times, v43 = drive_speed(model, mass_kg, front,
                             lambda t: ramp(t, 17, 18, 4000, 4500), 17, 25, 1.1,
                             stop_at_rest=True)
    i = int(np.argmax(v43 <= 0.0)) if np.any(v43 <= 0.0) else len(v43) - 1
    stop = times[i] if i == 0 else times[i - 1] + _DT * v43[i - 1] / (v43[i - 1] - v43[i])
    omega = 500.0 * 2 * math.pi / 60
    return {
        'liftoff_lift_over_weight': float(model.forces(600.0, 0, 0, 0.005).lift_n) / weight,
        'hover_gap_mm': gap * 1e3,
        'hover_thrust_n': float(model.forces(3500.0, 0, 0, gap).thrust_n),
        'thrust_peak_rpm': thrust_peak_rpm(model, 0.010)[0],
        'cruise_speed_m_s': omega * model.slip_radius_m / 2.0,
        'speed_at_14s_m_s': float(v42[-1]),
        'stop_time_s': float(stop),
    }


def full_size_figures(model: EdwModel) -> dict[str, float]:
    """Return the model's values of the figures in :data:`FULL_SIZE_TARGETS`."""
    return {
        'lift_500rpm_40mm_kn': float(model.forces(500.0, 0, 0, 0.040).lift_n) / 1e3,
        'max_thrust_40mm_kn': thrust_peak_rpm(model, 0.040)[1] / 1e3,
    }


def _fit(values: Mapping[str, Any], keys: Sequence[str], start: Sequence[float],
         bounds: tuple[Sequence[float], Sequence[float]],
         figures: Callable[[EdwModel], dict[str, float]],
         targets: Sequence[tuple[str, float, float]]) -> dict[str, float]:
    def residuals(p: np.ndarray) -> np.ndarray:
        got = figures(make_edw_model({**values, **dict(zip(keys, p))}))
        return np.array([(got[name] - target) / scale for name, target, scale in targets])

    res = least_squares(residuals, np.array(start, dtype=float), bounds=bounds,
                        x_scale=np.array(start, dtype=float), xtol=1e-10, ftol=1e-10,
                        gtol=1e-10, diff_step=1e-6, method='trf')
    return {k: float(f'{p:.8g}') for k, p in zip(keys, res.x)}


def fit_prototype(values: Mapping[str, Any]) -> dict[str, Any]:
    """Fit the prototype's calibrated parameters for the model ``values['edw.model']``.

    :returns: ``{'edw.calibrated_model': model, name: value, ...}`` (values to 8 digits).
    """
    fitted = _fit(values, PROTOTYPE_KEYS, PROTOTYPE_START, PROTOTYPE_BOUNDS,
                  lambda m: prototype_figures(m, float(values.get('car.mass_kg', 9.2))),
                  PROTOTYPE_TARGETS)
    return {'edw.calibrated_model': values['edw.model'], **fitted}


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
                  full_size_figures, FULL_SIZE_TARGETS)
    return {'edw.calibrated_model': values['edw.model'], **fitted, **carried}


def write_calibrated(path: str | Path, fitted: Mapping[str, float]) -> None:
    """Replace the lines between the BEGIN/END calibrated markers of a params file.

    :raises ValueError: when the markers are missing.
    """
    path = Path(path)
    lines = path.read_text(encoding='utf-8').splitlines(keepends=True)
    starts = [i for i, line in enumerate(lines) if line.strip() == BEGIN]
    ends = [i for i, line in enumerate(lines) if line.strip() == END]
    if len(starts) != 1 or len(ends) != 1 or ends[0] < starts[0]:
        raise ValueError(f'{path}: needs exactly one {BEGIN!r} ... {END!r} block')
    indent = lines[starts[0]][:len(lines[starts[0]]) - len(lines[starts[0]].lstrip())]
    block = [f'{indent}{key}: {value if isinstance(value, str) else repr(value)}\n'
             for key, value in fitted.items()]
    path.write_text(''.join(lines[:starts[0] + 1] + block + lines[ends[0]:]), encoding='utf-8')


def print_residuals(title: str, got: Mapping[str, float],
                    targets: Sequence[tuple[str, float, float]]) -> None:
    """Print each figure beside its target."""
    print(title)
    for name, target, scale in targets:
        print(f'  {name:26s} {got[name]:10.4f}  target {target:10.4f}  '
              f'residual {(got[name] - target) / scale:+.3f} (scale {scale})')


def main(argv: Sequence[str] | None = None) -> int:
    """Fit both configs, print residuals and write the calibrated blocks; return exit code."""
    parser = argparse.ArgumentParser(prog='python -m pmeds_ros.physics.calibration',
                                     description=__doc__.splitlines()[0])
    parser.add_argument('--prototype', default='config/prototype.yaml')
    parser.add_argument('--full-size', default='config/full_size.yaml')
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
    proto = fit_prototype(proto_values)
    print_residuals(f'prototype ({proto_values["edw.model"]}): {proto}',
                    prototype_figures(make_edw_model({**proto_values, **proto}),
                                      float(proto_values.get('car.mass_kg', 9.2))),
                    PROTOTYPE_TARGETS)
    full = fit_full_size(full_values, {**proto_values, **proto})
    print_residuals(f'full size ({full_values["edw.model"]}): {full}',
                    full_size_figures(make_edw_model({**full_values, **full})),
                    FULL_SIZE_TARGETS)
    if not args.dry_run:
        write_calibrated(args.prototype, proto)
        write_calibrated(args.full_size, full)
        print(f'wrote {args.prototype} and {args.full_size}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
