"""physics_sim: the car, its motors and height sensors simulated in place of the hardware.

Subscribes ``wheel_rpm/command``; publishes ``wheel_rpm/measured``, ``height/<wheel>``
(sensor_msgs/Range), ``odom`` (ground truth), ``sim/gap_truth``, ``joint_states``,
``diagnostics`` and ``clock``.  The physics (:class:`pmeds_ros.physics.car.CarSim`) runs at a
fixed step (``car.physics_rate_hz``) whatever ``real_time_factor`` is.  In lockstep (the
default, docs/lockstep.md) it moves past each clock instant only once the graph has answered
it, at most ``real_time_factor`` times as fast as the wall clock (0: as fast as the graph
answers); with ``lockstep:=false`` a wall-clock timer of its own (steady time: this node owns
the clock) advances it by wall time x factor.  Everything it publishes is stamped with sim
time; ``clock`` goes out every ``1 / clock_rate_hz`` of sim time *before* the messages of
that instant (the heights last).

Why the clock ticks at 200 Hz by default: docs/lockstep.md.

Every other node runs with ``use_sim_time:=true``.  All names are relative: under
``--ros-args -r __ns:=/car1`` the clock is ``/car1/clock``, while nodes with use_sim_time
listen on ``/clock``, so in a namespaced graph the other nodes need ``-r /clock:=/car1/clock``.

With ``can_in_the_loop`` (docs/lockstep.md, "CAN in the loop") a motor_driver commands the
wheels: physics_sim subscribes ``wheel_rpm/measured`` in place of ``wheel_rpm/command``, each
wheel takes the measured speed, and ``wheel_rpm/measured`` and ``joint_states`` are left to the
motor_driver.  The controllers run on the wall clock, so it runs at real time, free-running.

Faults (``fault.*``), ``real_time_factor``, ``command_timeout_s`` and ``timeout_action`` can be
changed at run time; the car's parameters are fixed at start-up (restart to change them).
"""

from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from pmeds_msgs.msg import GapState, LockstepAck, WheelRpm
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState, Range

from pmeds_ros import conventions as cv
from pmeds_ros import topics
from pmeds_ros.nodes.common import (check_on_set, COMMAND_QOS, declare_specs,
                                    diagnostic_status, ERROR, LOCKSTEP_QOS, matched, OK,
                                    SENSOR_QOS, spin_node, stamp_ns, take_ack, WARN)
from pmeds_ros.nodes.sim_messages import ClockEncoder, SimMessages, stamp_of
from pmeds_ros.physics.car import ALL_CAR_PARAMS
from pmeds_ros.sim.faults import FAULT_PARAMS, parse_faults
from pmeds_ros.sim.lockstep import COMMANDER, WorldLock
from pmeds_ros.sim.report import SimReporter
from pmeds_ros.sim.runtime import SIM_PARAMS, SimPacer, SimParams, tick_period
from pmeds_ros.sim.world import SimWorld

LEVELS = {'OK': OK, 'WARN': WARN, 'ERROR': ERROR}
CAR_KEYS = frozenset(s.name for s in ALL_CAR_PARAMS)
#: COMMAND_QOS with a reader queue of one: like a motor controller, the sim acts on the newest
#: command only, so commands queued behind a long physics tick never arrive late one by one.
LATEST_COMMAND_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                                reliability=COMMAND_QOS.reliability)


class PhysicsSim(Node):
    """Simulate one car; see the module docstring for topics, time and parameters."""

    def __init__(self, **kwargs) -> None:
        super().__init__('physics_sim', **kwargs)
        # parameters
        self.car_values = declare_specs(self, ALL_CAR_PARAMS)
        sim_values = declare_specs(self, SIM_PARAMS)
        self.p = SimParams.of(sim_values)
        _check_can_in_the_loop(self.p.can_in_the_loop, self.p.lockstep, self.p.real_time_factor)
        fault_values = declare_specs(self, FAULT_PARAMS)
        # the car and what runs around it
        self.world = SimWorld({**self.car_values, **sim_values, **fault_values})
        self.sim, self.gate = self.world.sim, self.world.gate
        self.car = self.sim.p           # the car model's typed view of its values
        self.pacer = SimPacer(self.world.step_ns * 1e-9, self.p.real_time_factor,
                              self.p.max_lag_s, time.monotonic())
        self.reporter = SimReporter(time.monotonic())
        self._diverged_logged = 0
        self._started = False   # the pacer is anchored at the first tick, not at start-up
        self._diag_due = True
        self.last_refusal = ''
        check_on_set(self, ALL_CAR_PARAMS + SIM_PARAMS + FAULT_PARAMS, self._on_params)
        # publishers
        self.messages = SimMessages(self.sim.sensors)
        self.clock_encoder = ClockEncoder()
        self._make_publishers()
        # subscriptions
        if self.p.can_in_the_loop:
            self.command_sub = self.create_subscription(
                WheelRpm, topics.WHEEL_RPM_MEASURED, self._on_measured, LATEST_COMMAND_QOS)
        else:
            self.command_sub = self.create_subscription(
                WheelRpm, topics.WHEEL_RPM_COMMAND, self._on_command, LATEST_COMMAND_QOS)
        self.lock = self._make_lock()
        # timers: the physics on the wall clock (this node owns sim time), diagnostics
        self.wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.tick_timer = None
        self._start_ticking()
        self.create_timer(self.p.diagnostics_period_s, self._request_diagnostics,
                          clock=self.wall)
        self._log_start()

    # --- wiring -------------------------------------------------------------------------
    def _make_lock(self) -> WorldLock | None:
        self._lock_timeouts = 0   # lockstep timeouts already reported on diagnostics
        if not self.p.lockstep:
            return None
        wait_for = [n.strip() for n in self.p.lockstep_wait_for.split(',') if n.strip()]
        self.ack_sub = self.create_subscription(LockstepAck, topics.LOCKSTEP, self._on_ack,
                                                LOCKSTEP_QOS)
        self._next_connect_check = 0.0
        return WorldLock(wait_for, self.p.lockstep_timeout_s,
                         self.p.lockstep_start_timeout_s, time.monotonic())

    def _make_publishers(self) -> None:
        self.clock_pub = self.create_publisher(ClockMsg, topics.CLOCK, COMMAND_QOS)
        # CAN in the loop the motor_driver measures the wheels: one writer per topic
        own_wheels = not self.p.can_in_the_loop
        self.measured_pub = self.create_publisher(WheelRpm, topics.WHEEL_RPM_MEASURED,
                                                  COMMAND_QOS) if own_wheels else None
        self.height_pubs = [self.create_publisher(Range, t, SENSOR_QOS)
                            for t in cv.HEIGHT_TOPICS]
        self.odom_pub = self.create_publisher(Odometry, topics.ODOM, COMMAND_QOS)
        self.truth_pub = self.create_publisher(GapState, topics.GAP_TRUTH, COMMAND_QOS)
        self.joint_pub = self.create_publisher(JointState, topics.JOINT_STATES,
                                               COMMAND_QOS) if own_wheels else None
        self.diag_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, COMMAND_QOS)

    def _log_start(self) -> None:
        if self.get_parameter('use_sim_time').value:
            self.get_logger().warning('use_sim_time is ignored for pacing: physics_sim owns '
                                      'the clock and paces itself on the wall clock')
        self.get_logger().info(
            f'simulating at {self.car.car.physics_rate_hz:g} Hz, real_time_factor '
            f'{self.p.real_time_factor:g}, EDW model {self.car.edw.model}, '
            + ('wheel speeds from wheel_rpm/measured (CAN in the loop), '
               if self.p.can_in_the_loop else '')
            + (f'lockstep (waiting for {self.p.lockstep_wait_for or "nobody"} to start)'
               if self.lock is not None else 'free-running clock'))

    # --- inputs ---------------------------------------------------------------------------
    def _on_command(self, msg: WheelRpm) -> None:
        reason = self.gate.offer([getattr(msg, w) for w in cv.WHEELS], self.now_ns * 1e-9)
        if reason is not None:
            self._refused('wheel_rpm/command', reason)
        elif self.lock is not None:
            self.lock.on_answer(COMMANDER, stamp_ns(msg.header.stamp))
            self._run_lockstep()

    def _on_measured(self, msg: WheelRpm) -> None:
        reason = self.world.offer_measured([getattr(msg, w) for w in cv.WHEELS],
                                           self.now_ns * 1e-9)
        if reason is not None:
            self._refused('wheel_rpm/measured', reason)

    def _refused(self, topic: str, reason: str) -> None:
        self.last_refusal = reason
        self.get_logger().warning(f'refused {topic}: {reason}', throttle_duration_sec=1.0)

    def _on_ack(self, msg: LockstepAck) -> None:
        take_ack(self.lock, msg, time.monotonic())
        self._run_lockstep()

    def _on_params(self, changed: dict) -> str | None:
        fixed = sorted(CAR_KEYS.intersection(changed))
        if fixed:
            return f'{", ".join(fixed)}: car parameters are fixed at start-up; restart the node'
        fault_keys = {k: v for k, v in changed.items() if k.startswith('fault.')}
        try:
            if fault_keys:   # checked before anything changes: all or nothing
                parse_faults({**self.world.fault_values, **fault_keys}, self.world.rpm_limit)
            self.gate.configure(changed.get('command_timeout_s'), changed.get('timeout_action'))
        except ValueError as err:
            return str(err)
        if 'real_time_factor' in changed:
            try:
                _check_can_in_the_loop(self.p.can_in_the_loop, False,
                                       float(changed['real_time_factor']))
            except ValueError as err:
                return str(err)
        if 'real_time_factor' in changed:
            self.pacer.set_factor(float(changed['real_time_factor']), time.monotonic())
            self._start_ticking()
        if 'max_lag_s' in changed:
            self.pacer.max_lag_s = float(changed['max_lag_s'])
        if fault_keys:
            self.world.set_faults(fault_keys)
        self._diag_due = True
        return None

    def _push(self) -> None:
        """Apply the pending push impulse once, then reset its parameter to zero."""
        jx, jy = self.world.push()
        self.get_logger().info(f'push of ({jx:g}, {jy:g}) N s applied')
        self.set_parameters([Parameter('fault.push_impulse_ns', Parameter.Type.DOUBLE_ARRAY,
                                       [0.0, 0.0])])

    # --- stepping -------------------------------------------------------------------------
    @property
    def now_ns(self) -> int:
        """Sim time (ns)."""
        return self.world.now_ns

    def _start_ticking(self) -> None:
        """(Re)start the pacing timer at the wall period that suits the factor."""
        if self.tick_timer is not None:
            self.destroy_timer(self.tick_timer)
        period = tick_period(self.p.tick_sim_period_s, self.pacer.factor)
        self.tick_timer = self.create_timer(period, self._tick, clock=self.wall)

    def _tick(self) -> None:
        """Run the physics steps that are due, within a wall budget, publishing on the way."""
        start = time.monotonic()
        if not self._started:
            self._started = True
            self.pacer.set_factor(self.pacer.factor, start)
            self.reporter.restart(start)
        if self.lock is not None:
            self._run_lockstep(start)
            return
        remaining = self.pacer.due(start)
        budget_end = start + max(0.005, 2.0 * self.tick_timer.timer_period_ns * 1e-9)
        if self.world.push_pending:
            self._push()
        while remaining > 0:
            n = min(remaining, self.world.steps_to_event())
            self._advance(n)
            remaining -= n
            if time.monotonic() > budget_end:
                break
        if self._diag_due:
            self._publish_diagnostics()

    def _run_lockstep(self, wall: float | None = None) -> None:
        """Publish the next instants while every participant has answered the last one."""
        lock = self.lock
        wall = time.monotonic() if wall is None else wall
        if not self._started:
            return                                  # the first tick anchors the pace
        if not lock.started:
            if not (lock.may_start(wall) and self._connected(wall)):
                return
            missing = lock.missing()
            if missing:
                self.get_logger().warning(f'lockstep: starting without READY from '
                                          f'{", ".join(missing)}')
            answering = [n for n, each in lock.ready.items() if each]
            self.get_logger().info('lockstep: world starts; waiting each instant for '
                                   f'{", ".join(answering) or "nobody yet"}')
            # paced from now, the first instant due at once (this branch runs until it is out)
            self.pacer.set_factor(self.pacer.factor, wall - self.world.clock_period *
                                  self.pacer.step_s / max(self.pacer.factor, 1e-9))
        budget_end = wall + max(0.005, 2.0 * self.tick_timer.timer_period_ns * 1e-9)
        while lock.may_advance(wall) and self.pacer.allows(self.world.clock_period, wall):
            if lock.last_dropped:
                self.get_logger().warning(
                    f'lockstep: no answer from {", ".join(lock.last_dropped)} within '
                    f'{lock.timeout_s:g} s at t={self.now_ns * 1e-9:.3f} s: going on without')
                lock.last_dropped = ()
                self._diag_due = True
            self._advance_instant()
            lock.published(self.now_ns, wall)
            wall = time.monotonic()
            if wall > budget_end:
                break
        if self._diag_due:
            self._publish_diagnostics()

    def _advance_instant(self) -> None:
        """Step the physics to the next clock instant, publishing what is due on the way."""
        if self.world.push_pending:
            self._push()
        period = self.world.clock_period
        remaining = period - self.world.steps % period
        while remaining > 0:
            n = min(remaining, self.world.steps_to_event())
            self._advance(n)
            remaining -= n

    def _connected(self, wall: float) -> bool:
        """Return True when every endpoint of ours has matched all its peers in the graph.

        Before the first instant only: a reader that matches late misses what came before
        (sensor data is best effort), and an instant lost at the start is a different run.
        """
        if wall < self._next_connect_check:
            return False
        self._next_connect_check = wall + 0.05
        if not self.lock.wait_for:
            return True
        return matched(self, [self.clock_pub, self.measured_pub, self.odom_pub,
                              *self.height_pubs, self.truth_pub, self.joint_pub,
                              self.command_sub, self.ack_sub], at_least_one=False)

    def _advance(self, n: int) -> None:
        """Step ``n`` times with the current command, then publish what is due."""
        first = self.world.steps
        due = self.world.advance(n)
        self.pacer.advanced(n)
        # every clock instant passed, in order, before the messages stamped with the last one;
        # the heights last: a node has an instant's clock, odom and measured rpm before the
        # gap estimate built from its heights (docs/lockstep.md)
        period, step_ns = self.world.clock_period, self.world.step_ns
        for step in range(first + period - first % period, first + n + 1, period):
            self.clock_pub.publish(self.clock_encoder.encode(step * step_ns))
        if self.world.diverged > self._diverged_logged:
            self._diverged_logged = self.world.diverged
            self.get_logger().error('physics state became non-finite; car reset to rest')
            self._diag_due = True
        if due:
            self._publish_state(due)

    def _publish_state(self, due: list[str]) -> None:
        t_ns = self.now_ns
        stamp = stamp_of(t_ns)   # one stamp shared by this instant's messages
        snap = self.world.snapshots.read()
        m = self.messages
        if 'measured' in due and self.measured_pub is not None:
            self.measured_pub.publish(m.measured(snap, stamp))
        if 'odom' in due:
            self.odom_pub.publish(m.odom(snap, stamp))
        if 'gap_truth' in due:
            self.truth_pub.publish(m.gap_truth(snap, stamp))
        if 'joint_states' in due and self.joint_pub is not None:
            self.joint_pub.publish(m.joint_states(snap, stamp))
        if 'height' in due:
            readings = self.world.snapshots.sample_sensors(snap, t_ns * 1e-9)
            for pub, msg in zip(self.height_pubs, m.ranges(readings, stamp)):
                pub.publish(msg)

    # --- diagnostics ----------------------------------------------------------------------
    def _request_diagnostics(self) -> None:
        self._diag_due = True

    def _publish_diagnostics(self) -> None:
        self._diag_due = False
        entries = self.reporter.report(time.monotonic(), self.pacer, self.gate,
                                       self.world.faults, self.world.diverged, self.last_refusal)
        lock = self.lock
        if lock is not None:
            entries.append(('lockstep', 'WARN' if lock.timeouts > self._lock_timeouts else 'OK',
                            'waiting for ' + (', '.join(lock.missing()) or 'nobody')
                            if not lock.started else
                            f'participants: {", ".join(lock.joined) or "none (free)"}', {
                                'participants': ', '.join(lock.joined),
                                'waiting_for': ', '.join(lock.waiting_for()),
                                'timeouts': lock.timeouts,
                                'ready': ', '.join(lock.ready)}))
            self._lock_timeouts = lock.timeouts
        msg = DiagnosticArray(status=[
            diagnostic_status(f'{self.get_name()}: {name}', LEVELS[level], message, values)
            for name, level, message, values in entries])
        msg.header.stamp = stamp_of(self.now_ns)
        self.diag_pub.publish(msg)


def _check_can_in_the_loop(can_in_the_loop: bool, lockstep: bool, factor: float) -> None:
    """Refuse CAN in the loop at anything but real time, free-running.

    :raises ValueError: saying what to set.
    """
    if can_in_the_loop and (lockstep or factor != 1.0):
        raise ValueError(f'can_in_the_loop runs at real time: the motor controllers and CAN '
                         f'follow the wall clock, which the graph can neither hold nor speed '
                         f'up; set lockstep:=false and real_time_factor:=1.0 (got lockstep '
                         f'{str(lockstep).lower()}, real_time_factor {factor:g})')


def main(args: list[str] | None = None) -> int:
    """Run the simulator until Ctrl-C or SIGTERM."""
    return spin_node(PhysicsSim, args)


if __name__ == '__main__':
    raise SystemExit(main())
