"""Motor-controller alarms through the CAN path into the supervisor's FAULT, on the pure cores.

The supervisor flies the car model (as in ``test_closed_loop_faults.py``); its measured rpm do
not come from the model directly but as the VESCs send them: STATUS frames at 50 Hz and
STATUS_4 / STATUS_5 at 5 Hz, encoded by the codec from the car's wheel speeds and the
controllers' surroundings, decoded by the motor driver's core, which also gets every command
(and ticks at 100 Hz).  The driver's alarms reach the supervisor two ways, as through the
nodes: on ``wheel_rpm/measured`` (a controller in alarm is measured NaN, a stopped motor shows
its real speed) and, with their reasons, as the ``alarm`` values of its ``diagnostics`` entries
(``alarms_by_wheel``), which the driver publishes as soon as an alarm starts.
"""

import numpy as np
import pytest

from pmeds_ros.can import vesc
from pmeds_ros.can.driver import MotorDriverCore
from pmeds_ros.can.health import alarm_text, alarms_by_wheel, controller_health, ERROR
from pmeds_ros.can.bus import BusStats
from pmeds_ros.control.modes import Mode
from pmeds_ros.control.supervisor import MOTOR_ALARM_HOLD_S, Supervisor
from pmeds_ros.flight.harness import ClosedLoop, QuasiStaticCar
from pmeds_ros.physics.car import CarSim


class CanPathLoop(ClosedLoop):
    """ClosedLoop with the wheel rpm heard through STATUS frames and the driver core."""

    def __init__(self, sup, sim):
        super().__init__(sup, sim)
        self.feed['rpm'] = False
        self.driver = MotorDriverCore.from_params({})
        self.driver.start(0.0)
        self.v_in = [24.0] * 4
        self.temp_fet = [35.0] * 4
        self.temp_motor = [40.0] * 4
        self.steps = 0

    def sense(self):
        s = super().sense()
        t, d = self.t, self.driver
        if self.steps % 4 == 0:                                  # STATUS at 50 Hz
            for motor, rpm in zip(d.motors, s.wheel_rpm):
                d.handle_frame(vesc.encode_status(motor.controller_id, motor.erpm(rpm), 5.0,
                                                  0.4), t)
        if self.steps % 40 == 0:                                 # STATUS_4 / 5 at 5 Hz
            for i, motor in enumerate(d.motors):
                d.handle_frame(vesc.encode_status_4(motor.controller_id, self.temp_fet[i],
                                                    self.temp_motor[i], 1.0), t)
                d.handle_frame(vesc.encode_status_5(motor.controller_id, 0, self.v_in[i]), t)
        if self.steps % 2 == 0:                                  # the driver at 100 Hz
            if self.sup.mode != Mode.IDLE:
                d.command(self.sup.command, t)
            d.tick(t)
            # what the supervisor node takes from the driver's diagnostics entries
            entries = [{'wheel': m.wheel, 'alarm': alarm_text(r)}
                       for m, r in zip(d.motors, d.alarm_reasons())]
            self.sup.set_motor_alarms(t, alarms_by_wheel(entries))
        self.steps += 1
        self.sup.set_measured_rpm(t, d.measured_rpm(t))
        return s


def hovering(car_values, **params):
    sim = CarSim(car_values)
    sup = Supervisor({**car_values, 'liftoff_ramp_rpm_per_s': 1500.0, **params}, sim.model)
    loop = CanPathLoop(sup, sim)
    loop.run(0.1)
    assert sup.levitate(True)[0]
    loop.run(5.0)
    assert sup.mode == Mode.HOVER, sup.status()
    return loop


def lands(loop, wheel, reason, duration=15.0):
    """Fly on after the fault; check the FAULT naming the wheel and why, a controlled landing."""
    start = loop.t
    loop.run(duration)
    log = loop.array(start)
    status = loop.sup.status()
    assert status.mode == Mode.FAULT and status.phase == 'landed', status
    # the driver's alarm with its reason, and the supervisor's own check of the wheel
    assert len(status.faults) == 2 and f'{wheel} rpm far from command' in status.faults
    assert any(f.startswith(f'{wheel} motor controller alarm: {reason}')
               for f in status.faults), status.faults
    faulted = log['t'][np.flatnonzero(log['mode'] == Mode.FAULT)[0]] - start
    cmds = np.column_stack([log[k] for k in ('cmd_lf', 'cmd_rf', 'cmd_lr', 'cmd_rr')])
    assert np.all(np.isfinite(cmds)) and np.all(cmds[-1] == 0.0)
    airborne = np.flatnonzero(log['airborne'] > 0.5)
    down = airborne[-1] + 1
    print(f'FAULT {faulted:.2f} s after the fault, landed at {log["t"][down] - start:.2f} s, '
          f'sink {-log["heave_rate"].min():.3f} m/s, drift {abs(log["v"]).max():.3f} m/s')
    assert log['heave_rate'].min() > -0.1, 'hard landing'
    # From hover: a stuck rear wheel rolls the car on a little (docs/faults.md), then it stops.
    assert abs(log['v']).max() < 0.2 and abs(log['v'][-1]) < 0.01
    return faulted


@pytest.mark.parametrize('setting, value, reason', [
    ('v_in', 10.0, 'input voltage 10.0 V below 18.0 V'),
    ('temp_fet', 90.0, 'FET 90.0 C above 85.0 C'),
])
def test_a_controller_in_alarm_ends_in_the_named_fault_and_a_landing(car_values, setting, value,
                                                                     reason):
    loop = hovering(car_values)
    getattr(loop, setting)[1] = value                      # the right front controller
    faulted = lands(loop, 'right_front', reason)
    # Heard at the next STATUS_4/5 (5 Hz): the alarm is the FAULT, before the rpm check's
    # rpm_error_time_s (0.2 s) would have found the NaN wheel.
    assert faulted < 0.2 + 0.02
    assert loop.sup.faults[0] == f'right_front motor controller alarm: {reason}'
    items = controller_health(loop.driver, BusStats(state='active'), loop.t)
    assert items[1].level == ERROR and reason in items[1].message
    assert 'right_front' in items[1].name
    # Cleared while still in alarm, a new lift-off faults on the same wheel at once.
    assert loop.sup.levitate(False) == (True, 'cleared: IDLE')
    assert loop.sup.levitate(True)[0]
    loop.run(0.5)
    assert loop.sup.mode == Mode.FAULT and loop.sup.faults[0] == \
        f'right_front motor controller alarm: {reason}'
    loop.run(5.0)
    # Back in range, cleared, it flies again.
    getattr(loop, setting)[1] = 24.0 if setting == 'v_in' else 35.0
    loop.run(0.5)
    assert loop.sup.levitate(False) == (True, 'cleared: IDLE')
    assert loop.sup.levitate(True)[0]
    loop.run(5.0)
    assert loop.sup.mode == Mode.HOVER


def test_a_motor_that_stops_while_status_continues_ends_in_the_named_fault(car_values):
    # The driver's alarm path: with the supervisor's own in-flight lag checks on, the
    # supervisor finds the wheel first (next test) and follows it down, so the driver's
    # set-point never stays alarm.rpm_error_max from the wheel.
    loop = hovering(car_values, rpm_lag_max=10000.0, rpm_fall_max=10000.0)
    loop.sim.set_motor_fault('left_rear', 'failed')        # no torque; STATUS still coming
    lands(loop, 'left_rear', 'not following its command while STATUS comes: measured')
    # STATUS kept coming from all four; the driver named the stopped wheel on diagnostics.
    assert all(ws.status_count > 500 for ws in loop.driver.wheel_status)
    assert loop.driver.alarms.raised == 1
    assert loop.driver.alarms.raised_wheels == [2]


def test_a_motor_that_stops_is_found_by_the_supervisor_before_the_driver(car_values):
    loop = hovering(car_values)
    start = loop.t
    loop.sim.set_motor_fault('left_rear', 'failed')
    loop.run(1.0)
    log = loop.array(start)
    faulted = log['t'][np.flatnonzero(log['mode'] == Mode.FAULT)[0]] - start
    print(f'FAULT {faulted:.3f} s after the motor stopped')
    assert faulted <= 0.15 and loop.sup.faults == ['left_rear rpm far from command']
    loop.run(15.0)
    assert loop.sup.status().phase == 'landed' and loop.driver.alarms.raised == 0


def test_an_alarm_is_a_fault_naming_the_wheel_once_while_spinning(car_values, edw_model):
    """The supervisor core alone: alarms as the node hands them over from diagnostics."""
    car = QuasiStaticCar(Supervisor(car_values, edw_model), edw_model, car_values)
    sup = car.sup
    car.step(0.0)
    sup.set_motor_alarms(0.0, ['', 'input voltage 10.0 V below 18.0 V', '', ''])
    assert car.step(0.005)[1].mode == Mode.IDLE and sup.faults == []   # not spinning: no FAULT
    with pytest.raises(ValueError, match='one alarm text per wheel'):
        sup.set_motor_alarms(0.01, ['FET 90.0 C above 85.0 C'])
    sup.set_motor_alarms(0.01, [''] * 4)
    assert sup.levitate(True)[0]
    t, _, statuses = car.run(0.01, 12.0)
    assert statuses[-1].mode == Mode.HOVER
    # The figures move (the FET heats on): one fault per wheel, as first named.
    for i, temp in enumerate((90.0, 91.5, 93.0)):
        sup.set_motor_alarms(t, ['', '', f'FET {temp:.1f} C above 85.0 C', ''])
        t, _, statuses = car.run(t, 0.05)
        assert statuses[-1].mode == Mode.FAULT
    assert sup.faults == ['left_rear motor controller alarm: FET 90.0 C above 85.0 C']
    t, _, statuses = car.run(t, 15.0)
    assert statuses[-1].phase == 'landed'        # the stand-in's wheels follow: rpm check quiet
    assert sup.levitate(False) == (True, 'cleared: IDLE')
    # Not heard again for MOTOR_ALARM_HOLD_S (the driver gone, its last word an alarm):
    # no longer a fault; the rpm checks stand guard.
    t += MOTOR_ALARM_HOLD_S + 0.01
    car.step(t)
    assert sup.levitate(True)[0]
    t, _, statuses = car.run(t, 1.0)
    assert all(s.mode == Mode.LIFTOFF for s in statuses) and sup.faults == []
