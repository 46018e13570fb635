"""A run's numbers beside the paper's, from a bag's series (no rclpy, no plotting).

Definitions (the run's; the paper's own are in its Section 4 and ``paper_figures.yaml``):

- lift-off: the first time the heave rises ``LIFT_RISE_M`` above the resting gap (median of
  the first half second); lift-off rpm is the mean |measured rpm| then.
- acceleration: from the first time the speed exceeds ``MOVING_M_S`` to the first time it
  reaches 95 % of the run's maximum; deceleration: from the last time at 95 % of the maximum
  to the first time after it below ``MOVING_M_S`` (the stop time).  The paper averages over
  its whole rpm manoeuvre instead (1.1 m/s / 5 s and 1.1 m/s / 6.5 s).
- touchdown: the last downward crossing of the lift-off height; its vertical speed is the
  heave's slope over the 50 ms before it.
- forces: the physics core's EDW model (``edw.model`` of the config) at the measured rpm,
  the odometry's wheel velocities and the per-wheel gaps (truth if recorded, else estimate).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Mapping

import numpy as np

from pmeds_ros.conventions import wheel_positions
from pmeds_ros.tools.bag_series import BagSeries, interp

LIFT_RISE_M = 0.0005
MOVING_M_S = 0.02
HOVER_MODE = 2

#: The paper's numbers (Section 4; paper_figures.yaml), keyed like the summary rows.
PAPER = {
    'liftoff_rpm': 600.0, 'max_gap_mm': 7.3, 'hover_rpm': 3500.0, 'max_speed_m_s': 1.1,
    'average_accel_m_s2': 0.22, 'average_decel_m_s2': 0.17, 'stop_time_s': 5.5,
    'hover_lift_per_wheel_n': 23.0, 'hover_thrust_per_wheel_n': 4.0,
    'hover_edw_efficiency': 0.595,
}


@dataclass
class Row:
    """One line of the summary table."""

    key: str
    description: str
    run: float | None
    paper: float | None
    unit: str


def heave_series(bs: BagSeries):
    """Return the heave source: the simulator's truth if recorded, else the estimate."""
    return bs.get('gap_truth') or bs.get('gap')


def edw_forces(bs: BagSeries, values: Mapping[str, Any]) -> dict[str, np.ndarray] | None:
    """Return per-wheel lift, thrust and efficiencies at the measured-rpm times, or None.

    None when the bag lacks rpm, odometry or gaps, or the physics core is not there.
    """
    rpm_s, odom, gaps = bs.get('rpm_measured'), bs.get('odom'), heave_series(bs)
    if rpm_s is None or odom is None or gaps is None:
        return None
    try:
        from pmeds_ros.edw.model import make_edw_model
        from pmeds_ros.edw.power import (induction_efficiency, paper_edw_efficiency,
                                         wheel_power)
    except ImportError:
        return None
    model = make_edw_model(values)
    t = rpm_s.t
    rpm = rpm_s.wheels()
    pos = wheel_positions(float(values.get('car.wheelbase_m', 0.40)),
                          float(values.get('car.track_m', 0.26)))
    vx, vy, wz = (interp(odom, c, t)[:, None] for c in ('vx', 'vy', 'wz'))
    v_x = vx - wz * pos[:, 1]          # rigid-body velocity of each wheel centre
    v_y = vy + wz * pos[:, 0]
    gap = np.column_stack([np.interp(t, gaps.t, g) for g in gaps.wheels().T])
    forces = model.forces(rpm, v_x, v_y, np.maximum(gap, 1e-4))
    power = wheel_power(forces, rpm, v_x, v_y, model.slip_radius_m)
    return {'t': t, 'lift_n': forces.lift_n, 'thrust_n': forces.thrust_n,
            'eta_paper': paper_edw_efficiency(forces.thrust_n, rpm, power.thrust_loss_w,
                                              model.outer_radius_m),
            'eta_induction': induction_efficiency(type(power)(*(p.sum(axis=1)
                                                                for p in power)))}


def _first(mask: np.ndarray) -> int | None:
    idx = np.flatnonzero(mask)
    return int(idx[0]) if len(idx) else None


def _last(mask: np.ndarray) -> int | None:
    idx = np.flatnonzero(mask)
    return int(idx[-1]) if len(idx) else None


def _hover_mask(bs: BagSeries, t: np.ndarray) -> np.ndarray | None:
    """Return where the car hovers at times ``t``.

    That is the supervisor's HOVER mode if recorded, else (open loop) lifted above the resting
    gap and slower than 0.05 m/s.
    """
    status = bs.get('status')
    if status is not None:
        idx = np.clip(np.searchsorted(status.t, t, side='right') - 1, 0, len(status) - 1)
        return status['mode'][idx] == HOVER_MODE
    heave, odom = heave_series(bs), bs.get('odom')
    if heave is None or odom is None:
        return None
    rest = float(np.median(heave['heave'][heave.t <= heave.t[0] + 0.5]))
    return ((interp(heave, 'heave', t) > rest + LIFT_RISE_M)
            & (np.abs(interp(odom, 'vx', t)) < 0.05))


def summarize(bs: BagSeries, values: Mapping[str, Any] | None = None) -> list[Row]:
    """Return the summary rows of a run (``run`` is None where the bag cannot tell)."""
    values = values or {}
    out: dict[str, float | None] = {k: None for k in (
        'duration_s', 'liftoff_time_s', 'liftoff_rpm', 'resting_gap_mm', 'max_gap_mm',
        'hover_gap_mm', 'hover_rise_mm', 'hover_rpm', 'max_speed_m_s', 'average_accel_m_s2',
        'average_decel_m_s2', 'stop_time_s', 'touchdown_time_s', 'touchdown_sink_m_s',
        'touchdown_speed_m_s', 'hover_lift_per_wheel_n', 'hover_thrust_per_wheel_n',
        'hover_edw_efficiency', 'faults_reported')}
    ends = [s.t[-1] for s in bs.series.values() if len(s)]
    out['duration_s'] = float(max(ends)) if ends else None
    heave, rpm_s, odom = heave_series(bs), bs.get('rpm_measured'), bs.get('odom')
    hover = None
    if heave is not None:
        h, t = heave['heave'], heave.t
        rest = float(np.median(h[t <= t[0] + 0.5]))
        out['resting_gap_mm'] = rest * 1e3
        out['max_gap_mm'] = float(h.max()) * 1e3
        up = h > rest + LIFT_RISE_M
        i = _first(up)
        if i is not None:
            out['liftoff_time_s'] = float(t[i])
            if rpm_s is not None:
                out['liftoff_rpm'] = float(np.mean(np.abs(
                    [np.interp(t[i], rpm_s.t, c) for c in rpm_s.wheels().T])))
            j = _last(up[:-1] & ~up[1:])
            if j is not None and j >= i:
                out['touchdown_time_s'] = float(t[j + 1])
                k = max(0, int(np.searchsorted(t, t[j + 1] - 0.05)) - 1)
                if t[j + 1] > t[k]:
                    out['touchdown_sink_m_s'] = float((h[k] - h[j + 1]) / (t[j + 1] - t[k]))
                if odom is not None:
                    out['touchdown_speed_m_s'] = float(interp(odom, 'vx', t[j + 1]))
        hover = _hover_mask(bs, t)
        if hover is not None and hover.any():
            out['hover_gap_mm'] = float(np.median(h[hover])) * 1e3
            out['hover_rise_mm'] = out['hover_gap_mm'] - rest * 1e3
    if rpm_s is not None:
        mask = _hover_mask(bs, rpm_s.t)
        if mask is not None and mask.any():
            out['hover_rpm'] = float(np.mean(np.abs(rpm_s.wheels()[mask])))
    if odom is not None and len(odom) > 1:
        v, t = odom['vx'], odom.t
        vmax = float(v.max())
        out['max_speed_m_s'] = vmax
        if vmax > 5 * MOVING_M_S:
            i0 = _first(v > MOVING_M_S)
            i1 = _first((v >= 0.95 * vmax) & (np.arange(len(v)) >= i0))
            if i1 is not None and t[i1] > t[i0]:
                out['average_accel_m_s2'] = float((v[i1] - v[i0]) / (t[i1] - t[i0]))
            i2 = _last(v >= 0.95 * vmax)
            i3 = _first((v <= MOVING_M_S) & (np.arange(len(v)) > i2))
            if i3 is not None and t[i3] > t[i2]:
                out['average_decel_m_s2'] = float((v[i2] - v[i3]) / (t[i3] - t[i2]))
                out['stop_time_s'] = float(t[i3] - t[i2])
    forces = edw_forces(bs, values)
    if forces is not None:
        mask = _hover_mask(bs, forces['t'])
        if mask is not None and mask.any():
            out['hover_lift_per_wheel_n'] = float(np.mean(forces['lift_n'][mask]))
            out['hover_thrust_per_wheel_n'] = float(np.mean(np.abs(forces['thrust_n'][mask])))
            out['hover_edw_efficiency'] = float(np.mean(forces['eta_paper'][mask]))
    status = bs.get('status')
    if status is not None:
        out['faults_reported'] = float(np.max(status['faults']))
    return [Row(k, DESCRIPTIONS[k][0], v, PAPER.get(k), DESCRIPTIONS[k][1])
            for k, v in out.items()]


DESCRIPTIONS = {
    'duration_s': ('length of the recording', 's'),
    'liftoff_time_s': ('lift-off time (heave 0.5 mm above rest)', 's'),
    'liftoff_rpm': ('mean abs(rpm) at lift-off', 'rpm'),
    'resting_gap_mm': ('resting gap', 'mm'),
    'max_gap_mm': ('largest suspension gap (heave)', 'mm'),
    'hover_gap_mm': ('median hover gap', 'mm'),
    'hover_rise_mm': ('median hover gap above the resting gap', 'mm'),
    'hover_rpm': ('mean abs(rpm) in hover (HOVER mode, or lifted and still)', 'rpm'),
    'max_speed_m_s': ('largest forward speed', 'm/s'),
    'average_accel_m_s2': ('average acceleration (moving -> 95 % of max)', 'm/s^2'),
    'average_decel_m_s2': ('average deceleration (95 % of max -> stopped)', 'm/s^2'),
    'stop_time_s': ('time from 95 % of max speed to stopped', 's'),
    'touchdown_time_s': ('touchdown time', 's'),
    'touchdown_sink_m_s': ('sink rate at touchdown', 'm/s'),
    'touchdown_speed_m_s': ('forward speed at touchdown', 'm/s'),
    'hover_lift_per_wheel_n': ('mean lift per wheel in hover (EDW model)', 'N'),
    'hover_thrust_per_wheel_n': ('mean abs(thrust) per wheel in hover (EDW model)', 'N'),
    'hover_edw_efficiency': ('mean EDW efficiency in hover (paper eq. 1-2, model loss)', ''),
    'faults_reported': ('most faults the supervisor reported at once', ''),
}


#: A wheel's gap counts as calm within this of its value before a speed change, m (issue 17).
CALM_BAND_M = 3e-4
#: HOVER and DRIVE: the supervisor flies the car on its Twists.
FLYING_MODES = (2.0, 3.0)


def gaps_calm(bs: BagSeries, band_m: float = CALM_BAND_M) -> list[dict[str, float | None]]:
    """Return, for each change of the forward Twist while flying, how soon the chassis calms.

    For each change: ``goal_m_s`` the new Twist, ``change_s`` its time, ``end_s`` the end of
    the speed change (the first status after it whose target speed is the new Twist's),
    ``calm_s`` how long after ``end_s`` every wheel's gap comes to stay within ``band_m`` of
    its mean over the second before the change (None: not within the window), ``worst_mm``
    the largest such deviation after ``end_s``.  Watched until the next change, or the car
    leaving HOVER and DRIVE; the gaps are the simulator's truth if recorded, else the
    estimate.  Empty without a Twist, status or gap series.
    """
    cmd, status, gaps = bs.get('cmd_vel'), bs.get('status'), heave_series(bs)
    if cmd is None or status is None or gaps is None:
        return []
    v = cmd['linear_x']
    # The first Twist changes the car's rest (0 m/s) too.
    changes = [i for i in range(len(v)) if v[i] != (v[i - 1] if i else 0.0)]
    out = []
    for n, i in enumerate(changes):
        t0, goal = float(cmd.t[i]), float(v[i])
        window_end = float(cmd.t[changes[n + 1]]) if n + 1 < len(changes) else gaps.t[-1]
        after = status.t >= t0
        flying = np.isin(status['mode'], FLYING_MODES)
        if not flying[np.searchsorted(status.t, t0, side='right') - 1]:
            continue
        leaves = _first(after & ~flying)
        if leaves is not None:
            window_end = min(window_end, float(status.t[leaves]))
        reached = _first(after & (status.t <= window_end)
                         & (np.abs(status['target_speed'] - goal) < 1e-9))
        entry: dict[str, float | None] = {'goal_m_s': goal, 'change_s': t0, 'end_s': None,
                                          'calm_s': None, 'worst_mm': None}
        out.append(entry)
        if reached is None:
            continue
        end = float(status.t[reached])
        entry['end_s'] = end
        w = gaps.wheels()
        before = w[(gaps.t >= t0 - 1.0) & (gaps.t < t0)]
        watched = (gaps.t >= end) & (gaps.t <= window_end)
        if not len(before) or not watched.any():
            continue
        off = np.abs(w[watched] - before.mean(axis=0)).max(axis=1)
        entry['worst_mm'] = float(off.max()) * 1e3
        t = gaps.t[watched]
        outside = _last(off > band_m)
        if outside is None:
            entry['calm_s'] = 0.0
        elif outside + 1 < len(t) and t[-1] - t[outside + 1] >= 0.5:
            entry['calm_s'] = float(t[outside + 1] - end)
    return out


def _fmt(value: float | None) -> str:
    return '' if value is None else f'{value:.4g}'


def to_markdown(rows: list[Row], title: str = 'Run summary') -> str:
    """Return the rows as a markdown table."""
    lines = [f'# {title}', '', '| quantity | run | paper | unit |', '|---|---:|---:|---|']
    lines += [f'| {r.description} (`{r.key}`) | {_fmt(r.run)} | {_fmt(r.paper)} | {r.unit} |'
              for r in rows]
    return '\n'.join(lines) + '\n'


def to_csv(rows: list[Row]) -> str:
    """Return the rows as CSV (key, description, run, paper, unit)."""
    import csv
    import io
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(['key', 'description', 'run', 'paper', 'unit'])
    for r in rows:
        writer.writerow([r.key, r.description, '' if r.run is None else repr(r.run),
                         '' if r.paper is None else repr(r.paper), r.unit])
    return buf.getvalue()


def to_json_dict(rows: list[Row]) -> dict[str, Any]:
    """Return the rows as ``{key: {description, run, paper, unit}}``."""
    return {r.key: {k: v for k, v in asdict(r).items() if k != 'key'} for r in rows}
