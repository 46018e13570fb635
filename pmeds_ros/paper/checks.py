"""Our open-loop numbers beside the paper's (Section 4, paper_figures.yaml; issue 3 targets).

:func:`checks_for` reads a trace of :func:`pmeds_ros.paper.offline.run_schedule`:

- 4.1: lift-off rpm (all auxiliary wheels unloaded; paper 600, +-15 %), rise above the resting
  gap at 3500 rpm (mean over 3450-3550 rpm; paper 7.3 mm, +-15 %) and the largest rise, lift
  per wheel there against m g / 4 (+-5 %), thrust per wheel there (paper ~4 N, +-50 %), and the
  open-loop heave ring test (:func:`heave_ring_test`; paper: lightly damped; DESIGN: ~6 Hz);
- 4.2: average acceleration over 9-14 s as the paper takes it, (v(14) - v(9)) / 5 s (0.22,
  +-25 %), and the steady speed after the second adjustment (mean over 15-17 s; 1.1, +-15 %);
- 4.3: 4.2's numbers, the stop (first |v| < 0.05 m/s after 18 s; paper 22.5 s), average
  deceleration (v(17) - v(23.5)) / 6.5 s (0.17, +-25 %), and whether it ends in static hover
  (airborne, |v| < 0.05 m/s over the last second).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from pmeds_ros.conventions import hover_rpm
from pmeds_ros.physics.car import CarSim
from pmeds_ros.physics.car_kernel import S_POS
from pmeds_ros.physics.car_params import motor_torque_max
from pmeds_ros.physics.car_specs import weight_share_n

STOP_SPEED_M_S = 0.05


@dataclass(frozen=True)
class Check:
    """One number: ours, the paper's, and the accepted relative tolerance (None: no target)."""

    name: str
    ours: float
    paper: float
    tolerance: float | None
    unit: str
    note: str = ''

    @property
    def passed(self) -> bool | None:
        """True / False against the target, None when there is none."""
        if self.tolerance is None:
            return None
        if not math.isfinite(self.ours):
            return False
        return abs(self.ours - self.paper) <= self.tolerance * abs(self.paper)


def _at(trace: Mapping[str, np.ndarray], key: str, t: float) -> float:
    return float(np.interp(t, trace['time_s'], trace[key]))


def _window(trace: Mapping[str, np.ndarray], t0: float, t1: float) -> np.ndarray:
    return (trace['time_s'] >= t0) & (trace['time_s'] <= t1)


def heave_ring_test(values: Mapping[str, Any], rpm: float = 3500.0, kick_m: float = 5e-4,
                    duration_s: float = 4.0) -> tuple[float, float]:
    """Return (frequency Hz, damping ratio) of the free heave oscillation in open-loop hover.

    The car starts at its hover equilibrium at ``rpm``, is lifted by ``kick_m`` and let go;
    the frequency comes from the mean period between upward zero crossings and the damping
    from a straight-line fit of the log peak amplitudes (log decrement).
    """
    sim = CarSim(values)
    sim.reset(wheel_rpm=hover_rpm(rpm))
    sim.x[0, S_POS + 2] += kick_m
    heave = np.empty(int(duration_s / sim.dt_s))
    for i in range(heave.size):
        sim.step(sim.dt_s, hover_rpm(rpm))
        heave[i] = sim.x[0, S_POS + 2]   # CG height: the heave plus a constant
    t = np.arange(heave.size) * sim.dt_s
    z = heave - np.mean(heave)
    up = np.nonzero((z[:-1] < 0.0) & (z[1:] >= 0.0))[0]
    if up.size < 3:
        return math.nan, math.nan
    period = float(np.mean(np.diff(t[up])))
    peaks = [np.max(z[a:b]) for a, b in zip(up[:-1], up[1:])]
    slope = np.polyfit(t[up[:-1]], np.log(np.maximum(peaks, 1e-15)), 1)[0]
    omega_d = 2.0 * math.pi / period
    zeta = -slope / math.hypot(slope, omega_d)
    return 1.0 / period, float(zeta)


def _checks_41(trace: Mapping[str, np.ndarray], values: Mapping[str, Any],
               ring: tuple[float, float] | None) -> list[Check]:
    rest = float(values.get('car.resting_gap_m', 0.005))
    share = weight_share_n(values)
    up = np.all(trace['aux_normal'] <= 0.0, axis=1)
    first = int(np.argmax(up)) if np.any(up) else None
    liftoff = float(np.mean(np.abs(trace['rpm'][first]))) if first is not None else math.nan
    command = np.abs(trace['command_rpm'][:, 0])
    hover = (command >= 3450.0) & (command <= 3550.0)
    rise = float(np.mean(trace['heave_m'][hover]) - rest) * 1e3
    lift = np.mean(trace['lift'][hover], axis=0)
    worst = lift[np.argmax(np.abs(lift / share - 1.0))]
    checks = [
        Check('lift-off rpm', liftoff, 600.0, 0.15, 'rpm', 'all aux wheels unloaded'),
        Check('rise at 3500 rpm', rise, 7.3, 0.15, 'mm', 'mean gap - resting gap'),
        Check('largest rise in 4.1', (np.max(trace['heave_m']) - rest) * 1e3, 7.3, None,
              'mm', 'up to 4000 rpm'),
        Check('hover lift per wheel', float(worst), share, 0.05, 'N',
              'worst wheel vs m g / 4 (paper ~23 N)'),
        Check('hover thrust per wheel', float(np.mean(np.abs(trace['thrust'][hover]))), 4.0,
              0.5, 'N', 'mean |thrust| at 3500 rpm'),
        Check('largest |thrust| in 4.1', float(np.max(np.abs(trace['thrust']))), 4.0, None, 'N',
              'paper: thrust rises until lift-off, then falls to ~4 N'),
        Check('largest motor torque in 4.1', float(np.max(np.abs(trace['motor_torque']))),
              motor_torque_max(values), None, 'N m',
              'paper column: our motors at vesc.l_current_max'),
    ]
    if ring is not None:
        checks += [Check('heave frequency (open loop)', ring[0], 6.0, 0.25, 'Hz',
                         'ring test at 3500 rpm; DESIGN ~6 Hz'),
                   Check('heave damping ratio', ring[1], 0.0, None, '',
                         'paper: almost zero (car.heave_damping_ns_m)')]
    return checks


def _checks_42(trace: Mapping[str, np.ndarray]) -> list[Check]:
    accel = (_at(trace, 'v_x_m_s', 14.0) - _at(trace, 'v_x_m_s', 9.0)) / 5.0
    steady = trace['v_x_m_s'][_window(trace, 15.0, 17.0)]
    i = int(np.argmin(np.abs(trace['time_s'] - 12.0)))
    front, rear = np.mean(trace['gap'][i, :2]) * 1e3, np.mean(trace['gap'][i, 2:]) * 1e3
    return [
        Check('4.2 average acceleration 9-14 s', accel, 0.22, 0.25, 'm/s^2',
              f'(v(14) - v(9)) / 5 s; at 12 s gaps front {front:.2f} / rear {rear:.2f} mm'),
        Check('4.2 steady speed', float(np.mean(steady)), 1.1, 0.15, 'm/s',
              f'mean 15-17 s (drift {steady[-1] - steady[0]:+.3f} m/s)'),
    ]


def _checks_43(trace: Mapping[str, np.ndarray]) -> list[Check]:
    t, v = trace['time_s'], trace['v_x_m_s']
    stopped = (t >= 18.0) & (np.abs(v) < STOP_SPEED_M_S)
    stop = float(t[np.argmax(stopped)]) if np.any(stopped) else math.nan
    decel = (_at(trace, 'v_x_m_s', 17.0) - _at(trace, 'v_x_m_s', 23.5)) / 6.5
    last = t >= t[-1] - 1.0
    airborne = bool(np.all(trace['aux_normal'][last] <= 0.0))
    at_rest = bool(np.all(np.abs(v[last]) < STOP_SPEED_M_S))
    return [
        Check('4.3 stop time', stop, 22.5, None, 's', f'first |v| < {STOP_SPEED_M_S} m/s'),
        Check('4.3 average deceleration 17-23.5 s', decel, 0.17, 0.25, 'm/s^2',
              '(v(17) - v(23.5)) / 6.5 s'),
        Check('4.3 ends in static hover', float(airborne and at_rest), 1.0, 0.0, '',
              f'airborne {airborne}, |v| < {STOP_SPEED_M_S} {at_rest} (final v '
              f'{v[-1]:+.3f} m/s)'),
    ]


def checks_for(name: str, trace: Mapping[str, np.ndarray], values: Mapping[str, Any],
               ring: tuple[float, float] | None = None) -> list[Check]:
    """Return the checks that schedule ``name``'s trace can answer."""
    if name == '4.1':
        return _checks_41(trace, values, ring)
    if name == '4.2':
        return _checks_42(trace)
    return _checks_42(trace) + _checks_43(trace)


def format_table(name: str, checks: list[Check]) -> str:
    """Return a Markdown table of the checks."""
    lines = [f'Schedule {name}: ours vs the paper', '',
             '| quantity | ours | paper | target | met | note |', '|---|---|---|---|---|---|']
    for c in checks:
        target = '-' if c.tolerance is None else f'+-{c.tolerance:.0%}'
        met = {None: '-', True: 'yes', False: 'NO'}[c.passed]
        name, note = (text.replace('|', '\\|') for text in (c.name, c.note))
        lines.append(f'| {name} | {c.ours:.4g} {c.unit} | {c.paper:.4g} {c.unit} | '
                     f'{target} | {met} | {note} |')
    return '\n'.join(lines)
