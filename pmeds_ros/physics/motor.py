"""The wheel motors: rotor inertia, a PI speed loop with a torque limit, and faults.

Each brushless outer-rotor motor carries its Halbach ring.  The rotor obeys
``J domega/dt = tau_motor - r_slip * thrust - b omega``: the EDW's load torque ``r_slip *
thrust`` is the reaction of the plate's eddy currents, and its power ``r_slip * thrust * omega =
thrust * (v + s_e)`` is the thrust power plus the eddy loss.  The controller is a PI loop on
speed whose torque saturates at the limit (with anti-windup), so a commanded rpm is reached over
time, as a VESC's speed mode does.  Commands are clamped to the rpm limit.

Faults (set per motor): ``failed`` - no torque, the rotor coasts down under the EDW's drag and
bearing friction; ``capped`` - the command is clamped to a lower rpm.

``followed`` is not a fault but CAN in the loop (physics_sim ``can_in_the_loop``): the wheel's
speed is what a real or emulated motor controller measured (``wheel_rpm/measured``), latched as
the command.  The rotor follows it within :data:`FOLLOW_TIME_S` with whatever torque that takes
(the EDW's load and the rotor's inertia included), so the chassis still gets the reaction
torque, and a 50 Hz STATUS sample is not a step of the wheel's speed.

The scalar functions are numba-compilable (see :mod:`pmeds_ros.jit`).
"""

from __future__ import annotations

import math

from pmeds_ros.jit import njit
from pmeds_ros.params import ParamSpec

MOTOR_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec('motor.rotor_inertia_kg_m2', 2.5e-3,
              'rotor + Halbach ring inertia about the axle (kg m^2)', 1e-7, 1e4),
    ParamSpec('motor.torque_limit_nm', 2.0, 'torque limit of each motor (N m)', 1e-4, 1e5),
    ParamSpec('motor.rpm_limit', 6000.0, 'speed limit; commands are clamped to it (rpm)',
              1.0, 1e5),
    ParamSpec('motor.speed_kp_nm_s', 0.3, 'speed-loop proportional gain (N m per rad/s)',
              0.0, 1e6),
    ParamSpec('motor.speed_ki_nm', 8.0, 'speed-loop integral gain (N m per rad)', 0.0, 1e8),
    ParamSpec('motor.friction_nm_s', 1.0e-5, 'viscous bearing friction (N m per rad/s)',
              0.0, 1e3),
    ParamSpec('motor.release_below_rpm', 0.0,
              'commands below this |rpm| let the motor coast, no torque (0: never); not what '
              'a VESC does: below s_pid_min_erpm its speed loop brakes with duty 0',
              0.0, 1e4),
)

#: Motor fault codes of the step kernel's fault array (``followed``: CAN in the loop).
MOTOR_OK, MOTOR_FAILED, MOTOR_CAPPED, MOTOR_FOLLOWED = 0, 1, 2, 3
MOTOR_FAULTS: dict[str, int] = {'failed': MOTOR_FAILED, 'capped': MOTOR_CAPPED,
                                'followed': MOTOR_FOLLOWED}
#: Time constant with which a ``followed`` rotor takes the measured speed, s: a quarter of the
#: VESC's 20 ms STATUS period, so the wheel is at each sample well before the next one, and
#: long against the physics step (1 ms by default; the integration needs dt < 2 x this).
FOLLOW_TIME_S = 0.005


@njit
def target_speed(command_rpm: float, fault: int, cap_rpm: float, rpm_limit: float,
                 release_rpm: float) -> float:
    """Return the speed the loop tracks (rad/s), or NaN when the motor must coast.

    :param command_rpm: last valid commanded rpm (signed).
    :param fault: MOTOR_OK, MOTOR_FAILED, MOTOR_CAPPED or MOTOR_FOLLOWED.
    :param cap_rpm: the cap of a capped motor (rpm, >= 0).
    :param rpm_limit: the motor's rpm limit.
    :param release_rpm: commands below this magnitude coast.
    """
    limit = rpm_limit
    if fault == MOTOR_FOLLOWED:      # a measured speed, even a slow one, is the wheel's speed
        return max(-limit, min(limit, command_rpm)) * (math.pi / 30.0)
    if fault == MOTOR_CAPPED:
        limit = min(limit, abs(cap_rpm))
    if fault == MOTOR_FAILED or abs(command_rpm) < release_rpm:
        return math.nan
    return max(-limit, min(limit, command_rpm)) * (math.pi / 30.0)


@njit
def speed_loop(target_rad_s: float, omega: float, integral: float, kp: float, ki: float,
               torque_limit: float) -> tuple[float, float]:
    """Return (motor torque N m, rate of the integral term N m/s) of the PI speed loop.

    The integral stops growing while the torque is saturated in the error's direction, or
    at the torque limit itself (conditional integration), so a long spin-up does not
    overshoot.  A NaN target (coast) gives zero torque and bleeds the integral away.

    :param target_rad_s: speed to track (rad/s) or NaN.
    :param omega: rotor speed (rad/s).
    :param integral: integral term (N m).
    """
    if math.isnan(target_rad_s):
        return 0.0, -integral * 1000.0
    error = target_rad_s - omega
    raw = kp * error + integral
    torque = max(-torque_limit, min(torque_limit, raw))
    rate = ki * error
    winding_up = (torque != raw and (error > 0.0) == (raw > 0.0)) or (
        abs(integral) >= torque_limit and (rate > 0.0) == (integral > 0.0))
    if winding_up:
        rate = 0.0
    return torque, rate


@njit
def follow_torque(target_rad_s: float, omega: float, load_nm: float,
                  inertia: float) -> float:
    """Return the torque (N m) that brings the rotor to ``target_rad_s`` in FOLLOW_TIME_S.

    CAN in the loop: the speed is the controller's measurement, so the torque is not limited
    here (the real or emulated controller's own limits shaped the measured speed already).

    :param target_rad_s: measured speed (rad/s).
    :param omega: rotor speed (rad/s).
    :param load_nm: the EDW's load torque plus bearing friction (N m, opposing +omega).
    :param inertia: rotor inertia (kg m^2).
    """
    return inertia * (target_rad_s - omega) / FOLLOW_TIME_S + load_nm
