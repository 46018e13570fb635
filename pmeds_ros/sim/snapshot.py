"""A fast snapshot of one simulated car for publishing at 100-1000 Hz (no rclpy).

:attr:`pmeds_ros.physics.car.CarSim.state` builds a full :class:`CarState` (powers, slips,
forces; about 100 us of numpy per call), more than a node publishing several topics each
millisecond can afford.  :func:`snapshot` computes only what the physics_sim node publishes,
with the same formulas as :func:`pmeds_ros.physics.car_state.make_state`, in one compiled
call (tests hold the two equal).  The per-wheel gaps and motor torques come from the car
kernel's own ``evaluate`` at the current state, as ``CarSim.state`` does.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from pmeds_ros.conventions import RPM_PER_RAD_S
from pmeds_ros.jit import njit
from pmeds_ros.physics import car_kernel as k
from pmeds_ros.physics.car import CarBatch

#: Layout of the flat snapshot vector.
(POSITION, QUAT_XYZW, VEL_BASE, RATE_BASE, HEAVE, HEAVE_RATE, PITCH, PITCH_RATE, ROLL,
 ROLL_RATE, YAW, WHEEL_RPM, WHEEL_ANGLE, GAP, TORQUE, SIZE) = (
    0, 3, 7, 10, 13, 14, 15, 16, 17, 18, 19, 20, 24, 28, 32, 36)


class Snapshot(NamedTuple):
    """What the node publishes of one car, as plain Python floats (lists of 3 or 4).

    Frames and units as :class:`pmeds_ros.physics.car_state.CarState`.
    """

    position: list
    quaternion_xyzw: list
    velocity_base: list
    angular_velocity_base: list
    heave: float
    heave_rate: float
    pitch: float
    pitch_rate: float
    roll: float
    roll_rate: float
    yaw: float
    wheel_rpm: list
    wheel_angle_rad: list
    gap_m: list
    motor_torque_nm: list


@njit
def fill_snapshot(s: np.ndarray, out: np.ndarray, cg_height: float, v: np.ndarray) -> None:
    """Write one car's snapshot into ``v`` (SIZE,) from its state ``s`` and outputs ``out``.

    :param s: kernel state (N_STATE,); ``out``: kernel outputs (N_OUTPUT,) at this state.
    :param cg_height: CG height above the base_link origin (m).
    """
    w, x, y, z = s[k.S_QUAT], s[k.S_QUAT + 1], s[k.S_QUAT + 2], s[k.S_QUAT + 3]
    n = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    r00, r01, r02 = 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)
    r10, r11, r12 = 2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)
    r20, r21, r22 = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
    pitch = math.asin(min(1.0, max(-1.0, -r20)))
    roll = math.atan2(r21, r22)
    h = cg_height
    v[POSITION] = s[k.S_POS] - h * r02
    v[POSITION + 1] = s[k.S_POS + 1] - h * r12
    v[POSITION + 2] = s[k.S_POS + 2] - h * r22
    v[QUAT_XYZW], v[QUAT_XYZW + 1], v[QUAT_XYZW + 2], v[QUAT_XYZW + 3] = x, y, z, w
    wx, wy, wz = s[k.S_RATE], s[k.S_RATE + 1], s[k.S_RATE + 2]
    # velocity of the base_link origin, h below the CG: v_cg + omega x (0, 0, -h)
    ux, uy = -h * wy, h * wx
    vx = s[k.S_VEL] + r00 * ux + r01 * uy
    vy = s[k.S_VEL + 1] + r10 * ux + r11 * uy
    vz = s[k.S_VEL + 2] + r20 * ux + r21 * uy
    v[VEL_BASE] = r00 * vx + r10 * vy + r20 * vz
    v[VEL_BASE + 1] = r01 * vx + r11 * vy + r21 * vz
    v[VEL_BASE + 2] = r02 * vx + r12 * vy + r22 * vz
    v[RATE_BASE], v[RATE_BASE + 1], v[RATE_BASE + 2] = wx, wy, wz
    v[HEAVE], v[HEAVE_RATE] = v[POSITION + 2], vz
    v[PITCH] = pitch
    v[PITCH_RATE] = math.cos(roll) * wy - math.sin(roll) * wz
    v[ROLL] = roll
    v[ROLL_RATE] = wx + math.tan(pitch) * (math.sin(roll) * wy + math.cos(roll) * wz)
    v[YAW] = math.atan2(r10, r00)
    for i in range(4):
        v[WHEEL_RPM + i] = s[k.S_WHEEL + i] * RPM_PER_RAD_S
        v[WHEEL_ANGLE + i] = s[k.S_ANGLE + i]
        v[GAP + i] = out[k.O_GAP + i]
        v[TORQUE + i] = out[k.O_TORQUE + i]


class SnapshotReader:
    """Reads :class:`Snapshot` of car 0 of a :class:`CarBatch` (or :class:`CarSim`).

    :param sim: the simulated car(s).
    """

    def __init__(self, sim: CarBatch) -> None:
        self.sim = sim
        self._ds = np.zeros((sim.n_cars, k.N_STATE))
        self._v = np.zeros(SIZE)
        self.read()   # compile (or load) the kernels now, not in the first tick of a flight

    def read(self) -> Snapshot:
        """Return the snapshot of the current state (refreshes the kernel's outputs)."""
        sim = self.sim
        k.evaluate(sim.x, sim.inputs, sim.params, sim.force_map.table, sim.out, self._ds)
        fill_snapshot(sim.x[0], sim.out[0], sim.params[k.P_CG_HEIGHT], self._v)
        v = self._v.tolist()
        return Snapshot(v[POSITION:POSITION + 3], v[QUAT_XYZW:QUAT_XYZW + 4],
                        v[VEL_BASE:VEL_BASE + 3], v[RATE_BASE:RATE_BASE + 3], v[HEAVE],
                        v[HEAVE_RATE], v[PITCH], v[PITCH_RATE], v[ROLL], v[ROLL_RATE], v[YAW],
                        v[WHEEL_RPM:WHEEL_RPM + 4], v[WHEEL_ANGLE:WHEEL_ANGLE + 4],
                        v[GAP:GAP + 4], v[TORQUE:TORQUE + 4])

    def sample_sensors(self, snap: Snapshot, stamp_s: float) -> list:
        """Sample the car's height sensors at ``snap`` (as ``CarSim.read_sensors`` does).

        :returns: the four readings (m; NaN none, +-inf out of range), LF RF LR RR.
        """
        return self.sim.sensors.sample_one(snap.heave, snap.pitch, snap.roll)
