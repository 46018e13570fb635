"""The wheel motors: rotor inertia, a VESC's speed mode, and faults.

Each brushless outer-rotor motor carries its Halbach ring.  The rotor obeys
``J domega/dt = Kt iq - r_slip * thrust - b omega``: the EDW's load torque ``r_slip *
thrust`` is the reaction of the plate's eddy currents, and its power ``r_slip * thrust * omega =
thrust * (v + s_e)`` is the thrust power plus the eddy loss.  The q current ``iq`` is what the
VESC firmware's speed mode makes of a SET_RPM each 1 ms cycle (:mod:`pmeds_ros.vesc_cycle`, the
emulated controllers' arithmetic too): the set-point ramps at ``vesc.s_pid_ramp_erpms_s``, the
speed PID's output times ``vesc.l_current_max`` is the current, the modulation's voltage
(``motor.v_in_v``, ``vesc.l_max_duty``) and the battery current bound it, and while the set-point
is below ``vesc.s_pid_min_erpm`` the phases are shorted (duty 0) and a running motor brakes.  A
motor that is off (at the start) stays off, coasting, until a command reaches the minimum ERPM.
Commands are clamped to the rpm limit.  The physics step is the PID's cycle (1 kHz, the
firmware's ``sp_pid_loop_rate``).  What physics_sim leaves out of the firmware model, and why:
the command timeout (physics_sim commands every cycle; its own command gate does what the motor
driver does when the supervisor falls silent), the temperature and input-voltage limits (no
thermal or battery model) and the current modes (the supervisor only sends speeds).

Faults (set per motor): ``failed`` - no current flows (an open phase): the rotor coasts down
under the EDW's drag and bearing friction while the controller's loops run on; ``capped`` - the
command is clamped to a lower rpm.

``followed`` is not a fault but CAN in the loop (physics_sim ``can_in_the_loop``): the wheel's
speed is what a real or emulated motor controller measured (``wheel_rpm/measured``), latched as
the command.  The rotor follows it within :data:`FOLLOW_TIME_S` with whatever torque that takes
(the EDW's load and the rotor's inertia included), so the chassis still gets the reaction
torque, and a 50 Hz STATUS sample is not a step of the wheel's speed.

The scalar functions are numba-compilable (see :mod:`pmeds_ros.jit`).
"""

from __future__ import annotations

from pmeds_ros.jit import njit
from pmeds_ros.params import ParamSpec
from pmeds_ros.vesc_firmware import PROTOTYPE_SETTINGS, vesc_param_specs

#: The firmware's parameters the car's motors do not read (see the module's docstring).
NOT_MODELLED = ('sp_pid_loop_rate_hz', 'timeout_msec', 'timeout_brake_current', 'l_min_vin',
                'l_max_vin', 'l_battery_cut_start', 'l_battery_cut_end', 'l_temp_fet_start',
                'l_temp_fet_end', 'l_temp_motor_start', 'l_temp_motor_end', 'cc_min_current')

MOTOR_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec('motor.rotor_inertia_kg_m2', 2.5e-3,
              'rotor + Halbach ring inertia about the axle (kg m^2)', 1e-7, 1e4),
    ParamSpec('motor.rpm_limit', 6000.0, 'speed limit; commands are clamped to it (rpm)',
              1.0, 1e5),
    ParamSpec('motor.friction_nm_s', 1.0e-5, 'viscous bearing friction (N m per rad/s)',
              0.0, 1e3),
    ParamSpec('motor.v_in_v', 24.0, 'motor controllers\' input voltage (the battery), V',
              1.0, 1e4),
) + vesc_param_specs('vesc.', NOT_MODELLED, PROTOTYPE_SETTINGS)

#: Motor fault codes of the step kernel's fault array (``followed``: CAN in the loop).
MOTOR_OK, MOTOR_FAILED, MOTOR_CAPPED, MOTOR_FOLLOWED = 0, 1, 2, 3
MOTOR_FAULTS: dict[str, int] = {'failed': MOTOR_FAILED, 'capped': MOTOR_CAPPED,
                                'followed': MOTOR_FOLLOWED}
#: Time constant with which a ``followed`` rotor takes the measured speed, s: a quarter of the
#: VESC's 20 ms STATUS period, so the wheel is at each sample well before the next one, and
#: long against the physics step (1 ms by default; the integration needs dt < 2 x this).
FOLLOW_TIME_S = 0.005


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
