"""Driving at the thrust limit (issue 17): a lowered target never speeds the car up.

The supervisor flies the car model (:class:`pmeds_ros.flight.harness.ClosedLoop`).  A Twist
that lowers |target speed| must not be followed by a car faster than it was at that moment
or than the new target (+0.02 m/s), from any state Twists inside the limits reach; a
hypothesis search over Twist sequences looks for the worst case.
"""

import numpy as np
import pytest
from hypothesis import (example, given, HealthCheck, Phase, settings, strategies as st,
                        target)

from pmeds_ros.control.modes import Mode
from pmeds_ros.control.supervisor import SPEED_LIMITED_TURNING, Supervisor, YAW_LIMITED
from pmeds_ros.flight.harness import ClosedLoop
from pmeds_ros.physics.car import CarSim
from pmeds_ros.tools import stop_floor

#: How much faster than at a speed-lowering Twist (or than its target) the car may go, m/s.
TOLERANCE = 0.02


def hovering(car_values, **params):
    """Lift off (fast ramp) into HOVER; return the loop."""
    sim = CarSim(car_values)
    sup = Supervisor({**car_values, 'liftoff_ramp_rpm_per_s': 1500.0, **params}, sim.model)
    loop = ClosedLoop(sup, sim)
    loop.run(0.1)
    assert sup.levitate(True)[0]
    loop.run(5.0)
    assert sup.mode == Mode.HOVER
    return loop


def fly_twists(loop, segments):
    """Hold each (speed, yaw rate, seconds) Twist in turn (sent every step); return the log
    of each segment (dicts of arrays, from its start)."""
    logs = []
    for speed, yaw_rate, duration in segments:
        start = loop.t
        loop.run(duration, lambda lp, s, v=speed, w=yaw_rate: lp.sup.set_twist(lp.t, v, w))
        logs.append(loop.array(start))
    return logs


def settled(log):
    """Return whether the speed target stood still over the last second of ``log`` and the
    car kept within 0.01 m/s of it."""
    late = log['t'] >= log['t'][-1] - 1.0
    target_speed = log['target_speed'][late]
    return bool(late.any() and np.ptp(target_speed) < 0.005
                and np.all(np.abs(log['v'][late] - target_speed) < 0.01))


def excess_after_lowering(segments, logs, steady_only=False):
    """Return the worst excess of |v| over its bound after a speed-lowering Twist, m/s.

    The bound of a segment whose Twist lowers |target speed|: the larger of |v| at its
    start and its own |target|, plus :data:`TOLERANCE` (negative: inside it).

    :param steady_only: judge only Twists that find the car's speed target settled (not in
        the middle of an acceleration or a braking).
    """
    worst = -1.0                    # no speed-lowering Twist judged
    for (before, now, log, last) in zip(segments, segments[1:], logs[1:], logs):
        if abs(now[0]) >= abs(before[0]):
            continue
        if steady_only and last is not None and not settled(last):
            continue
        bound = max(abs(log['v'][0]), abs(now[0])) + TOLERANCE
        worst = max(worst, float(np.abs(log['v']).max() - bound))
    return worst


def test_turn_then_stop_stops_within_6_5_s_never_faster(car_values):
    """The issue's teleop case: 0.5 m/s, then 0.5 m/s with 1 rad/s, then stop."""
    loop = hovering(car_values)
    fwd, turn, stop = fly_twists(loop, [(0.5, 0.0, 5.0), (0.5, 1.0, 6.0), (0.0, 0.0, 8.0)])
    late = turn['t'] >= turn['t'][0] + 4.0
    v_turn, w_turn = turn['v'][late], turn['yaw_rate'][late]
    print(f'turning: {v_turn.min():.3f}..{v_turn.max():.3f} m/s at '
          f'{w_turn.min():.3f}..{w_turn.max():.3f} rad/s')
    # Inside the envelope: speed cut to what the thrust holds, the yaw rate met.
    assert np.all(np.abs(w_turn - 1.0) <= 0.06)
    assert np.all(v_turn > 0.15)
    v0 = stop['v'][0]
    moving = np.flatnonzero(np.abs(stop['v']) >= 0.02)
    stopped_after = stop['t'][moving[-1] + 1] - stop['t'][0] if moving.size else 0.0
    print(f'stop from {v0:.3f} m/s: fastest {np.abs(stop["v"]).max():.3f} m/s, '
          f'|v| < 0.02 m/s after {stopped_after:.2f} s')
    assert np.abs(stop['v']).max() <= abs(v0) + TOLERANCE
    assert stopped_after <= 6.5
    assert loop.sup.mode == Mode.HOVER and loop.sup.faults == []


def test_a_target_outside_the_envelope_is_reported_not_chased(car_values):
    loop = hovering(car_values)
    turns = []
    loop.run(3.0, lambda lp, s: (lp.sup.set_twist(lp.t, 0.5, 1.0),
                                 turns.append(lp.sup.status())))
    status = turns[-1]
    assert status.limits == [SPEED_LIMITED_TURNING]
    # The speed target is shaped inside the envelope (not left at 0.5 to wind up on).
    assert status.target_speed < 0.25 and status.goal_speed == 0.5
    assert abs(loop.sup.flight.speed_loop.integral) < 0.1
    after, = fly_twists(loop, [(0.5, 0.0, 8.0)])
    assert loop.sup.status().limits == []
    # Reachable again: met.  The car still slides sideways from the turn (the EDWs hold
    # little laterally), and the yaw rate's swing past zero turns some of that slide into
    # forward speed: up to 0.57 m/s (0.79 m/s before, with the speed integral wound up).
    print(f'after the turn: {after["v"].min():.3f}..{after["v"].max():.3f} m/s, at the end '
          f'{after["v"][-1]:.3f} m/s')
    assert after['v'].max() < 0.5 + 0.1
    assert np.all(np.abs(after['v'][after['t'] >= after['t'][0] + 6.0] - 0.5) < 0.02)


def test_a_turn_asked_too_fast_waits_for_the_braking(car_values):
    """2 m/s, then 1 rad/s: the yaw rate grows along the envelope as the car slows, so the
    car brakes before it slides (turned at once it slid at up to 1.80 m/s, now 1.28)."""
    loop = hovering(car_values)
    fly_twists(loop, [(2.0, 0.0, 8.0)])
    slide, limits = [], []
    loop.run(14.0, lambda lp, s: (lp.sup.set_twist(lp.t, 2.0, 1.0),
                                  slide.append(lp.sim.state.velocity_base[1]),
                                  limits.append(tuple(lp.sup.limits))))
    late = loop.array(loop.t - 2.0)
    print(f'largest slide {np.abs(slide).max():.3f} m/s; last 2 s '
          f'{late["yaw_rate"].min():.3f}..{late["yaw_rate"].max():.3f} rad/s')
    assert YAW_LIMITED in limits[20]                       # 0.1 s in: the yaw rate waits
    assert np.abs(slide).max() < 1.4
    # met, but for a slow yaw / slide swing of about 0.1 rad/s that either way leaves
    assert np.all(np.abs(late['yaw_rate'] - 1.0) <= 0.15)
    assert loop.sup.mode == Mode.DRIVE and loop.sup.faults == []


def test_forward_backward_and_spot_turn_keep_their_accuracy(car_values):
    loop = hovering(car_values)
    logs = fly_twists(loop, [(0.5, 0.0, 10.0), (0.0, 0.0, 5.0), (-0.5, 0.0, 10.0),
                             (0.0, 0.0, 5.0), (0.0, 1.0, 6.0)])
    for log, goal in ((logs[0], 0.5), (logs[2], -0.5)):
        v = log['v'][log['t'] >= log['t'][0] + 6.0]
        print(f'{goal:+.1f} m/s: {v.min():.4f}..{v.max():.4f}')
        # 0.5000..0.5042 and -0.5035..-0.5000 (before: the same and -0.5038..-0.5000).
        assert np.all(np.abs(v - goal) <= 0.01 * abs(goal))
    spot = logs[4]
    late = spot['t'] >= spot['t'][0] + 4.0
    print(f'spot turn {spot["yaw_rate"][late].min():.3f}..{spot["yaw_rate"][late].max():.3f} '
          f'rad/s, |v| <= {np.abs(spot["v"][late]).max():.4f} m/s')
    # 0.989..0.996 rad/s, |v| <= 0.0004 m/s (before: 0.989..0.999, 0.0007).
    assert np.all(np.abs(spot['yaw_rate'][late] - 1.0) <= 0.012)
    assert np.abs(spot['v'][late]).max() < 0.013


SPEEDS = st.one_of(st.sampled_from([0.0, 0.5, -0.5, 1.1, 2.0, -2.0]),
                   st.floats(-2.0, 2.0).map(lambda x: round(x, 2)))
YAW_RATES = st.one_of(st.sampled_from([0.0, 1.0, -1.0, 0.5]),
                      st.floats(-1.0, 1.0).map(lambda x: round(x, 2)))
WORST: dict = {}


def search(loop_values, segments, name, allowed, steady_only=False):
    """Fly ``segments`` then a stop; record and return the excess (see the module doc)."""
    loop = hovering(loop_values)
    flown = segments + [(0.0, 0.0, 3.0)]
    logs = fly_twists(loop, flown)
    excess = excess_after_lowering([(0.0, 0.0, 0.0)] + flown, [None] + logs, steady_only)
    target(excess, label=f'{name}: excess over the bound, m/s')
    if excess > WORST.get(name, (-np.inf,))[0]:
        WORST[name] = (excess, segments)
    assert excess <= allowed, f'{excess:.3f} m/s faster than allowed after {segments}'
    assert loop.sup.faults == []
    return excess


#: From a settled target the issue's bound itself (+0.02 m/s) holds: the search's worst case
#: was -0.0014 m/s (inside it), 2 m/s lowered to 1.1 m/s.
STEADY_ALLOWED = 0.0


@settings(max_examples=60, deadline=None, derandomize=True, database=None,
          phases=[Phase.explicit, Phase.generate, Phase.target],
          suppress_health_check=[HealthCheck.too_slow])
@given(segments=st.lists(st.tuples(SPEEDS, YAW_RATES, st.sampled_from([3.0, 4.0])),
                         min_size=1, max_size=3))
@example(segments=[(0.5, 0.0, 3.0), (0.5, 1.0, 3.0)])
@example(segments=[(2.0, 0.0, 3.0), (2.0, 1.0, 3.0), (0.0, -1.0, 3.0)])
@example(segments=[(-2.0, -0.3, 4.0), (1.1, 1.0, 3.0)])
def test_search_from_steady_driving_a_lowered_target_never_speeds_the_car_up(car_values,
                                                                             segments):
    """Twists held 3-4 s, judged where the speed target had settled: cruising or turning."""
    search(car_values, segments, 'steady', STEADY_ALLOWED, steady_only=True)


#: Mid-acceleration a stop still lets the car gain up to this over the bound (m/s; the search
#: found +0.220 m/s, a stop 1.5 s into an acceleration toward 1.8 m/s from 0.4 m/s after a
#: turn; with no thrust hold +0.21 m/s, a stop 1 s into 0 -> 1.1 m/s, now +0.17; before
#: issue 17: +0.29): removing the thrust pitches the chassis through the rotors' momentum and
#: the pitched car's gaps thrust it on, whatever the controller does (the floor below;
#: docs/control.md).  A bound of what holds, not the issue's +0.02 m/s.
TRANSIENT_ALLOWED = 0.25


@settings(max_examples=60, deadline=None, derandomize=True, database=None,
          phases=[Phase.explicit, Phase.generate, Phase.target],
          suppress_health_check=[HealthCheck.too_slow])
@given(segments=st.lists(st.tuples(SPEEDS, YAW_RATES, st.sampled_from([0.3, 0.8, 1.5, 3.0])),
                         min_size=1, max_size=4))
@example(segments=[(1.1, 0.0, 1.0)])
@example(segments=[(0.0, 0.0, 0.3), (0.5, 0.0, 0.3)])
@example(segments=[(-0.44, -1.0, 0.3), (0.5, 0.11, 0.8), (0.5, 0.0, 0.3), (0.0, 0.5, 0.8)])
def test_search_mid_manoeuvre_a_lowered_target_is_bounded(car_values, segments):
    """Any Twist sequence, stops in the middle of an acceleration or a turn included."""
    search(car_values, segments, 'transient', TRANSIENT_ALLOWED)


@pytest.fixture(scope='module', autouse=True)
def report_worst():
    """Print the worst case each search found, at the end of the module."""
    yield
    for name, (excess, segments) in WORST.items():
        print(f'\nworst case of the {name} search: {excess:+.4f} m/s over the bound after '
              f'{segments}')


def test_a_stop_mid_acceleration_gains_little_more_than_the_floor(car_values):
    """1 s into 0 -> 1.1 m/s (0.4 m/s^2 asked): even the four rpm stepped at once to zero
    thrust let the car gain 0.16 m/s (the rotors' momentum pitches it, the pitched gaps thrust
    it on: :mod:`pmeds_ros.tools.stop_floor`), so the issue's +0.02 m/s is out of any
    controller's reach at that acceleration; the supervisor's stop gains 0.19 m/s (0.235
    without the thrust hold, ``stop_hold_s`` 0)."""
    floor = stop_floor.stop(car_values, 1.0, floor=True)
    held = stop_floor.stop(car_values, 1.0, floor=False)
    print(f"stop 1 s into the acceleration at {floor['speed']:.3f} m/s: floor "
          f"+{floor['rise']:.3f} m/s ({floor['sum_change']:.0f} rpm of signed sum), "
          f"supervisor +{held['rise']:.3f} m/s")
    assert floor['rise'] > 0.1
    assert held['rise'] <= floor['rise'] + 0.04
