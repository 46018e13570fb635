"""Feedback loops of the supervisor: speed and yaw-rate tracking, heave/pitch/roll damping.

The open-loop speed equilibrium is unstable (above the thrust peak a faster car sees more
forward thrust: positive feedback), so the force model's feedforward alone drifts; the PI loop
on measured speed holds the target.  Outputs are wanted accelerations, which the supervisor
scales by mass or inertia into the wanted wrench.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class TrackingLoop:
    """Feedforward plus PI on a rate error, with a bounded, conditionally frozen integral.

    :param kp: proportional gain, wanted acceleration per unit error, 1/s.
    :param ki: integral gain, 1/s^2.
    :param integral_limit: bound on the integral's contribution (acceleration units).
    """

    kp: float
    ki: float
    integral_limit: float
    integral: float = 0.0

    def reset(self) -> None:
        """Forget the integral (on (re)engagement)."""
        self.integral = 0.0

    def release(self, measured: float, dt: float, tau: float) -> None:
        """Let the integral's push along ``measured`` go, with time constant ``tau``.

        Used while the goal lowers the magnitude: what the integral built up to drive the
        car on (against a turn's drag, say) must not push it faster once that load goes.
        """
        if self.integral * measured > 0.0 and dt > 0.0:
            self.integral *= tau / (tau + dt) if tau > 0.0 else 0.0

    def step(self, reference: float, reference_rate: float, measured: float, dt: float,
             saturated: bool = False) -> float:
        """Return the wanted acceleration for this step.

        :param reference: shaped target (speed or yaw rate).
        :param reference_rate: its rate, used as feedforward acceleration.
        :param measured: measured value.
        :param dt: time step, s.
        :param saturated: True when the last allocation could not deliver this loop's
            output; the integral is then frozen (anti-windup).
        """
        error = reference - measured
        if not saturated and dt > 0.0:
            lim = self.integral_limit
            self.integral = min(max(self.integral + self.ki * error * dt, -lim), lim)
        return reference_rate + self.kp * error + self.integral


def _clip(x: float, limit: float) -> float:
    return min(max(x, -limit), limit)


@dataclass(frozen=True)
class Damping:
    """Added damping of the chassis modes from the gap estimate (force per rate), clipped.

    The clip keeps each request inside what the motors can follow at the mode's frequency:
    a clipped request stays in phase with the rate (it still removes energy every cycle),
    whereas a request the torque-limited motors cannot follow comes back late, and late
    damping pumps the mode instead.
    """

    heave: float
    pitch: float
    roll: float
    heave_max: float = float('inf')
    moment_max: float = float('inf')

    def wrench_change(self, heave_rate: float, pitch_rate: float,
                      roll_rate: float) -> tuple[float, float, float]:
        """Return the wanted change of (lift N, pitch moment N m, roll moment N m).

        Rising (positive heave rate) asks for less lift; a positive pitch rate (nose going
        down, REP-103) asks for a negative pitch moment; likewise for roll.
        """
        return (_clip(-self.heave * heave_rate, self.heave_max),
                _clip(-self.pitch * pitch_rate, self.moment_max),
                _clip(-self.roll * roll_rate, self.moment_max))
