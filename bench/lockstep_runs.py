"""The lockstep issue's check: one flight at factor 1, 5, as fast as possible and loaded.

Flies ``config/scenarios/step_and_turn.yaml`` with ``scenario`` (whole graph, bag recorded)
at real_time_factor 1, 5 and 0, then at 1 again with two busy loops stealing both cores.
Prints, per run, the wall time and the supervisor issue's figures measured from the bag, and
whether each run's ``wheel_rpm/command`` (every sim stamp, to 1e-9 rpm) and mode changes
are those of the first run.

The figures and their goals: :mod:`pmeds_ros.tools.step_figures`.

Usage: ``python bench/lockstep_runs.py [--runs 1,5,0,1busy]`` after ``source scripts/env.sh``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import subprocess
import sys
import tempfile
import time


REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from pmeds_ros.tools.compare_runs import differences, read_trace  # noqa: E402
from pmeds_ros.tools.step_figures import missed, step_figures  # noqa: E402

SCENARIO = REPO / 'config' / 'scenarios' / 'step_and_turn.yaml'
BUSY = 'while True: pass'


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
        f = step_figures(run_dir / 'bag')
        trace = read_trace(run_dir / 'bag').until_landed()
        same = 'reference' if first is None else (
            'yes' if not differences(first, trace, 1e-9) else
            'NO: ' + '; '.join(differences(first, trace, 1e-9)[:3]))
        first = first or trace
        met = not missed(f)
        ok = ok and met and not same.startswith('NO')
        print(f'  factor {factor}{" + 2 busy loops" if busy else "":16s} {wall:7.1f}  '
              f'{f["reach_s"]:5.2f}  {f["overshoot_pct"]:5.2f}  {f["stop_s"]:5.2f}  '
              f'{f["yaw_rad_s"]:6.3f}  {same} ({len(trace.commands)} commands)'
              + ('' if met else '  FIGURES MISSED'))
    print(f'run folders: {root}')
    return 0 if ok else 1


if __name__ == '__main__':
    raise SystemExit(main())
