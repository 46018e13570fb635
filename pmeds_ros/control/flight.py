"""Closed-loop flight: re-synchronised nominal rpm, tracking loops, damping and allocation.

One controller serves every airborne mode.  The nominal rpm re-synchronises the wheels to the
measured speed (all wheels at the same |slip|, so their thrusts cancel and lift stays that of
hover: the paper's "adjust twice", done continuously).  The speed and yaw-rate loops and the
heave/pitch/roll damping ask for a wrench; the allocation turns it into rpm inside the rpm,
slew and lift-margin bounds (:mod:`.allocation`).
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from pmeds_ros.conventions import (FRONT_REAR, HOVER_SIGN, hover_rpm, N_WHEELS, plate_rpm,
                                   wheel_positions)
from pmeds_ros.physics.car_specs import weight_share_n

from .allocation import Allocation, allocate, lift_map, N_WRENCH, thrust_map
from .compiled import flight_allocation, law_of, pack_constants
from .force_model import ForceModel, linearise, min_slip_rpm
from .inputs import GapInput
from .loops import Damping, TrackingLoop
from .shaping import ShapedTarget
from .supervisor_params import SupervisorParams, within_motor_ramp

#: Wrench rows whose wanted value starts from the nominal point's (lift, pitch, roll).
KEEP_NOMINAL = np.array([1.0, 0.0, 0.0, 1.0, 1.0])


class FlightController:
    """Speed and yaw-rate tracking with chassis damping, allocated to four rpm.

    :param values: checked supervisor and car parameters.
    :param model: EDW force model.
    """

    def __init__(self, values: Mapping[str, Any], model: ForceModel) -> None:
        """Bind parameters; targets and integrals start at rest."""
        self.model = model
        #: the force law as the compiled kernel takes it (None: numpy only)
        self.law = law_of(model)
        #: False runs the numpy reference even where the compiled kernel could
        self.compiled = True
        self.speed_ref = ShapedTarget(1.0, 1.0, 1.0)
        self.yaw_ref = ShapedTarget(1.0, 1.0, 1.0)
        self.speed_loop = TrackingLoop(0.0, 0.0, 0.0)
        self.yaw_loop = TrackingLoop(0.0, 0.0, 0.0)
        self.thrust_saturated = False
        self.yaw_saturated = False
        #: the last step held a reference near the car (:meth:`.ShapedTarget.govern`)
        self.speed_governed = False
        self.yaw_governed = False
        #: the last step's speed goal was cut to the envelope (:meth:`envelope_speed`)
        self.speed_envelope_limited = False
        #: the last step's yaw goal was cut to the envelope (:meth:`envelope_yaw_rate`)
        self.yaw_envelope_limited = False
        #: seconds left of the thrust hold after a rise was stopped (``stop_hold_s``)
        self.stop_hold_left = 0.0
        self._stopping_rise = False
        self.last: Allocation | None = None
        self.gaps: np.ndarray | None = None
        self.configure(values)
        if self.law is not None:
            # Compile (first run after an install: seconds) or load the kernel now, not in
            # the first control step of a flight.
            self._allocate_compiled(hover_rpm(values['working_rpm']), [0.0] * 4, [0.0] * 4,
                                    np.full(4, values['car.resting_gap_m']), [0.0] * 5,
                                    values['working_rpm'], 0.005, True)

    def configure(self, values: Mapping[str, Any]) -> None:
        """Take new parameter values, keeping targets and integrals where they are."""
        v = values
        # every rpm rate within the controllers' set-point ramp: what the motors can follow
        self.p = p = SupervisorParams.of(within_motor_ramp(v))
        self.mass = float(p.car.mass_kg)
        self.weight_share = weight_share_n(v)
        self.positions = wheel_positions(p.car.wheelbase_m, p.car.track_m)
        self._x, self._y = self.positions[:, 0].tolist(), self.positions[:, 1].tolist()
        self._hover_sign, self._front = HOVER_SIGN.tolist(), (FRONT_REAR > 0).tolist()
        self.lift_map = lift_map(self.positions)
        self.thrust_map = thrust_map(self.positions)
        self.slip_radius = float(v.get('edw.slip_radius_m', p.edw.outer_radius_m))
        share = self.weight_share
        low_gap = p.car.resting_gap_m + p.low_gap_margin_m
        self.min_slip = min_slip_rpm(self.model, p.lift_margin * share, low_gap,
                                     p.rpm_max)
        self.weights = np.array([p.weight_lift, p.weight_thrust, p.weight_yaw,
                                 p.weight_pitch, p.weight_roll], dtype=float)
        self._constants = pack_constants(
            self.lift_map, self.thrust_map, KEEP_NOMINAL, self.weights,
            p.regularisation_per_rpm, p.rate_weight_per_rpm,
            p.sum_rate_weight_per_rpm, p.rpm_max, self.min_slip, self.slip_radius)
        self.damping = Damping(p.heave_damping_n_s_m, p.pitch_damping_n_m_s,
                               p.roll_damping_n_m_s, p.heave_damping_max_n,
                               p.attitude_damping_max_n_m)
        for loop, kp, ki in ((self.speed_loop, p.speed_kp, p.speed_ki),
                             (self.yaw_loop, p.yaw_kp, p.yaw_ki)):
            loop.kp, loop.ki, loop.integral_limit = kp, ki, p.integral_limit_m_s2
        for shaper, accel, decel, jerk in (
                (self.speed_ref, p.accel_max_m_s2, p.decel_max_m_s2, p.jerk_max_m_s3),
                (self.yaw_ref, p.yaw_accel_max_rad_s2, p.yaw_accel_max_rad_s2,
                 p.yaw_jerk_max_rad_s3)):
            shaper.accel_max, shaper.decel_max, shaper.jerk_max = accel, decel, jerk
        self.speed_ref.bound = p.max_speed_m_s
        self.speed_ref.brake_jerk_max = p.brake_jerk_max_m_s3
        self.speed_ref.stop_jerk_max = p.stop_jerk_max_m_s3
        self.yaw_ref.bound = p.max_yaw_rate_rad_s

    def reset(self, speed: float = 0.0, yaw_rate: float = 0.0) -> None:
        """Re-engage: targets start from the given state, integrals from zero."""
        self.speed_ref.reset(speed)
        self.yaw_ref.reset(yaw_rate)
        self.speed_loop.reset()
        self.yaw_loop.reset()
        self.thrust_saturated = self.yaw_saturated = False
        self.speed_governed = self.yaw_governed = False
        self.stop_hold_left, self._stopping_rise = 0.0, False
        self.gaps = None

    def filter_gaps(self, gaps: np.ndarray, dt: float) -> np.ndarray:
        """Return the low-passed gaps the force model is evaluated at.

        The nearly undamped heave and pitch modes ripple every wheel's thrust at ~6 Hz;
        cancelling that ripple through rpm would drive those very modes (lift and thrust
        change together with rpm), and the ripple averages out in the speed anyway.
        """
        gaps = np.asarray(gaps, dtype=float)
        tau = self.p.gap_filter_s
        if self.gaps is None or tau <= 0.0:
            self.gaps = gaps.copy()
        else:
            k = dt / (tau + dt)
            self.gaps = np.array([f + (g - f) * k for f, g in zip(self.gaps.tolist(),
                                                                  gaps.tolist())])
        return self.gaps

    def nominal_rpm(self, magnitude: float, v_x: float, yaw_rate: float) -> np.ndarray:
        """Return the re-synchronised rpm: every wheel at slip ``magnitude`` (front -, rear +).

        Cruise at v needs |n_rear| = |n_front| + 2 v 60 / (2 pi r_slip) (DESIGN §2); on a turn
        each wheel is synchronised to its own plate-relative speed.
        """
        return np.array(self._nominal(magnitude, self._wheel_speeds(v_x, yaw_rate, 0.0)[0]))

    def thrust_n(self, rpm: np.ndarray, odom: tuple[float, float, float],
                 gaps: np.ndarray) -> np.ndarray:
        """Return the model's thrust (N, +x) of each wheel at signed ``rpm`` (k, 4)."""
        rpm = np.asarray(rpm, dtype=float)
        speeds, lateral = self._wheel_speeds(*odom)
        n = rpm.size
        f = self.model.forces(rpm.reshape(-1), np.resize(speeds, n), np.resize(lateral, n),
                              np.resize(np.asarray(gaps, dtype=float), n))
        return np.asarray(f.thrust_n, dtype=float).reshape(rpm.shape)

    # Per wheel in plain floats: numpy on four values costs more than the arithmetic.
    def _wheel_speeds(self, v: float, wz: float, v_y: float) -> tuple[list, list]:
        """Return each wheel's plate-relative forward and lateral speed, m/s."""
        return ([v - wz * y for y in self._y], [v_y + wz * x for x in self._x])

    def _nominal(self, magnitude: float, v_wheel: list) -> list:
        return [plate_rpm(u, self.slip_radius) + sign * magnitude
                for u, sign in zip(v_wheel, self._hover_sign)]

    def step(self, command: np.ndarray, dt: float, magnitude: float, goal_speed: float,
             goal_yaw_rate: float, odom: tuple[float, float, float], gap: GapInput,
             lift_margin: bool, decel: float | None = None) -> np.ndarray:
        """Return the allocated rpm that tracks the shaped goals and damps the chassis.

        :param command: last rpm command (4,): linearisation point and slew origin.
        :param dt: time step, s.
        :param magnitude: |slip| rpm of the nominal (re-synchronised) point.
        :param goal_speed: wanted forward speed, m/s (shaped here).
        :param goal_yaw_rate: wanted yaw rate, rad/s (shaped here).
        :param odom: measured forward speed (m/s), yaw rate (rad/s) and lateral speed (m/s).
        :param gap: a usable gap estimate.
        :param lift_margin: keep every wheel's |slip| above the lift-margin slip.
        :param decel: braking limit of the speed target for this step (faults).
        """
        v, wz, v_y = odom
        p = self.p
        speeds, lateral = self._wheel_speeds(v, wz, v_y)
        goal_speed = self.envelope_speed(goal_speed, goal_yaw_rate, wz)
        goal_yaw_rate = self.envelope_yaw_rate(goal_yaw_rate, v)
        holding = self._stop_hold(goal_speed, v, dt)
        if not holding:
            self.speed_ref.step(goal_speed, dt, decel)
        self.yaw_ref.step(goal_yaw_rate, dt)
        # Saturation-aware targets (docs/control.md): a reference the car cannot follow is
        # held a lead ahead of it (its integral sees no more error than that lead); a lowered
        # goal brakes from where the car is, and the integral's push along the motion goes.
        self.speed_governed = not holding and self.speed_ref.govern(
            v, p.speed_lead_max_m_s, goal_speed)
        self.yaw_governed = self.yaw_ref.govern(wz, p.yaw_lead_max_rad_s, goal_yaw_rate)
        if self.speed_ref.lowering(goal_speed):
            self.speed_loop.release(v, dt, p.brake_release_s)
        if self.yaw_ref.lowering(goal_yaw_rate):
            self.yaw_loop.release(wz, dt, p.brake_release_s)
        gaps = self.filter_gaps(gap.gaps, dt)
        accel = 0.0 if holding else self.speed_loop.step(
            self.speed_ref.value, self.speed_ref.rate, v, dt, self.thrust_saturated)
        yaw_accel = self.yaw_loop.step(self.yaw_ref.value, self.yaw_ref.rate, wz, dt,
                                       self.yaw_saturated)
        d_lift, d_pitch, d_roll = self.damping.wrench_change(gap.heave_rate, gap.pitch_rate,
                                                             gap.roll_rate)
        # Lift and attitude moments: keep the nominal point's (its passive EDS stiffness holds
        # the hover gap) plus damping; thrust and yaw moment: what the loops ask.
        # In base_link dv_x/dt = F_x / m + wz v_y: a car sliding sideways in a turn (the EDWs
        # hold little laterally) needs thrust just to keep its forward speed, and loses that
        # speed into the slide, or gains it back, as the yaw rate changes (docs/control.md).
        change = [d_lift, self.mass * (accel - wz * v_y),
                  self.p.yaw_inertia_kg_m2 * yaw_accel, d_pitch, d_roll]
        allocate_ = self._allocate_compiled if self.law is not None and self.compiled \
            else self._allocate
        result = allocate_(command, speeds, lateral, gaps, change, magnitude, dt, lift_margin)
        # Anti-windup: freeze an integral while its row is clearly not delivered (thrust and
        # yaw are wanted as the loops ask: change is the whole of those rows).
        # The absolute parts scale with the weight (the prototype: 0.09 N, 0.018 N m; the
        # full-size car: 25 N, 36 N m), so that a large car does not freeze its integrals.
        weight = N_WHEELS * self.weight_share
        self.thrust_saturated = abs(result.residual[1]) > 1e-3 * weight + 0.2 * abs(change[1])
        self.yaw_saturated = abs(result.residual[2]) > \
            0.5e-3 * weight * self.p.car.wheelbase_m + 0.2 * abs(change[2])
        self.last = result
        return result.rpm

    def _stop_hold(self, goal_speed: float, v: float, dt: float) -> bool:
        """Return whether the speed loop holds its thrust at zero this step.

        A goal that ends a rise (lowered while the target still speeds up) starts the hold:
        for ``stop_hold_s`` the loop asks for no thrust and the target sits on the car, at
        rest.  Removing the accelerating thrust changes the signed rpm sum, whose rotor
        momentum pitches the car, and the pitched car's gaps thrust it on the way it was
        accelerating for a pitch period or two, however fast the thrust goes
        (docs/control.md): a loop that braked on that surge at once would add to it.
        """
        ref = self.speed_ref
        stopping = ref.lowering(goal_speed) and ref.rate * (goal_speed - ref.value) < 0.0
        if stopping and not self._stopping_rise:
            self.stop_hold_left = self.p.stop_hold_s
        self._stopping_rise = stopping
        if self.stop_hold_left <= 0.0:
            return False
        self.stop_hold_left -= dt
        ref.reset(v)
        return True

    def envelope_speed(self, goal_speed: float, goal_yaw_rate: float,
                       yaw_rate: float = 0.0) -> float:
        """Return ``goal_speed`` inside the speed x yaw-rate envelope (docs/control.md).

        A steady turn at speed v and yaw rate w slides the car sideways until the EDWs'
        small lateral force carries m w v, and holding v then takes a thrust of m w |v_y|:
        about m^2 w^2 v / k_lateral.  The thrust the wheels have therefore bounds v w^2
        (``envelope_speed_yaw2_m_s3``).  The largest of the goal, the shaped and the
        measured yaw rate counts, so that a turn still winding down keeps the speed inside
        too (the thrust it would take to speed up is what brakes the yaw).
        """
        limit = self.p.envelope_speed_yaw2_m_s3
        w = max(abs(goal_yaw_rate), abs(self.yaw_ref.value), abs(yaw_rate))
        self.speed_envelope_limited = False
        if limit <= 0.0 or w * w * abs(goal_speed) <= limit:
            return goal_speed
        self.speed_envelope_limited = True
        return math.copysign(limit / (w * w), goal_speed)

    def envelope_yaw_rate(self, goal_yaw_rate: float, speed: float) -> float:
        """Return ``goal_yaw_rate`` inside the envelope at the car's measured ``speed``.

        The speed goal is cut to the turn's envelope (:meth:`envelope_speed`), but a car
        brakes only so fast: turned at once, a car still faster than the turn allows slides
        instead (the lateral force cannot bend its path), and as it yaws its forward speed
        turns into the slide (the prototype at 2 m/s told 1 rad/s slid at 1.80 m/s; 1.28
        with this).  So the yaw rate waits for the speed: it grows along the envelope as
        the car slows, the braking going first.
        """
        limit = self.p.envelope_speed_yaw2_m_s3
        self.yaw_envelope_limited = False
        if limit <= 0.0 or goal_yaw_rate * goal_yaw_rate * abs(speed) <= limit:
            return goal_yaw_rate
        self.yaw_envelope_limited = True
        return math.copysign(math.sqrt(limit / abs(speed)), goal_yaw_rate)

    def _allocate(self, command: np.ndarray, speeds: list, lateral: list, gaps: np.ndarray,
                  change: list, magnitude: float, dt: float, lift_margin: bool) -> Allocation:
        """Bound, linearise and allocate with numpy: the reference of :mod:`.compiled`.

        :param command: last rpm command (4,).
        :param speeds: plate-relative forward speed of each wheel, m/s.
        :param lateral: plate-relative lateral speed of each wheel, m/s.
        :param gaps: filtered gap of each wheel, m.
        :param change: the wanted wrench's change from the nominal point's lift, pitch and
            roll, and the wanted thrust and yaw moment.
        :param magnitude: |slip| rpm of the nominal point; ``dt``, ``lift_margin``: as
            :meth:`bounds`.
        """
        n_nom = np.array(self._nominal(magnitude, speeds))
        v_wheel, vy_wheel = np.array(speeds), np.array(lateral)
        lo, hi = self.bounds(command, dt, v_wheel, lift_margin)
        # Linearise at the last command (one Newton step per update converges on the
        # nonlinear allocation), not at the measured rpm: a command computed from the
        # measured rpm would wrap a second, fast loop around each motor's speed loop.
        wf = linearise(self.model, command, n_nom, v_wheel, vy_wheel, gaps)
        f_lin = self.lift_map @ wf.lift + self.thrust_map @ wf.thrust
        f_nom = self.lift_map @ wf.lift_nominal + self.thrust_map @ wf.thrust_nominal
        jac = self.lift_map * wf.dlift_drpm + self.thrust_map * wf.dthrust_drpm
        wanted = np.array(change) + KEEP_NOMINAL * f_nom
        return allocate(f_lin, jac, wanted, self.weights, command, n_nom,
                        self.p.regularisation_per_rpm, lo, hi,
                        self.p.rate_weight_per_rpm,
                        self.p.sum_rate_weight_per_rpm)

    def _allocate_compiled(self, command: np.ndarray, speeds: list, lateral: list,
                           gaps: np.ndarray, change: list, magnitude: float, dt: float,
                           lift_margin: bool) -> Allocation:
        """:meth:`_allocate` in one compiled kernel (:func:`.compiled.flight_allocation`)."""
        out = np.empty(4 + 2 * N_WRENCH)
        scalars = np.array([*change, magnitude, self.p.slew_rpm_per_s * dt,
                            1.0 if lift_margin else 0.0])
        iterations = flight_allocation(self.law[0], self.law[1], self._constants, command,
                                       np.array((speeds, lateral, gaps.tolist())), scalars, out)
        predicted = out[4:4 + N_WRENCH]
        return Allocation(out[:4], predicted, out[4 + N_WRENCH:] - predicted, iterations)

    def bounds(self, command: np.ndarray, dt: float, v_wheel: np.ndarray,
               lift_margin: bool) -> tuple[np.ndarray, np.ndarray]:
        """Return the rpm bounds of this step: rpm and slew limits, and the lift margin.

        :param command: last rpm command (4,).
        :param dt: time step, s.
        :param v_wheel: plate-relative forward speed of each wheel, m/s.
        :param lift_margin: keep every wheel's |slip| at or above the lift-margin slip.
        """
        step = self.p.slew_rpm_per_s * dt
        rpm_max = self.p.rpm_max
        last = command.tolist()
        lo = [max(c - step, -rpm_max) for c in last]
        hi = [min(c + step, rpm_max) for c in last]
        if lift_margin:
            # Front wheels spin negative: slip <= -min_slip; rear: slip >= +min_slip.  When the
            # slew window lies on the wrong side, move as fast as allowed toward safety.
            for i, (u, front) in enumerate(zip(np.asarray(v_wheel).tolist(), self._front)):
                plate = plate_rpm(u, self.slip_radius)
                if front:
                    hi[i] = max(min(hi[i], plate - self.min_slip), lo[i])
                else:
                    lo[i] = min(max(lo[i], plate + self.min_slip), hi[i])
        return np.array(lo), np.array(hi)
