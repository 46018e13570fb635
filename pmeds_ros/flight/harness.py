"""The supervisor core flown against simple plants, in one process (no rclpy).

- :class:`ClosedLoop`: the supervisor flying the car model (physics at 1 kHz, the supervisor
  at 200 Hz) on the model's true gaps, rates, speed and rpm; the gap estimator is left out.
- :class:`QuasiStaticCar`: a stand-in plant for mode tests: wheels follow their commands, the
  car sits at its equilibrium gap.

These are the control tests' plants (they lived in ``test/control`` before).  A whole flight
as the graph flies it, estimator and scenario included, is :mod:`pmeds_ros.flight.inprocess`.
"""

from __future__ import annotations

from typing import Any, Callable, Mapping

import numpy as np

from pmeds_ros.control.inputs import GapInput
from pmeds_ros.physics.car_specs import weight_share_n


def level_gap(gap_m: float, heave_rate: float = 0.0, valid: bool = True) -> GapInput:
    """Return a level GapInput at ``gap_m`` under every wheel."""
    return GapInput(np.full(4, gap_m), gap_m, heave_rate, valid=valid)


class QuasiStaticCar:
    """A stand-in plant for mode tests: wheels follow commands, the car sits at its gap.

    Measured rpm equal the last command; the gap is the model's equilibrium gap for the mean
    |rpm| (never below the resting gap); speed and yaw rate are set by the test.
    """

    def __init__(self, sup: Any, model: Any, values: Mapping[str, Any]) -> None:
        """Bind the supervisor core, the EDW model and the car's values."""
        from pmeds_ros.edw.model import equilibrium_gap
        self.sup, self.model = sup, model
        self.share = weight_share_n(values)
        self.resting = values['car.resting_gap_m']
        # Equilibrium gap against mean |rpm|, tabulated once (bisection per step is slow).
        self.rpm_table = np.linspace(0.0, 6000.0, 601)
        self.gap_table = equilibrium_gap(model, self.rpm_table, self.share, lo_m=0.0, hi_m=0.1)
        self.v_x = 0.0
        self.yaw_rate = 0.0
        self.gap_ok = True
        self.feed = {'gap': True, 'odom': True, 'rpm': True}
        self.rpm_offset = np.zeros(4)
        self.lift_fails = False

    def gap(self) -> float:
        """Return the gap the car sits at for the current command (m)."""
        n = float(np.mean(np.abs(self.sup.command)))
        if self.lift_fails or n < 1.0:
            return self.resting
        return max(self.resting, float(np.interp(n, self.rpm_table, self.gap_table)))

    def step(self, t: float) -> tuple:
        """Feed the inputs at ``t`` and run one supervisor update; return (command, status)."""
        if self.feed['gap']:
            self.sup.set_gap(t, level_gap(self.gap(), valid=self.gap_ok))
        if self.feed['odom']:
            self.sup.set_odom(t, self.v_x, self.yaw_rate)
        if self.feed['rpm']:
            self.sup.set_measured_rpm(t, self.sup.command + self.rpm_offset)
        return self.sup.update(t)

    def run(self, t0: float, duration: float, dt: float = 0.005) -> tuple:
        """Step from ``t0`` for ``duration`` seconds; return (end time, commands, statuses)."""
        commands, statuses = [], []
        n = int(round(duration / dt))
        for i in range(1, n + 1):
            c, s = self.step(t0 + i * dt)
            commands.append(c)
            statuses.append(s)
        return t0 + n * dt, np.array(commands), statuses


#: Supervisor phases, logged by index.
PHASES = ('', 'braking', 'descending', 'landed')


class ClosedLoop:
    """The supervisor flying the car model: physics at 1 kHz, the supervisor at 200 Hz.

    The supervisor sees the model's true gaps, chassis rates, speed and wheel rpm (the gap
    estimator is tested on its own); ``log`` keeps one row per supervisor step.
    """

    def __init__(self, sup: Any, sim: Any, rate_hz: float = 200.0) -> None:
        """Bind the supervisor core and the car (:class:`pmeds_ros.physics.car.CarSim`)."""
        self.sup, self.sim = sup, sim
        self.dt = 1.0 / rate_hz
        self.substeps = int(round(self.dt / sim.dt_s))
        self.t = 0.0
        self.log = []
        self.feed = {'gap': True, 'odom': True, 'rpm': True}

    def sense(self) -> Any:
        """Feed the supervisor the car's state now; return that state."""
        s = self.sim.state
        t = self.t
        if self.feed['gap']:
            self.sup.set_gap(t, GapInput(s.gap_m.copy(), float(s.heave), float(s.heave_rate),
                                         float(s.pitch), float(s.pitch_rate), float(s.roll),
                                         float(s.roll_rate), True))
        if self.feed['odom']:
            self.sup.set_odom(t, float(s.velocity_base[0]), float(s.angular_velocity_base[2]),
                              float(s.velocity_base[1]))
        if self.feed['rpm']:
            self.sup.set_measured_rpm(t, s.wheel_rpm.copy())
        return s

    def run(self, duration: float, on_step: Callable | None = None) -> Any:
        """Fly for ``duration`` seconds; ``on_step(self, state)`` may act each step."""
        for _ in range(int(round(duration / self.dt))):
            s = self.sense()
            if on_step is not None:
                on_step(self, s)
            cmd, status = self.sup.update(self.t)
            self.log.append((self.t, status.mode, float(s.velocity_base[0]),
                             float(s.angular_velocity_base[2]), float(s.heave),
                             float(s.heave_rate), float(np.min(s.gap_m)), *s.wheel_rpm,
                             *cmd, status.target_speed, bool(s.airborne),
                             PHASES.index(status.phase)))
            self.sim.step(self.sim.dt_s, cmd, n_steps=self.substeps)
            self.t += self.dt
        return self.sup.status()

    def array(self, since: float = 0.0) -> dict[str, np.ndarray]:
        """Return the log from time ``since`` as a dict of arrays."""
        names = ('t', 'mode', 'v', 'yaw_rate', 'heave', 'heave_rate', 'min_gap',
                 'rpm_lf', 'rpm_rf', 'rpm_lr', 'rpm_rr', 'cmd_lf', 'cmd_rf', 'cmd_lr',
                 'cmd_rr', 'target_speed', 'airborne', 'phase')
        rows = np.array([r for r in self.log if r[0] >= since - 1e-9], dtype=float)
        return {n: rows[:, i] for i, n in enumerate(names)}
