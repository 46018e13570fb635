"""One control cycle of a VESC in speed mode, as compilable scalar functions.

The arithmetic of the firmware's speed mode (vedderb/bldc b9d287b3) that both the emulated
controllers (:class:`pmeds_ros.vesc_firmware.VescFirmware`) and the simulated car's motors
(:mod:`pmeds_ros.physics.car_kernel`) run, so the two cannot drift apart:

- :func:`ramp_step`: the set-point's step towards the command (``foc_math.c``
  ``foc_run_pid_control_speed``: ``utils_step_towards(m_speed_pid_set_rpm, m_speed_command_rpm,
  s_pid_ramp_erpms_s / rate)``, then the ERPM limits);
- :func:`speed_pid`: the PID on ERPM whose output is a fraction of ``lo_current_max``, reset
  while the set-point is below ``s_pid_min_erpm``;
- :func:`erpm_current_max`: ``update_override_limits``' cut of the current towards the ERPM
  limits;
- :func:`limited_current`: the q current and voltage the limits and the modulation allow;
  at duty 0 ("brake when set ERPM is below min ERPM", ``mcpwm_foc.c``) the shorted phases
  draw what the back-EMF drives, up to ``lo_current_max``.

Plain floats in and out; numba compiles them into the car's kernel (:func:`pmeds_ros.jit.jitable`),
and from Python they are ordinary functions.
"""

from __future__ import annotations

import math

from pmeds_ros.jit import jitable

SQRT3 = math.sqrt(3.0)
#: ``limited_current``'s ``duty`` when the current, not the duty, is set.
NO_DUTY = math.nan


@jitable
def clamp(x: float, lo: float, hi: float) -> float:
    """``utils_truncate_number``: x within [lo, hi]."""
    return min(max(x, lo), hi)


@jitable
def ramp_step(speed_set: float, command: float, ramp_erpms_s: float, dt: float,
              min_erpm_limit: float, max_erpm_limit: float) -> float:
    """Return the speed set-point (ERPM) one cycle of ``dt`` later.

    :param ramp_erpms_s: ``s_pid_ramp_erpms_s``; 0 sets the command at once.
    :param min_erpm_limit: ``l_min_erpm`` (negative); ``max_erpm_limit``: ``l_max_erpm``.
    """
    if ramp_erpms_s > 0.0:
        step = ramp_erpms_s * dt
        speed_set += clamp(command - speed_set, -step, step)
    else:
        speed_set = command
    return clamp(speed_set, min_erpm_limit, max_erpm_limit)


@jitable
def speed_pid(speed_set: float, erpm: float, i_term: float, prev_error: float,
              d_filter: float, kp: float, ki: float, kd: float, kd_filter: float,
              min_erpm: float, dt: float) -> tuple[float, float, float, float]:
    """Return (output -1..1, i_term, prev_error, d_filter) of one speed-PID cycle.

    The gains are the firmware's, whose terms it divides by 20; below ``min_erpm`` the PID is
    reset and gives 0 (the caller then holds duty 0).
    """
    error = speed_set - erpm
    if abs(speed_set) < min_erpm:
        return 0.0, 0.0, error, d_filter
    p_term = error * kp / 20.0
    d_term = (error - prev_error) * (kd / dt) / 20.0
    d_filter -= kd_filter * (d_filter - d_term)            # UTILS_LP_FAST
    output = clamp(p_term + i_term + d_filter, -1.0, 1.0)
    i_term = clamp(i_term + error * ki * dt / 20.0, -1.0, 1.0)
    if ki < 1e-9:
        i_term = 0.0
    return output, i_term, error, d_filter


@jitable
def erpm_current_max(lo_max: float, erpm: float, current_max: float, max_erpm: float,
                     min_erpm: float, erpm_start: float) -> float:
    """Return ``lo_current_max`` cut towards the ERPM limits (``l_erpm_start`` of them)."""
    cut_start, cut_end = max_erpm * erpm_start, max_erpm
    if erpm > cut_start + 0.1:
        lo_max = min(lo_max, 0.0 if erpm > cut_end - 0.1 else
                     (erpm - cut_start) * -current_max / (cut_end - cut_start) + current_max)
    cut_start, cut_end = min_erpm * erpm_start, min_erpm
    if erpm < cut_start - 0.1:
        lo_max = min(lo_max, 0.0 if erpm < cut_end + 0.1 else
                     (erpm - cut_start) * -current_max / (cut_end - cut_start) + current_max)
    return lo_max


@jitable
def limited_current(iq: float, duty: float, vq_prev: float, bemf: float, lo_min: float,
                    lo_max: float, in_min: float, in_max: float, v_in: float,
                    max_duty: float, r: float) -> tuple[float, float]:
    """Return (iq A, vq V) of this cycle for a wanted ``iq``, or a set ``duty`` (not NaN).

    :param vq_prev: last cycle's vq (the modulation that bounds the battery current).
    :param bemf: back-EMF, omega_e x flux linkage (V).
    :param lo_min, lo_max: motor current limits now (A); ``in_min``, ``in_max``: battery.
    """
    if not math.isnan(duty):
        # Duty control: the voltage set, the current what the motor then draws, limited to
        # lo_current_max by the duty PI (shorted phases at duty 0 brake the motor).
        vq = duty * v_in / SQRT3
        i = (vq - bemf) / r
        if abs(i) <= lo_max:
            return i, vq
        i = clamp(i, -lo_max, lo_max)
        return i, r * i + bemf
    mod_q = vq_prev * 1.5 / v_in
    if mod_q > 0.001:
        iq = clamp(iq, in_min / mod_q, in_max / mod_q)
    elif mod_q < -0.001:
        iq = clamp(iq, in_max / mod_q, in_min / mod_q)
    iq = clamp(iq, lo_min, lo_max) if mod_q > 0.0 else clamp(iq, -lo_max, -lo_min)
    # The current loop gets what the voltage allows.
    v_max = max_duty * v_in / SQRT3
    vq = clamp(r * iq + bemf, -v_max, v_max)
    return (vq - bemf) / r, vq
