"""The installed ``scenario`` tool against a fake car in this process (clock, supervisor, odom).

The fake car stands in for physics_sim and the supervisor (not needed to test the tool): it
publishes sim ``clock`` at 4x real time, answers supervisor/levitate and estop, latches
supervisor/status, and its speed follows cmd_vel at 0.5 m/s^2.  Given ``lockstep_wait_for``
it is a world in lockstep, as physics_sim (docs/lockstep.md, with physics_sim's own
:class:`WorldLock`): its clock starts once those participants said READY, and each instant
waits for the answers of the participants that said they answer each one.
"""

from __future__ import annotations

import os
from pathlib import Path
import subprocess
import sys
import threading
import time

from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
import numpy as np
from pmeds_msgs.msg import LockstepAck, SupervisorStatus, WheelRpm
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rosgraph_msgs.msg import Clock
from std_srvs.srv import SetBool, Trigger
import yaml

from rosproc import executable
from pmeds_ros.nodes.common import COMMAND_QOS, LATCHED_QOS, LOCKSTEP_QOS, take_ack
from pmeds_ros.paper.schedules import get_schedule
from pmeds_ros.sim.lockstep import WorldLock
from pmeds_ros.topics import LOCKSTEP

RTF = 4.0          # sim seconds per wall second of the fake clock
TICK_NS = round(0.005 * RTF * 1e9)   # sim time per 5 ms tick
#: physics_sim's lockstep_timeout_s and lockstep_start_timeout_s defaults
LOCKSTEP_TIMEOUT_S, START_TIMEOUT_S = 2.0, 60.0


class FakeCar:
    """Clock, supervisor services and status, odometry: just enough for the scenario tool."""

    def __init__(self, context, namespace: str = '') -> None:
        self.node = rclpy.create_node('fake_car', namespace=namespace, context=context)
        n = self.node
        self.t = 0.0
        self.t_ns = 0
        self.mode = SupervisorStatus.IDLE
        self.speed = 0.0
        self.target = 0.0
        self.levitate_calls: list[bool] = []
        self.estops = 0
        self.rpm: list[tuple[float, list[float]]] = []
        self.clock_pub = n.create_publisher(Clock, 'clock', COMMAND_QOS)
        self.status_pub = n.create_publisher(SupervisorStatus, 'supervisor/status', LATCHED_QOS)
        self.odom_pub = n.create_publisher(Odometry, 'odom', COMMAND_QOS)
        n.create_subscription(Twist, 'cmd_vel', self._on_twist, COMMAND_QOS)
        n.create_subscription(WheelRpm, 'wheel_rpm/command', self._on_rpm, COMMAND_QOS)
        n.create_service(SetBool, 'supervisor/levitate', self._on_levitate)
        n.create_service(Trigger, 'supervisor/estop', self._on_estop)
        # e.g. the recorder of a bring-up: its READY says it matched the publishers it knows
        # (ours among them), and its DONE of each instant holds a world it lags behind; with
        # a free-running clock, beside two busy loops a recorder matched ours only ~12 s of
        # sim time in, after the flight's twist (a bag without cmd_vel's effect, or status)
        wait_for = [w.strip() for w in n.declare_parameter('lockstep_wait_for', '').value
                    .split(',') if w.strip()]
        self.lock = None
        if wait_for:
            self.lock = WorldLock(wait_for, LOCKSTEP_TIMEOUT_S, START_TIMEOUT_S,
                                  time.monotonic())
            n.create_subscription(LockstepAck, LOCKSTEP, self._on_lockstep, LOCKSTEP_QOS)
        n.create_timer(0.005, self._tick)
        self._publish_status()

    def _on_lockstep(self, msg: LockstepAck) -> None:
        take_ack(self.lock, msg, time.monotonic())

    def _on_twist(self, msg: Twist) -> None:
        self.target = msg.linear.x if self.mode in (2, 3) else 0.0

    def _on_rpm(self, msg: WheelRpm) -> None:
        self.rpm.append((self.t, [msg.left_front, msg.right_front, msg.left_rear,
                                  msg.right_rear]))

    def _on_levitate(self, req, resp):
        self.levitate_calls.append(req.data)
        if req.data:
            self.mode = SupervisorStatus.LIFTOFF
            self._liftoff_at = self.t
        else:
            self.mode = SupervisorStatus.LANDING
            self._landing_at = self.t
        resp.success = True
        return resp

    def _on_estop(self, req, resp):
        self.estops += 1
        self.mode = SupervisorStatus.ESTOP
        resp.success = True
        return resp

    def _publish_status(self) -> None:
        self.status_pub.publish(SupervisorStatus(mode=self.mode, mode_name=str(self.mode)))

    def _tick(self) -> None:
        if self.lock is not None and not (
                (self.lock.started or self.lock.may_start(time.monotonic()))
                and self.lock.may_advance(time.monotonic())):
            return                       # not started yet, or the instant is not answered
        dt = TICK_NS * 1e-9
        self.t_ns += TICK_NS
        self.t = self.t_ns * 1e-9
        if self.mode == 1 and self.t - self._liftoff_at > 2.0:
            self.mode = SupervisorStatus.HOVER
        if self.mode == 4 and self.t - self._landing_at > 2.0:
            self.mode = SupervisorStatus.IDLE
        self.speed += float(np.clip(self.target - self.speed, -0.5 * dt, 0.5 * dt))
        self.clock_pub.publish(Clock(clock=rclpy.time.Time(nanoseconds=self.t_ns).to_msg()))
        odom = Odometry()
        odom.twist.twist.linear.x = self.speed
        self.odom_pub.publish(odom)
        self._publish_status()
        if self.lock is not None:
            self.lock.published(self.t_ns, time.monotonic())


def _fly(tmp_path: Path, ros_context, ros_env, steps: list, extra: list[str] = (),
         namespace: str = ''):
    scenario = tmp_path / 'sc.yaml'
    scenario.write_text(yaml.safe_dump({'name': 'test', 'steps': steps}))
    car = FakeCar(ros_context, namespace)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(car.node)
    spinning = threading.Thread(target=executor.spin, daemon=True)
    spinning.start()
    try:
        res = subprocess.run([executable('scenario'), str(scenario), '--no-bringup',
                              '--startup-timeout', '30', *extra], env=ros_env,
                             capture_output=True, text=True, timeout=120)
    finally:
        executor.shutdown(timeout_sec=2.0)
        car.node.destroy_node()
    return res, car


def test_scenario_flies_through_the_supervisor_contract(tmp_path, ros_context, ros_env):
    steps = [{'wait_until': {'mode': 'IDLE'}, 'timeout': 10}, {'levitate': True},
             {'wait_until': {'mode': 'HOVER'}, 'timeout': 10},
             {'twist': {'linear_x': 0.5}, 'until': {'speed_ge': 0.45}, 'timeout': 10},
             {'twist': {'linear_x': 0.0}, 'until': {'abs_speed_le': 0.02}, 'timeout': 10},
             'land', {'wait_until': {'mode': 'IDLE'}, 'timeout': 10}]
    res, car = _fly(tmp_path, ros_context, ros_env, steps, ['--namespace', 'car7'],
                    namespace='/car7')
    assert res.returncode == 0, res.stderr
    assert car.levitate_calls == [True, False]
    assert 'scenario test finished' in res.stderr and 'step 7/7' in res.stderr
    assert 'run folder' not in res.stdout                 # --no-bringup: nothing recorded


def test_scenario_reports_a_failed_step(tmp_path, ros_context, ros_env):
    steps = [{'levitate': True}, {'wait_until': {'mode': 'DRIVE'}, 'timeout': 3}]
    res, _ = _fly(tmp_path, ros_context, ros_env, steps)
    assert res.returncode == 1
    assert 'FAILED: step 2 (wait until' in res.stderr and 'not reached within 3 s' in res.stderr


def test_open_loop_schedule_goes_to_wheel_rpm_command(tmp_path, ros_context, ros_env):
    res, car = _fly(tmp_path, ros_context, ros_env, [{'rpm': {'schedule': '4.1'}}])
    assert res.returncode == 0, res.stderr
    assert car.levitate_calls == []
    t = np.array([r[0] for r in car.rpm])
    rpm = np.array([r[1] for r in car.rpm])
    assert len(t) > 200 and t[-1] - t[0] > 20.0
    sched = get_schedule('4.1')
    # the command lags our sim time by a few ticks at most: compare to the schedule's band
    shift = t - t[0]
    lo, hi = sched.rpm(np.maximum(shift - 0.3, 0.0)), sched.rpm(shift + 0.3)
    inside = (rpm >= np.minimum(lo, hi) - 1e-6) & (rpm <= np.maximum(lo, hi) + 1e-6)
    assert inside.mean() > 0.98
    assert np.all(np.sign(rpm[-1]) == [-1, -1, 1, 1]) and abs(rpm[-1, 0]) == 4000.0


def test_bad_scenario_exits_2(ros_env, tmp_path):
    res = subprocess.run([executable('scenario'), 'no_such_thing'], env=ros_env,
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and 'named: ' in res.stderr


def test_an_unknown_executor_exits_2_before_any_bringup(ros_env, tmp_path):
    res = subprocess.run([executable('scenario'), 'paper_closed_loop', '--run-dir',
                          str(tmp_path / 'run')], env={**ros_env, 'PMEDS_EXECUTOR': 'multi'},
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and 'PMEDS_EXECUTOR' in res.stderr, res.stderr
    assert 'Traceback' not in res.stderr and not (tmp_path / 'run').exists()


def test_scenario_brings_up_records_and_stops_its_car(tmp_path, ros_env):
    """Default mode: scenario starts bringup (here a graph of the fake car and the real
    recorder), records the flight into <run>/bag and leaves no process behind."""
    from pmeds_ros.tools.bag_series import read_bag
    fake = tmp_path / 'fake_car'
    fake.write_text(f'#!/bin/sh\nexec {sys.executable} '
                    f'{Path(__file__).with_name("fake_car_node.py")} "$@"\n')
    fake.chmod(0o755)
    (tmp_path / 'car.yaml').write_text('/**:\n  ros__parameters:\n    car.mass_kg: 9.2\n')
    graph = tmp_path / 'graph.yaml'
    graph.write_text(yaml.safe_dump({
        'arguments': {k: {'default': v} for k, v in (
            ('use_sim', True), ('record', False), ('bag', ''), ('real_time_factor', 1.0),
            ('namespace', ''))},
        'params_files': ['car.yaml'],
        # in lockstep with the recorder, as physics_sim is under bringup (graph.yaml)
        'nodes': {'fake_car': {'executable': str(fake),
                               'parameters': {'lockstep_wait_for': 'recorder'}},
                  'recorder': {'executable': executable('recorder'), 'when': 'record',
                               'sim_time': True, 'parameters': {'output': '$bag'},
                               'required': False}}}))
    scenario = tmp_path / 'hop.yaml'
    scenario.write_text(yaml.safe_dump({'name': 'hop', 'steps': [
        {'wait_until': {'mode': 'IDLE'}}, {'levitate': True},
        {'wait_until': {'mode': 'HOVER'}, 'timeout': 10},
        {'twist': {'linear_x': 0.3}, 'duration': 2.0}, 'land',
        {'wait_until': {'mode': 'IDLE'}, 'timeout': 10}]}))
    run_dir = tmp_path / 'run'
    env = {**ros_env, 'PMEDS_TEST_MARK': str(tmp_path)}
    res = subprocess.run([executable('scenario'), str(scenario), '--run-dir', str(run_dir),
                          '--bringup-arg', f'graph:={graph}'], env=env, capture_output=True,
                         text=True, timeout=120)
    log = (run_dir / 'bringup.log').read_text()
    assert res.returncode == 0, res.stderr + log
    assert f'run folder: {run_dir.resolve()}' in res.stdout
    assert 'bring-up exited with code 0' in res.stderr
    assert 'started recorder' in log and f'output:={run_dir / "bag"}' in log
    bs = read_bag(run_dir / 'bag')
    twist = bs.get('cmd_vel')
    assert twist is not None and np.isclose(twist['linear_x'], 0.3).sum() >= 5
    assert bs.get('status') is not None and bs.get('odom')['vx'].max() > 0.2
    for entry in Path('/proc').iterdir():        # nothing of this run is left
        if entry.name.isdigit():
            try:
                environ = (entry / 'environ').read_bytes()
            except OSError:
                continue
            assert f'PMEDS_TEST_MARK={tmp_path}'.encode() not in environ.split(b'\0') or \
                int(entry.name) == os.getpid()
