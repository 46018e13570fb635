"""The supervisor on the gap estimator's output (noisy, outlier-prone height sensors)."""

import numpy as np
import pytest

from pmeds_ros.control.inputs import GapInput
from pmeds_ros.control.modes import Mode
from pmeds_ros.control.supervisor import Supervisor
from pmeds_ros.estimation.config import EstimatorConfig
from pmeds_ros.estimation.estimator import GapEstimator, RangeReading
from pmeds_ros.flight.harness import ClosedLoop
from pmeds_ros.physics.car import CarSim


def estimated_loop(car_values):
    """Return a closed loop whose supervisor gets its gaps from the estimator, and its feed.

    ``feed(loop, state, speed=None)`` is the loop's ``on_step``: the sensor readings go
    through the estimator, its newest estimate to the supervisor, and ``speed`` as a Twist.
    """
    sim = CarSim(car_values, seed=1)
    sup = Supervisor(car_values, sim.model)
    estimator = GapEstimator(EstimatorConfig.from_params(car_values))
    loop = ClosedLoop(sup, sim)
    loop.feed['gap'] = False

    def feed(lp, state, speed=None):
        readings = sim.read_sensors(lp.t)
        done = []
        for i in range(4):
            done += estimator.add_reading(
                i, RangeReading(float(readings.range_m[i]), lp.t, 0.002, 0.08), lp.t)
        for e in done[-1:]:
            lp.sup.set_gap(lp.t, GapInput(np.array(e.gaps), e.heave, e.heave_rate, e.pitch,
                                          e.pitch_rate, e.roll, e.roll_rate, e.valid))
        if speed is not None:
            lp.sup.set_twist(lp.t, speed, 0.0)

    return loop, feed


def test_fly_on_estimated_gaps(car_values):
    loop, estimated = estimated_loop(car_values)
    sup = loop.sup
    loop.run(0.1, estimated)
    assert sup.levitate(True)[0]
    loop.run(10.0, estimated)
    assert sup.mode == Mode.HOVER and sup.faults == []
    hover = loop.array(loop.t - 2.0)
    start = loop.t
    loop.run(7.0, lambda lp, s: estimated(lp, s, 1.1))
    step = loop.array(start)
    outside = np.flatnonzero(np.abs(step['v'] - 1.1) > 0.055)
    settle = step['t'][outside[-1] + 1] - start
    start = loop.t
    assert sup.levitate(False)[0]
    loop.run(14.0, estimated)
    land = loop.array(start)
    touchdown = np.flatnonzero(land['airborne'] > 0.5)[-1]
    print(f'hover heave peak-peak {np.ptp(hover["heave"]) * 1e3:.3f} mm, command jitter '
          f'{np.std(np.diff(hover["cmd_lf"])):.1f} rpm/step; 1.1 m/s within 5 % after '
          f'{settle:.2f} s; touchdown {land["heave_rate"][touchdown] * 1e3:.1f} mm/s')
    assert np.ptp(hover['heave']) < 0.0003
    assert settle <= 5.0 and step['v'].max() <= 1.1 * 1.05
    assert step['min_gap'].min() >= car_values['car.resting_gap_m'] + 0.002
    assert sup.mode == Mode.IDLE and abs(land['heave_rate'][touchdown]) < 0.02


@pytest.mark.parametrize('speed', [0.5, 1.1])
def test_a_coasting_wheel_does_not_rock_the_car(car_values, speed):
    # Heave damping changes every rpm together.  With one motor coasting, the others' reaction
    # torques no longer cancel front against rear, and damping on the estimated heave rate
    # rocked the car in pitch (28-34 mrad peak to peak) until the wheel was found stuck; the
    # heave ringing it left (2 mm) rode on the touch-down.  Seen since: 8-16 mrad, 1 mm;
    # since the wheel is found in flight by its lag (0.5 s after the fault here, not 0.76):
    # 23 / 26 mrad, one kick of -14 mrad as the descent starts, no sustained rocking; found
    # falling away (0.1 s) with the healthy rear rising against the push: 28 / 21 mrad, the
    # heave ringing 0.8 / 0.7 mm (1.0-1.1 before).  Held higher, that rear rocked it (32-43).
    loop, estimated = estimated_loop(car_values)
    loop.run(0.1, estimated)
    assert loop.sup.levitate(True)[0]
    loop.run(8.0, estimated)
    loop.run(8.0, lambda lp, s: estimated(lp, s, speed))
    start, chassis = loop.t, []

    def watched(lp, state, speed=None):
        chassis.append((lp.t - start, float(state.heave), float(state.pitch)))
        estimated(lp, state, speed)

    loop.sim.set_motor_fault('left_rear', 'failed')
    loop.run(1.0, lambda lp, s: watched(lp, s, speed))
    loop.run(6.0, watched)
    status = loop.sup.status()
    assert status.mode == Mode.FAULT and status.phase == 'landed', status
    t, heave, pitch = np.array(chassis).T
    rocking = np.ptp(pitch[t < 2.0])
    ringing = np.ptp(heave[(t > 0.7) & (t < 1.5)])   # descending, before the last drop
    print(f'pitch {rocking * 1e3:.1f} mrad, heave ringing {ringing * 1e3:.2f} mm peak to peak')
    assert rocking < 0.03 and ringing < 1.5e-3
