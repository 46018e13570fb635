"""The car in 6 DOF over the plate: N cars stepped together, or one through :class:`CarSim`.

Use::

    values = load_params_file('config/prototype.yaml')
    sim = CarSim(values, seed=1)              # resting on its auxiliary wheels at the origin
    for _ in range(1000):
        sim.step(0.001, [-3500, -3500, 3500, 3500])   # signed rpm, LF RF LR RR
    s = sim.state                              # CarState: pose, twist, gaps, rpm, forces...
    r = sim.read_sensors()                     # SensorReadings of the four height sensors

:class:`CarBatch` is the same for N cars (arrays (N, ...)); the physics is the compiled kernel of
:mod:`pmeds_ros.physics.car_kernel` (semi-implicit Euler at ``car.physics_rate_hz``; see there),
the EDW forces a tabulated map of the configured model (:mod:`pmeds_ros.edw.forcemap`).

Faults for the physics_sim node: :meth:`CarBatch.set_motor_fault` (failed = coasting, capped),
:meth:`CarBatch.push` (horizontal force for a while), ``sensors.set_fault`` (dead, stuck, ...).
Commands that are NaN or inf are refused element-wise (the last valid one is kept); finite
commands are clamped to ``motor.rpm_limit``.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from pmeds_ros import conventions as cv
from pmeds_ros.edw.forcemap import force_map_for
from pmeds_ros.edw.model import equilibrium_gap, make_edw_model
from pmeds_ros.params import check_values, merged
from pmeds_ros.physics import car_kernel as k
from pmeds_ros.physics.car_params import (ALL_CAR_PARAMS, CAR_PARAMS, CarParams, pack_params,
                                          stability_problems)
from pmeds_ros.physics.car_playback import play
from pmeds_ros.physics.car_specs import weight_share_n
from pmeds_ros.physics.car_state import N_SNAP, CarState, make_state, snapshot
from pmeds_ros.physics.motor import MOTOR_FAULTS, MOTOR_PARAMS
from pmeds_ros.physics.sensors import HeightSensors, SensorReadings

__all__ = ['ALL_CAR_PARAMS', 'CAR_PARAMS', 'PARALLEL_FROM_CARS', 'CarBatch', 'CarSim',
           'CarState', 'stability_problems']

#: Batches this large step on all CPU cores (smaller ones on one: threads cost ~10 us).
PARALLEL_FROM_CARS = 64


class CarBatch:
    """N cars stepped together by the compiled kernel (all arrays have a leading axis N).

    :param values: parameter values (car.*, motor.*, sensor.*, edw.*, plate.*); missing keys
        take the defaults of :data:`ALL_CAR_PARAMS`.
    :param seed: seed of the sensors' noise (the physics itself is deterministic).
    :param n_cars: number of cars.
    :raises ValueError: when a value is out of range (all problems in one message).
    """

    def __init__(self, values: Mapping[str, Any], seed: int = 0, n_cars: int = 1) -> None:
        v = merged(ALL_CAR_PARAMS, values)
        problems = check_values(CAR_PARAMS + MOTOR_PARAMS, v)
        problems = problems or stability_problems(v)
        if problems:
            raise ValueError('; '.join(problems))
        self.values = v
        self.p = CarParams.of(v)
        self.n_cars = int(n_cars)
        self.model = make_edw_model(v)
        self.force_map = force_map_for(v)
        self.params = pack_params(v, self.force_map)
        self.dt_s = 1.0 / float(self.p.car.physics_rate_hz)
        self.rng = np.random.default_rng(seed)
        self.sensors = HeightSensors(v, self.rng, self.n_cars)
        self.x = np.zeros((self.n_cars, k.N_STATE))
        self.inputs = np.zeros((self.n_cars, k.N_INPUT))
        self.inputs[:, k.I_CMD:k.I_CMD + 4] = np.nan
        self.out = np.zeros((self.n_cars, k.N_OUTPUT))
        self._ds = np.zeros((self.n_cars, k.N_STATE))
        self._snap = np.zeros((self.n_cars, N_SNAP))
        self.time_s = 0.0
        self._state: CarState | None = None
        self.reset()
        self._kernel = k.step_parallel if self.n_cars >= PARALLEL_FROM_CARS else k.step
        # Compile (or load from the disk cache) now, not on the first step of a running node.
        self._kernel(self.x, self.inputs, self.params, self.force_map.table, self.out,
                     self.dt_s, 0)

    def reset(self, x: float = 0.0, y: float = 0.0, yaw: float = 0.0, v_x: float = 0.0,
              wheel_rpm: Sequence[float] | None = None, heave: float | None = None,
              car: int | slice = slice(None)) -> None:
        """Place car(s) level at (x, y, yaw) moving at v_x, wheels spinning at ``wheel_rpm``.

        With ``heave`` None the car sits on its auxiliary wheels, or, when the wheels lift
        more than its weight, level at the mean of the wheels' equilibrium gaps (motors'
        integral terms preset to hold their load), so a test or a node can start in hover.
        Clears the motor faults and pushes of those cars; the time restarts at 0 when all cars
        are reset.
        """
        rpm = np.zeros(4) if wheel_rpm is None else cv.as_wheel_array(wheel_rpm)
        rpm = np.clip(rpm, -self.p.motor.rpm_limit, self.p.motor.rpm_limit)
        if heave is None:
            heave = self._rest_or_hover_heave(rpm, v_x)
        h = self.p.car.cg_height_m
        s = np.zeros(k.N_STATE)
        s[k.S_POS:k.S_POS + 3] = (x, y, heave + h)
        s[k.S_QUAT:k.S_QUAT + 4] = (np.cos(yaw / 2.0), 0.0, 0.0, np.sin(yaw / 2.0))
        s[k.S_VEL:k.S_VEL + 2] = (v_x * np.cos(yaw), v_x * np.sin(yaw))
        s[k.S_WHEEL:k.S_WHEEL + 4] = cv.rpm_to_rad_s(rpm)
        s[k.S_CMD:k.S_CMD + 4] = rpm
        self.x[car] = s
        self.inputs[car] = 0.0
        self.inputs[car, k.I_CMD:k.I_CMD + 4] = np.nan
        k.evaluate(self.x, self.inputs, self.params, self.force_map.table, self.out, self._ds)
        load = (self.params[k.P_SLIP_RADIUS] * self.out[:, k.O_THRUST:k.O_THRUST + 4]
                + self.params[k.P_FRICTION] * self.x[:, k.S_WHEEL:k.S_WHEEL + 4])[car]
        self._hold_speed(car, rpm, load)
        if car == slice(None):
            self.time_s = 0.0
        self._state = None

    def _hold_speed(self, car: int | slice, rpm: np.ndarray, load: np.ndarray) -> None:
        """Start each controller holding ``rpm`` against ``load`` (N m), as after a long spin.

        Running in speed mode at its set-point, the integral term carrying the load.
        """
        p = self.params
        erpm = rpm * p[k.P_POLE_PAIRS]
        running = np.abs(erpm) >= p[k.P_MIN_ERPM]
        iq = np.clip(load / k.torque_constant(p), -p[k.P_CURRENT_MAX], p[k.P_CURRENT_MAX])
        omega_e = cv.rpm_to_rad_s(rpm) * p[k.P_POLE_PAIRS]
        x = self.x[car]
        x[..., k.S_RUNNING:k.S_RUNNING + 4] = running
        x[..., k.S_SET:k.S_SET + 4] = np.where(running, erpm, 0.0)
        x[..., k.S_ITERM:k.S_ITERM + 4] = np.where(running, iq / p[k.P_CURRENT_MAX], 0.0)
        x[..., k.S_IQ:k.S_IQ + 4] = np.where(running, iq, 0.0)
        x[..., k.S_VQ:k.S_VQ + 4] = omega_e * p[k.P_FLUX] + np.where(running, p[k.P_R] * iq, 0.0)
        self.x[car] = x

    def _rest_or_hover_heave(self, rpm: np.ndarray, v_x: float) -> float:
        rest = float(self.p.car.resting_gap_m)
        share = weight_share_n(self.values)
        gaps = equilibrium_gap(self.model, rpm, share, v_x, lo_m=0.0, hi_m=0.2)
        return max(rest, float(np.mean(gaps)))

    def step(self, dt: float | None = None, rpm_command: Sequence[float] | None = None,
             n_steps: int = 1) -> None:
        """Advance by ``n_steps`` steps of ``dt`` (default ``1 / car.physics_rate_hz``).

        :param dt: step (s); keep it near the default, the integrator is fixed-step.
        :param rpm_command: signed rpm (4,) for every car or (N, 4); None keeps the last.
        :param n_steps: steps with this command (one call, much faster than a Python loop).
        """
        dt = self.dt_s if dt is None else float(dt)
        if not dt > 0.0:
            raise ValueError(f'dt must be positive, got {dt}')
        if rpm_command is not None:
            try:
                self.inputs[:, k.I_CMD:k.I_CMD + 4] = rpm_command
            except (ValueError, TypeError):
                raise ValueError(f'rpm_command must be 4 numbers {cv.WHEELS} or '
                                 f'({self.n_cars}, 4), got {rpm_command!r}') from None
        self._kernel(self.x, self.inputs, self.params, self.force_map.table, self.out, dt,
                     int(n_steps))
        self.time_s += dt * n_steps
        self._state = None

    def set_motor_fault(self, wheel: int | str, kind: str | None, cap_rpm: float = 0.0,
                        car: int | slice = slice(None)) -> None:
        """Fail a motor ('failed': it coasts), cap it ('capped' at ``cap_rpm``), or clear it.

        :raises ValueError: for an unknown wheel or fault kind, or a non-finite cap.
        """
        index = cv.WHEELS.index(wheel) if isinstance(wheel, str) else int(wheel)
        if not 0 <= index < cv.N_WHEELS:
            raise ValueError(f'wheel index {wheel} is not in 0..3')
        if kind is not None and kind not in MOTOR_FAULTS:
            raise ValueError(f'unknown motor fault {kind!r}; known: {", ".join(MOTOR_FAULTS)}')
        if not np.isfinite(cap_rpm):
            raise ValueError(f'cap_rpm must be finite, got {cap_rpm}')
        self.inputs[car, k.I_FAULT + index] = 0 if kind is None else MOTOR_FAULTS[kind]
        self.inputs[car, k.I_CAP + index] = abs(cap_rpm)

    def push(self, force_n: Sequence[float], duration_s: float,
             car: int | slice = slice(None), frame: str = 'odom') -> None:
        """Apply a horizontal force (x, y; N) at the CG for ``duration_s`` seconds.

        The force is held fixed in odom for the whole push; with ``frame='base_link'`` it is
        given along the car's heading at the moment of the call.  It is clipped to 100 times
        the car's weight so the state stays finite.  Impulse = force x duration.

        :raises ValueError: for a non-finite force or duration, or an unknown frame.
        """
        f = np.zeros((self.n_cars, 3))
        f[:, :2] = np.asarray(force_n, dtype=float).reshape(2)
        if not (np.all(np.isfinite(f)) and np.isfinite(duration_s)):
            raise ValueError('push force and duration must be finite')
        if frame == 'base_link':
            yaw = np.broadcast_to(self.state.yaw, (self.n_cars,))
            c, s = np.cos(yaw), np.sin(yaw)
            f[:, 0], f[:, 1] = c * f[:, 0] - s * f[:, 1], s * f[:, 0] + c * f[:, 1]
        elif frame != 'odom':
            raise ValueError(f"push frame must be 'odom' or 'base_link', got {frame!r}")
        cap = 100.0 * self.p.car.mass_kg * max(self.p.car.gravity_m_s2, 1.0)
        norm = np.hypot(f[:, 0], f[:, 1])
        f *= np.minimum(1.0, cap / np.maximum(norm, 1e-300))[:, None]
        self.inputs[car, k.I_PUSH:k.I_PUSH + 3] = f[car]
        self.inputs[car, k.I_PUSH_LEFT] = max(0.0, float(duration_s))

    def play(self, dt: float | None, commands: np.ndarray,
             record_every: int = 1) -> tuple[np.ndarray, CarState]:
        """Step once per row of ``commands`` in one compiled call; return what was recorded.

        :param dt: step (s), None for ``1 / car.physics_rate_hz``.
        :param commands: (T, 4) for every car or (T, N, 4) signed rpm, one row per step
            (NaN keeps the latched command, as in :meth:`step`).
        :param record_every: record the state every this many steps (and after the last).
        :returns: the record times (R,) and a :class:`CarState` whose arrays lead with (R, N)
            (with (R,) for :class:`CarSim`).
        """
        dt = self.dt_s if dt is None else float(dt)
        every = int(record_every)
        if not (dt > 0.0 and every >= 1):
            raise ValueError(f'dt must be positive and record_every >= 1, got {dt}, {every}')
        commands = np.asarray(commands, dtype=float)
        if commands.ndim == 2:
            commands = np.broadcast_to(commands[:, None, :], (len(commands), self.n_cars, 4))
        if commands.shape[1:] != (self.n_cars, 4):
            raise ValueError(f'commands must be (T, 4) or (T, {self.n_cars}, 4), got '
                             f'{commands.shape}')
        n_steps = commands.shape[0]
        index = np.append(np.arange(0, n_steps, every), n_steps)
        record = np.empty((len(index), self.n_cars, k.N_STATE))
        # always a writable C array: a read-only broadcast view (one car) would be another
        # numba signature, compiled again (17 s) instead of loaded from the cache
        play(self.x, self.inputs, self.params, self.force_map.table, self.out, dt,
             np.require(commands, float, ('C', 'W')), every, record)
        times = self.time_s + index * dt
        self.time_s += n_steps * dt
        self._state = None
        flat = record.reshape(-1, k.N_STATE)
        inputs = np.tile(self.inputs, (len(index), 1))   # faults held during the play
        out = np.empty((len(flat), k.N_OUTPUT))
        snap = np.empty((len(flat), N_SNAP))
        snapshot(flat, inputs, self.params, self.force_map.table, out, snap)
        shape = (len(index), self.n_cars)
        state = make_state(0.0, flat.reshape(*shape, -1), out.reshape(*shape, -1),
                           snap.reshape(*shape, -1), self.params)
        return times, state

    @property
    def state(self) -> CarState:
        """The current state of all cars (computed on first access after a step)."""
        if self._state is None:
            snapshot(self.x, self.inputs, self.params, self.force_map.table, self.out,
                     self._snap)
            self._state = make_state(self.time_s, self.x, self.out, self._snap, self.params)
        return self._state

    def read_sensors(self, stamp_s: float | None = None) -> SensorReadings:
        """Sample the height sensors of all cars now (stamp defaults to the sim time)."""
        s = self.state
        true_range = self.sensors.true_range(s.heave, s.pitch, s.roll)
        return self.sensors.sample(self.time_s if stamp_s is None else stamp_s, true_range)


class CarSim(CarBatch):
    """One car: :class:`CarBatch` with N = 1 whose state and readings drop the car axis."""

    def __init__(self, values: Mapping[str, Any], seed: int = 0) -> None:
        """Build one car; see :class:`CarBatch` for the arguments."""
        super().__init__(values, seed, n_cars=1)

    @property
    def state(self) -> CarState:
        """The car's current state, arrays without the car axis."""
        if self._state is None:
            snapshot(self.x, self.inputs, self.params, self.force_map.table, self.out,
                     self._snap)
            self._state = make_state(self.time_s, self.x, self.out, self._snap, self.params,
                                     car=0)
        return self._state

    def play(self, dt: float | None, commands: np.ndarray,
             record_every: int = 1) -> tuple[np.ndarray, CarState]:
        """Like :meth:`CarBatch.play` for (T, 4) commands; the record arrays lead with (R,)."""
        times, state = super().play(dt, commands, record_every)
        return times, state.select_along(1, 0)

    def read_sensors(self, stamp_s: float | None = None) -> SensorReadings:
        """Sample the four height sensors now: ``range_m`` and ``valid`` shaped (4,)."""
        r = super().read_sensors(stamp_s)
        return SensorReadings(r.stamp_s, r.range_m[0], r.valid[0])
