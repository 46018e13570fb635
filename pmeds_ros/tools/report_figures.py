"""Figures of a run in the manner of the paper's Figures 14-21, every line from the bag's series.

Each function returns a matplotlib Figure (Agg backend, no display) whose lines hold the plotted
data, so a test can read them back; :func:`make_figures` builds all the bag supports.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import matplotlib
matplotlib.use('Agg')
from matplotlib.figure import Figure  # noqa: E402  (backend first)
import numpy as np  # noqa: E402

from pmeds_ros.conventions import relative_rpm, WHEELS  # noqa: E402
from pmeds_ros.tools.bag_series import BagSeries, interp  # noqa: E402
from pmeds_ros.tools.run_summary import edw_forces, heave_series, PAPER  # noqa: E402
from pmeds_ros.tools.scenario_steps import MODES  # noqa: E402

LABELS = ('LF', 'RF', 'LR', 'RR')


def _figure(rows: int = 1, title: str = '') -> tuple[Figure, list]:
    fig = Figure(figsize=(8.0, 3.0 * rows), constrained_layout=True)
    axes = [fig.add_subplot(rows, 1, i + 1) for i in range(rows)]
    if title:
        fig.suptitle(title)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel('time (s)')
    return fig, axes


def gaps_figure(bs: BagSeries) -> Figure | None:
    """Per-wheel air gaps and the heave over time (Figure 14's quantity, in time)."""
    heave = heave_series(bs)
    if heave is None:
        return None
    source = 'simulator truth' if bs.get('gap_truth') else 'estimate'
    fig, (ax,) = _figure(1, f'Air gaps ({source})')
    for w, label in zip(WHEELS, LABELS):
        ax.plot(heave.t, heave[w] * 1e3, label=label, lw=0.8)
    ax.plot(heave.t, heave['heave'] * 1e3, 'k', label='heave', lw=1.5)
    estimate = bs.get('gap')
    if estimate is not None and bs.get('gap_truth') is not None:
        ax.plot(estimate.t, estimate['heave'] * 1e3, 'k:', label='heave (estimate)', lw=1.0)
    ax.axhline(PAPER['max_gap_mm'], ls=':', color='grey', lw=1.0, label='paper: 7.3 mm')
    ax.set_ylabel('gap (mm)')
    ax.legend(ncol=3, fontsize='small')
    return fig


def gap_vs_rpm_figure(bs: BagSeries) -> Figure | None:
    """Heave against the mean |measured rpm| (Figure 14)."""
    heave, rpm_s = heave_series(bs), bs.get('rpm_measured')
    if heave is None or rpm_s is None:
        return None
    fig = Figure(figsize=(6.0, 4.0), constrained_layout=True)
    ax = fig.add_subplot(1, 1, 1)
    mean_rpm = np.mean(np.abs(rpm_s.wheels()), axis=1)
    ax.plot(mean_rpm, np.interp(rpm_s.t, heave.t, heave['heave']) * 1e3, lw=0.8)
    ax.set_xlabel('mean |rpm| of the four EDWs')
    ax.set_ylabel('heave gap (mm)')
    ax.set_title('Suspension gap against EDW speed')
    ax.grid(True, alpha=0.3)
    return fig


def rpm_figure(bs: BagSeries) -> Figure | None:
    """Per-wheel measured rpm, commands dashed (Figures 16 and 19)."""
    measured, command = bs.get('rpm_measured'), bs.get('rpm_command')
    if measured is None and command is None:
        return None
    fig, (ax,) = _figure(1, 'EDW speeds (signed, front negative in hover)')
    for i, label in enumerate(LABELS):
        if measured is not None:
            line, = ax.plot(measured.t, measured.wheels()[:, i], label=f'{label} measured')
        if command is not None:
            ax.plot(command.t, command.wheels()[:, i], '--', lw=0.8, label=f'{label} command',
                    color=line.get_color() if measured is not None else None)
    ax.set_ylabel('rpm')
    ax.legend(ncol=4, fontsize='x-small')
    return fig


def relative_rpm_figure(bs: BagSeries, outer_radius_m: float) -> Figure | None:
    """Per-wheel relative rpm over the plate, conventions.relative_rpm (Figures 17 and 20)."""
    measured, odom = bs.get('rpm_measured'), bs.get('odom')
    if measured is None or odom is None:
        return None
    fig, (ax,) = _figure(1, f'Relative EDW speeds (n - v 60 / (2 pi R_o), R_o = '
                            f'{outer_radius_m * 1e3:g} mm)')
    vx = interp(odom, 'vx', measured.t)
    rel = relative_rpm(measured.wheels(), vx[:, None], outer_radius_m)
    for i, label in enumerate(LABELS):
        ax.plot(measured.t, rel[:, i], label=label)
    ax.set_ylabel('relative rpm')
    ax.legend(ncol=4, fontsize='small')
    return fig


def speed_figure(bs: BagSeries) -> Figure | None:
    """Forward speed and acceleration (Figures 18 and 21), targets where recorded."""
    odom = bs.get('odom')
    if odom is None or len(odom) < 2:
        return None
    fig, (ax_v, ax_a) = _figure(2, 'Translation speed and acceleration')
    ax_v.plot(odom.t, odom['vx'], label='odom linear.x')
    status = bs.get('status')
    if status is not None:
        ax_v.plot(status.t, status['target_speed'], '--', label='target (supervisor)')
    ax_v.axhline(PAPER['max_speed_m_s'], ls=':', color='grey', lw=1.0,
                 label='paper: steady 1.1 m/s')
    ax_v.set_ylabel('speed (m/s)')
    ax_v.legend(fontsize='small')
    ax_a.plot(odom.t, np.gradient(odom['vx'], odom.t), lw=0.8, label='d/dt linear.x')
    ax_a.set_ylabel('acceleration (m/s²)')
    return fig


def modes_figure(bs: BagSeries) -> Figure | None:
    """Plot the supervisor's mode over time."""
    status = bs.get('status')
    if status is None:
        return None
    fig, (ax,) = _figure(1, 'Supervisor mode')
    ax.step(status.t, status['mode'], where='post')
    ax.set_yticks(list(MODES.values()), list(MODES))
    ax.set_ylim(-0.5, max(MODES.values()) + 0.5)
    return fig


def forces_figure(bs: BagSeries, values: Mapping[str, Any]) -> Figure | None:
    """Per-wheel lift and thrust from the EDW model (Figure 15)."""
    forces = edw_forces(bs, values)
    if forces is None:
        return None
    fig, (ax_l, ax_t) = _figure(2, f'EDW forces ({values.get("edw.model", "finite_plate")} '
                                   'model at the measured rpm, speed and gaps)')
    for i, label in enumerate(LABELS):
        ax_l.plot(forces['t'], forces['lift_n'][:, i], label=label)
        ax_t.plot(forces['t'], forces['thrust_n'][:, i], label=label)
    ax_l.set_ylabel('lift (N)')
    ax_t.set_ylabel('thrust (N)')
    ax_l.legend(ncol=4, fontsize='small')
    return fig


def efficiency_figure(bs: BagSeries, values: Mapping[str, Any]) -> Figure | None:
    """EDW efficiency, by the paper's eq. 1-2 per wheel and as induction machine for the car."""
    forces = edw_forces(bs, values)
    if forces is None:
        return None
    fig, (ax_p, ax_i) = _figure(2, 'Efficiency (model)')
    for i, label in enumerate(LABELS):
        ax_p.plot(forces['t'], forces['eta_paper'][:, i] * 100, label=label)
    ax_p.set_ylabel('paper eq. 1-2 (%)')
    ax_p.set_title('P_EDW / (P_EDW + P_loss), P_EDW = |F_T| R_o ω, P_loss = thrust × slip',
                   fontsize='small')
    ax_p.legend(ncol=4, fontsize='small')
    ax_i.plot(forces['t'], forces['eta_induction'] * 100)
    ax_i.set_ylabel('car thrust×v / shaft (%)')
    return fig


def make_figures(bs: BagSeries, values: Mapping[str, Any]) -> dict[str, Figure]:
    """Return every figure the bag can support, by file stem."""
    outer = float(values.get('edw.outer_radius_m', 0.05))
    candidates = {
        'gaps': gaps_figure(bs), 'gap_vs_rpm': gap_vs_rpm_figure(bs), 'rpm': rpm_figure(bs),
        'relative_rpm': relative_rpm_figure(bs, outer), 'speed': speed_figure(bs),
        'modes': modes_figure(bs), 'forces': forces_figure(bs, values),
        'efficiency': efficiency_figure(bs, values),
    }
    return {name: fig for name, fig in candidates.items() if fig is not None}


def save_figures(figures: Mapping[str, Figure], out_dir: Path, dpi: int = 110) -> list[Path]:
    """Write each figure as ``<out_dir>/<name>.png``; return the paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, fig in figures.items():
        path = out_dir / f'{name}.png'
        fig.savefig(path, dpi=dpi)
        paths.append(path)
    return paths
