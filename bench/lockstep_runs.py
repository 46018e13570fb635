"""The lockstep issue's check: one flight at factor 1, 5, as fast as possible and loaded.

Flies ``config/scenarios/step_and_turn.yaml`` with ``scenario`` (whole graph, bag recorded)
at real_time_factor 1, 5 and 0, then at 1 again with two busy loops stealing both cores.
Prints, per run, the wall time and the supervisor issue's figures measured from the bag, and
whether each run's ``wheel_rpm/command`` (every sim stamp, to 1e-9 rpm) and mode changes
are those of the first run.

- 1.1 m/s reached: first time after the step that the speed stays within 5 % for 2 s
  (goal: within 5 s); overshoot: the peak over 1.1 (goal: at most 5 %).
- stopped: after the step to 0, the first time the speed stays below 0.02 m/s for 1 s
  (goal: within 6.5 s).
- yaw: the mean yaw rate over the last 3 s of the 0.5 m/s, 0.5 rad/s step (goal: +-10 %).

Usage: ``python bench/lockstep_runs.py [--runs 1,5,0,1busy]`` after ``source scripts/env.sh``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import subprocess
import sys
import tempfile
import time

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from pmeds_ros.tools.bag_series import read_bag  # noqa: E402
from pmeds_ros.tools.compare_runs import differences, read_trace  # noqa: E402

SCENARIO = REPO / 'config' / 'scenarios' / 'step_and_turn.yaml'
BUSY = 'while True: pass'


def _held(t: np.ndarray, ok: np.ndarray, start: float, hold_s: float) -> float:
    """First time >= start from which ``ok`` holds for ``hold_s`` (nan: never)."""
    for i in np.flatnonzero((t >= start) & ok):
        window = (t >= t[i]) & (t <= t[i] + hold_s)
        if t[window][-1] >= t[i] + hold_s - 0.02 and ok[window].all():
            return float(t[i] - start)
    return float('nan')


def figures(bag: Path) -> dict[str, float]:
    """Return the supervisor issue's figures of one step_and_turn bag."""
    bs = read_bag(bag)
    cmd, odom = bs.get('cmd_vel'), bs.get('odom')
    vx, wz, t = odom['vx'], odom['wz'], odom.t
    step_up = cmd.t[np.argmax(np.isclose(cmd['linear_x'], 1.1))]
    step_down = cmd.t[np.argmax((cmd.t > step_up) & np.isclose(cmd['linear_x'], 0.0))]
    turn = cmd.t[np.argmax(np.isclose(cmd['angular_z'], 0.5))]
    up = (t >= step_up) & (t < step_down)
    return {
        'reach_s': _held(t, np.abs(vx - 1.1) <= 0.055, step_up, 2.0),
        'overshoot_pct': 100.0 * (vx[up].max() / 1.1 - 1.0),
        'stop_s': _held(t, np.abs(vx) < 0.02, step_down, 1.0),
        'yaw_rad_s': float(wz[(t >= turn + 5.0) & (t <= turn + 8.0)].mean()),
    }


def fly(run_dir: Path, factor: str, busy: bool) -> float:
    """Fly the scenario once; return the wall time."""
    loops = [subprocess.Popen([sys.executable, '-c', BUSY]) for _ in range(2 if busy else 0)]
    start = time.monotonic()
    try:
        res = subprocess.run(['scenario', str(SCENARIO), '--real-time-factor', factor,
                              '--run-dir', str(run_dir)], capture_output=True, text=True,
                             timeout=1800)
    finally:
        for p in loops:
            p.kill()
            p.wait()
    if res.returncode != 0:
        raise RuntimeError(f'scenario at factor {factor} failed:\n{res.stderr[-3000:]}')
    return time.monotonic() - start


def main() -> int:
    """Fly the runs and print the table."""
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--runs', default='1,5,0,1busy',
                   help='comma-separated factors; "busy" after one adds two busy loops')
    p.add_argument('--keep', type=Path, help='keep the run folders here')
    args = p.parse_args()
    root = args.keep or Path(tempfile.mkdtemp(prefix='lockstep_runs_'))
    first = None
    print(f'{SCENARIO.name}: run, wall s, 1.1 m/s reached s (<= 5), overshoot % (<= 5), '
          f'stopped s (<= 6.5), yaw rad/s (0.45-0.55), same flight as the first run')
    ok = True
    for i, run in enumerate(args.runs.split(',')):
        factor, busy = run.removesuffix('busy'), run.endswith('busy')
        run_dir = root / f'{i}_factor_{factor}{"_busy" if busy else ""}'
        wall = fly(run_dir, factor, busy)
        f = figures(run_dir / 'bag')
        trace = read_trace(run_dir / 'bag').until_landed()
        same = 'reference' if first is None else (
            'yes' if not differences(first, trace, 1e-9) else
            'NO: ' + '; '.join(differences(first, trace, 1e-9)[:3]))
        first = first or trace
        met = (f['reach_s'] <= 5.0 and f['overshoot_pct'] <= 5.0 and f['stop_s'] <= 6.5
               and abs(f['yaw_rad_s'] - 0.5) <= 0.05)
        ok = ok and met and not same.startswith('NO')
        print(f'  factor {factor}{" + 2 busy loops" if busy else "":16s} {wall:7.1f}  '
              f'{f["reach_s"]:5.2f}  {f["overshoot_pct"]:5.2f}  {f["stop_s"]:5.2f}  '
              f'{f["yaw_rad_s"]:6.3f}  {same} ({len(trace.commands)} commands)'
              + ('' if met else '  FIGURES MISSED'))
    print(f'run folders: {root}')
    return 0 if ok else 1


if __name__ == '__main__':
    raise SystemExit(main())
