"""Run the paper's open-loop schedules through the car model alone: CSV, figures, a table.

``python -m pmeds_ros.paper.offline 4.2 --out DIR [--config config/prototype.yaml]`` runs
schedule 4.2 (or 4.1, 4.3, ``all``) at the physics rate and writes into DIR:

- ``schedule_<name>.csv``: time series (time, per-wheel rpm, relative rpm, gap, lift, thrust,
  powers; heave, pitch, roll, x, v_x, the paper's EDW efficiency of the car);
- ``fig<N>_*.png``: figures in the manner of the paper's Figures 14-21;
- ``summary_<name>.md``: our numbers beside the paper's (:mod:`pmeds_ros.paper.checks`),
  also printed.  The exit status is 0 whether or not the numbers meet their targets (the
  table says which do); 2 for bad arguments.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from pmeds_ros.conventions import WHEELS, rpm_to_rad_s
from pmeds_ros.paper.checks import checks_for, format_table, heave_ring_test
from pmeds_ros.paper.schedules import SCHEDULES, get_schedule
from pmeds_ros.params import load_params_file
from pmeds_ros.physics.car import CarSim

#: Per-wheel series of a trace (each (T, 4)) and their CSV unit suffixes.
WHEEL_SERIES = {'command_rpm': 'rpm', 'rpm': 'rpm', 'relative_rpm': 'rpm', 'gap': 'm',
                'lift': 'n', 'thrust': 'n', 'lateral': 'n', 'aux_normal': 'n',
                'edw_power': 'w', 'eddy_loss': 'w', 'thrust_power': 'w', 'motor_power': 'w',
                'motor_torque': 'nm'}
#: Car series of a trace (each (T,)).
CAR_SERIES = ('time_s', 'heave_m', 'pitch_rad', 'roll_rad', 'yaw_rad', 'x_m', 'y_m',
              'v_x_m_s', 'v_z_m_s', 'paper_edw_efficiency')


def run_schedule(values: Mapping[str, Any], name: str, seed: int = 0,
                 record_hz: float = 200.0) -> dict[str, np.ndarray]:
    """Fly schedule ``name`` open loop from rest and return its recorded time series.

    :param values: parameter values (e.g. ``load_params_file('config/prototype.yaml')``).
    :param name: '4.1', '4.2' or '4.3'.
    :param seed: sensor seed (the recorded physics does not depend on it).
    :param record_hz: recording rate (a divisor of the physics rate is best).
    :returns: arrays keyed by :data:`CAR_SERIES` and :data:`WHEEL_SERIES` names.
    """
    schedule = get_schedule(name)
    sim = CarSim(values, seed=seed)
    dt = sim.dt_s
    n_steps = int(round(schedule.duration_s / dt))
    every = max(1, int(round(1.0 / (record_hz * dt))))
    times, s = sim.play(dt, schedule.rpm(np.arange(n_steps) * dt), every)
    r_o = float(sim.values['edw.outer_radius_m'])
    # The paper's eq. 1-2 over the four wheels: sum P_EDW / (sum P_EDW + sum P_loss), with
    # P_loss the thrust's eddy loss s_e thrust, as power.wheel_power books it.
    p_edw = np.sum(np.abs(s.thrust_n) * r_o * np.abs(rpm_to_rad_s(s.wheel_rpm)), axis=-1)
    total = p_edw + np.sum(np.abs(s.edw_power_w - s.thrust_power_w), axis=-1)
    efficiency = np.divide(p_edw, total, out=np.zeros_like(total), where=total > 0.0)
    return {
        'time_s': times, 'heave_m': s.heave, 'pitch_rad': s.pitch, 'roll_rad': s.roll,
        'yaw_rad': s.yaw, 'x_m': s.position[:, 0], 'y_m': s.position[:, 1],
        'v_x_m_s': s.velocity_base[:, 0], 'v_z_m_s': s.velocity_odom[:, 2],
        'paper_edw_efficiency': efficiency, 'command_rpm': schedule.rpm(times),
        'rpm': s.wheel_rpm, 'relative_rpm': s.relative_rpm, 'gap': s.gap_m, 'lift': s.lift_n,
        'thrust': s.thrust_n, 'lateral': s.lateral_n, 'aux_normal': s.aux_normal_n,
        'edw_power': s.edw_power_w, 'eddy_loss': s.eddy_loss_w,
        'thrust_power': s.thrust_power_w, 'motor_power': s.motor_power_w,
        'motor_torque': s.motor_torque_nm,
    }


def paper_figures(values: Mapping[str, Any], record_hz: float = 100.0) -> dict[str, float]:
    """Return our value of every paper figure, by check name, from the full car model.

    Flies 4.1 (with the heave ring test) and 4.3 (which contains 4.2) in a few tenths of a
    second, so a calibration can hold the dynamic car, not a quasi-static one, to the paper.
    """
    checks = (checks_for('4.1', run_schedule(values, '4.1', record_hz=record_hz), values,
                         heave_ring_test(values))
              + checks_for('4.3', run_schedule(values, '4.3', record_hz=record_hz), values))
    return {c.name: c.ours for c in checks}


def write_csv(trace: Mapping[str, np.ndarray], path: Path) -> None:
    """Write a trace as CSV, one column per car series and per wheel of each wheel series."""
    names, columns = [], []
    for key in CAR_SERIES:
        names.append(key)
        columns.append(trace[key])
    for key, unit in WHEEL_SERIES.items():
        for i, wheel in enumerate(WHEELS):
            names.append(f'{key}_{wheel}_{unit}')
            columns.append(trace[key][:, i])
    np.savetxt(path, np.column_stack(columns), delimiter=',', header=','.join(names),
               comments='', fmt='%.9g')


def _figure(path: Path, title: str, panels: Sequence[tuple[str, Any]]) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(len(panels), 1, figsize=(7.0, 2.6 * len(panels) + 0.6),
                             sharex=True, squeeze=False)
    for ax, (ylabel, draw) in zip(axes[:, 0], panels):
        draw(ax)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel('time (s)')
    axes[0, 0].set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _wheels(trace: Mapping[str, np.ndarray], key: str, scale: float = 1.0) -> Any:
    def draw(ax: Any) -> None:
        for i, wheel in enumerate(('LF', 'RF', 'LR', 'RR')):
            ax.plot(trace['time_s'], trace[key][:, i] * scale, label=wheel,
                    linestyle='-' if i % 2 == 0 else '--')
        ax.legend(fontsize=7, ncol=4)
    return draw


def _line(trace: Mapping[str, np.ndarray], key: str, scale: float = 1.0) -> Any:
    return lambda ax: ax.plot(trace['time_s'], trace[key] * scale)


def write_figures(trace: Mapping[str, np.ndarray], name: str, out: Path) -> list[Path]:
    """Draw the paper's figures for schedule ``name`` (4.1: 14-15, 4.2: 16-18, 4.3: 19-21)."""
    paths = []
    if name == '4.1':
        figures = [
            ('fig14_gap_and_rpm.png', 'Suspension air gap and rotational speed (cf. Fig. 14)',
             [('rpm', _wheels(trace, 'rpm')), ('air gap (mm)', _wheels(trace, 'gap', 1e3))]),
            ('fig15_forces.png', 'EDW forces during static suspension (cf. Fig. 15)',
             [('lift (N)', _wheels(trace, 'lift')), ('thrust (N)', _wheels(trace, 'thrust'))]),
        ]
    else:
        first = 16 if name == '4.2' else 19
        figures = [
            (f'fig{first}_rpm.png', f'Rotational speed of the EDWs, schedule {name} '
             f'(cf. Fig. {first})', [('rpm', _wheels(trace, 'rpm'))]),
            (f'fig{first + 1}_relative_rpm.png', f'Relative rotational speed, schedule {name} '
             f'(cf. Fig. {first + 1})', [('relative rpm', _wheels(trace, 'relative_rpm'))]),
            (f'fig{first + 2}_speed.png', f'Translation speed, schedule {name} '
             f'(cf. Fig. {first + 2})', [('v_x (m/s)', _line(trace, 'v_x_m_s')),
                                         ('air gap (mm)', _wheels(trace, 'gap', 1e3))]),
        ]
    for filename, title, panels in figures:
        path = out / filename
        _figure(path, title, panels)
        paths.append(path)
    return paths


def default_config() -> Path:
    """Return the prototype config of the source tree, or of the installed package."""
    source = Path(__file__).resolve().parents[2] / 'config' / 'prototype.yaml'
    if source.is_file():
        return source
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory('pmeds_ros')) / 'config' / 'prototype.yaml'
    except (ImportError, LookupError):
        return source


def main(argv: Sequence[str] | None = None) -> int:
    """Run schedule(s), write CSV, figures and the comparison table; return the exit code."""
    parser = argparse.ArgumentParser(prog='python -m pmeds_ros.paper.offline',
                                     description=__doc__.split('\n')[0])
    parser.add_argument('schedule', choices=[*SCHEDULES, 'all'])
    parser.add_argument('--out', type=Path, required=True, help='output directory')
    parser.add_argument('--config', type=Path, default=None,
                        help='ROS 2 params file (default: the prototype)')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--record-hz', type=float, default=200.0)
    parser.add_argument('--no-figures', action='store_true')
    args = parser.parse_args(argv)
    args.config = args.config or default_config()
    if not args.config.is_file():
        parser.error(f'config file {args.config} does not exist')
    if not args.record_hz > 0.0:
        parser.error('--record-hz must be positive')
    values = load_params_file(args.config)
    args.out.mkdir(parents=True, exist_ok=True)
    names = list(SCHEDULES) if args.schedule == 'all' else [args.schedule]
    for name in names:
        trace = run_schedule(values, name, args.seed, args.record_hz)
        write_csv(trace, args.out / f'schedule_{name}.csv')
        if not args.no_figures:
            write_figures(trace, name, args.out)
        ring = heave_ring_test(values) if name == '4.1' else None
        table = format_table(name, checks_for(name, trace, values, ring))
        (args.out / f'summary_{name}.md').write_text(table + '\n', encoding='utf-8')
        print(table)
    return 0


if __name__ == '__main__':
    sys.exit(main())
