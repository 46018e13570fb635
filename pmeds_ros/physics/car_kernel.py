"""The compiled heart of the car model: state derivatives and the fixed-step integrator.

Arrays per car (leading axis N): state ``S_*``, inputs ``I_*``, outputs ``O_*``, params
``P_*``.  Frames, forces and the choice of symplectic Euler: docs/models.md.
"""

from __future__ import annotations

import math

import numpy as np

from pmeds_ros.conventions import plane_gap
from pmeds_ros.edw.forcemap import lookup
from pmeds_ros.jit import njit, njit_parallel, prange
from pmeds_ros.physics.contact import aux_wheel_force
from pmeds_ros.physics.motor import follow_torque, MOTOR_CAPPED, MOTOR_FAILED, MOTOR_FOLLOWED
from pmeds_ros.vesc_cycle import (erpm_current_max, limited_current, NO_DUTY, ramp_step,
                                  speed_pid)

# State: the rigid body, each wheel's speed and angle, and its motor controller's cycle state
# (the PID's integral, the latched command, the ramped set-point ERPM, the PID's last error
# and filtered D term, the q current and voltage, running 0/1).
(S_POS, S_QUAT, S_VEL, S_RATE, S_WHEEL, S_ANGLE, S_ITERM, S_CMD, S_SET, S_PREV_ERROR,
 S_D_FILTER, S_IQ, S_VQ, S_RUNNING, N_STATE) = (0, 3, 7, 10, 13, 17, 21, 25, 29, 33, 37, 41,
                                                45, 49, 53)
I_CMD, I_FAULT, I_CAP, I_PUSH, I_PUSH_LEFT, N_INPUT = 0, 4, 8, 12, 15, 16
(O_GAP, O_LIFT, O_THRUST, O_LATERAL, O_SLIP, O_TORQUE, O_AUX, O_VX, O_VY,
 N_OUTPUT) = 0, 4, 8, 12, 16, 20, 24, 28, 32, 36
# Params: the car, then each motor controller's (the firmware's names: docs/models.md).
(P_MASS, P_GRAVITY, P_CG_HEIGHT, P_IXX, P_IYY, P_IZZ, P_HEAVE_DAMPING, P_AXLE_HEIGHT,
 P_SLIP_RADIUS, P_LATERAL_RATIO, P_SLIP_STEP, P_GAP_STEP, P_ROTOR_INERTIA, P_RPM_LIMIT,
 P_FRICTION, P_AUX_STIFFNESS, P_AUX_DAMPING, P_AUX_ROLLING, P_AUX_LATERAL,
 P_AUX_FRICTION_SPEED, P_AUX_DROP, P_GAP_SCALE,
 P_KP, P_KI, P_KD, P_KD_FILTER, P_MIN_ERPM, P_RAMP, P_POLE_PAIRS, P_FLUX, P_R, P_V_IN,
 P_MAX_DUTY, P_CURRENT_MAX, P_CURRENT_MIN, P_IN_CURRENT_MAX, P_IN_CURRENT_MIN, P_ERPM_MAX,
 P_ERPM_MIN, P_ERPM_START,
 P_WHEEL_XY, P_AUX_XY, N_PARAM) = tuple(range(40)) + (40, 48, 56)

_plane_gap = njit(plane_gap)


@njit
def _rotation(s: np.ndarray) -> tuple[float, ...]:
    """Return the rotation matrix (row-major, 9 floats) of the state's unit quaternion."""
    w, x, y, z = s[S_QUAT], s[S_QUAT + 1], s[S_QUAT + 2], s[S_QUAT + 3]
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not n > 0.0:
        w, x, y, z, n = 1.0, 0.0, 0.0, 0.0, 1.0
    w, x, y, z = w / n, x / n, y / n, z / n
    return (1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y),
            2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x),
            2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y))


@njit
def _point_velocity(rot: tuple[float, ...], v: tuple[float, float, float],
                    w: tuple[float, float, float], x: float, y: float,
                    z: float) -> tuple[float, float, float]:
    """Return the odom velocity of body point (x, y, z): v + R (w x r), w in base_link."""
    ux, uy, uz = w[1] * z - w[2] * y, w[2] * x - w[0] * z, w[0] * y - w[1] * x
    return (v[0] + rot[0] * ux + rot[1] * uy + rot[2] * uz,
            v[1] + rot[3] * ux + rot[4] * uy + rot[5] * uz,
            v[2] + rot[6] * ux + rot[7] * uy + rot[8] * uz)


@njit
def _moment(rot: tuple[float, ...], fx: float, fy: float, fz: float, x: float, y: float,
            z: float) -> tuple[float, float, float]:
    """Return the base_link moment of an odom force (fx, fy, fz) at body point (x, y, z)."""
    bx = rot[0] * fx + rot[3] * fy + rot[6] * fz
    by = rot[1] * fx + rot[4] * fy + rot[7] * fz
    bz = rot[2] * fx + rot[5] * fy + rot[8] * fz
    return y * bz - z * by, z * bx - x * bz, x * by - y * bx


@njit
def derivatives(s: np.ndarray, inp: np.ndarray, p: np.ndarray, table: np.ndarray,
                ds: np.ndarray, out: np.ndarray) -> None:
    """Write the time derivative of one car's state into ``ds`` and its forces into ``out``.

    :param s: state (N_STATE,); ``inp``: inputs (N_INPUT,); ``p``: params (N_PARAM,);
        ``table``: force map; ``ds``: (N_STATE,) result; ``out``: (N_OUTPUT,) result.
    """
    rot = _rotation(s)
    r00, r10, r20, r21, r22 = rot[0], rot[3], rot[6], rot[7], rot[8]
    pitch = math.asin(max(-1.0, min(1.0, -r20)))
    roll = math.atan2(r21, r22)
    hn = math.hypot(r00, r10)
    cy, sy = (r00 / hn, r10 / hn) if hn > 0.0 else (1.0, 0.0)
    h = p[P_CG_HEIGHT]
    heave = s[S_POS + 2] - r22 * h
    vx, vy, vz = s[S_VEL], s[S_VEL + 1], s[S_VEL + 2]
    wx, wy, wz = s[S_RATE], s[S_RATE + 1], s[S_RATE + 2]
    v, w = (vx, vy, vz), (wx, wy, wz)
    fx = fy = mx = my = mz = 0.0
    fz = -p[P_MASS] * p[P_GRAVITY]
    if inp[I_PUSH_LEFT] > 0.0:
        fx += inp[I_PUSH]
        fy += inp[I_PUSH + 1]
        fz += inp[I_PUSH + 2]
    j_rotor = p[P_ROTOR_INERTIA]
    h_rotor = 0.0
    for i in range(4):
        x = p[P_WHEEL_XY + 2 * i]
        y = p[P_WHEEL_XY + 2 * i + 1]
        gap = _plane_gap(heave, pitch, roll, x, y)
        # Velocity of the axle (R_o above the magnet plane) and of the lowest point, odom.
        za, bz = p[P_AXLE_HEIGHT] - h, -h
        avx, avy, _ = _point_velocity(rot, v, w, x, y, za)
        bvz = _point_velocity(rot, v, w, x, y, bz)[2]
        v_fwd = cy * avx + sy * avy
        v_lat = -sy * avx + cy * avy
        omega = s[S_WHEEL + i]
        s_e = omega * p[P_SLIP_RADIUS] - v_fwd
        s_y = -p[P_LATERAL_RATIO] * v_lat
        lift, drag = lookup(table, p[P_SLIP_STEP], p[P_GAP_STEP], p[P_GAP_SCALE],
                            math.hypot(s_e, s_y), gap)
        thrust = drag * s_e
        lateral = drag * s_y
        damp = -0.25 * p[P_HEAVE_DAMPING] * bvz
        # Thrust at the axle, the rest at the lowest point: odom forces, then body moments.
        tx, ty = cy * thrust, sy * thrust
        lx, ly, lz = -sy * lateral, cy * lateral, lift + damp
        fx += tx + lx
        fy += ty + ly
        fz += lz
        m_x, m_y, m_z = _moment(rot, tx, ty, 0.0, x, y, za)
        mx, my, mz = mx + m_x, my + m_y, mz + m_z
        m_x, m_y, m_z = _moment(rot, lx, ly, lz, x, y, bz)
        mx, my, mz = mx + m_x, my + m_y, mz + m_z
        # Motor: the controller's q current of this cycle (or the measured speed followed:
        # CAN in the loop), rotor loaded by the EDW, reaction on the chassis.
        friction = p[P_FRICTION] * omega
        if int(inp[I_FAULT + i]) == MOTOR_FOLLOWED:
            target = max(-p[P_RPM_LIMIT], min(p[P_RPM_LIMIT], s[S_CMD + i])) * (math.pi / 30.0)
            torque = follow_torque(target, omega, p[P_SLIP_RADIUS] * thrust + friction,
                                   j_rotor)
        else:
            torque = torque_constant(p) * s[S_IQ + i]
        ds[S_WHEEL + i] = (torque - p[P_SLIP_RADIUS] * thrust - friction) / j_rotor
        ds[S_ANGLE + i] = omega
        my += friction - torque
        h_rotor += j_rotor * omega
        out[O_GAP + i] = gap
        out[O_LIFT + i] = lift
        out[O_THRUST + i] = thrust
        out[O_LATERAL + i] = lateral
        out[O_SLIP + i] = s_e
        out[O_TORQUE + i] = torque
        out[O_VX + i] = v_fwd
        out[O_VY + i] = v_lat
    drop = p[P_AUX_DROP]
    for i in range(4):
        x = p[P_AUX_XY + 2 * i]
        y = p[P_AUX_XY + 2 * i + 1]
        depth = r22 * drop - _plane_gap(heave, pitch, roll, x, y)
        normal = 0.0
        if depth > 0.0:
            cz = -drop - h
            cvx, cvy, cvz = _point_velocity(rot, v, w, x, y, cz)
            f_fwd, f_lat, normal = aux_wheel_force(
                depth, cy * cvx + sy * cvy, -sy * cvx + cy * cvy, -cvz, p[P_AUX_STIFFNESS],
                p[P_AUX_DAMPING], p[P_AUX_ROLLING], p[P_AUX_LATERAL], p[P_AUX_FRICTION_SPEED])
            ax, ay, az = cy * f_fwd - sy * f_lat, sy * f_fwd + cy * f_lat, normal
            fx += ax
            fy += ay
            fz += az
            m_x, m_y, m_z = _moment(rot, ax, ay, az, x, y, cz)
            mx, my, mz = mx + m_x, my + m_y, mz + m_z
        out[O_AUX + i] = normal
    m = p[P_MASS]
    ds[S_POS], ds[S_POS + 1], ds[S_POS + 2] = vx, vy, vz
    ds[S_VEL], ds[S_VEL + 1], ds[S_VEL + 2] = fx / m, fy / m, fz / m
    ixx, iyy, izz = p[P_IXX], p[P_IYY], p[P_IZZ]
    # Euler's equations with the spinning rotors' momentum (0, h_rotor, 0) in the body.
    lx_, ly_, lz_ = ixx * wx, iyy * wy + h_rotor, izz * wz
    ds[S_RATE] = (mx - (wy * lz_ - wz * ly_)) / ixx
    ds[S_RATE + 1] = (my - (wz * lx_ - wx * lz_)) / iyy
    ds[S_RATE + 2] = (mz - (wx * ly_ - wy * lx_)) / izz
    qw, qx, qy, qz = s[S_QUAT], s[S_QUAT + 1], s[S_QUAT + 2], s[S_QUAT + 3]
    ds[S_QUAT] = 0.5 * (-qx * wx - qy * wy - qz * wz)
    ds[S_QUAT + 1] = 0.5 * (qw * wx + qy * wz - qz * wy)
    ds[S_QUAT + 2] = 0.5 * (qw * wy + qz * wx - qx * wz)
    ds[S_QUAT + 3] = 0.5 * (qw * wz + qx * wy - qy * wx)


@njit
def torque_constant(p: np.ndarray) -> float:
    """N m per A of q current: 1.5 x pole pairs x flux linkage (amplitude-invariant FOC)."""
    return 1.5 * p[P_POLE_PAIRS] * p[P_FLUX]


@njit
def _motor_controllers(s: np.ndarray, inp: np.ndarray, p: np.ndarray, dt: float) -> None:
    """Run one cycle of each wheel's controller in speed mode (:mod:`pmeds_ros.vesc_cycle`).

    Writes the q current (and voltage) that drives the rotor over the next step; the physics
    step is the speed PID's period.
    """
    pole_pairs = p[P_POLE_PAIRS]
    for i in range(4):
        fault = int(inp[I_FAULT + i])
        if fault == MOTOR_FOLLOWED:
            continue
        omega = s[S_WHEEL + i]
        erpm = omega * pole_pairs * (30.0 / math.pi)
        bemf = omega * pole_pairs * p[P_FLUX]
        command = s[S_CMD + i]
        if fault == MOTOR_CAPPED:
            cap = abs(inp[I_CAP + i])
            command = max(-cap, min(cap, command))
        command *= pole_pairs
        if s[S_RUNNING + i] == 0.0:
            if abs(command) < p[P_MIN_ERPM]:     # a SET_RPM this slow does not start it
                s[S_IQ + i], s[S_VQ + i], s[S_ITERM + i] = 0.0, bemf, 0.0
                continue
            s[S_RUNNING + i] = 1.0
            s[S_SET + i] = erpm                   # the ramp starts where the motor is
        speed_set = ramp_step(s[S_SET + i], command, p[P_RAMP], dt, p[P_ERPM_MIN],
                              p[P_ERPM_MAX])
        output, s[S_ITERM + i], s[S_PREV_ERROR + i], s[S_D_FILTER + i] = speed_pid(
            speed_set, erpm, s[S_ITERM + i], s[S_PREV_ERROR + i], s[S_D_FILTER + i], p[P_KP],
            p[P_KI], p[P_KD], p[P_KD_FILTER], p[P_MIN_ERPM], dt)
        current_max = erpm_current_max(p[P_CURRENT_MAX], erpm, p[P_CURRENT_MAX], p[P_ERPM_MAX],
                                       p[P_ERPM_MIN], p[P_ERPM_START])
        duty = 0.0 if abs(speed_set) < p[P_MIN_ERPM] else NO_DUTY   # below: shorted phases
        iq, vq = limited_current(output * current_max, duty, s[S_VQ + i], bemf,
                                 p[P_CURRENT_MIN], current_max, p[P_IN_CURRENT_MIN],
                                 p[P_IN_CURRENT_MAX], p[P_V_IN], p[P_MAX_DUTY], p[P_R])
        if fault == MOTOR_FAILED:                 # no current flows; the loops run on
            iq, vq = 0.0, bemf
        s[S_SET + i], s[S_IQ + i], s[S_VQ + i] = speed_set, iq, vq


@njit
def _latch_commands(s: np.ndarray, inp: np.ndarray, rpm_limit: float) -> None:
    """Latch finite commands (clamped to the rpm limit); NaN or inf keeps the last one."""
    for i in range(4):
        c = inp[I_CMD + i]
        if math.isfinite(c):
            s[S_CMD + i] = max(-rpm_limit, min(rpm_limit, c))


@njit
def _step_car(s: np.ndarray, inp: np.ndarray, p: np.ndarray, table: np.ndarray,
              out: np.ndarray, dt: float, n_steps: int, ds: np.ndarray) -> None:
    """Advance one car by ``n_steps`` semi-implicit Euler steps (see :func:`step`)."""
    for _ in range(n_steps):
        _latch_commands(s, inp, p[P_RPM_LIMIT])
        _motor_controllers(s, inp, p, dt)
        derivatives(s, inp, p, table, ds, out)
        for j in range(S_VEL, S_RATE + 3):
            s[j] += dt * ds[j]
        for i in range(4):
            s[S_WHEEL + i] += dt * ds[S_WHEEL + i]
        _drift(s, dt)
        if inp[I_PUSH_LEFT] > 0.0:
            inp[I_PUSH_LEFT] -= dt


@njit
def _drift(s: np.ndarray, dt: float) -> None:
    """Move positions, attitude and wheel angles over dt at the (new) velocities."""
    for j in range(3):
        s[S_POS + j] += dt * s[S_VEL + j]
    _rotate(s, dt)
    for i in range(4):
        a = s[S_ANGLE + i] + dt * s[S_WHEEL + i]
        if abs(a) > math.pi:   # wrap into [-pi, pi): a joint angle stays exact
            a -= 2.0 * math.pi * math.floor((a + math.pi) / (2.0 * math.pi))
        s[S_ANGLE + i] = a


@njit
def step(state: np.ndarray, inputs: np.ndarray, p: np.ndarray, table: np.ndarray,
         out: np.ndarray, dt: float, n_steps: int) -> None:
    """Advance N cars by ``n_steps`` semi-implicit (symplectic) Euler steps of ``dt``.

    Velocities, wheel speeds and loop integrals first take the derivative at the current
    state, then positions, attitude (exact rotation by the new body rates) and wheel angles
    move with the new velocities.  ``out`` holds the forces at the last step's start.  The
    cars are independent, so each runs all its steps in turn.

    :param state: (N, N_STATE), updated in place; ``inputs``: (N, N_INPUT), push time
        counted down in place; ``out``: (N, N_OUTPUT) written.
    """
    ds = np.zeros(N_STATE)
    for c in range(state.shape[0]):
        _step_car(state[c], inputs[c], p, table, out[c], dt, n_steps, ds)


@njit_parallel
def step_parallel(state: np.ndarray, inputs: np.ndarray, p: np.ndarray, table: np.ndarray,
                  out: np.ndarray, dt: float, n_steps: int) -> None:
    """Do what :func:`step` does with the cars shared among the CPU cores (large N)."""
    for c in prange(state.shape[0]):
        ds = np.zeros(N_STATE)
        _step_car(state[c], inputs[c], p, table, out[c], dt, n_steps, ds)


@njit
def _rotate(s: np.ndarray, dt: float) -> None:
    """Turn the attitude quaternion by the body rates over dt (exact for constant rates)."""
    wx, wy, wz = s[S_RATE], s[S_RATE + 1], s[S_RATE + 2]
    rate = math.sqrt(wx * wx + wy * wy + wz * wz)
    half = 0.5 * rate * dt
    if rate > 0.0:
        k = math.sin(half) / rate
    else:
        k = 0.5 * dt
    ew, ex, ey, ez = math.cos(half), k * wx, k * wy, k * wz
    qw, qx, qy, qz = s[S_QUAT], s[S_QUAT + 1], s[S_QUAT + 2], s[S_QUAT + 3]
    nw = qw * ew - qx * ex - qy * ey - qz * ez
    nx = qw * ex + qx * ew + qy * ez - qz * ey
    ny = qw * ey - qx * ez + qy * ew + qz * ex
    nz = qw * ez + qx * ey - qy * ex + qz * ew
    n = math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
    if not (n > 0.0 and math.isfinite(n)):
        nw, nx, ny, nz, n = 1.0, 0.0, 0.0, 0.0, 1.0
    s[S_QUAT], s[S_QUAT + 1], s[S_QUAT + 2], s[S_QUAT + 3] = nw / n, nx / n, ny / n, nz / n


@njit
def evaluate(state: np.ndarray, inputs: np.ndarray, p: np.ndarray, table: np.ndarray,
             out: np.ndarray, dstate: np.ndarray) -> None:
    """Fill ``out`` (forces) and ``dstate`` (derivatives) for N cars without stepping."""
    for c in range(state.shape[0]):
        derivatives(state[c], inputs[c], p, table, dstate[c], out[c])
