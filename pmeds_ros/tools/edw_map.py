"""``edw_map``: an EDW's lift and thrust for a config, rpm and gap; maps as in Figures 10/24.

Examples::

    edw_map --config config/prototype.yaml --rpm 3500 --gap 0.0123 --json
    edw_map --config config/full_size.yaml --rpm 0:2000:10 --gap-mm 10:50:10 --out maps

A single rpm and gap print the forces (``--json``: exactly ``{"lift_n": ..., "thrust_n": ...}``).
Ranges ``start:stop:step`` (stop included) print a table, or with ``--out DIR`` write
``<config>_lift.png``, ``<config>_thrust.png`` (force vs rpm, one curve per gap) and a CSV.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Sequence

import numpy as np

from pmeds_ros.edw.model import MODELS, EdwModel, make_edw_model
from pmeds_ros.params import load_params_file


def parse_values(text: str) -> np.ndarray:
    """Parse ``x`` or ``start:stop:step`` (stop included) into a float array.

    :raises argparse.ArgumentTypeError: on malformed text, a step <= 0 or stop < start.
    """
    try:
        parts = [float(p) for p in text.split(':')]
    except ValueError:
        raise argparse.ArgumentTypeError(f'not a number or start:stop:step range: {text!r}')
    if not all(np.isfinite(parts)):
        raise argparse.ArgumentTypeError(f'values must be finite: {text!r}')
    if len(parts) == 1:
        return np.array(parts)
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f'a range is start:stop:step, got {text!r}')
    start, stop, step = parts
    if step <= 0 or stop < start:
        raise argparse.ArgumentTypeError(f'range needs step > 0 and stop >= start: {text!r}')
    count = int(np.floor((stop - start) / step + 1e-9)) + 1
    if count > 100000:
        raise argparse.ArgumentTypeError(f'range has {count} points (max 100000): {text!r}')
    return start + step * np.arange(count)


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    parser = argparse.ArgumentParser(prog='edw_map', description=__doc__.splitlines()[0])
    parser.add_argument('--config', default='config/prototype.yaml',
                        help='ROS 2 params file (default: %(default)s)')
    parser.add_argument('--rpm', type=parse_values, required=True,
                        help='signed wheel rpm, or start:stop:step')
    gap = parser.add_mutually_exclusive_group(required=True)
    gap.add_argument('--gap', type=parse_values, help='air gap in metres, or a range')
    gap.add_argument('--gap-mm', type=parse_values, help='air gap in millimetres, or a range')
    parser.add_argument('--speed', type=float, default=0.0,
                        help='plate-relative forward speed of the wheel, m/s (default 0)')
    parser.add_argument('--model', choices=MODELS, help='override edw.model of the config')
    parser.add_argument('--json', action='store_true', help='print {"lift_n", "thrust_n"}')
    parser.add_argument('--out', type=Path, help='directory for PNG maps and a CSV')
    return parser


def write_maps(model: EdwModel, rpm: np.ndarray, gaps: np.ndarray, speed: float,
               out: Path, stem: str) -> list[Path]:
    """Write lift/thrust-vs-rpm PNGs (one curve per gap) and a CSV; return the paths."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    grid_rpm, grid_gap = np.meshgrid(rpm, gaps)
    forces = model.forces(grid_rpm, speed, 0.0, grid_gap)
    paths = []
    for name, values, label in (('lift', forces.lift_n, 'Levitation force'),
                                ('thrust', forces.thrust_n, 'Driving force')):
        fig, ax = plt.subplots(figsize=(6.4, 4.4))
        colours = plt.cm.viridis(np.linspace(0.0, 0.9, len(gaps)))
        for gap, row, colour in zip(gaps, values, colours):
            ax.plot(rpm, row, color=colour, label=f'{gap * 1e3:g} mm')
        ax.set_xlabel('Rotational speed (rpm)')
        ax.set_ylabel(f'{label} (N)')
        ax.set_title(f'{stem}: {label.lower()}, {model.name}, {speed:g} m/s')
        ax.grid(True, alpha=0.3)
        ax.legend(title='air gap', fontsize='small', ncol=2)
        fig.tight_layout()
        path = out / f'{stem}_{name}.png'
        fig.savefig(path, dpi=100)
        plt.close(fig)
        paths.append(path)
    csv = out / f'{stem}_forces.csv'
    table = np.column_stack([grid_rpm.ravel(), grid_gap.ravel(), forces.lift_n.ravel(),
                             forces.thrust_n.ravel()])
    np.savetxt(csv, table, delimiter=',', header='rpm,gap_m,lift_n,thrust_n', comments='',
               fmt='%.6g')
    return paths + [csv]


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``edw_map``; return the exit code (argparse exits 2 on bad input)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    gaps = args.gap if args.gap is not None else args.gap_mm * 1e-3
    try:
        model = make_edw_model(load_params_file(args.config), args.model)
    except (OSError, ValueError) as exc:
        parser.error(f'{args.config}: {exc}')
    if not model.calibrated:
        print(f"edw_map: note: {args.config}'s calibrated values were fitted for "
              f"{model.values['edw.calibrated_model']}, not {model.name}", file=sys.stderr)
    single = args.rpm.size == 1 and gaps.size == 1
    if args.json and not single:
        parser.error('--json needs a single --rpm and gap')
    if args.out is not None:
        stem = Path(args.config).stem
        for path in write_maps(model, args.rpm, gaps, args.speed, args.out, stem):
            print(f'wrote {path}')
        return 0
    if single:
        forces = model.forces(args.rpm[0], args.speed, 0.0, gaps[0])
        lift, thrust = float(forces.lift_n), float(forces.thrust_n)
        if args.json:
            print(json.dumps({'lift_n': lift, 'thrust_n': thrust}))
        else:
            print(f'lift_n: {lift:.6g}\nthrust_n: {thrust:.6g}')
        return 0
    print('rpm,gap_m,lift_n,thrust_n')
    grid_rpm, grid_gap = np.meshgrid(args.rpm, gaps)
    forces = model.forces(grid_rpm, args.speed, 0.0, grid_gap)
    for row in zip(grid_rpm.ravel(), grid_gap.ravel(), forces.lift_n.ravel(),
                   forces.thrust_n.ravel()):
        print(','.join(f'{x:.6g}' for x in row))
    return 0


if __name__ == '__main__':
    sys.exit(main())
