"""The car's parameters as data (ParamSpec), their cross-checks, and the kernel's packing.

:data:`ALL_CAR_PARAMS` is everything :class:`pmeds_ros.physics.car.CarSim` reads: ``car.*``
(:mod:`pmeds_ros.physics.car_specs`, re-exported here), ``motor.*``
(:mod:`pmeds_ros.physics.motor`), ``sensor.*`` (:mod:`pmeds_ros.physics.sensors`) and the
EDW model's ``edw.*`` / ``plate.*`` (:mod:`pmeds_ros.edw.model`).
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from pmeds_ros import conventions as cv
from pmeds_ros.edw.forcemap import ForceMap
from pmeds_ros.edw.model import EDW_PARAMS
from pmeds_ros.params import merged, ParamSpec, view_type
from pmeds_ros.physics import car_kernel as k
from pmeds_ros.physics.car_specs import CAR_PARAMS, weight_share_n
from pmeds_ros.physics.motor import MOTOR_PARAMS
from pmeds_ros.physics.sensors import SENSOR_PARAMS
from pmeds_ros.vesc_firmware import VescConfig


#: Every parameter the car model reads.
ALL_CAR_PARAMS: tuple[ParamSpec, ...] = CAR_PARAMS + MOTOR_PARAMS + SENSOR_PARAMS + EDW_PARAMS
#: Typed view of them: ``CarParams.of(values).car.mass_kg``.
CarParams = view_type(ALL_CAR_PARAMS, 'CarParams')


def stability_problems(values: Mapping[str, Any]) -> list[str]:
    """Return why the fixed step would be unstable for these values (empty list: fine).

    Symplectic Euler is stable while omega dt < 2 for every stiff mode and c dt / m < 2 for
    every damper; we ask for half of that margin: the auxiliary-wheel contact in heave, pitch
    and roll, its damping, and the motors' speed loops.
    """
    p = CarParams.of(values)
    dt = 1.0 / p.car.physics_rate_hz
    k_c, c_c, m = p.car.aux_stiffness_n_m, p.car.aux_damping_ns_m, p.car.mass_kg
    modes = {'heave': (4.0 * k_c, 4.0 * c_c, m),
             'pitch': (4.0 * k_c * p.car.aux_x_m ** 2, 4.0 * c_c * p.car.aux_x_m ** 2,
                       p.car.inertia_yy_kg_m2),
             'roll': (4.0 * k_c * p.car.aux_y_m ** 2, 4.0 * c_c * p.car.aux_y_m ** 2,
                      p.car.inertia_xx_kg_m2)}
    problems = []
    for mode, (stiffness, damping, inertia) in modes.items():
        if stiffness > 0.0 and (stiffness / inertia) ** 0.5 * dt > 1.0:
            problems.append(f'auxiliary-wheel contact too stiff for car.physics_rate_hz in '
                            f'{mode}: omega dt = {(stiffness / inertia) ** 0.5 * dt:.2f} > 1')
        if damping * dt / inertia > 1.0:
            problems.append(f'car.aux_damping_ns_m too large for car.physics_rate_hz in {mode}:'
                            f' c dt / m = {damping * dt / inertia:.2f} > 1')
    c = motor_controller(values)
    # The speed PID's proportional gain at the rotor, N m per rad/s.
    kp = c.s_pid_kp / 20.0 * c.pole_pairs * 30.0 / np.pi * c.l_current_max * c.torque_constant
    if kp * dt / p.motor.rotor_inertia_kg_m2 > 1.0:
        problems.append(f'vesc.s_pid_kp too large for car.physics_rate_hz: kp dt / J = '
                        f'{kp * dt / p.motor.rotor_inertia_kg_m2:.2f} > 1 (kp {kp:.3g} N m s '
                        f'at the rotor)')
    return problems


def motor_controller(values: Mapping[str, Any]) -> VescConfig:
    """Return each wheel's motor controller as the car's ``vesc.*`` values configure it."""
    return VescConfig.from_values(merged(MOTOR_PARAMS, values), 'vesc.')


def motor_torque_max(values: Mapping[str, Any]) -> float:
    """N m: each motor's torque at its current limit (``vesc.l_current_max``)."""
    c = motor_controller(values)
    return c.l_current_max * c.torque_constant


def pack_params(values: Mapping[str, Any], fmap: ForceMap) -> np.ndarray:
    """Return the kernel's parameter vector from checked values and the force map's grid."""
    v = values
    p = CarParams.of(v)
    vec = np.zeros(k.N_PARAM)
    mass, gravity = p.car.mass_kg, p.car.gravity_m_s2
    names = {
        k.P_MASS: mass, k.P_GRAVITY: gravity, k.P_CG_HEIGHT: p.car.cg_height_m,
        k.P_IXX: p.car.inertia_xx_kg_m2, k.P_IYY: p.car.inertia_yy_kg_m2,
        k.P_IZZ: p.car.inertia_zz_kg_m2, k.P_HEAVE_DAMPING: p.car.heave_damping_ns_m,
        k.P_AXLE_HEIGHT: p.edw.outer_radius_m, k.P_SLIP_RADIUS: p.edw.slip_radius_m,
        k.P_LATERAL_RATIO: p.edw.lateral_slip_ratio, k.P_SLIP_STEP: fmap.slip_step,
        k.P_GAP_STEP: fmap.gap_step, k.P_GAP_SCALE: fmap.gap_scale_m,
        k.P_ROTOR_INERTIA: p.motor.rotor_inertia_kg_m2,
        k.P_RPM_LIMIT: p.motor.rpm_limit, k.P_FRICTION: p.motor.friction_nm_s,
        k.P_V_IN: p.motor.v_in_v,
        k.P_AUX_STIFFNESS: p.car.aux_stiffness_n_m,
        k.P_AUX_DAMPING: p.car.aux_damping_ns_m,
        k.P_AUX_ROLLING: p.car.aux_rolling_friction,
        k.P_AUX_LATERAL: p.car.aux_lateral_friction,
        k.P_AUX_FRICTION_SPEED: p.car.aux_friction_speed_m_s,
        # Tyres sized so that the static deflection under an equal weight share is built in.
        k.P_AUX_DROP: p.car.resting_gap_m + weight_share_n(v) / p.car.aux_stiffness_n_m,
    }
    vesc = p.vesc
    names.update({
        k.P_KP: vesc.s_pid_kp, k.P_KI: vesc.s_pid_ki, k.P_KD: vesc.s_pid_kd,
        k.P_KD_FILTER: vesc.s_pid_kd_filter, k.P_MIN_ERPM: vesc.s_pid_min_erpm,
        k.P_RAMP: vesc.s_pid_ramp_erpms_s, k.P_POLE_PAIRS: motor_controller(v).pole_pairs,
        k.P_FLUX: vesc.foc_motor_flux_linkage, k.P_R: vesc.foc_motor_r,
        k.P_MAX_DUTY: vesc.l_max_duty, k.P_CURRENT_MAX: vesc.l_current_max,
        k.P_CURRENT_MIN: vesc.l_current_min, k.P_IN_CURRENT_MAX: vesc.l_in_current_max,
        k.P_IN_CURRENT_MIN: vesc.l_in_current_min, k.P_ERPM_MAX: vesc.l_max_erpm,
        k.P_ERPM_MIN: vesc.l_min_erpm, k.P_ERPM_START: vesc.l_erpm_start})
    for index, value in names.items():
        vec[index] = float(value)
    wheels = cv.wheel_positions(p.car.wheelbase_m, p.car.track_m)
    aux = cv.wheel_positions(2.0 * p.car.aux_x_m, 2.0 * p.car.aux_y_m)
    vec[k.P_WHEEL_XY:k.P_WHEEL_XY + 8] = wheels.reshape(-1)
    vec[k.P_AUX_XY:k.P_AUX_XY + 8] = aux.reshape(-1)
    return vec
