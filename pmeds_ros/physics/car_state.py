"""What the car model reports: pose, twist, gaps, wheel speeds, forces and powers.

:class:`CarState` holds arrays with a leading car axis N (or none, after :meth:`select`), in
the units and frames of DESIGN §2: odom / base_link (REP-103), metres, radians, newtons,
watts, signed rpm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from functools import cached_property

import numpy as np

from pmeds_ros import conventions as cv
from pmeds_ros.edw.model import EdwForces
from pmeds_ros.edw.power import WheelPower, wheel_power
from pmeds_ros.jit import njit
from pmeds_ros.physics import car_kernel as k

_SCALARS = ('time_s', 'slip_radius_m')


@dataclass(frozen=True)
class CarState:
    """A snapshot of N cars.

    :ivar time_s: simulation time (s).
    :ivar position: base_link origin in odom (N, 3); its z is the heave.
    :ivar quaternion_xyzw: orientation base_link -> odom, ROS order (N, 4).
    :ivar roll, pitch, yaw: REP-103 ZYX angles (N,) (rad).
    :ivar velocity_odom: velocity of the base_link origin in odom (N, 3) (m/s).
    :ivar velocity_base: the same velocity in base_link (N, 3): the Odometry twist.
    :ivar angular_velocity_base: body rates in base_link (N, 3) (rad/s).
    :ivar heave, heave_rate, pitch_rate, roll_rate: GapState's chassis values (N,).
    :ivar gap_m: per-wheel air gap (N, 4), LF RF LR RR.
    :ivar wheel_rpm: measured (true) wheel speeds, signed rpm (N, 4).
    :ivar wheel_angle_rad: wheel joint angles (N, 4) (rad, wrapped now and then).
    :ivar rpm_command: the latched (last valid, clamped) commands (N, 4).
    :ivar relative_rpm: ``n - v_x 60 / (2 pi R_o)`` with each wheel's v_x (N, 4).
    :ivar wheel_v_x, wheel_v_y: plate-relative wheel-centre velocity, heading frame (N, 4).
    :ivar lift_n, thrust_n, lateral_n: EDW forces (N, 4); thrust > 0 pushes forward.
    :ivar slip_speed_m_s: slip s_e = omega r_slip - v_x (N, 4).
    :ivar motor_torque_nm: motor torques on the rotors (N, 4).
    :ivar aux_normal_n: plate force on each auxiliary wheel (N, 4); all zero when airborne.
    :ivar slip_radius_m: the EDW model's r_slip (m).

    Powers (W, per wheel, computed on first access): ``motor_power_w``, ``edw_power_w``,
    ``thrust_power_w``, ``eddy_loss_w``, the last three from
    :func:`pmeds_ros.edw.power.wheel_power`.
    """

    time_s: float
    position: np.ndarray
    quaternion_xyzw: np.ndarray
    roll: np.ndarray
    pitch: np.ndarray
    yaw: np.ndarray
    velocity_odom: np.ndarray
    velocity_base: np.ndarray
    angular_velocity_base: np.ndarray
    heave: np.ndarray
    heave_rate: np.ndarray
    pitch_rate: np.ndarray
    roll_rate: np.ndarray
    gap_m: np.ndarray
    wheel_rpm: np.ndarray
    wheel_angle_rad: np.ndarray
    rpm_command: np.ndarray
    relative_rpm: np.ndarray
    wheel_v_x: np.ndarray
    wheel_v_y: np.ndarray
    lift_n: np.ndarray
    thrust_n: np.ndarray
    lateral_n: np.ndarray
    slip_speed_m_s: np.ndarray
    motor_torque_nm: np.ndarray
    aux_normal_n: np.ndarray
    slip_radius_m: float

    def select(self, car: int) -> 'CarState':
        """Return the state of one car, arrays without the car axis."""
        return self.select_along(0, car)

    def select_along(self, axis: int, index: int) -> 'CarState':
        """Return the state with ``index`` taken along array ``axis`` (0: the car axis)."""
        return CarState(**{f.name: (getattr(self, f.name) if f.name in _SCALARS
                                    else np.take(getattr(self, f.name), index, axis=axis))
                           for f in fields(self)})

    @cached_property
    def _power(self) -> WheelPower:
        forces = EdwForces(self.lift_n, self.thrust_n, self.lateral_n, self.slip_speed_m_s)
        return wheel_power(forces, self.wheel_rpm, self.wheel_v_x, self.wheel_v_y,
                           self.slip_radius_m)

    @property
    def motor_power_w(self) -> np.ndarray:
        """Motor shaft power ``torque * omega``, rotor inertia included (W)."""
        return self.motor_torque_nm * cv.rpm_to_rad_s(self.wheel_rpm)

    @property
    def edw_power_w(self) -> np.ndarray:
        """Power the EDW takes from the rotor, ``r_slip thrust omega`` (W)."""
        return self._power.shaft_w

    @property
    def thrust_power_w(self) -> np.ndarray:
        """Thrust times the wheel's forward speed (W)."""
        return self._power.thrust_w

    @property
    def eddy_loss_w(self) -> np.ndarray:
        """Eddy-current loss in the plate (W)."""
        return self._power.eddy_loss_w

    @property
    def airborne(self) -> np.ndarray:
        """True where no auxiliary wheel touches the plate."""
        return np.all(self.aux_normal_n <= 0.0, axis=-1)


N_SNAP = 22


@njit
def snapshot(state: np.ndarray, inputs: np.ndarray, p: np.ndarray, table: np.ndarray,
             out: np.ndarray, snap: np.ndarray) -> None:
    """Fill ``out`` (forces) and ``snap`` (pose and twist, layout of :func:`make_state`)."""
    ds = np.zeros(k.N_STATE)
    h = p[k.P_CG_HEIGHT]
    for c in range(state.shape[0]):
        s = state[c]
        k.derivatives(s, inputs[c], p, table, ds, out[c])
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = k._rotation(s)
        wx, wy, wz = s[k.S_RATE], s[k.S_RATE + 1], s[k.S_RATE + 2]
        n = math.sqrt(s[k.S_QUAT] ** 2 + s[k.S_QUAT + 1] ** 2 + s[k.S_QUAT + 2] ** 2
                      + s[k.S_QUAT + 3] ** 2)
        n = n if n > 0.0 else 1.0
        pitch = math.asin(max(-1.0, min(1.0, -r20)))
        roll = math.atan2(r21, r22)
        # base_link origin: h below the CG along body z; its velocity v + R (w x (0, 0, -h)).
        ux, uy = -h * wy, h * wx
        vx = s[k.S_VEL] + r00 * ux + r01 * uy
        vy = s[k.S_VEL + 1] + r10 * ux + r11 * uy
        vz = s[k.S_VEL + 2] + r20 * ux + r21 * uy
        row = snap[c]
        row[0] = s[k.S_POS] - r02 * h
        row[1] = s[k.S_POS + 1] - r12 * h
        row[2] = s[k.S_POS + 2] - r22 * h
        row[3] = s[k.S_QUAT + 1] / n
        row[4] = s[k.S_QUAT + 2] / n
        row[5] = s[k.S_QUAT + 3] / n
        row[6] = s[k.S_QUAT] / n
        row[7], row[8], row[9] = roll, pitch, math.atan2(r10, r00)
        row[10], row[11], row[12] = vx, vy, vz
        row[13] = r00 * vx + r10 * vy + r20 * vz
        row[14] = r01 * vx + r11 * vy + r21 * vz
        row[15] = r02 * vx + r12 * vy + r22 * vz
        row[16], row[17], row[18] = wx, wy, wz
        row[19] = vz
        # ZYX Euler-angle rates from body rates.
        row[20] = math.cos(roll) * wy - math.sin(roll) * wz
        row[21] = wx + math.tan(pitch) * (math.sin(roll) * wy + math.cos(roll) * wz)


def make_state(time_s: float, x: np.ndarray, out: np.ndarray, snap: np.ndarray,
               p: np.ndarray, car: int | None = None) -> CarState:
    """Build a :class:`CarState` from the kernel's arrays (one car's rows with ``car``)."""
    if car is not None:
        x, out, snap = x[car], out[car], snap[car]

    def o(index: int) -> np.ndarray:
        return out[..., index:index + 4].copy()

    rpm = cv.rad_s_to_rpm(x[..., k.S_WHEEL:k.S_WHEEL + 4])
    wheel_v_x = o(k.O_VX)
    snap = snap.copy()
    return CarState(
        time_s=float(time_s), position=snap[..., 0:3], quaternion_xyzw=snap[..., 3:7],
        roll=snap[..., 7], pitch=snap[..., 8], yaw=snap[..., 9],
        velocity_odom=snap[..., 10:13], velocity_base=snap[..., 13:16],
        angular_velocity_base=snap[..., 16:19], heave=snap[..., 2],
        heave_rate=snap[..., 19], pitch_rate=snap[..., 20], roll_rate=snap[..., 21],
        gap_m=o(k.O_GAP), wheel_rpm=rpm,
        wheel_angle_rad=x[..., k.S_ANGLE:k.S_ANGLE + 4].copy(),
        rpm_command=x[..., k.S_CMD:k.S_CMD + 4].copy(),
        relative_rpm=cv.relative_rpm(rpm, wheel_v_x, p[k.P_AXLE_HEIGHT]),
        wheel_v_x=wheel_v_x, wheel_v_y=o(k.O_VY), lift_n=o(k.O_LIFT), thrust_n=o(k.O_THRUST),
        lateral_n=o(k.O_LATERAL), slip_speed_m_s=o(k.O_SLIP), motor_torque_nm=o(k.O_TORQUE),
        aux_normal_n=o(k.O_AUX), slip_radius_m=float(p[k.P_SLIP_RADIUS]))
