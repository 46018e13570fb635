"""The supervisor's parameters as data, and the checks that span several of them."""

from __future__ import annotations

from typing import Any, Callable, Mapping

from pmeds_ros.edw.model import EDW_PARAMS
from pmeds_ros.params import check_values, merged, ParamSpec, view_type
from pmeds_ros.physics.car_specs import CAR_PARAMS, weight_share_n

P = ParamSpec

#: Every supervisor parameter (node-specific; car and EDW values come from ``/**``).
SUPERVISOR_PARAMS: tuple[ParamSpec, ...] = (
    # Wheel speeds and their limits.
    P('working_rpm', 3500.0, 'hover rpm magnitude of every wheel (paper: 3500)', 10.0, 10000.0),
    P('rpm_max', 6000.0, 'no command ever exceeds this magnitude, rpm', 100.0, 10000.0),
    P('slew_rpm_per_s', 4000.0, 'largest change of a command, rpm/s (motor torque limit); '
      'never more than the controllers\' ramp, vesc.s_pid_ramp_erpms_s / motor_pole_pairs',
      10.0, 100000.0),
    # The VESC's speed set-point steps towards a SET_RPM by at most this ramp (vedderb/bldc
    # foc_math.c); a command slewing faster is followed late, a feedback loop around it lags.
    # The prototype's controllers ramp at 4000 rpm/s, what heave damping needs (a 1 mm heave
    # settles in 3 s; at the firmware's 25000 ERPM/s, 3571 rpm/s, it does not): docs/lockstep.md.
    P('vesc.s_pid_ramp_erpms_s', 28000.0, 'the motor controllers\' speed set-point ramp '
      '(VESC s_pid_ramp_erpms_s, firmware default 25000; in a params file one value under /** '
      'for it, physics_sim\'s motors and motor_driver\'s controllers), '
      'ERPM/s: lift-off, speed changes, damping and landing plan every command within it, at '
      'most this / motor_pole_pairs rpm/s (0: no ramp)', 0.0, 1.0e6),
    # Below it the controllers short the phases instead of regulating (vedderb/bldc
    # mcpwm_foc.c); a full-size front wheel crosses 0 rpm near 5 m/s (docs/control.md).
    P('vesc.s_pid_min_erpm', 900.0, 'the motor controllers\' lowest regulated speed (VESC '
      's_pid_min_erpm; in a params file one value under /** for it and physics_sim\'s motors, '
      'equal to motor_driver\'s speed_loop_min_erpm), ERPM: in hover and drive no command '
      'stays below it (one wanted there waits at its edge, one beyond crosses it at once)',
      0.0, 100000.0),
    P('motor_pole_pairs', 7, 'pole pairs of the wheel motors (ERPM = rpm x pole pairs; keep '
      'it equal to motor_driver\'s wheels.*.motor_pole_pairs)', 1, 50),
    P('liftoff_ramp_rpm_per_s', 600.0, 'rpm ramp rate from rest to the working rpm',
      10.0, 10000.0),
    # Fast through the band above the thrust peak, where a residual speed grows.
    P('landing_ramp_rpm_per_s', 800.0, 'rpm ramp-down rate while landing', 10.0, 10000.0),
    P('fault_ramp_rpm_per_s', 1500.0, 'rpm ramp-down rate of the landing after a wheel stops '
      'following its command', 10.0, 20000.0),
    # Followed on an old measurement, the others stay above a decaying stuck wheel and
    # push the car (docs/faults.md finding H).
    P('stuck_lead_max_s', 0.1, 'longest age of a measured rpm (its header stamp to now) over '
      'which a stuck wheel\'s decay is carried forward before the others follow it, s '
      '(0: follow the measurement as it is)', 0.0, 1.0),
    # Descending below a coasting wheel, the others out-thrust it (docs/faults.md finding K).
    P('stuck_follow_band_rpm', 200.0, 'for stuck_follow_max_s after a wheel is found stuck, '
      'the others descend no more than this |slip| below it (they wait for a coasting '
      'wheel), rpm', 0.0, 5000.0),
    P('stuck_follow_max_s', 4.0, 'longest wait of the descent for a stuck wheel above the '
      'others (a wheel stuck spinning, or read high, is not waited for longer), s', 0.0,
      60.0),
    # Taking back the stuck wheel's push at its end (docs/faults.md, issue 17).
    P('stuck_partner_lag_ratio', 1.0, 'with one wheel stuck, the healthy wheel at its end '
      '(front or rear) rises in |slip| while the car would otherwise get faster than at the '
      'fault, by up to this times the other end\'s lag behind the stuck wheel; 0: it stays '
      'with the other end', 0.0, 5.0),
    # Lift-off check and lift margin.
    P('liftoff_check_rpm', 1500.0, 'by this rpm the gap must have risen, else FAULT', 100.0,
      10000.0),
    P('liftoff_min_rise_m', 0.001, 'rise above the resting gap that proves lift-off', 0.0001,
      0.05),
    # Near the thrust peak the speed loop holds a push only by pitching the car; below this
    # rpm equal slip does better (docs/faults.md finding J).
    P('closed_loop_min_rpm', 1600.0, 'lift-off and descent hold speed and damp the chassis '
      'above this rpm; below it every wheel runs at the same slip, re-synchronised to the '
      'measured speed (keep it well above the thrust peak, ~800 rpm for the calibrated '
      'prototype)', 0.0, 10000.0),
    P('liftoff_timeout_s', 20.0, 'longest lift-off before FAULT', 1.0, 300.0),
    P('lift_margin', 1.2, 'every wheel keeps a slip rpm whose lift at the low gap carries '
      'this multiple of its weight share', 1.0, 5.0),
    P('low_gap_margin_m', 0.002, 'the low gap of the lift margin: resting gap plus this',
      0.0, 0.05),
    # Targets and their shaping.
    P('max_speed_m_s', 2.0, 'largest target speed magnitude, m/s', 0.0, 50.0),
    P('max_yaw_rate_rad_s', 1.0, 'largest target yaw rate magnitude, rad/s', 0.0, 10.0),
    P('absurd_speed_m_s', 20.0, 'Twists faster than this are ignored as absurd, not clipped',
      0.0, 1000.0),
    P('absurd_yaw_rate_rad_s', 20.0, 'Twists turning faster than this are ignored', 0.0,
      1000.0),
    P('accel_max_m_s2', 0.4, 'target acceleration limit while speeding up, m/s^2', 0.01, 20.0),
    P('decel_max_m_s2', 0.4, 'target deceleration limit while braking, m/s^2', 0.01, 20.0),
    P('fault_decel_m_s2', 0.3, 'deceleration of the braking that precedes a fault landing',
      0.01, 20.0),
    P('brake_timeout_s', 8.0, 'longest braking before a landing or fault landing descends '
      'anyway, s', 0.5, 120.0),
    P('jerk_max_m_s3', 0.4, 'target jerk limit while speeding up, m/s^3', 0.01, 200.0),
    P('brake_jerk_max_m_s3', 0.4, 'target jerk limit while braking, m/s^3', 0.01, 200.0),
    # A rise ended faster than the chassis pitch period (~0.17 s) rocks the car, and the
    # pitched car's gaps thrust it on (docs/control.md).
    P('stop_jerk_max_m_s3', 2.4, 'target jerk limit while a goal below the target speed '
      'ends its rise (acceleration 0.4 m/s^2 to 0 in one pitch period), m/s^3', 0.01, 1000.0),
    P('yaw_accel_max_rad_s2', 0.5, 'target yaw acceleration limit, rad/s^2', 0.01, 50.0),
    P('yaw_jerk_max_rad_s3', 1.0, 'target yaw jerk limit, rad/s^3', 0.01, 500.0),
    # Saturation-aware targets (docs/control.md).
    P('speed_lead_max_m_s', 0.1, 'the shaped speed target is never further than this from '
      'the measured speed: a target the thrust cannot reach (in a turn) is not chased, and '
      'the speed integral sees no larger error, m/s', 0.001, 10.0),
    P('yaw_lead_max_rad_s', 0.1, 'the shaped yaw-rate target is never further than this '
      'from the measured yaw rate (as speed_lead_max_m_s), rad/s', 0.001, 10.0),
    P('envelope_speed_yaw2_m_s3', 0.18, 'speed x yaw rate^2 the thrust holds in a steady turn '
      '(the car slides sideways until the small lateral EDW force carries the turn): the '
      'speed target is kept below this / yaw rate^2; python -m pmeds_ros.tools.envelope '
      'computes it from the force model, m/s^3 (0: no limit)', 0.0, 1.0e4),
    P('brake_release_s', 0.5, 'while a goal lowers the speed (or yaw rate) magnitude, the '
      'loop integral\'s push along the motion decays with this time constant, s (0: at '
      'once)', 0.0, 10.0),
    # A thrust change is a change of the signed rpm sum, whose rotor momentum pitches the car,
    # and the pitched car's gaps thrust it the way the removed thrust pushed
    # (docs/control.md): a speed loop that brakes harder on that surge pushes it on.
    P('stop_hold_s', 0.3, 'when a goal below the target speed ends its rise, for this long '
      'the speed loop asks for no thrust (its feedforward, proportional and integral terms '
      'held) and the target follows the car; braking starts from there, s (0: off)', 0.0,
      5.0),
    P('stop_speed_m_s', 0.02, 'below this speed the car counts as stopped, m/s', 0.001, 1.0),
    # Loop gains.
    P('speed_kp', 1.0, 'speed loop: wanted acceleration per speed error, 1/s', 0.0, 100.0),
    P('speed_ki', 0.5, 'speed loop integral gain, 1/s^2', 0.0, 100.0),
    P('yaw_kp', 4.0, 'yaw loop: wanted yaw acceleration per yaw-rate error, 1/s', 0.0, 200.0),
    P('yaw_ki', 2.0, 'yaw loop integral gain, 1/s^2', 0.0, 200.0),
    P('yaw_inertia_kg_m2', 0.38, 'yaw inertia used by the yaw loop, kg m^2', 0.001, 1.0e5),
    P('integral_limit_m_s2', 1.0, 'bound on each loop integral, as an acceleration', 0.0, 50.0),
    P('heave_damping_n_s_m', 150.0, 'added heave damping: lift per heave rate, N s/m', 0.0,
      1.0e6),
    P('pitch_damping_n_m_s', 5.0, 'added pitch damping, N m s/rad', 0.0, 1.0e5),
    P('roll_damping_n_m_s', 1.5, 'added roll damping, N m s/rad', 0.0, 1.0e5),
    P('heave_damping_max_n', 0.3, 'clip of the heave damping request, N (what the motors '
      'can follow at the ~6.7 Hz heave mode)', 0.0, 1.0e6),
    P('attitude_damping_max_n_m', 0.05, 'clip of the pitch and roll damping requests, N m',
      0.0, 1.0e5),
    P('damping_age_max_s', 0.035, 'no damping on a gap estimate older than this, s: its '
      'rates may have changed sign since (a quarter period of the 5.5-6.3 Hz chassis modes is '
      '40-46 ms)', 0.001, 1.0),
    P('damping_rpm_error_max', 200.0, 'heave damping is withheld while a measured rpm is this '
      'far from its command, rpm: a collective rpm change pitches the chassis by the motor '
      'reaction torques, which cancel front against rear only while all four motors follow',
      1.0, 10000.0),
    P('gap_filter_s', 0.5, 'time constant of the gaps the force model is evaluated at: the '
      'allocation ignores the fast heave/pitch ripple of thrust, damping acts on rates, s',
      0.0, 10.0),
    # Allocation weights: 1 / the error of each wrench row that counts as one unit.
    P('weight_lift', 10.0, 'allocation weight of the lift row, 1/N', 0.0, 1.0e4),
    P('weight_thrust', 10.0, 'allocation weight of the thrust row, 1/N', 0.0, 1.0e4),
    P('weight_yaw', 40.0, 'allocation weight of the yaw-moment row, 1/(N m)', 0.0, 1.0e4),
    P('weight_pitch', 2.0, 'allocation weight of the pitch-moment row, 1/(N m)', 0.0, 1.0e4),
    P('weight_roll', 20.0, 'allocation weight of the roll-moment row, 1/(N m)', 0.0, 1.0e4),
    P('regularisation_per_rpm', 1.0e-3, 'allocation pull toward the re-synchronised rpm, '
      'per rpm', 1.0e-6, 10.0),
    P('rate_weight_per_rpm', 0.0, 'allocation pull toward the last command, per rpm',
      0.0, 10.0),
    P('sum_rate_weight_per_rpm', 0.05, 'allocation pull of the signed rpm sum (front/rear '
      'thrust difference) toward its last value, per rpm: changing it pitches the chassis '
      'through all four motors reaction torques at once', 0.0, 10.0),
    # Safety.
    P('cmd_vel_timeout_s', 0.5, 'stale cmd_vel: target speed and yaw rate fall to zero', 0.01,
      60.0, old_names=('cmd_timeout_s',)),
    P('gap_timeout_s', 0.25, 'stale gap estimate while levitating: FAULT', 0.005, 10.0),
    P('gap_invalid_time_s', 0.1, 'an invalid gap estimate lasting this long: FAULT (the '
      'last good gaps are used meanwhile, without damping), s', 0.0, 10.0),
    P('odom_timeout_s', 0.3, 'stale odometry while levitating: FAULT', 0.005, 10.0),
    P('rpm_timeout_s', 0.25, 'stale measured rpm while spinning: FAULT', 0.005, 10.0),
    P('rpm_error_max', 400.0, 'FAULT when a measured rpm stays this far from its command '
      'for rpm_error_time_s, rpm', 1.0, 10000.0),
    P('rpm_error_time_s', 0.2, 'how long an rpm error may last before FAULT, s', 0.0, 10.0),
    P('rpm_lag_max', 200.0, 'in flight (HOVER, DRIVE), FAULT when a measured rpm stays this '
      'far outside every command of the rpm_lag_window_s before it was measured, for '
      'rpm_lag_time_s: a wheel falling behind is found in ~0.1 s, rpm', 1.0, 10000.0),
    P('rpm_lag_time_s', 0.05, 'how long an rpm lag may last before FAULT, s', 0.0, 10.0),
    P('rpm_fall_max', 50.0, 'in flight, FAULT when a measured rpm this far outside the '
      'commands of the rpm_lag_window_s before it moves further away from them (at '
      'rpm_fall_rate_rpm_per_s or faster) for rpm_fall_time_s; a motor merely late moves '
      'toward them, rpm', 1.0, 10000.0),
    P('rpm_fall_rate_rpm_per_s', 500.0, 'how fast a wheel moving away from its commands '
      'counts as falling away, rpm/s', 0.0, 1e6),
    P('rpm_fall_time_s', 0.02, 'how long a wheel may fall away before FAULT, s', 0.0, 10.0),
    P('rpm_lag_window_s', 0.15, 'the commands of this long before a measurement count as '
      'what the motor may still be following (DDS, CAN, a graph lagging up to physics_sim\'s '
      '0.1 s), s', 0.0, 1.0),
    P('idle_rpm', 50.0, 'all measured rpm below this: wheels count as stopped', 0.0, 1000.0),
)

SUPERVISOR_PARAM_NAMES = frozenset(s.name for s in SUPERVISOR_PARAMS)
#: Car and EDW values the supervisor needs besides its own parameters.
CAR_KEYS = ('car.mass_kg', 'car.gravity_m_s2', 'car.wheelbase_m', 'car.track_m',
            'car.resting_gap_m', 'edw.outer_radius_m')
#: The car specs the supervisor node declares (from the numba-free spec module).
CAR_SPECS: tuple[ParamSpec, ...] = tuple(s for s in CAR_PARAMS if s.name in CAR_KEYS)
#: Typed, read-only view of the supervisor's checked values (``p.working_rpm``,
#: ``p.car.mass_kg``); build one with ``SupervisorParams.of(values)``.
SupervisorParams = view_type(
    SUPERVISOR_PARAMS + CAR_SPECS
    + tuple(s for s in EDW_PARAMS if s.name in ('edw.outer_radius_m', 'edw.slip_radius_m')),
    'SupervisorParams')


#: The supervisor's rpm rates that the controllers' ramp bounds.
RAMPED_RATES = ('slew_rpm_per_s', 'liftoff_ramp_rpm_per_s', 'landing_ramp_rpm_per_s',
                'fault_ramp_rpm_per_s')


def motor_ramp_rpm_per_s(values: Mapping[str, Any]) -> float:
    """Return the controllers' set-point ramp in wheel rpm/s (inf: no ramp)."""
    ramp = float(values['vesc.s_pid_ramp_erpms_s'])
    return ramp / float(values['motor_pole_pairs']) if ramp > 0.0 else float('inf')


def within_motor_ramp(values: Mapping[str, Any]) -> dict[str, Any]:
    """Return ``values`` with every rpm rate of :data:`RAMPED_RATES` at most the ramp.

    The values the supervisor plans with; the parameters themselves keep what was set.
    """
    ramp = motor_ramp_rpm_per_s(values)
    return {**values, **{name: min(float(values[name]), ramp) for name in RAMPED_RATES}}


def validate(values: Mapping[str, Any],
             lift_at: Callable[[float, float], float] | None = None) -> list[str]:
    """Return every problem that spans several parameters (empty list: consistent).

    :param values: supervisor and car parameters (``car.mass_kg``, ``car.resting_gap_m``).
    :param lift_at: optional ``lift_at(slip_rpm, gap_m) -> N`` of one wheel at rest; when
        given, the working rpm must lift the car's weight share with the lift margin at the
        low gap.
    """
    v = values
    problems = []
    if v['working_rpm'] >= v['rpm_max']:
        problems.append(f"working_rpm={v['working_rpm']} must be below rpm_max={v['rpm_max']}")
    if v['liftoff_check_rpm'] >= v['working_rpm']:
        problems.append(f"liftoff_check_rpm={v['liftoff_check_rpm']} must be below "
                        f"working_rpm={v['working_rpm']}")
    if v['max_speed_m_s'] > v['absurd_speed_m_s']:
        problems.append('max_speed_m_s must not exceed absurd_speed_m_s')
    if v['max_yaw_rate_rad_s'] > v['absurd_yaw_rate_rad_s']:
        problems.append('max_yaw_rate_rad_s must not exceed absurd_yaw_rate_rad_s')
    if v['idle_rpm'] >= v['liftoff_check_rpm']:
        problems.append('idle_rpm must be below liftoff_check_rpm')
    if lift_at is not None:
        share = weight_share_n(v)
        low_gap = v['car.resting_gap_m'] + v['low_gap_margin_m']
        lift = lift_at(v['working_rpm'], low_gap)
        if lift < v['lift_margin'] * share:
            problems.append(
                f"working_rpm={v['working_rpm']} lifts {lift:.1f} N per wheel at "
                f"{low_gap * 1000:.1f} mm, below lift_margin x weight share "
                f"({v['lift_margin'] * share:.1f} N): raise working_rpm or lower lift_margin")
    return problems


def checked_values(old: Mapping[str, Any], updates: Mapping[str, Any],
                   lift_at: Callable[[float, float], float] | None = None) -> dict[str, Any]:
    """Return ``old`` with ``updates`` laid over it, checked alone and together.

    Supervisor parameters missing from both take their defaults; of the rest only the car
    values of :data:`CAR_KEYS` (and ``edw.slip_radius_m``) are kept.

    :param old: the values in force (empty at start).
    :param updates: new values.
    :param lift_at: see :func:`validate`.
    :raises ValueError: listing every problem.
    """
    values = merged(SUPERVISOR_PARAMS, {**old, **updates})
    for key in CAR_KEYS + ('edw.slip_radius_m',):
        if key in updates or key in old:
            values[key] = updates.get(key, old.get(key))
    missing = [k for k in CAR_KEYS if k not in values]
    problems = [f'missing car parameters: {", ".join(missing)}'] if missing else []
    problems = problems or check_values(SUPERVISOR_PARAMS, values)
    problems = problems or validate(values, lift_at)
    if problems:
        raise ValueError('; '.join(problems))
    return values
