"""The supervisor core: modes, requests, safety and the final command clamp (no rclpy).

A node (or a notebook) feeds timestamped inputs (``set_twist``, ``set_gap``, ``set_odom``,
``set_measured_rpm``), forwards requests (``levitate``, ``estop``) and calls ``update(t)`` at a
steady rate (200 Hz) for the four signed rpm commands and the status.

IDLE -> LIFTOFF -> HOVER <-> DRIVE -> LANDING -> IDLE; any fault while spinning -> FAULT, which
brakes to a stop (when odometry allows) and lands; ESTOP commands 0 rpm at once, flagged
``brake`` so that the motor driver brakes actively.  Closed-loop flight is
:class:`.flight.FlightController`.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any, Mapping, Sequence

import numpy as np

from pmeds_ros.conventions import FRONT_REAR, HOVER_SIGN, WHEELS
from pmeds_ros.timing import BackwardJump

from .flight import FlightController
from .force_model import ForceModel, lift_at_rest
from .inputs import GapInput, RpmTrend, Stamped, TwistCounters, TwistScreen
from .modes import Mode, SupervisorStatus
from .safety import CommandHistory, FaultMonitor, final_clamp
from .shaping import ShapedTarget
from .supervisor_params import checked_values, SupervisorParams

#: Longest step the loops integrate over (a stalled caller must not cause a jump).
MAX_DT = 0.05
#: Yaw rate below which a car at rest counts as not turning, rad/s.
STILL_YAW_RATE = 0.02
#: A reference held near the car this long is reported as a limit (not a passing lag), s.
LIMIT_REPORT_S = 0.25
#: A motor controller's alarm counts this long after the driver last reported it, s: three
#: periods of motor_driver's default 1 Hz diagnostics (it also reports at once on a change).
#: A driver gone silent is found by the stale measured rpm; the hold only keeps the reason.
MOTOR_ALARM_HOLD_S = 3.0
#: In flight commands keep this much above the controllers' lowest regulated speed, so the
#: driver's rounding to whole ERPM never puts one below it.
DEAD_BAND_MARGIN = 1.05
#: What supervisor/status ``limits`` and diagnostics say.
SPEED_LIMITED_TURNING = 'speed limited by thrust while turning'
SPEED_LIMITED = 'speed limited by thrust'
YAW_LIMITED = 'yaw rate limited by thrust'


#: 1/s: how fast the stuck wheel's partner brings the car back within its speed at the fault
PARTNER_GAIN_PER_S = 5.0
#: |slip| values the partner is tried at, between the descent's and its highest
PARTNER_CANDIDATES = 49


def flight_dead_band_rpm(p: SupervisorParams) -> float:
    """Return the half width (rpm) of the band no flight command stays in.

    Below ``vesc.s_pid_min_erpm`` the controllers do not regulate the speed; commands keep
    :data:`DEAD_BAND_MARGIN` above it.
    """
    return DEAD_BAND_MARGIN * p.vesc.s_pid_min_erpm / p.motor_pole_pairs


class Supervisor:
    """Mode machine, safety and flight control of the four-EDW car.

    :param values: flat parameters: the supervisor's (missing ones take their defaults) and
        the ``car.*`` / ``edw.*`` values of :data:`.supervisor_params.CAR_KEYS`
        (``edw.slip_radius_m`` optional).
    :param model: EDW force model; built from ``values`` with ``make_edw_model`` when None.
    :raises ValueError: on any bad or inconsistent value.
    """

    def __init__(self, values: Mapping[str, Any], model: ForceModel | None = None) -> None:
        """Check and bind the parameters, start in IDLE."""
        if model is None:
            from pmeds_ros.edw.model import make_edw_model
            model = make_edw_model(values)
        self.model = model
        self.values = self._checked(values)
        self.flight = FlightController(self.values, model)
        self.twist_counters = TwistCounters()
        self.magnitude = ShapedTarget(1.0, 1.0, 1.0)
        self.command_history = CommandHistory(0.0)       # its span: _configure
        self._configure()
        self.mode = Mode.IDLE
        self.phase = ''
        self.faults: list[str] = []
        self.command = np.zeros(4)
        # In hover and drive the allocation's own rpm, which may lie inside the controllers'
        # dead band where the command sent waits at its edge (_dead_band); None elsewhere.
        self._allocated: np.ndarray | None = None
        # clamped_<reason>: own commands the last clamp corrected (wheel_commands.REASONS)
        self.counters = {'clamped_commands': 0, 'clamped_nan': 0, 'clamped_inf': 0,
                         'clamped_out_of_range': 0, 'requests_refused': 0, 'faults': 0,
                         'clock_jumps_back': 0}
        self.clock = BackwardJump()
        self._resync = False     # after a clock jump: wait for the motors to report
        self.twist, self.gap, self.odom, self.measured = Stamped(), Stamped(), Stamped(), Stamped()
        self.motor_alarms = Stamped()
        self.measured_trend = RpmTrend()
        self.t: float | None = None
        self._t_liftoff = 0.0
        self._t_phase = 0.0
        self._hold_speed = 0.0   # |speed| when a wheel was found stuck
        self._twist_timed_out = True
        self.limits: list[str] = []
        self._governed_since: list[float | None] = [None, None]

    # -- parameters ---------------------------------------------------------------------------
    def _checked(self, updates: Mapping[str, Any]) -> dict[str, Any]:
        return checked_values(getattr(self, 'values', {}), updates,
                              functools.partial(lift_at_rest, self.model))

    def _configure(self) -> None:
        self.flight.configure(self.values)
        self.p = p = self.flight.p        # the view of these values the controller built
        self.screen = TwistScreen(p.max_speed_m_s, p.max_yaw_rate_rad_s,
                                  p.absurd_speed_m_s, p.absurd_yaw_rate_rad_s,
                                  self.twist_counters)
        limits = dict(gap_timeout=p.gap_timeout_s, odom_timeout=p.odom_timeout_s,
                      rpm_timeout=p.rpm_timeout_s, rpm_error_max=p.rpm_error_max,
                      rpm_error_time=p.rpm_error_time_s, gap_invalid_time=p.gap_invalid_time_s,
                      rpm_lag_max=p.rpm_lag_max, rpm_lag_time=p.rpm_lag_time_s,
                      rpm_fall_max=p.rpm_fall_max, rpm_fall_rate=p.rpm_fall_rate_rpm_per_s,
                      rpm_fall_time=p.rpm_fall_time_s)
        old = getattr(self, 'monitor', None)
        # New limits keep the timers, the stuck wheels, the named alarms and the peaks (the
        # invalid-gap timer starts again, as it always has).
        self.monitor = FaultMonitor(**limits) if old is None else \
            dataclasses.replace(old, invalid_since=math.nan, **limits)
        # the window before the oldest measurement still taken as fresh
        self.command_history.keep_s = p.rpm_lag_window_s + p.rpm_timeout_s
        up, down = p.liftoff_ramp_rpm_per_s, p.landing_ramp_rpm_per_s
        # The rpm ramps are S-curves (0.5 s of jerk) so the nearly undamped heave is not kicked.
        m = self.magnitude
        m.accel_max, m.decel_max, m.jerk_max = up, down, max(up, down) / 0.5

    def set_params(self, updates: Mapping[str, Any]) -> list[str]:
        """Change parameters at run time, all or none; return the problems (empty: applied)."""
        try:
            values = self._checked(updates)
        except ValueError as error:
            self.counters['requests_refused'] += 1
            return [str(error)]
        self.values = values
        self._configure()
        return []

    # -- inputs -------------------------------------------------------------------------------
    def set_twist(self, t: float, linear_x: float, angular_z: float) -> bool:
        """Take a Twist's target speed (m/s) and yaw rate (rad/s); return whether it is used.

        Non-finite or absurd Twists, and any Twist while not levitating, are ignored (counted).
        """
        self._check_clock(t)
        if self.mode not in (Mode.HOVER, Mode.DRIVE):
            self.twist_counters.ignored_not_levitating += 1
            return False
        goal = self.screen.screen(linear_x, angular_z)
        if goal is None:
            return False
        self.twist.set(t, goal)
        return True

    def set_gap(self, t: float, gap: GapInput) -> None:
        """Take a gap estimate received at ``t``."""
        self._check_clock(t)
        self.gap.set(t, gap)

    def set_odom(self, t: float, v_x: float, yaw_rate: float, v_y: float = 0.0) -> None:
        """Take the odometry's twist in base_link: forward speed, yaw rate, lateral speed.

        Non-finite values are taken as no odometry (its timeout then applies).
        """
        self._check_clock(t)
        odom = (float(v_x), float(yaw_rate), float(v_y))
        if all(map(math.isfinite, odom)):
            self.odom.set(t, odom)

    def set_measured_rpm(self, t: float, rpm: np.ndarray,
                         measured_at: float | None = None) -> None:
        """Take the four measured signed wheel rpm (LF, RF, LR, RR), received at ``t``.

        ``measured_at``: when the motors were measured, on the same clock (a message's header
        stamp); None or 0 (an unstamped message): taken as ``t``.
        """
        self._check_clock(t)
        rpm = np.asarray(rpm, dtype=float).reshape(4)
        self.measured.set(t, rpm)
        self.measured_trend.add(measured_at if measured_at else t, rpm)

    def set_motor_alarms(self, t: float, reasons: Sequence[str]) -> None:
        """Take the motor driver's alarms, received at ``t``.

        ``reasons``: per wheel (LF, RF, LR, RR) why its controller is in alarm, '' for none
        (``can/alarms.py``; the node reads them from ``diagnostics``).  While the car spins,
        each alarm is a FAULT naming the wheel and the reason.
        """
        self._check_clock(t)
        reasons = [str(r) for r in reasons]
        if len(reasons) != len(WHEELS):
            raise ValueError(f'need one alarm text per wheel {WHEELS}, got {len(reasons)}')
        self.motor_alarms.set(t, reasons)

    def _check_clock(self, t: float) -> None:
        """Notice the clock going back (a restarted simulator, a stepped system clock).

        Every input held is from another time line and is dropped.  A spinning car faults
        and descends from what the motors report once they report again: the old command
        may belong to a car that is no longer there (a new simulator starts at rest).
        """
        back = self.clock.check(t)
        if not back:
            return
        self.counters['clock_jumps_back'] += 1
        self.twist, self.gap, self.odom, self.measured = Stamped(), Stamped(), Stamped(), Stamped()
        self.motor_alarms = Stamped()
        self.measured_trend = RpmTrend()
        self.command_history.clear()
        self._twist_timed_out = True
        self.monitor.reset()
        self.t = t
        self._t_phase = self._t_liftoff = t
        if self.mode in (Mode.IDLE, Mode.ESTOP) or self.phase == 'landed':
            return
        self._fault([f'clock jumped back {back:.2f} s'])
        self.phase = 'descending'
        self._resync = True

    # -- requests -----------------------------------------------------------------------------
    def levitate(self, on: bool, t: float | None = None) -> tuple[bool, str]:
        """Ask to lift off (True) or to land (False); return (accepted, message).

        False also clears a FAULT (once landed) or an ESTOP (once the wheels are at rest),
        back to IDLE.

        :param on: True lifts off and hovers, False lands.
        :param t: now, s (default: the last update time), for the input freshness check.
        """
        t = self.t if t is None else t
        ok, message = self._lift_off(t) if on else self._land()
        if not ok:
            self.counters['requests_refused'] += 1
        return ok, message

    def _lift_off(self, t: float | None) -> tuple[bool, str]:
        if self.mode in (Mode.LIFTOFF, Mode.HOVER, Mode.DRIVE):
            return True, f'already {self.mode.name}'
        if self.mode in (Mode.FAULT, Mode.ESTOP):
            return False, f'refused in {self.mode.name}: request levitate false to clear it'
        p = self.p
        stale = [name for name, s, timeout in (
            ('gap estimate', self.gap, p.gap_timeout_s),
            ('odometry', self.odom, p.odom_timeout_s),
            ('measured rpm', self.measured, p.rpm_timeout_s))
            if t is None or not s.fresh(t, timeout)]
        if stale:
            return False, 'refused: no fresh ' + ', '.join(stale)
        if not self.gap.value.usable():
            return False, 'refused: gap estimate invalid'
        if self.mode == Mode.IDLE:
            self.magnitude.reset(0.0)
        self._enter(Mode.LIFTOFF)
        self._t_liftoff = t
        return True, 'lifting off'

    def _land(self) -> tuple[bool, str]:
        if self.mode == Mode.IDLE:
            return True, 'already IDLE'
        if self.mode == Mode.FAULT and self.phase != 'landed':
            return False, 'fault landing still in progress'
        if self.mode == Mode.ESTOP and not self._wheels_stopped():
            return False, 'wheels still spinning'
        if self.mode in (Mode.FAULT, Mode.ESTOP):
            self.faults = []
            self.monitor.clear()
            self._configure()
            self._enter(Mode.IDLE)
            return True, 'cleared: IDLE'
        if self.mode == Mode.LANDING:
            return True, 'already LANDING'
        airborne = self.mode in (Mode.HOVER, Mode.DRIVE)
        self._enter(Mode.LANDING, 'braking' if airborne else 'descending')
        return True, 'landing'

    def estop(self) -> tuple[bool, str]:
        """Stop all motors at once: 0 rpm from now on, flagged ``brake`` for the driver."""
        self.command = np.zeros(4)
        self._enter(Mode.ESTOP)
        return True, 'emergency stop: 0 rpm, brake'

    def _wheels_stopped(self) -> bool:
        m = self.measured.value
        return m is None or bool(np.all(np.abs(m) < self.p.idle_rpm))

    def _enter(self, mode: Mode, phase: str = '') -> None:
        if mode != self.mode:
            self.monitor.reset()
        if mode == Mode.LIFTOFF and self.mode == Mode.IDLE:
            # A new flight: targets and integrals from rest, no Twist from a past flight.
            self.flight.reset()
            self.twist = Stamped()
            self.monitor.reset_peaks()
        # Otherwise targets and integrals carry over, so braking starts where driving was.
        if mode in (Mode.IDLE, Mode.ESTOP):
            self._resync = False
        self.mode, self.phase = mode, phase
        self._t_phase = self.t if self.t is not None else 0.0

    def _fault(self, reasons: list[str]) -> None:
        new = [r for r in reasons if r not in self.faults]
        if not new:                 # every step, usually: nothing else below acts then
            return
        self.faults += new
        self.counters['faults'] += len(new)
        stuck = self.monitor.stuck.any()
        if new and self.mode != Mode.FAULT:
            braking = self.mode in (Mode.HOVER, Mode.DRIVE) or self.phase == 'braking'
            self._enter(Mode.FAULT, 'braking' if braking and not stuck else 'descending')
        if new and stuck:
            # A wheel that does not follow its command has lost its corner's lift (the car
            # leans on that auxiliary wheel): no closed-loop braking or damping leaning on
            # it, but a quick open-loop descent; the open-loop car gathers speed if slow.
            self.phase, self._t_phase = 'descending', self.t
            self._hold_speed = abs(self._odom()[0])
            self.magnitude.reset(float(np.mean(np.abs(self.command))))
            self.magnitude.decel_max = self.p.fault_ramp_rpm_per_s

    # -- the step -----------------------------------------------------------------------------
    def update(self, t: float) -> tuple[np.ndarray, SupervisorStatus]:
        """Advance to time ``t``; return the four signed rpm commands and the status."""
        self._check_clock(t)
        dt = 0.0 if self.t is None else min(max(t - self.t, 0.0), MAX_DT)
        self.t = t
        if self.mode not in (Mode.IDLE, Mode.ESTOP) and self.phase != 'landed':
            alarms = self.motor_alarms.value \
                if self.motor_alarms.fresh(t, MOTOR_ALARM_HOLD_S) else ()
            self._fault(self.monitor.check(t, self.gap, self.odom, self.measured, self.command,
                                           True, alarms, self._followed(),
                                           self.measured_trend.rate.tolist()))
        if self.mode == Mode.LIFTOFF:
            command = self._liftoff(t, dt)
        elif self.mode in (Mode.HOVER, Mode.DRIVE):
            command = self._fly(t, dt)
        elif self.mode in (Mode.LANDING, Mode.FAULT):
            command = self._land_step(t, dt)
        else:
            command = np.zeros(4)
        if self.mode not in (Mode.HOVER, Mode.DRIVE):
            self.limits = []
            self._allocated = None
        self.command = self._final_clamp(command, dt)
        self.command_history.add(t, self.command)
        return self.command.copy(), self.status()

    def _followed(self) -> tuple[list[float], list[float]] | None:
        """Return the commands a motor measured in flight may still be following, or None.

        Only in HOVER and DRIVE: in the lift-off a motor at its current limit falls behind
        its ramp, and the landing follows a stuck wheel on purpose.
        """
        if self.mode not in (Mode.HOVER, Mode.DRIVE) or self.measured.stamp is None:
            return None
        at, p = self.measured_trend.measured_at, self.p
        if at is None or not self.t - p.rpm_timeout_s <= at <= self.t:
            # a stamp of another clock (CAN in the loop: motor_driver on the wall clock, the
            # supervisor on sim time): when it arrived, the window covers its way here
            at = self.measured.stamp
        return self.command_history.band(at - p.rpm_lag_window_s, at)

    def _gap_ok(self) -> bool:
        return self.gap.fresh(self.t, self.p.gap_timeout_s) and self.gap.value.usable()

    def _odom_ok(self) -> bool:
        return self.odom.fresh(self.t, self.p.odom_timeout_s)

    def _airborne(self) -> bool:
        p = self.p
        return self._gap_ok() and \
            self.gap.value.heave > p.car.resting_gap_m + p.liftoff_min_rise_m

    def _gap_or_last(self) -> GapInput | None:
        """Return the gap estimate, or without one the last filtered gaps and no damping."""
        if self._gap_ok():
            return self.gap.value
        gaps = self.flight.gaps
        if gaps is None:
            return None
        return GapInput(gaps.copy(), float(np.mean(gaps)))

    def _for_damping(self, gap: GapInput | None) -> GapInput | None:
        """Return ``gap`` for the flight loops: no rates if old, no heave rate if a wheel lags.

        Damping on a rate is right only while the rate is still the chassis's: an estimate
        older than ``damping_age_max_s`` (under a quarter period of the chassis modes) may have
        changed sign since, and damping on it would pump the mode.  With the gap_estimator
        killed mid-roll, the last roll rate held the roll request at its clip (~340 rpm of
        left/right split) until the stale-gap FAULT 0.25 s later.

        Heave damping changes every rpm together, and that pitches the chassis by the motors'
        reaction torques, which cancel front against rear only while all four motors follow
        their commands.  With one coasting, heave damping on the estimated heave rate rocked
        the car in pitch (30 mrad peak to peak; 13 with it withheld) in the 0.6 s before the
        wheel was found stuck, and left the heave ringing through the descent.  Pitch and
        roll damping stay.
        """
        if gap is None:
            return gap
        if not self.gap.fresh(self.t, self.p.damping_age_max_s):
            return dataclasses.replace(gap, heave_rate=0.0, pitch_rate=0.0, roll_rate=0.0)
        if not self.measured.fresh(self.t, self.p.rpm_timeout_s):
            return gap
        limit = self.p.damping_rpm_error_max
        if all(abs(m - c) <= limit for m, c in zip(
                np.asarray(self.measured.value, dtype=float).tolist(), self.command.tolist())):
            return gap
        return dataclasses.replace(gap, heave_rate=0.0)

    def _odom(self) -> tuple[float, float, float]:
        return self.odom.value if self._odom_ok() else (0.0, 0.0, 0.0)

    def _ramp(self, goal: float, dt: float) -> np.ndarray:
        """Closed-loop or open-loop rpm at the ramped magnitude (lift-off and descent).

        Closed loop (speed hold, damping) while airborne above ``closed_loop_min_rpm``; with
        the gap estimate lost, on the last filtered gaps and without damping.  Open loop
        below it, or with a stuck wheel: every wheel at the same |slip|, re-synchronised to
        the measured speed (to rest without odometry), so that the thrusts cancel and the
        lifts match front to rear.
        """
        before = self.magnitude.value
        magnitude = self._follow_stuck(self.magnitude.step(goal, dt), before)
        gap = self._gap_or_last()
        airborne = self._airborne() if self._gap_ok() else gap is not None
        if airborne and self._odom_ok() and magnitude >= self.p.closed_loop_min_rpm \
                and not self.monitor.stuck.any():
            return self.flight.step(self.command, dt, magnitude, 0.0, 0.0, self._odom(),
                                    self._for_damping(gap), lift_margin=False)
        # Equal rpm would give a drifting car more slip at one end and let the drift grow;
        # equal slip at the measured speed does not (docs/faults.md finding J).
        if self.monitor.stuck.any():
            return self._stuck_descent(magnitude, gap, dt)
        return self.flight.nominal_rpm(magnitude, *self._odom()[:2])

    def _stuck_descent(self, magnitude: float, gap: GapInput | None = None,
                       dt: float = 0.0) -> np.ndarray:
        """Return the descent's rpm with a stuck wheel, re-synchronised to the measured speed.

        Every wheel goes to the stuck wheel's |slip| ``magnitude``, where the thrusts cancel;
        but a healthy wheel at the stuck wheel's end (front or rear) is not taken below the
        other end's |slip|.  Above the thrust peak a wheel at lower slip thrusts more: the
        slowed (coasting or capped) wheel pushes its end's way, the other end's wheels push
        back more the lower they come, and a healthy wheel beside the stuck one that came
        down first (it has the least way to go) pushed along with it: a rear wheel capped at
        half speed while cruising at 0.5 m/s sped the car to 1.36 m/s (docs/faults.md).  So
        it waits at the other end's |slip| (raised to it) and comes down with them, higher
        while the car would otherwise gain speed (:meth:`_balance_partner`).  With stuck
        wheels at both ends each end would wait for the other: equal slip.
        """
        v, wz = self._odom()[:2]
        plate = self.flight.nominal_rpm(0.0, v, wz)
        target = np.full(4, magnitude)
        stuck = self.monitor.stuck
        front = FRONT_REAR > 0
        ends = [at_end for at_end in (front, ~front) if (stuck & at_end).any()]
        if len(ends) == 1:
            at_end = ends[0]
            other_slip = float(np.max(np.abs(self.command - plate)[~at_end]))
            target[at_end & ~stuck] = max(magnitude, other_slip)
            partners = np.flatnonzero(at_end & ~stuck)
            if partners.size == 1 and gap is not None \
                    and self.measured.fresh(self.t, self.p.rpm_timeout_s):
                self._balance_partner(target, int(partners[0]), plate, gap, dt)
        return plate + HOVER_SIGN * target

    def _balance_partner(self, target: np.ndarray, partner: int, plate: np.ndarray,
                         gap: GapInput, dt: float) -> None:
        """Raise the stuck wheel's ``partner``'s |slip| in ``target`` as far as the speed needs.

        Above the thrust peak the stuck wheel, slower than the others, pushes its end's way
        harder, and the others cannot come down faster than it does (the motors' set-point
        ramp): a rear capped at half speed while cruising gained 0.12 m/s that way.  The
        healthy wheel at its end takes that push back by rising (less thrust the higher its
        slip), but only while the car would otherwise get faster than it was when the wheel
        was found stuck, and by no more than the other end lags behind the stuck wheel: held
        higher, it comes down too slowly once the stuck wheel stops, and the other end
        pushes then (+0.16 m/s with a front capped at half speed).
        """
        p, i = self.p, partner
        sign, low = float(HOVER_SIGN[i]), float(target[i])
        rpm = self.measured_trend.ahead(self.t, p.stuck_lead_max_s)
        slip = np.abs(rpm - plate)
        other_end = (FRONT_REAR > 0) != (FRONT_REAR[i] > 0)
        lag = max(float(np.max(slip[other_end])) - float(np.min(slip[self.monitor.stuck])),
                  0.0)
        high = max(low, min(low + p.stuck_partner_lag_ratio * lag,
                            p.rpm_max - sign * float(plate[i])))
        slips = np.linspace(low, high, PARTNER_CANDIDATES)
        rows = np.tile(rpm, (slips.size, 1))
        rows[:, i] = plate[i] + sign * slips
        odom = self._odom()
        # At the low-passed mean gap: neither the 6 Hz chassis modes nor the attitude the
        # partner's own lift gives the car are chased.
        gaps = np.full(4, float(np.mean(self.flight.filter_gaps(gap.gaps, dt))))
        net = self.flight.thrust_n(rows, odom, gaps).sum(axis=1)
        # The thrust that brings |v| back within the hold speed in 1 / PARTNER_GAIN_PER_S.
        k, v, hold = self.flight.mass * PARTNER_GAIN_PER_S, odom[0], self._hold_speed
        miss = np.maximum(k * (-hold - v) - net, 0.0) + np.maximum(net - k * (hold - v), 0.0)
        target[i] = float(slips[int(np.argmin(miss))])     # the lowest that does

    def _follow_stuck(self, magnitude: float, before: float) -> float:
        """Return the ramp's |slip| magnitude, kept with the slowest stuck wheel's |slip|.

        A coasting (or capped) wheel cannot be ramped down: past the thrust peak its thrust
        grows as it slows, and healthy wheels left above it push the car on (0.5 m/s became
        1.7 m/s in the descent).  So every wheel descends with the slowest stuck one.  Nor
        are they ramped far below one that slows by itself: its corner would stay lifted,
        the car pitch, and the low end out-thrust the other (0.4 m/s became 2.5 m/s).

        :param magnitude: this step's ramped magnitude.
        :param before: the magnitude of the step before (a stuck wheel never raises it).
        """
        stuck = self.monitor.stuck
        if not stuck.any() or not self.measured.fresh(self.t, self.p.rpm_timeout_s):
            return magnitude
        p = self.p
        # Carried forward over the measurement's age: the others follow where it is now.
        rpm = self.measured_trend.ahead(self.t, p.stuck_lead_max_s)
        slip = np.abs(rpm - self.flight.nominal_rpm(0.0, *self._odom()[:2]))
        follow = float(np.min(slip[stuck]))
        if not math.isfinite(follow):
            return magnitude
        if follow < magnitude:
            self.magnitude.reset(follow)
            return follow
        # Held, not raised (a wheel read high that follows its command would ratchet it up),
        # and for a while only (one stuck spinning would hold the car up for good).
        floor = min(follow - p.stuck_follow_band_rpm, before)
        if magnitude < floor and self.t - self._t_phase <= p.stuck_follow_max_s:
            self.magnitude.reset(floor)
            return floor
        return magnitude

    def _liftoff(self, t: float, dt: float) -> np.ndarray:
        p = self.p
        command = self._ramp(p.working_rpm, dt)
        # Judged on a usable estimate only: a moment without one (a late or invalid estimate,
        # which the fault monitor tolerates for gap_invalid_time_s) is no evidence of no lift.
        if self.magnitude.value >= p.liftoff_check_rpm and self._gap_ok() \
                and not self._airborne():
            self._fault([f"lift-off: gap did not rise by {p.liftoff_check_rpm:.0f} rpm"])
        elif t - self._t_liftoff > p.liftoff_timeout_s:
            self._fault(['lift-off: timeout'])
        elif self.magnitude.value >= p.working_rpm:
            self._enter(Mode.HOVER)
        return command

    def _goals(self, t: float) -> tuple[float, float]:
        fresh = self.twist.fresh(t, self.p.cmd_vel_timeout_s)
        if not fresh and not self._twist_timed_out and self.twist.value is not None:
            self.twist_counters.timeouts += 1
        self._twist_timed_out = not fresh
        return self.twist.value if fresh else (0.0, 0.0)

    def _fly(self, t: float, dt: float) -> np.ndarray:
        goal_v, goal_w = self._goals(t)
        # The allocation goes on from its own rpm, not from a command held at the dead
        # band's edge: its slew-limited steps then cross the band as they would anywhere.
        origin = self.command if self._allocated is None else self._allocated
        command = self.flight.step(origin, dt,
                                   self.p.working_rpm, goal_v, goal_w, self._odom(),
                                   self._for_damping(self._gap_or_last() or self.gap.value),
                                   lift_margin=True)
        # A non-finite rpm (the final clamp sends 0 for it) is no place to go on from.
        self._allocated = command.copy() if np.isfinite(command).all() else None
        self._note_limits(t, goal_w)
        moving = goal_v != 0.0 or goal_w != 0.0 or self.flight.speed_ref.value != 0.0 or \
            self.flight.yaw_ref.value != 0.0
        if self.mode == Mode.HOVER and moving:
            self._enter(Mode.DRIVE)
        elif self.mode == Mode.DRIVE and not moving and self._still():
            self._enter(Mode.HOVER)
        return command

    def _note_limits(self, t: float, goal_w: float) -> None:
        """Report the targets the thrust does not reach (envelope, or held near the car)."""
        f = self.flight
        held = []
        for i, governed in enumerate((f.speed_governed, f.yaw_governed)):
            if not governed:
                self._governed_since[i] = None
            elif self._governed_since[i] is None:
                self._governed_since[i] = t
            held.append(governed and t - self._governed_since[i] >= LIMIT_REPORT_S)
        turning = goal_w != 0.0 or abs(f.yaw_ref.value) > STILL_YAW_RATE
        limits = []
        if f.speed_envelope_limited or (held[0] and turning):
            limits.append(SPEED_LIMITED_TURNING)
        elif held[0]:
            limits.append(SPEED_LIMITED)
        if held[1] or f.yaw_envelope_limited:
            limits.append(YAW_LIMITED)
        self.limits = limits

    def _still(self) -> bool:
        v, wz, _ = self._odom()
        return abs(v) < self.p.stop_speed_m_s and abs(wz) < STILL_YAW_RATE

    def _land_step(self, t: float, dt: float) -> np.ndarray:
        p = self.p
        if self.phase == 'landed':
            return np.zeros(4)
        if self.phase == 'braking':
            gap = self._gap_or_last()
            if not self._odom_ok() or gap is None:
                self.phase = 'descending'    # speed unknown: no closed-loop braking
                self.magnitude.reset(float(np.mean(np.abs(self.command))))
            else:
                decel = p.fault_decel_m_s2 if self.mode == Mode.FAULT else None
                command = self.flight.step(self.command, dt,
                                           p.working_rpm, 0.0, 0.0, self._odom(),
                                           self._for_damping(gap), True, decel)
                timeout = t - self._t_phase > p.brake_timeout_s
                if (self.flight.speed_ref.value == 0.0 and self._still()) or timeout:
                    self.phase = 'descending'
                    self.magnitude.reset(float(np.mean(np.abs(command))))
                return command
        if self._resync:
            if not self.measured.fresh(t, p.rpm_timeout_s):
                return np.zeros(4)        # slew-limited from the last command
            # Descend from where the motors are (the slew limit starts there too).
            measured = np.nan_to_num(np.asarray(self.measured.value, dtype=float))
            self.command = np.clip(measured, -p.rpm_max, p.rpm_max)
            self.magnitude.reset(float(np.mean(np.abs(self.command))))
            self._resync = False
        # Descending: an S-curve ramp of the magnitude down to rest (heave damped above the
        # lift-off check rpm).
        command = self._ramp(0.0, dt)
        down = self._down_with_stuck_wheel()
        if down and self.command.any():
            return np.zeros(4)                # every motor to rest at the slew limit
        if self.magnitude.value <= 0.0 or down:
            if self.mode == Mode.LANDING:
                self._enter(Mode.IDLE)
            else:
                self.phase = 'landed'
            return np.zeros(4)
        return command

    def _down_with_stuck_wheel(self) -> bool:
        """Return whether a descent with a stuck wheel has touched down (the rpm go to 0).

        That descent does not brake first, so it lands moving; as the |slip| falls below the
        plate rpm the front wheels' commands cross 0 rpm, where the motor controllers do not
        regulate (duty 0 below their minimum ERPM), and the rears, still at slip, pushed
        the landed car from 0.57 to 0.69 m/s.  At rest on the auxiliary wheels, all four
        stopped brake it instead; the phase is 'landed' once the commands are at 0.
        """
        return (self.mode == Mode.FAULT and bool(self.monitor.stuck.any())
                and self._gap_ok() and not self._airborne())

    def _dead_band(self) -> float:
        """Return the half width (rpm) of the band no command stays in now (0: none).

        Below ``vesc.s_pid_min_erpm`` the controllers do not regulate the speed.  Lift-off
        and landing pass 0 rpm on purpose; in hover and drive no wheel is left unregulated.
        """
        if self.mode not in (Mode.HOVER, Mode.DRIVE):
            return 0.0
        return flight_dead_band_rpm(self.p)

    def _final_clamp(self, command: np.ndarray, dt: float) -> np.ndarray:
        """Last line of defence: finite, slew-limited (not in ESTOP), within +-rpm_max."""
        step = np.inf if self.mode == Mode.ESTOP else self.p.slew_rpm_per_s * dt
        clamped, wrong = final_clamp(command, self.command, self.p.rpm_max, step,
                                     self._dead_band())
        self.counters['clamped_commands'] += bool(wrong)
        for reason in wrong:
            self.counters[f'clamped_{reason}'] += 1
        return clamped

    def status(self) -> SupervisorStatus:
        """Return the current status: mode, targets, faults and counters."""
        goal = self.twist.value if (self.twist.value is not None and not self._twist_timed_out
                                    and self.mode in (Mode.HOVER, Mode.DRIVE)) else (0.0, 0.0)
        speed = self.odom.value[0] if self.odom.value is not None else float('nan')
        return SupervisorStatus(
            int(self.mode), self.mode.name, self.flight.speed_ref.value, speed,
            self.flight.yaw_ref.value, list(self.faults), self.mode == Mode.ESTOP, self.phase,
            goal[0], goal[1], {**self.counters, **self.twist_counters.as_dict()},
            list(self.limits))
