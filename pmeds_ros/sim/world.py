"""The simulated car as physics_sim steps it: commands through the gate, faults, the schedule.

The physics_sim node and the in-process flight (:mod:`pmeds_ros.flight.inprocess`) both step
a :class:`SimWorld`, so the two fly the same world; each only adds how it hands the results
on (messages, or the cores directly).  No rclpy.

With ``can_in_the_loop`` the wheels are not driven by the motor model: each follows the speed
a motor controller measured (:meth:`SimWorld.offer_measured`, the motor model's ``followed``
mode).  A wheel whose controller reports nothing (NaN: silent or in alarm) coasts, and so do
all of them while no measurement came for ``command_timeout_s``: its speed is then unknown,
and braking it to 0 rpm, as a timed-out command does, would invent a speed the motor never had.
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np

from pmeds_ros.physics.car import ALL_CAR_PARAMS, CarSim
from pmeds_ros.physics.motor import FOLLOW_TIME_S
from pmeds_ros.sim.faults import Faults, parse_faults
from pmeds_ros.sim.runtime import CommandGate, period_steps
from pmeds_ros.sim.snapshot import SnapshotReader

#: The state topics in the order physics_sim publishes an instant's messages (heights last).
STATE_TOPICS = ('measured', 'odom', 'gap_truth', 'joint_states', 'height')


class SimWorld:
    """One car stepped at the fixed physics rate with the gate's command and the faults.

    :param values: the car's (``ALL_CAR_PARAMS``), physics_sim's (``SIM_PARAMS``) and the
        fault (``FAULT_PARAMS``) values, flat.
    :raises ValueError: for bad values.
    """

    def __init__(self, values: Mapping[str, Any]) -> None:
        car_values = {s.name: values[s.name] for s in ALL_CAR_PARAMS if s.name in values}
        self.sim = CarSim(car_values, seed=int(values['seed']))
        self.snapshots = SnapshotReader(self.sim)
        rate = float(self.sim.values['car.physics_rate_hz'])
        self.rpm_limit = float(self.sim.values['motor.rpm_limit'])
        self.step_ns = int(round(1e9 / rate))
        self.gate = CommandGate(self.rpm_limit, values['command_timeout_s'],
                                values['timeout_action'])
        #: steps between clock instants, and between each state topic's messages
        self.clock_period = period_steps(values['clock_rate_hz'], rate)
        self.periods = {
            'height': period_steps(self.sim.values['sensor.rate_hz'], rate),
            'odom': period_steps(values['odom_rate_hz'], rate),
            'gap_truth': period_steps(values['gap_truth_rate_hz'], rate),
            'measured': period_steps(values['measured_rate_hz'], rate),
            'joint_states': period_steps(values['joint_states_rate_hz'], rate),
        }
        # (topic, period) in the order they are published, read at every instant
        self._due_every = tuple((name, self.periods[name]) for name in STATE_TOPICS)
        self.steps = 0
        self.diverged = 0
        self.fault_values = {k: v for k, v in values.items() if k.startswith('fault.')}
        self.can_in_the_loop = bool(values.get('can_in_the_loop', False))
        if self.can_in_the_loop and self.step_ns * 1e-9 > 0.5 * FOLLOW_TIME_S:
            raise ValueError(f'can_in_the_loop needs car.physics_rate_hz >= '
                             f'{2.0 / FOLLOW_TIME_S:g} (the wheels follow the measured speed '
                             f'within {FOLLOW_TIME_S:g} s)')
        #: per wheel: its controller reported a speed (CAN in the loop)
        self.measured_known = (False,) * len(self.gate.rpm)
        self._motor_faults: tuple | None = None
        self.faults = Faults()
        self._apply(self._checked_faults(self.fault_values))
        self.push_pending = self.faults.push_impulse_ns != (0.0, 0.0)

    @property
    def now_ns(self) -> int:
        """Sim time (ns)."""
        return self.steps * self.step_ns

    # --- faults ---------------------------------------------------------------------------
    def set_faults(self, settings: Mapping[str, Any]) -> None:
        """Change ``fault.*`` values; a push impulse that is set acts at the next instant.

        :raises ValueError: for a bad value (nothing is changed then).
        """
        faults = self._checked_faults({**self.fault_values, **settings})
        self.fault_values.update(settings)
        self._apply(faults)
        if 'fault.push_impulse_ns' in settings and faults.push_impulse_ns != (0.0, 0.0):
            self.push_pending = True

    def _checked_faults(self, values: Mapping[str, Any]) -> Faults:
        faults = parse_faults(values, self.rpm_limit)
        if self.can_in_the_loop and any(kind is not None for kind, _ in faults.motor):
            raise ValueError('fault.motor_* act on the motor model, which can_in_the_loop '
                             'does not run: fail the controller instead (motor_driver '
                             'emulate.motor_open, emulate.v_in_v, ...)')
        return faults

    def offer_measured(self, rpm: Sequence[float], now_s: float) -> str | None:
        """CAN in the loop: take the four measured signed rpm (NaN: not known) at ``now_s``.

        The known ones become the wheels' speeds (clamped to the rpm limit); the unknown ones
        coast.  Returns why the measurement was refused (not four numbers, or infinite), or None.
        """
        values = np.asarray(rpm, dtype=float)
        if values.shape != self.gate.rpm.shape or np.isinf(values).any():
            return f'wheel_rpm/measured must be 4 finite numbers or NaN, got {rpm!r}'
        known = np.isfinite(values)
        clamped = np.clip(np.where(known, values, 0.0), -self.rpm_limit, self.rpm_limit)
        reason = self.gate.offer(clamped, now_s)
        if reason is None:
            self.measured_known = tuple(bool(k) for k in known)
        return reason

    def _apply(self, faults: Faults) -> None:
        self.faults = faults
        for i, (kind, value) in enumerate(faults.sensor):
            self.sim.sensors.set_fault(i, kind, value)
        self._motor_faults = None   # re-applied with the command on the next step

    def push(self) -> tuple[float, float]:
        """Apply the pending push impulse (base_link, N s) once; return it.

        The impulse is then set back to zero, as physics_sim sets its parameter back.
        """
        jx, jy = self.faults.push_impulse_ns
        yaw, duration = self.snapshots.read().yaw, self.faults.push_duration_s
        force = ((jx * math.cos(yaw) - jy * math.sin(yaw)) / duration,
                 (jx * math.sin(yaw) + jy * math.cos(yaw)) / duration)
        self.sim.push(force, duration)
        self.push_pending = False
        self.set_faults({'fault.push_impulse_ns': [0.0, 0.0]})
        return jx, jy

    # --- stepping -------------------------------------------------------------------------
    def steps_to_event(self) -> int:
        """Count the steps to the next state message or command timeout.

        Commands only arrive between such runs, so nothing else happens inside one.
        """
        steps = self.steps
        n = None                                  # the nearest message, in plain ints
        for _, p in self._due_every:
            k = p - steps % p
            if n is None or k < n:
                n = k
        deadline = self.gate.deadline_s()
        if deadline is not None:
            to_deadline = math.ceil(deadline * 1e9 / self.step_ns - steps - 1e-6)
            if to_deadline > 0:
                n = min(n, to_deadline)
        return n

    def advance(self, n: int) -> list[str]:
        """Step ``n`` times with the gate's command; return the state topics due now.

        A non-finite state is never handed on: the car is put back at rest, counted in
        :attr:`diverged`, and nothing is due.
        """
        rpm, coast = self.gate.output(self.now_ns * 1e-9)
        if self.can_in_the_loop:
            # a stale or missing measurement: the wheel's speed is unknown, it coasts
            if self.gate.mode(self.now_ns * 1e-9) != 'active':
                coast = True
            motor = tuple(('followed', 0.0) if known and not coast else ('failed', 0.0)
                          for known in self.measured_known)
        else:
            motor = tuple(('failed', 0.0) if coast else f for f in self.faults.motor)
        if motor != self._motor_faults:
            for i, (kind, value) in enumerate(motor):
                self.sim.set_motor_fault(i, kind, value)
            self._motor_faults = motor
        self.sim.step(self.step_ns * 1e-9, rpm, n)
        self.steps += n
        steps = self.steps
        due = [name for name, p in self._due_every if steps % p == 0]
        if due and not math.isfinite(float(np.add.reduce(self.sim.x, axis=None))):
            self.diverged += 1
            self.sim.reset()
            self._motor_faults = None
            return []
        return due
