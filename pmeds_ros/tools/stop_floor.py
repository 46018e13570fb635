"""Print how much a stop in the middle of an acceleration lets the car gain, and the floor.

Above the thrust peak every wheel's thrust falls as its signed rpm rises, so removing the
accelerating thrust raises the signed rpm sum of the four wheels by about thrust / |dT/dn|.
That sum is the rotors' angular momentum about the axles: changing it pitches the chassis
(nose up), and on a pitched car the rear wheels, which push forward, come closer to the plate
while the front ones, which push backward, rise, so the car is thrust forward, however fast
or slowly the thrust is removed (the pitch's time integral is the momentum change over the
pitch stiffness).  The floor is therefore what the car gains when the four rpm are stepped at
the stop straight to the zero-thrust point (every wheel at the same slip; each motor then at
its torque limit, faster than any command's slew), with no controller acting after it::

    python -m pmeds_ros.tools.stop_floor                       # config/prototype.yaml
    python -m pmeds_ros.tools.stop_floor config/full_size.yaml

For each instant of a 0 -> 1.1 m/s acceleration it prints the speed and acceleration at the
stop, the signed-sum change, the floor's rise and the supervisor's (the pure closed loop,
:class:`pmeds_ros.flight.harness.ClosedLoop`).  docs/control.md has the figures.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from pmeds_ros.control.modes import Mode
from pmeds_ros.control.supervisor import Supervisor
from pmeds_ros.conventions import FRONT_REAR, plate_rpm
from pmeds_ros.flight.harness import ClosedLoop
from pmeds_ros.params import load_params_file
from pmeds_ros.physics.car import CarSim

#: Seconds into the acceleration at which the stop is given.
INSTANTS = (0.3, 0.6, 1.0, 1.5, 2.0, 3.0)
#: The acceleration's goal, m/s (the paper's closed-loop drive).
GOAL_M_S = 1.1
#: How long the car is watched after the stop, s.
WATCH_S = 3.0
#: How long the floor is watched: the pitch's push is over within three pitch periods, and
#: later the open-loop speed's own drift (a faster car sees more thrust) is a controller's to
#: catch, s.
FLOOR_WATCH_S = 0.5


def hovering(values: Mapping[str, Any]) -> ClosedLoop:
    """Lift off (fast ramp) into HOVER; return the loop."""
    sim = CarSim(values)
    sup = Supervisor({**values, 'liftoff_ramp_rpm_per_s': 1500.0}, sim.model)
    loop = ClosedLoop(sup, sim)
    loop.run(0.1)
    sup.levitate(True)
    loop.run(5.0)
    if sup.mode != Mode.HOVER:
        raise RuntimeError(f'the car did not reach HOVER ({sup.mode.name})')
    return loop


def accelerate(values: Mapping[str, Any], seconds: float) -> ClosedLoop:
    """Return a loop hovering, then driven toward :data:`GOAL_M_S` for ``seconds``."""
    loop = hovering(values)
    loop.run(seconds, lambda lp, s: lp.sup.set_twist(lp.t, GOAL_M_S, 0.0))
    return loop


def zero_thrust_rpm(values: Mapping[str, Any], command: np.ndarray, v: float) -> np.ndarray:
    """Return the rpm with every wheel at the mean slip of ``command`` at speed ``v``."""
    radius = float(values.get('edw.slip_radius_m', values['edw.outer_radius_m']))
    plate = plate_rpm(v, radius)
    slip = float(np.mean(np.abs(command - plate)))
    return plate + np.where(FRONT_REAR > 0, -slip, slip)


def stop(values: Mapping[str, Any], seconds: float, floor: bool) -> dict[str, float]:
    """Stop ``seconds`` into the acceleration; return what the car did.

    :param floor: step the rpm to the zero-thrust point and leave them there (the floor);
        else send the supervisor a stop Twist.
    :return: speed (m/s) and the target's acceleration (m/s^2) at the stop, the signed-sum
        change (rpm, floor only) and the largest rise of the speed over the next
        :data:`FLOOR_WATCH_S` (floor) or :data:`WATCH_S`, m/s.
    """
    loop = accelerate(values, seconds)
    sim = loop.sim
    v0 = float(sim.state.velocity_base[0])
    a0 = loop.sup.flight.speed_ref.rate
    speeds, change = [], float('nan')
    if floor:
        goal = zero_thrust_rpm(values, loop.sup.command, v0)
        change = float(goal.sum() - loop.sup.command.sum())
        for _ in range(int(round(FLOOR_WATCH_S / loop.dt))):
            sim.step(sim.dt_s, goal, n_steps=loop.substeps)
            speeds.append(float(sim.state.velocity_base[0]))
    else:
        start = loop.t
        loop.run(WATCH_S, lambda lp, s: lp.sup.set_twist(lp.t, 0.0, 0.0))
        speeds = loop.array(start)['v'].tolist()
    return {'speed': v0, 'accel': a0, 'sum_change': change,
            'rise': max(speeds) - v0}


def table(values: Mapping[str, Any],
          instants: Sequence[float] = INSTANTS) -> list[dict[str, float]]:
    """Return one row per instant: the stop's state, the floor's rise and the supervisor's."""
    rows = []
    for seconds in instants:
        f, s = stop(values, seconds, True), stop(values, seconds, False)
        rows.append({'seconds': seconds, 'speed': f['speed'], 'accel': f['accel'],
                     'sum_change': f['sum_change'], 'floor': f['rise'],
                     'supervisor': s['rise']})
    return rows


def main(argv: Sequence[str] | None = None) -> int:
    """Print the table for a params file."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('config', nargs='?', type=Path,
                        default=Path(__file__).resolve().parents[2] / 'config' /
                        'prototype.yaml')
    args = parser.parse_args(argv)
    values = load_params_file(args.config, 'supervisor')   # the car (/**) and the supervisor
    rows = table(values)
    print(f'stop during 0 -> {GOAL_M_S} m/s ({args.config.name}); rise = largest speed '
          f'after the stop ({FLOOR_WATCH_S} s for the floor, {WATCH_S:.0f} s for the '
          f'supervisor) minus the speed at it')
    print('  into accel  speed m/s  target accel m/s^2  sum change rpm  floor rise m/s  '
          'supervisor rise m/s  floor per rpm (m/s)')
    for r in rows:
        print(f'  {r["seconds"]:9.1f} s {r["speed"]:9.3f} {r["accel"]:19.3f} '
              f'{r["sum_change"]:15.0f} {r["floor"]:15.3f} {r["supervisor"]:20.3f} '
              f'{r["floor"] / r["sum_change"]:20.2e}')
    ratio = [r['floor'] / r['accel'] for r in rows if r['accel'] > 0.05]
    if ratio:
        print(f'floor rise per acceleration at the stop: {min(ratio):.2f}-{max(ratio):.2f} s '
              f'(a rise within 0.02 m/s needs an acceleration below '
              f'{0.02 / max(ratio):.3f} m/s^2 at the stop)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
