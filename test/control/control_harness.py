"""Helpers of the supervisor-core tests: a level gap estimate and a quasi-static stand-in car."""

import numpy as np

from pmeds_ros.control.inputs import GapInput


def random_bounded_lsq(seed):
    """Return a random bounded least-squares problem ``(a, b, lo, hi)`` of four unknowns.

    Badly scaled columns, some bounds fixing their unknown (``lo == hi``): the cases an
    active-set solver gets wrong first.
    """
    rng = np.random.default_rng(seed)
    m = int(rng.integers(4, 10))
    a = rng.normal(size=(m, 4)) * rng.choice([1e-2, 1.0, 100.0], size=4)
    b = rng.normal(size=m) * rng.choice([0.1, 10.0])
    lo = rng.normal(size=4) - rng.random(4) * 2.0
    hi = lo + rng.random(4) * 3.0 * rng.choice([0.0, 1.0], size=4)
    return a, b, lo, hi


def level_gap(gap_m, heave_rate=0.0, valid=True):
    """Return a level GapInput at ``gap_m`` under every wheel."""
    return GapInput(np.full(4, gap_m), gap_m, heave_rate, valid=valid)


class QuasiStaticCar:
    """A stand-in plant for mode tests: wheels follow commands, the car sits at its gap.

    Measured rpm equal the last command; the gap is the model's equilibrium gap for the mean
    |rpm| (never below the resting gap); speed and yaw rate are set by the test.
    """

    def __init__(self, sup, model, values):
        from pmeds_ros.edw.model import equilibrium_gap
        self.sup, self.model = sup, model
        self.share = values['car.mass_kg'] * 9.80665 / 4.0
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

    def gap(self):
        n = float(np.mean(np.abs(self.sup.command)))
        if self.lift_fails or n < 1.0:
            return self.resting
        return max(self.resting, float(np.interp(n, self.rpm_table, self.gap_table)))

    def step(self, t):
        """Feed the inputs at ``t`` and run one supervisor update; return (command, status)."""
        if self.feed['gap']:
            self.sup.set_gap(t, level_gap(self.gap(), valid=self.gap_ok))
        if self.feed['odom']:
            self.sup.set_odom(t, self.v_x, self.yaw_rate)
        if self.feed['rpm']:
            self.sup.set_measured_rpm(t, self.sup.command + self.rpm_offset)
        return self.sup.update(t)

    def run(self, t0, duration, dt=0.005):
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

    def __init__(self, sup, sim, rate_hz=200.0):
        self.sup, self.sim = sup, sim
        self.dt = 1.0 / rate_hz
        self.substeps = int(round(self.dt / sim.dt_s))
        self.t = 0.0
        self.log = []
        self.feed = {'gap': True, 'odom': True, 'rpm': True}

    def sense(self):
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

    def run(self, duration, on_step=None):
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

    def array(self, since=0.0):
        """Return the log from time ``since`` as a dict of arrays."""
        names = ('t', 'mode', 'v', 'yaw_rate', 'heave', 'heave_rate', 'min_gap',
                 'rpm_lf', 'rpm_rf', 'rpm_lr', 'rpm_rr', 'cmd_lf', 'cmd_rf', 'cmd_lr',
                 'cmd_rr', 'target_speed', 'airborne', 'phase')
        rows = np.array([r for r in self.log if r[0] >= since - 1e-9], dtype=float)
        return {n: rows[:, i] for i, n in enumerate(names)}
