"""The supervisor flying the 6-DOF car model (pure Python, no ROS): the paper's manoeuvres.

Physics at 1 kHz, supervisor at 200 Hz, ideal sensing (true gaps, speed, rpm).  One mission
(lift-off, speed step, stop, turns, landing) is flown once per module and each test checks one
phase of it; fault paths fly their own short flights.
"""

import numpy as np
import pytest

from pmeds_ros.control.modes import Mode
from pmeds_ros.control.supervisor import Supervisor
from pmeds_ros.edw.model import equilibrium_gap
from pmeds_ros.flight.harness import ClosedLoop
from pmeds_ros.physics.car import CarSim

RESTING = 0.005


def twist(speed, yaw_rate=0.0):
    """Return an on_step callback that sends a Twist every supervisor step."""
    return lambda loop, state: loop.sup.set_twist(loop.t, speed, yaw_rate)


def fly(car_values, **params):
    sim = CarSim(car_values)
    sup = Supervisor({**car_values, **params}, sim.model)
    return ClosedLoop(sup, sim)


def lift_off(loop, duration=12.0):
    loop.run(0.1)
    assert loop.sup.levitate(True) == (True, 'lifting off')
    loop.run(duration)
    assert loop.sup.mode == Mode.HOVER, loop.sup.status()


@pytest.fixture(scope='module')
def mission(car_values):
    """Fly the whole mission once; return the loop and the start time of each phase."""
    loop = fly(car_values)
    phases = {}
    lift_off(loop)
    phases['step'] = loop.t
    loop.run(8.0, twist(1.1))
    phases['stop'] = loop.t
    loop.run(8.0, twist(0.0))
    phases['cruise'] = loop.t
    loop.run(6.0, twist(0.5))
    phases['turn'] = loop.t
    loop.run(5.0, twist(0.5, 0.5))
    phases['halt'] = loop.t
    loop.run(10.0, twist(0.0))
    phases['spot'] = loop.t
    loop.run(5.0, twist(0.0, 0.5))
    phases['rest'] = loop.t
    loop.run(5.0, twist(0.0))
    phases['land'] = loop.t
    assert loop.sup.levitate(False) == (True, 'landing')
    loop.run(14.0)
    phases['end'] = loop.t
    return loop, phases


def phase(mission, name, until=None):
    loop, phases = mission
    names = list(phases)
    end = phases[names[names.index(name) + 1]] if until is None else until
    log = loop.array(phases[name])
    keep = log['t'] < end - 1e-9
    log = {k: v[keep] for k, v in log.items()}
    log['t'] = log['t'] - phases[name]
    return log


def test_liftoff_reaches_hover_and_settles(mission):
    loop, phases = mission
    log = loop.array()
    hover_at = log['t'][np.argmax(log['mode'] == Mode.HOVER)]
    ramp = log['t'][(log['mode'] == Mode.LIFTOFF)]
    assert 5.0 < ramp[-1] - ramp[0] < 8.0               # 0 -> 3500 rpm S-curve at 600 rpm/s
    after = log['t'] >= hover_at
    heave = log['heave'][after & (log['t'] < phases['step'])]
    t = log['t'][after & (log['t'] < phases['step'])] - hover_at
    final = heave[-1]
    outside = np.flatnonzero(np.abs(heave - final) > 1e-4)
    settle = t[outside[-1]] if outside.size else 0.0
    print(f'hover gap {final * 1e3:.2f} mm; within 0.1 mm {settle:.2f} s after HOVER')
    assert settle <= 3.0
    assert RESTING + 0.005 < final < 0.02               # about the paper's ~7-9 mm rise
    before_step = np.flatnonzero(log['t'] < phases['step'])[-1]
    assert abs(log['cmd_lf'][before_step] + 3500.0) < 20.0


def test_speed_step_to_1_1(mission):
    log = phase(mission, 'step')
    v, t = log['v'], log['t']
    outside = np.flatnonzero(np.abs(v - 1.1) > 0.055)
    settle = t[outside[-1] + 1]
    overshoot = (v.max() - 1.1) / 1.1
    print(f'1.1 m/s within 5 % after {settle:.2f} s, overshoot {overshoot * 100:.1f} %, '
          f'lowest gap {log["min_gap"].min() * 1e3:.2f} mm')
    assert settle <= 5.0
    assert overshoot <= 0.05
    assert log['min_gap'].min() >= RESTING + 0.002
    # Re-synchronised cruise, as the paper's front 3500 / rear 4000 rpm: |rear| > |front|.
    assert abs(log['cmd_lr'][-1]) - abs(log['cmd_lf'][-1]) > 300.0


def test_stop_from_1_1(mission):
    log = phase(mission, 'stop')
    moving = np.flatnonzero(np.abs(log['v']) >= 0.02)
    stopped_at = log['t'][moving[-1] + 1]
    print(f'|v| < 0.02 m/s after {stopped_at:.2f} s; undershoot {log["v"].min():.3f} m/s')
    assert stopped_at <= 6.5
    assert log['min_gap'].min() >= RESTING + 0.002
    assert log['mode'][-1] == Mode.HOVER


def test_turn_left_at_0_5(mission):
    log = phase(mission, 'turn')
    late = log['t'] >= 2.0
    yaw = log['yaw_rate'][late]
    print(f'yaw rate from 2 s: {yaw.min():.3f}..{yaw.max():.3f} rad/s; '
          f'speed {log["v"][late].min():.2f}..{log["v"][late].max():.2f} m/s')
    assert np.all(np.abs(yaw - 0.5) <= 0.05)
    assert log['min_gap'].min() >= RESTING + 0.002


def test_turn_on_the_spot(mission):
    log = phase(mission, 'spot')
    late = log['t'] >= 2.0
    yaw = log['yaw_rate'][late]
    print(f'spot turn yaw rate from 2 s: {yaw.min():.3f}..{yaw.max():.3f} rad/s, '
          f'|v| <= {np.abs(log["v"]).max():.3f} m/s')
    assert np.all(np.abs(yaw - 0.5) <= 0.05)
    assert np.abs(log['v']).max() < 0.1


def test_landing_is_gentle(mission):
    loop, _ = mission
    log = phase(mission, 'land', until=np.inf)
    down = np.flatnonzero(log['airborne'] < 0.5)
    touchdown_rate = log['heave_rate'][down[0] - 1]
    print(f'touchdown {log["t"][down[0]]:.2f} s after the request at '
          f'{touchdown_rate * 1e3:.1f} mm/s (fastest sink {log["heave_rate"].min() * 1e3:.1f})')
    assert abs(touchdown_rate) < 0.02
    assert log['heave_rate'].min() > -0.03
    assert loop.sup.mode == Mode.IDLE and np.all(log['cmd_lf'][-1] == 0.0)


@pytest.mark.parametrize('push_rpm', [2000.0, 1300.0, 900.0])
def test_a_push_in_the_descent_is_not_amplified(car_values, push_rpm):
    """A 0.05 m/s push on the way down is neither amplified nor rung up into the touch-down.

    Between the thrust peak (~780 rpm) and about twice it the speed is unstable open loop and
    poorly held closed loop; with the loop closed down to 1000 rpm and equal rpm below, the
    same push reached 0.14-0.28 m/s, and at 2000 rpm rang up to 0.14 m/s and a 37 mm/s sink.
    Re-synchronised below 1600 rpm the car keeps what it was given; above, the loop takes it
    out.
    """
    loop = fly(car_values, liftoff_ramp_rpm_per_s=1500.0)
    lift_off(loop, 6.0)
    assert loop.sup.levitate(False) == (True, 'landing')
    mass = car_values['car.mass_kg']

    def push_once(loop, state):
        if loop.sup.phase == 'descending' and loop.sup.magnitude.value < push_rpm \
                and not loop.pushed:
            loop.sim.push((mass * 0.05 / 0.1, 0.0), 0.1)
            loop.pushed = True
    loop.pushed = False
    start = loop.t
    loop.run(8.0, push_once)
    log = loop.array(start)
    down = np.flatnonzero(log['airborne'] < 0.5)[0]
    fastest = np.abs(log['v'][:down]).max()
    print(f'pushed at {push_rpm:.0f} rpm: touch-down at {log["v"][down]:+.3f} m/s, '
          f'{log["heave_rate"][down - 1] * 1e3:.1f} mm/s, fastest {fastest:.3f} m/s')
    assert loop.pushed and loop.sup.mode == Mode.IDLE
    assert fastest < 0.08 and abs(log['v'][down]) < 0.08
    assert log['heave_rate'][down - 1] > -0.02


def test_mission_commands_stay_inside_limits(mission):
    loop, _ = mission
    log = loop.array()
    cmds = np.column_stack([log[k] for k in ('cmd_lf', 'cmd_rf', 'cmd_lr', 'cmd_rr')])
    assert np.all(np.isfinite(cmds)) and np.abs(cmds).max() <= 6000.0
    step = np.abs(np.diff(cmds, axis=0)).max()
    assert step <= loop.sup.values['slew_rpm_per_s'] * loop.dt + 1e-6
    counters = loop.sup.status().counters
    assert counters['clamped_nan'] == counters['clamped_inf'] == 0
    assert loop.sup.faults == []


def hover_decay(car_values, amplitude, **params):
    """Return (heave log, time log) after displacing a hovering car by ``amplitude``."""
    loop = fly(car_values, liftoff_ramp_rpm_per_s=1500.0, **params)
    lift_off(loop, 6.0)
    sim = loop.sim
    share = car_values['car.mass_kg'] * 9.81 / 4.0
    rpm = sim.state.wheel_rpm.copy()
    gap = float(np.mean(equilibrium_gap(sim.model, rpm, share)))
    sim.reset(wheel_rpm=rpm, heave=gap + amplitude)
    start = loop.t
    loop.run(3.0)
    log = loop.array(start)
    return log['heave'] - log['heave'][-200:].mean(), log['t'] - start


def test_small_heave_is_damped_with_zeta_0_2(car_values):
    """The open-loop heave is nearly undamped; 0.1 mm must decay like zeta >= 0.2."""
    settle = {}
    for damping in (0.0, 150.0):
        heave, t = hover_decay(car_values, 0.0001, heave_damping_n_s_m=damping)
        outside = np.flatnonzero(np.abs(heave) > 0.00001)
        settle[damping] = t[outside[-1]] if outside.size else 0.0
    print(f'0.1 mm heave to 10 %: bare {settle[0.0]:.2f} s, damped {settle[150.0]:.2f} s')
    # zeta >= 0.2 at ~6.7 Hz decays to 10 % within ln(10) / (zeta omega) = 0.27 s.
    assert settle[150.0] <= 0.3 < 2.0 < settle[0.0]


def test_1_mm_heave_back_within_0_1_mm_in_3_s(car_values):
    """1 mm is beyond what the torque-limited motors can damp linearly; the clipped request
    still removes energy every cycle (about 0.07 mm per cycle at 3500 rpm)."""
    settle = {}
    for damping in (0.0, 150.0):
        heave, t = hover_decay(car_values, 0.001, heave_damping_n_s_m=damping)
        outside = np.flatnonzero(np.abs(heave) > 0.0001)
        settle[damping] = t[outside[-1]] if outside.size else 0.0
    print(f'1 mm heave to 0.1 mm: bare {settle[0.0]:.2f} s (window 3 s), damped '
          f'{settle[150.0]:.2f} s')
    assert settle[150.0] < 2.9 < settle[0.0]
