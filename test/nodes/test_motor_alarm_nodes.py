"""Motor-controller alarms through the nodes: emulated VESCs -> motor_driver -> supervisor.

motor_driver runs four emulated VESCs (the firmware model) on a virtual bus, the supervisor
commands it over ``wheel_rpm/command`` and hears ``wheel_rpm/measured`` and the driver's
``diagnostics``; a probe plays the rest of the car (a level gap that rises with the measured
rpm, the car at rest).  Each fault is set on an emulated VESC while the car hovers, as
``emulate.*`` parameters at run time: it must end in a FAULT naming the wheel and the reason,
and a controlled landing (finite, slew-limited commands down to 0 rpm).  Wall clock: the
driver's timing is the steady clock's anyway.
"""

from __future__ import annotations

import math
import time
import uuid
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from nav_msgs.msg import Odometry
import numpy as np
from pmeds_msgs.msg import GapState, SupervisorStatus, WheelRpm
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_srvs.srv import SetBool

from pmeds_ros.conventions import WHEELS
from pmeds_ros.nodes.common import COMMAND_QOS, LATCHED_QOS, stamp_s
from pmeds_ros.nodes.motor_driver import MotorDriver
from pmeds_ros.nodes.supervisor import SupervisorNode

CONFIG = Path(__file__).resolve().parents[2] / 'config' / 'prototype.yaml'
RESTING_GAP = 0.005
SLEW = 4000.0            # rpm/s, the prototype's slew_rpm_per_s


class Graph:
    """motor_driver with emulated VESCs, the supervisor, and a probe for the rest."""

    def __init__(self, ctx) -> None:
        # 60 A: the firmware's default motor follows the default ramp on the bench rotor
        # (at the wheels' 20 A it lags behind it, test_motor_driver.py).
        driver = {'interface': 'virtual', 'channel': f'alarm-{uuid.uuid4().hex[:8]}',
                  'emulate_controllers': True,
                  **{f'wheels.{w}.current_limit': 60.0 for w in WHEELS}}
        self.driver = MotorDriver(context=ctx, parameter_overrides=[
            Parameter(k, value=v) for k, v in driver.items()])
        # The prototype's own lift-off ramp (600 rpm/s): the emulated VESCs run the firmware's
        # 1 kHz loop in Python, and on a loaded machine they fall behind a faster ramp by
        # more than the supervisor's 400 rpm (it faults on that, rightly).  Inputs may be 1 s
        # old: one executor spins three nodes here, and on a shared 2-core machine under
        # nice it stalls past the prototype's 0.25 s (the stale-input FAULT, another test's).
        # (100 Hz: half the prototype's step rate, less for the one executor to do.)
        stale_ok = [Parameter(name, value=1.0)
                    for name in ('gap_timeout_s', 'odom_timeout_s', 'rpm_timeout_s')]
        stale_ok.append(Parameter('rate_hz', value=100.0))
        # The driver's alarms are what is tested here: the supervisor's own in-flight lag
        # checks (which would find a stopped motor first, and on this loaded one-executor
        # graph could find an emulation that falls behind) are tested in process and
        # through the simulator's graph (test/faults).
        stale_ok += [Parameter(name, value=10000.0) for name in ('rpm_lag_max', 'rpm_fall_max')]
        self.supervisor = SupervisorNode(
            context=ctx, parameter_overrides=stale_ok,
            cli_args=['--ros-args', '--params-file', str(CONFIG)])
        p = self.probe = Node('alarm_probe', context=ctx)
        self.gap_pub = p.create_publisher(GapState, 'gap', COMMAND_QOS)
        self.odom_pub = p.create_publisher(Odometry, 'odom', COMMAND_QOS)
        self.measured: list[WheelRpm] = []
        self.commands: list[WheelRpm] = []
        self.statuses: list[SupervisorStatus] = []
        self.diagnostics: list[DiagnosticArray] = []
        p.create_subscription(WheelRpm, 'wheel_rpm/measured', self.measured.append, COMMAND_QOS)
        p.create_subscription(WheelRpm, 'wheel_rpm/command', self.commands.append, COMMAND_QOS)
        p.create_subscription(SupervisorStatus, 'supervisor/status', self.statuses.append,
                              LATCHED_QOS)
        p.create_subscription(DiagnosticArray, 'diagnostics', self.diagnostics.append,
                              COMMAND_QOS)
        self.levitate = p.create_client(SetBool, 'supervisor/levitate')
        p.create_timer(0.01, self.sense)
        self.executor = SingleThreadedExecutor(context=ctx)
        for node in (self.driver, self.supervisor, p):
            self.executor.add_node(node)

    def sense(self) -> None:
        """Publish a level gap that rises 7 mm from 600 to 2600 rpm (mean |measured|)."""
        rpm = [getattr(self.measured[-1], w) for w in WHEELS] if self.measured else [0.0] * 4
        mean = float(np.nanmean(np.abs(rpm))) if not all(map(math.isnan, rpm)) else 0.0
        gap = RESTING_GAP + 0.007 * min(max((mean - 600.0) / 2000.0, 0.0), 1.0)
        msg = GapState(heave=gap, valid=True, sensors_used=4)
        msg.left_front = msg.right_front = msg.left_rear = msg.right_rear = gap
        self.gap_pub.publish(msg)
        self.odom_pub.publish(Odometry())

    def spin_until(self, done, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.005)
            if done():
                return True
        return False

    def mode(self) -> int | None:
        return self.statuses[-1].mode if self.statuses else None

    def request(self, levitate: bool) -> SetBool.Response:
        future = self.levitate.call_async(SetBool.Request(data=levitate))
        assert self.spin_until(future.done, 10.0), 'supervisor/levitate did not answer'
        return future.result()

    def lift_off(self, attempts: int = 3) -> None:
        """Lift off to HOVER: the set-up of each case, not what it tests.

        On a loaded shared machine the wall-clock emulation sometimes falls behind the lift-off
        and the supervisor faults (rightly); then it lands, is cleared and lifts off again.
        """
        assert self.spin_until(lambda: self.levitate.service_is_ready() and
                               len(self.measured) > 20, 20.0), 'graph never came up'
        core = self.supervisor.core
        for attempt in range(attempts):
            assert self.request(True).success
            if self.spin_until(lambda: self.mode() in (SupervisorStatus.HOVER,
                                                       SupervisorStatus.FAULT), 30.0) and \
                    self.mode() == SupervisorStatus.HOVER:
                return
            print(f'lift-off {attempt + 1} failed: {list(core.faults)}')
            assert self.spin_until(lambda: core.phase == 'landed', 30.0), core.status()
            assert self.request(False).success
        raise AssertionError(f'no lift-off in {attempts} attempts')

    def close(self) -> None:
        self.executor.shutdown()
        for node in (self.driver, self.supervisor, self.probe):
            node.destroy_node()


@pytest.fixture
def graph(ros_context):
    g = Graph(ros_context)
    yield g
    g.close()


@pytest.mark.parametrize('parameter, value, wheel, reason', [
    ('emulate.v_in_v', [24.0, 10.0, 24.0, 24.0], 'right_front',
     'input voltage 10.0 V below 18.0 V'),
    ('emulate.temp_fet_c', [30.0, 30.0, 30.0, 90.0], 'right_rear', 'FET 90.0 C above 85.0 C'),
    ('emulate.motor_open', [False, False, True, False], 'left_rear',
     'not following its command while STATUS comes: measured'),
])
def test_an_emulated_controller_fault_ends_in_the_named_fault_and_a_landing(graph, parameter,
                                                                            value, wheel,
                                                                            reason):
    graph.lift_off()
    hover = len(graph.commands)
    assert graph.driver.set_parameters([Parameter(parameter, value=value)])[0].successful
    set_at = time.monotonic()
    assert graph.spin_until(lambda: graph.mode() == SupervisorStatus.FAULT, 5.0), \
        graph.statuses[-1]
    faulted_at = time.monotonic()
    core = graph.supervisor.core                # (the message has no phase)
    assert graph.spin_until(lambda: core.phase == 'landed', 30.0), core.status()
    print(f'{wheel}: FAULT {faulted_at - set_at:.2f} s after the fault was set, landed '
          f'{time.monotonic() - set_at:.2f} s after (wall clock)')
    graph.spin_until(lambda: False, 0.3)        # the landed zeros reach the driver
    faults = list(graph.statuses[-1].faults)
    named = [f for f in faults if f.startswith(f'{wheel} motor controller alarm: {reason}')]
    assert named and f'{wheel} rpm far from command' in faults, faults
    if parameter != 'emulate.motor_open':
        # heard from the driver before the NaN wheel's rpm check (0.2 s) could find it; a
        # stopped motor is found by both checks alike (the same 400 rpm for 0.2 s)
        assert faults[0] == named[0], faults
    # The driver named it too, on its entry for that wheel, as an ERROR (a stopped motor's
    # only while it is still sent SET_RPM: braked at the end, it is no longer off command).
    entries = [s for array in graph.diagnostics for s in array.status
               if {kv.key: kv.value for kv in s.values}.get('wheel') == wheel]
    assert any(reason.split(':')[0] in s.message and s.level == DiagnosticStatus.ERROR
               for s in entries), entries[-1:]
    # A controlled landing: finite commands, no step beyond the slew limit, 0 rpm at the end.
    cmds = graph.commands[hover:]
    rpm = np.array([[getattr(m, w) for w in WHEELS] for m in cmds])
    stamps = np.array([stamp_s(m.header.stamp) for m in cmds])
    assert np.all(np.isfinite(rpm)) and np.all(rpm[-1] == 0.0)
    steps = np.abs(np.diff(rpm, axis=0)).max(axis=1)
    # (a clock seen going back would descend from the measured rpm, not the last command)
    assert core.counters['clock_jumps_back'] == 0
    # The descent runs at the slew limit: 0.01 rpm allows for stamps as float seconds
    # (wall-clock stamps near 1.8e9 s round by ~0.2 us; 4000 rpm/s x 0.2 us = 1e-3 rpm).
    bad = np.flatnonzero(steps > SLEW * np.diff(stamps) + 0.01)
    assert not bad.size, [(np.diff(stamps)[i], steps[i]) for i in bad[:3]]
    assert np.abs(rpm[0]).min() > 3000.0            # it was flying when the fault came
    assert graph.driver.core.mode in ('running', 'braked')
