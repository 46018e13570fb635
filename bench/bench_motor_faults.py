"""Issue 17's motor-fault figures: how much faster than at the fault the car gets.

Every wheel coasting (``failed``) or capped at half speed (1750 rpm), injected at instants
of a manoeuvre: 0.3 / 1 / 2 s into 0 -> 1.1 m/s, cruising at 0.5 and 1.1 m/s, 0.3 / 1 s into
the braking from 1.1 m/s.  The pure closed loop (``flight/harness.py`` ClosedLoop: the
supervisor core flying the car model, ideal sensing), prototype config, the landing flown out
for 20 s.  Per case: the speed at the fault, the largest |speed| after it minus |speed| at
the fault, and whether the car landed.  The issue's bound is +0.05 m/s
(``test/control/test_closed_loop_faults.py`` asserts it for cruising and braking).

Prints figures; asserts nothing.  Run: ``.venv/bin/python bench/bench_motor_faults.py
[--wheels left_rear,right_front]``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pmeds_ros.control.modes import Mode  # noqa: E402
from pmeds_ros.conventions import WHEELS  # noqa: E402
from pmeds_ros.params import load_params_file  # noqa: E402
from pmeds_ros.tools.stop_floor import hovering  # noqa: E402

CONFIG = ROOT / 'config' / 'prototype.yaml'
#: manoeuvre -> the (Twist speed, seconds) flown before the fault
MANOEUVRES = {'accelerating 0.3 s': [(1.1, 0.3)], 'accelerating 1 s': [(1.1, 1.0)],
              'accelerating 2 s': [(1.1, 2.0)], 'cruising 0.5': [(0.5, 6.0)],
              'cruising 1.1': [(1.1, 6.0)], 'braking 0.3 s': [(1.1, 6.0), (0.0, 0.3)],
              'braking 1 s': [(1.1, 6.0), (0.0, 1.0)]}
CAP_RPM = 1750.0


def fly(values: dict, wheel: str, fault: str, manoeuvre: str) -> tuple[float, float, bool]:
    """Return (speed at the fault, gain of |speed| after it, landed) of one case."""
    loop = hovering(values)
    sim, sup = loop.sim, loop.sup
    for speed, seconds in MANOEUVRES[manoeuvre]:
        loop.run(seconds, lambda lp, s, v=speed: lp.sup.set_twist(lp.t, v, 0.0))
    at_fault, start = float(sim.state.velocity_base[0]), loop.t
    sim.set_motor_fault(wheel, *((fault,) if fault == 'failed' else (fault, CAP_RPM)))
    loop.run(20.0)
    v = loop.array(start)['v']
    status = sup.status()
    landed = status.mode == Mode.FAULT and status.phase == 'landed'
    return at_fault, float(np.abs(v).max()) - abs(at_fault), landed


def main(argv: list[str] | None = None) -> int:
    """Fly the grid, print a line a case and the worst gain a manoeuvre; 0 if all landed."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--wheels', default=','.join(WHEELS),
                        help='comma-separated wheels (default: all four)')
    args = parser.parse_args(argv)
    values = load_params_file(CONFIG)
    print(f'{"wheel":12s} {"fault":7s} {"manoeuvre":20s} {"at fault":>9s} {"gain":>8s}  landed')
    worst: dict[str, float] = {}
    all_landed = True
    for wheel in args.wheels.split(','):
        for fault in ('failed', 'capped'):
            for manoeuvre in MANOEUVRES:
                at_fault, gain, landed = fly(values, wheel, fault, manoeuvre)
                kind = manoeuvre.split()[0]
                worst[kind] = max(worst.get(kind, -np.inf), gain)
                all_landed = all_landed and landed
                print(f'{wheel:12s} {fault:7s} {manoeuvre:20s} {at_fault:9.3f} '
                      f'{gain:+8.3f}  {"yes" if landed else "NO"}')
    print('largest gain (m/s, the issue\'s bound +0.05): ' +
          ', '.join(f'{kind} {gain:+.3f}' for kind, gain in worst.items()))
    return 0 if all_landed else 1


if __name__ == '__main__':
    sys.exit(main())
