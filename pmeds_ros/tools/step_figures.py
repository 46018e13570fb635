"""The supervisor's step-response figures of a ``step_and_turn`` flight, read from its bag.

``config/scenarios/step_and_turn.yaml`` lifts off, steps the Twist to 1.1 m/s, back to 0, to
0.5 m/s with 0.5 rad/s of yaw, and lands; its ``cmd_vel`` marks each step.  The figures and
their goals (the supervisor issue's):

- ``reach_s``: first time after the step to 1.1 m/s from which the speed stays within 5 % for
  2 s (goal: at most 5 s); ``overshoot_pct``: the peak over 1.1 m/s (goal: at most 5 %);
- ``stop_s``: after the step to 0, the first time the speed stays below 0.02 m/s for 1 s
  (goal: at most 6.5 s);
- ``yaw_rad_s``: the mean yaw rate over the last 3 s of the turning step (goal: 0.5 +-10 %).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pmeds_ros.tools.bag_series import read_bag

#: name -> (lowest, highest) of a figure that meets its goal.
GOALS: dict[str, tuple[float, float]] = {
    'reach_s': (0.0, 5.0), 'overshoot_pct': (-np.inf, 5.0), 'stop_s': (0.0, 6.5),
    'yaw_rad_s': (0.45, 0.55)}


def held(t: np.ndarray, ok: np.ndarray, start: float, hold_s: float) -> float:
    """Return the first time after ``start`` from which ``ok`` holds ``hold_s`` (nan: never)."""
    for i in np.flatnonzero((t >= start) & ok):
        window = (t >= t[i]) & (t <= t[i] + hold_s)
        if t[window][-1] >= t[i] + hold_s - 0.02 and ok[window].all():
            return float(t[i] - start)
    return float('nan')


def step_figures(bag: str | Path) -> dict[str, float]:
    """Return the figures (see the module) of one ``step_and_turn`` bag."""
    bs = read_bag(Path(bag))
    cmd, odom = bs.get('cmd_vel'), bs.get('odom')
    vx, wz, t = odom['vx'], odom['wz'], odom.t
    step_up = cmd.t[np.argmax(np.isclose(cmd['linear_x'], 1.1))]
    step_down = cmd.t[np.argmax((cmd.t > step_up) & np.isclose(cmd['linear_x'], 0.0))]
    turn = cmd.t[np.argmax(np.isclose(cmd['angular_z'], 0.5))]
    up = (t >= step_up) & (t < step_down)
    return {
        'reach_s': held(t, np.abs(vx - 1.1) <= 0.055, step_up, 2.0),
        'overshoot_pct': 100.0 * (vx[up].max() / 1.1 - 1.0),
        'stop_s': held(t, np.abs(vx) < 0.02, step_down, 1.0),
        'yaw_rad_s': float(wz[(t >= turn + 5.0) & (t <= turn + 8.0)].mean()),
    }


def missed(figures: dict[str, float]) -> list[str]:
    """Return the figures outside their goals (a nan, never reached, misses)."""
    return [f'{name} {figures[name]:.3f} not in [{lo}, {hi}]'
            for name, (lo, hi) in GOALS.items() if not lo <= figures[name] <= hi]
