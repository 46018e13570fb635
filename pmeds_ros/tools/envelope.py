"""Print the speed x yaw-rate envelope a car holds at its working rpm, from its force model.

A steady turn at forward speed v and yaw rate w (base_link, REP-103) needs, besides the lift
of hover:

- a lateral force m w v: the EDWs give it only from sideways slip, so the car slides at
  v_y until the four wheels' lateral forces carry it (``lateral_n`` of the force model at each
  wheel's plate-relative speed v - w y, v_y + w x);
- a forward thrust -m w v_y to keep v while the car slides (base_link: dv_x/dt = F_x / m +
  w v_y);
- a thrust difference left/right whose yaw moment cancels that of the lateral forces.

For each yaw rate the tool bisects the largest v for which the supervisor's own allocation
(:func:`pmeds_ros.control.allocation.allocate`, rpm within ``rpm_max`` and the lift margin,
no slew limit) delivers that wrench, and prints it with v w^2, which the slide makes about
constant (m^2 w^2 v / k_lateral <= the thrust); the smallest v w^2 is the value for the
supervisor's ``envelope_speed_yaw2_m_s3``::

    python -m pmeds_ros.tools.envelope                         # config/prototype.yaml
    python -m pmeds_ros.tools.envelope config/full_size.yaml
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from pmeds_ros.control.allocation import allocate
from pmeds_ros.control.force_model import DERIVATIVE_STEP_RPM
from pmeds_ros.control.supervisor import Supervisor
from pmeds_ros.conventions import hover_rpm, plate_rpm, FRONT_REAR
from pmeds_ros.edw.model import equilibrium_gap
from pmeds_ros.params import load_params_file
from pmeds_ros.physics.car_specs import weight_share_n

#: Yaw rates the envelope is printed at, as shares of the largest target yaw rate.
YAW_SHARES = (0.1, 0.2, 0.3, 0.5, 0.7, 1.0)
#: A turn is held when the allocation delivers thrust and yaw moment within this share of the
#: weight (N; N m per m of wheelbase) and lift within twice it (the gaps settle a little
#: lower); pitch and roll are left to the passive EDS stiffness, as in flight.
TOLERANCE = 1e-2
#: Rows slower than this share of ``max_speed_m_s`` do not count toward the recommended
#: ``envelope_speed_yaw2_m_s3``.
MIN_SPEED_SHARE = 0.05


def steady_turn(sup: Supervisor, v: float, w: float, iterations: int = 40) -> dict[str, Any]:
    """Return the steady turn at (v, w): rpm, sideslip, thrust, and whether it is held.

    :param sup: a supervisor core (its parameters, force model and flight controller).
    :param v: forward speed, m/s.
    :param w: yaw rate, rad/s.
    """
    f, p, model = sup.flight, sup.p, sup.model
    x, y = f.positions[:, 0], f.positions[:, 1]
    share = weight_share_n(sup.values)
    gap = np.full(4, float(equilibrium_gap(model, p.working_rpm, share)))
    mass = p.car.mass_kg
    u = v - w * y
    rpm = hover_rpm(p.working_rpm) + plate_rpm(u, f.slip_radius)
    plate = plate_rpm(u, f.slip_radius)
    lo = np.where(FRONT_REAR > 0, -p.rpm_max, plate + f.min_slip)
    hi = np.where(FRONT_REAR > 0, plate - f.min_slip, p.rpm_max)
    weight = 4 * share
    v_y = 0.0
    residual = np.zeros(5)
    for _ in range(iterations):
        lateral = v_y + w * x
        h = DERIVATIVE_STEP_RPM
        forces = model.forces(np.concatenate((rpm - h, rpm + h, rpm)), np.tile(u, 3),
                              np.tile(lateral, 3), np.tile(gap, 3))
        lift = np.asarray(forces.lift_n).reshape(3, 4)
        thrust = np.asarray(forces.thrust_n).reshape(3, 4)
        f_y = np.asarray(forces.lateral_n).reshape(3, 4)[2]
        # Lateral balance: the slide grows until the wheels carry m w v (k from the model).
        k = -float(np.sum(model.forces(rpm, u, lateral + 0.01, gap).lateral_n) - f_y.sum()) / 0.01
        if k > 0.0:
            v_y += (f_y.sum() - mass * w * v) / k
        wanted = np.array([weight, -mass * w * v_y, -float(np.sum(x * f_y)), 0.0, 0.0])
        jac = f.lift_map * (lift[1] - lift[0]) / (2 * h) + \
            f.thrust_map * (thrust[1] - thrust[0]) / (2 * h)
        f_lin = f.lift_map @ lift[2] + f.thrust_map @ thrust[2]
        result = allocate(f_lin, jac, wanted, f.weights, rpm, rpm, p.regularisation_per_rpm,
                          lo, hi)
        rpm = result.rpm
        residual = result.residual
    scale = np.array([2.0 * weight, weight, weight * p.car.wheelbase_m])
    held = bool(np.all(np.abs(residual[:3]) <= TOLERANCE * scale))
    return {'rpm': rpm, 'v_y': v_y, 'thrust': -mass * w * v_y, 'held': held,
            'residual': residual}


def _largest(held: Callable[[float], bool], top: float, steps: int) -> float:
    """Return the largest value in [0, ``top``] for which ``held`` (bisection)."""
    if held(top):
        return top
    lo, hi = 0.0, top
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        if held(mid):
            lo = mid
        else:
            hi = mid
    return lo


def max_speed(sup: Supervisor, w: float, v_max: float, steps: int = 14) -> float:
    """Return the largest forward speed (to ``v_max``) held in a steady turn at ``w``."""
    return _largest(lambda v: steady_turn(sup, v, w)['held'], v_max, steps)


def max_yaw_rate(sup: Supervisor, w_max: float, steps: int = 12) -> float:
    """Return the largest yaw rate (to ``w_max``) held turning on the spot."""
    return _largest(lambda w: steady_turn(sup, 0.0, w)['held'], w_max, steps)


def envelope(sup: Supervisor) -> list[tuple[float, float, float]]:
    """Return (yaw rate, largest speed, speed x yaw rate^2) rows of a supervisor's car."""
    p = sup.p
    rows = []
    for share in YAW_SHARES:
        w = share * p.max_yaw_rate_rad_s
        v = max_speed(sup, w, p.max_speed_m_s)
        rows.append((w, v, v * w * w))
    return rows


def main(argv: Sequence[str] | None = None) -> int:
    """Print the envelope of a params file's car."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('config', nargs='?', default=str(
        Path(__file__).resolve().parents[2] / 'config' / 'prototype.yaml'))
    args = parser.parse_args(argv)
    values = load_params_file(args.config, 'supervisor')     # the supervisor's own view
    sup = Supervisor(values)
    p = sup.p
    rows = envelope(sup)
    print(f'{args.config}: working rpm {p.working_rpm:.0f}, mass {p.car.mass_kg} kg, '
          f'max speed {p.max_speed_m_s} m/s, max yaw rate {p.max_yaw_rate_rad_s} rad/s')
    print('yaw rate (rad/s)  largest steady speed (m/s)  speed x yaw^2 (m/s^3)')
    for w, v, c in rows:
        print(f'{w:16.2f}  {v:26.3f}  {c:21.3f}')
    spot = max_yaw_rate(sup, p.max_yaw_rate_rad_s)
    if spot < p.max_yaw_rate_rad_s:
        print(f'turning on the spot held up to {spot:.3f} rad/s (below max_yaw_rate_rad_s '
              f'{p.max_yaw_rate_rad_s})')
    # (a turn held only at a crawl is the yaw rate's own limit, not the slide's)
    limited = [c for _, v, c in rows if MIN_SPEED_SHARE * p.max_speed_m_s <= v < p.max_speed_m_s]
    if limited:
        print(f'envelope_speed_yaw2_m_s3: {min(limited):.3f} (in force: '
              f'{p.envelope_speed_yaw2_m_s3})')
    else:
        print('not thrust-limited up to max_speed_m_s at max_yaw_rate_rad_s')
    return 0


if __name__ == '__main__':
    sys.exit(main())
