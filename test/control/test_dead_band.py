"""In flight no command stays where the motor controllers do not regulate the speed.

Below ``vesc.s_pid_min_erpm`` a VESC shorts the phases instead of following a SET_RPM, and a
wheel commanded there drifts under the EDW's drag.  The full-size car's front wheels turn at
the plate rpm less their working slip, so they cross 0 rpm near 5.3 m/s; before this rule
the car went to FAULT cruising at 6 m/s ("left_front rpm far from command", docs/control.md).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pmeds_ros.control.modes import Mode
from pmeds_ros.control.safety import final_clamp, out_of_dead_band
from pmeds_ros.control.supervisor import flight_dead_band_rpm, Supervisor
from pmeds_ros.flight.harness import ClosedLoop
from pmeds_ros.params import load_params_file
from pmeds_ros.physics.car import CarSim

FULL_SIZE = Path(__file__).resolve().parents[2] / 'config' / 'full_size.yaml'
#: The harness log's wheel keys (``ClosedLoop.array``), in the conventions' wheel order.
WHEEL_KEYS = ('lf', 'rf', 'lr', 'rr')


def test_a_wanted_rpm_inside_the_band_waits_at_the_edge_of_its_side():
    assert out_of_dead_band(5.0, 7.5, 1.0, 7.5) == 7.5
    assert out_of_dead_band(-1.0, 7.5, 1.0, 7.5) == 7.5        # within the hysteresis
    assert out_of_dead_band(-2.0, -7.5, 1.0, 7.5) == -7.5


def test_a_wanted_rpm_past_the_hysteresis_jumps_across_the_band():
    assert out_of_dead_band(-2.0, 7.5, 1.0, 7.5) == -7.5
    assert out_of_dead_band(3.0, -7.5, 1.0, 7.5) == 7.5
    assert out_of_dead_band(-9.0, 7.5, 1.0, 7.5) == -8.5       # slew-limited beyond the edge


def test_outside_the_band_the_command_is_only_slew_limited():
    assert out_of_dead_band(30.0, 20.0, 1.0, 7.5) == 21.0
    assert out_of_dead_band(8.0, 7.5, 1.0, 7.5) == 8.0
    assert out_of_dead_band(3.0, 9.0, 1.0, 7.5) == 8.0
    assert out_of_dead_band(3.0, 8.0, 1.0, 7.5) == 7.5         # a step that would enter waits
    assert out_of_dead_band(0.0, 3.0, 1.0, 7.5) == 2.0         # a flight entered in the band


def test_the_final_clamp_keeps_every_wheel_out_of_the_band():
    clamped, wrong = final_clamp(np.array([0.0, -2.5, 2.0, float('nan')]),
                                 np.array([-7.5, 7.5, 7.5, 100.0]), 2000.0, 1.0, 7.5)
    assert clamped.tolist() == [-7.5, -7.5, 7.5, 99.0] and wrong == {'nan'}


def _hovering() -> ClosedLoop:
    """The full-size car lifted off into HOVER (its 60 rpm/s ramp: 8 s)."""
    sim = CarSim(load_params_file(FULL_SIZE, 'physics_sim'))
    sup = Supervisor(load_params_file(FULL_SIZE, 'supervisor'), sim.model)
    loop = ClosedLoop(sup, sim)
    loop.run(0.1)
    assert sup.levitate(True)[0]
    loop.run(8.0)
    assert sup.mode == Mode.HOVER
    return loop


def _cruise(speed: float, seconds: float) -> tuple[Supervisor, dict]:
    loop = _hovering()
    loop.run(seconds, lambda lp, s: lp.sup.set_twist(lp.t, speed, 0.0))
    return loop.sup, loop.array()


@pytest.mark.parametrize('speed, tolerance', [(6.0, 0.01), (5.35, 0.15)])
def test_the_full_size_car_cruises_where_its_front_wheels_stand_still(speed, tolerance):
    """6 m/s: the fronts at +19 rpm, crossed on the way; 5.35 m/s: their wanted rpm near 0,
    where the commands switch sides of the band (a slow swing of the speed, within 0.15)."""
    sup, a = _cruise(speed, 40.0)
    assert sup.status().faults == [] and sup.mode == Mode.DRIVE
    band = flight_dead_band_rpm(sup.p)
    flying = np.isin(a['mode'], (int(Mode.HOVER), int(Mode.DRIVE)))
    commands = np.stack([a[f'cmd_{w}'] for w in WHEEL_KEYS])[:, flying]
    assert np.abs(commands).min() >= band * (1.0 - 1e-9)
    last = a['t'] >= a['t'][-1] - 15.0
    assert np.abs(a['v'][last] - speed).max() <= tolerance


def test_after_a_non_finite_allocation_the_next_goes_on_from_the_command_sent():
    loop = _hovering()
    sup = loop.sup
    step, origins = sup.flight.step, []

    def once_nan(command, *args, **kwargs):
        origins.append(command.copy())
        rpm = step(command, *args, **kwargs)
        return np.full(4, np.nan) if len(origins) == 1 else rpm

    sup.flight.step = once_nan
    start = len(loop.log)
    loop.run(0.02)
    a = loop.array()
    sent = np.array([a[f'cmd_{w}'][start] for w in WHEEL_KEYS])   # NaN: 0 rpm, slewed
    assert np.abs(sent).max() < np.abs(origins[0]).max()
    assert np.array_equal(origins[1], sent)
    assert sup.counters['clamped_nan'] == 1 and sup.faults == []
