"""A VESC motor controller as its firmware (vedderb/bldc) drives the motor, as plain Python.

What the firmware does between a CAN command and the STATUS it sends, with its own parameter
names and defaults (``motor/mcconf_default.h``, ``applications/appconf_default.h``):

- SET_RPM: the speed PID (``foc_math.c`` ``foc_run_pid_control_speed``, run at
  ``sp_pid_loop_rate`` 1 kHz) tracks a set-point that steps towards the command by
  ``s_pid_ramp_erpms_s * dt`` each cycle; a motor not already running in speed mode starts its
  ramp at its present speed (``mcpwm_foc_set_pid_speed``).  Its output times ``lo_current_max``
  is the q current.  While the ramped set-point is below ``s_pid_min_erpm`` the PID is reset and
  the motor is held at duty 0 (``mcpwm_foc.c``: "Brake when set ERPM is below min ERPM"): the
  phases are shorted and a spinning motor brakes with up to ``lo_current_max``.  A SET_RPM below
  ``s_pid_min_erpm`` does not start a motor that is off.
- SET_CURRENT / SET_CURRENT_BRAKE: a q current (the brake against the rotation); below
  ``cc_min_current`` the modulation stops and the motor coasts.
- Limits (``mc_interface.c`` ``update_override_limits``): ``l_current_max`` / ``l_current_min``
  derated linearly between ``l_temp_fet_start`` and ``l_temp_fet_end`` (and the motor's), and a
  fault stop above the end; the input current ``l_in_current_max`` cut down between
  ``l_battery_cut_start`` and ``l_battery_cut_end``; the ERPM limit from ``l_erpm_start`` of
  ``l_max_erpm``; a voltage outside ``l_min_vin`` .. ``l_max_vin`` stops the motor
  (FAULT_CODE_UNDER_VOLTAGE / OVER_VOLTAGE).  The voltage the modulation can give,
  ``l_max_duty * v_in / sqrt(3)``, bounds the current at speed.
- Timeout (``timeout.c``): ``timeout_msec`` after the last command the controller applies
  ``timeout_brake_current`` (default 0 A: the modulation stops and the motor coasts).
- STATUS (``comm_can.c``): ERPM, the current ``SIGN(vq * iq) * |I|`` (``mcpwm_foc.c``
  ``mcpwm_foc_get_tot_current_filtered``: positive driving, negative braking, in either
  direction) and the duty ``SIGN(vq) * |mod| * 2/sqrt(3)``.

The current loop is taken as instant (it runs at tens of kHz against a mechanical time
constant of ~0.1 s): ``vq = R iq + omega_e * flux_linkage``.  The rotor behind it is a plain
inertia with viscous friction and a load torque from the caller (the EDW's drag).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any, Mapping

from pmeds_ros.params import ParamSpec
from pmeds_ros.vesc_cycle import (clamp, erpm_current_max, limited_current, NO_DUTY,
                                  ramp_step, speed_pid, SQRT3)

#: The firmware's defaults, by its own names (file: define).
FIRMWARE_DEFAULTS: dict[str, float] = {
    's_pid_kp': 0.004,              # mcconf_default.h MCCONF_S_PID_KP
    's_pid_ki': 0.004,              # MCCONF_S_PID_KI
    's_pid_kd': 0.0001,             # MCCONF_S_PID_KD
    's_pid_kd_filter': 0.2,         # MCCONF_S_PID_KD_FILTER
    's_pid_min_erpm': 900.0,        # MCCONF_S_PID_MIN_RPM
    's_pid_ramp_erpms_s': 25000.0,  # MCCONF_S_PID_RAMP_ERPMS_S
    'sp_pid_loop_rate_hz': 1000.0,  # MCCONF_SP_PID_LOOP_RATE PID_RATE_1000_HZ
    'l_current_max': 60.0,          # MCCONF_L_CURRENT_MAX
    'l_current_min': -60.0,         # MCCONF_L_CURRENT_MIN
    'l_in_current_max': 99.0,       # MCCONF_L_IN_CURRENT_MAX
    'l_in_current_min': -60.0,      # MCCONF_L_IN_CURRENT_MIN
    'l_max_duty': 0.95,             # MCCONF_L_MAX_DUTY
    'l_max_erpm': 100000.0,         # MCCONF_L_RPM_MAX
    'l_min_erpm': -100000.0,        # MCCONF_L_RPM_MIN
    'l_erpm_start': 0.8,            # MCCONF_L_RPM_START
    'l_min_vin': 8.0,               # MCCONF_L_MIN_VOLTAGE
    'l_max_vin': 57.0,              # MCCONF_L_MAX_VOLTAGE
    'l_battery_cut_start': 10.0,    # MCCONF_L_BATTERY_CUT_START
    'l_battery_cut_end': 8.0,       # MCCONF_L_BATTERY_CUT_END
    'l_temp_fet_start': 85.0,       # MCCONF_L_LIM_TEMP_FET_START
    'l_temp_fet_end': 100.0,        # MCCONF_L_LIM_TEMP_FET_END
    'l_temp_motor_start': 85.0,     # MCCONF_L_LIM_TEMP_MOTOR_START
    'l_temp_motor_end': 100.0,      # MCCONF_L_LIM_TEMP_MOTOR_END
    'cc_min_current': 0.05,         # MCCONF_CC_MIN_CURRENT
    'foc_motor_r': 0.015,           # MCCONF_FOC_MOTOR_R (ohm)
    'foc_motor_flux_linkage': 0.00245,  # MCCONF_FOC_MOTOR_FLUX_LINKAGE (Wb)
    'si_motor_poles': 14,           # MCCONF_SI_MOTOR_POLES
    'timeout_msec': 1000.0,         # appconf_default.h APPCONF_TIMEOUT_MSEC
    'timeout_brake_current': 0.0,   # APPCONF_TIMEOUT_BRAKE_CURRENT
}

#: What the prototype's controllers are set to where they differ from the firmware
#: (docs/hardware.md), the defaults of the motor driver's and the car model's ``vesc.``
#: parameters: a 500 ms command timeout that brakes at the wheels' brake_current (5 A), not
#: coasts; a set-point ramp of 4000 rpm/s at 7 pole pairs, the supervisor's slew (its heave
#: damping needs it; the supervisor's vesc.s_pid_ramp_erpms_s is the same value); and a speed
#: PID for the 2.5e-3 kg m^2 Halbach rotor at 60 A: the firmware's 0.004 / 0.004 follow a step
#: with a 0.12 s time constant, too slow for the supervisor's damping (docs/lockstep.md);
#: 0.058 / 1.55 give 0.3 N m per rad/s and 8 N m per rad at the rotor (x l_current_max x 1.5 x
#: pole pairs x flux linkage x ERPM per rad/s / 20), a loop of ~8 ms on that rotor.
PROTOTYPE_SETTINGS: dict[str, float] = {
    'timeout_msec': 500.0, 'timeout_brake_current': 5.0, 's_pid_ramp_erpms_s': 28000.0,
    's_pid_kp': 0.058, 's_pid_ki': 1.55}

_UNITS = {
    's_pid_kp': 'speed PID proportional gain (output per ERPM, x 1/20 as the firmware)',
    's_pid_ki': 'speed PID integral gain (output per ERPM s, x 1/20)',
    's_pid_kd': 'speed PID derivative gain (output s per ERPM, x 1/20)',
    's_pid_kd_filter': 'speed PID derivative low-pass factor per cycle (1: none)',
    's_pid_min_erpm': 'ERPM below which the speed loop holds duty 0 (brakes)',
    's_pid_ramp_erpms_s': 'ramp of the speed set-point, ERPM/s (0: no ramp)',
    'sp_pid_loop_rate_hz': 'rate of the speed PID, Hz',
    'l_current_max': 'motor current limit, A',
    'l_current_min': 'motor braking current limit, A (negative)',
    'l_in_current_max': 'battery current limit, A',
    'l_in_current_min': 'battery regenerative current limit, A (negative)',
    'l_max_duty': 'largest duty cycle',
    'l_max_erpm': 'ERPM limit, forward',
    'l_min_erpm': 'ERPM limit, reverse (negative)',
    'l_erpm_start': 'fraction of the ERPM limit where current limiting starts',
    'l_min_vin': 'input voltage below which the motor is stopped (under-voltage fault), V',
    'l_max_vin': 'input voltage above which the motor is stopped (over-voltage fault), V',
    'l_battery_cut_start': 'input voltage where the battery current starts being cut, V',
    'l_battery_cut_end': 'input voltage where the battery current is cut to 0, V',
    'l_temp_fet_start': 'FET temperature where current derating starts, deg C',
    'l_temp_fet_end': 'FET temperature of a fault stop (no current), deg C',
    'l_temp_motor_start': 'motor temperature where current derating starts, deg C',
    'l_temp_motor_end': 'motor temperature of a fault stop (no current), deg C',
    'cc_min_current': 'current below which the modulation stops (the motor coasts), A',
    'foc_motor_r': 'motor phase resistance, ohm',
    'foc_motor_flux_linkage': 'motor flux linkage, Wb',
    'si_motor_poles': 'motor poles (2 x pole pairs)',
    'timeout_msec': 'ms without a command before the timeout brake current applies (0: off)',
    'timeout_brake_current': 'brake current applied on a command timeout, A (0: coast)',
}
_RANGES = {'l_current_min': (-1e6, 0.0), 'l_in_current_min': (-1e6, 0.0),
           'l_min_erpm': (-1e6, 0.0), 'l_max_duty': (0.01, 1.0), 'l_erpm_start': (0.0, 1.0),
           'l_temp_fet_start': (-50.0, 200.0), 'l_temp_fet_end': (-50.0, 200.0),
           'l_temp_motor_start': (-50.0, 200.0), 'l_temp_motor_end': (-50.0, 200.0),
           'si_motor_poles': (2, 200), 's_pid_kd_filter': (0.0, 1.0),
           'sp_pid_loop_rate_hz': (25.0, 10000.0), 'foc_motor_r': (1e-5, 100.0),
           'foc_motor_flux_linkage': (1e-6, 10.0)}


def vesc_param_specs(prefix: str = 'vesc.', exclude: tuple[str, ...] = (),
                     settings: Mapping[str, float] | None = None) -> tuple[ParamSpec, ...]:
    """Return the firmware's parameters as specs named ``prefix + <firmware name>``.

    :param exclude: firmware names a node already has under a name of its own.
    :param settings: defaults of a car's controllers that differ from the firmware's
        (the description keeps the firmware's default).
    """
    settings = settings or {}
    out = []
    for name, default in FIRMWARE_DEFAULTS.items():
        if name in exclude:
            continue
        text = f'VESC {name}: {_UNITS[name]}'
        if name in settings:
            text += f' (firmware default {default:g})'
        out.append(ParamSpec(prefix + name, settings.get(name, default), text,
                             *_RANGES.get(name, (0.0, 1e6))))
    return tuple(out)


@dataclass(frozen=True)
class VescConfig:
    """One controller's configuration, by the firmware's names (defaults: the firmware's)."""

    s_pid_kp: float = FIRMWARE_DEFAULTS['s_pid_kp']
    s_pid_ki: float = FIRMWARE_DEFAULTS['s_pid_ki']
    s_pid_kd: float = FIRMWARE_DEFAULTS['s_pid_kd']
    s_pid_kd_filter: float = FIRMWARE_DEFAULTS['s_pid_kd_filter']
    s_pid_min_erpm: float = FIRMWARE_DEFAULTS['s_pid_min_erpm']
    s_pid_ramp_erpms_s: float = FIRMWARE_DEFAULTS['s_pid_ramp_erpms_s']
    sp_pid_loop_rate_hz: float = FIRMWARE_DEFAULTS['sp_pid_loop_rate_hz']
    l_current_max: float = FIRMWARE_DEFAULTS['l_current_max']
    l_current_min: float = FIRMWARE_DEFAULTS['l_current_min']
    l_in_current_max: float = FIRMWARE_DEFAULTS['l_in_current_max']
    l_in_current_min: float = FIRMWARE_DEFAULTS['l_in_current_min']
    l_max_duty: float = FIRMWARE_DEFAULTS['l_max_duty']
    l_max_erpm: float = FIRMWARE_DEFAULTS['l_max_erpm']
    l_min_erpm: float = FIRMWARE_DEFAULTS['l_min_erpm']
    l_erpm_start: float = FIRMWARE_DEFAULTS['l_erpm_start']
    l_min_vin: float = FIRMWARE_DEFAULTS['l_min_vin']
    l_max_vin: float = FIRMWARE_DEFAULTS['l_max_vin']
    l_battery_cut_start: float = FIRMWARE_DEFAULTS['l_battery_cut_start']
    l_battery_cut_end: float = FIRMWARE_DEFAULTS['l_battery_cut_end']
    l_temp_fet_start: float = FIRMWARE_DEFAULTS['l_temp_fet_start']
    l_temp_fet_end: float = FIRMWARE_DEFAULTS['l_temp_fet_end']
    l_temp_motor_start: float = FIRMWARE_DEFAULTS['l_temp_motor_start']
    l_temp_motor_end: float = FIRMWARE_DEFAULTS['l_temp_motor_end']
    cc_min_current: float = FIRMWARE_DEFAULTS['cc_min_current']
    foc_motor_r: float = FIRMWARE_DEFAULTS['foc_motor_r']
    foc_motor_flux_linkage: float = FIRMWARE_DEFAULTS['foc_motor_flux_linkage']
    si_motor_poles: int = int(FIRMWARE_DEFAULTS['si_motor_poles'])
    timeout_msec: float = FIRMWARE_DEFAULTS['timeout_msec']
    timeout_brake_current: float = FIRMWARE_DEFAULTS['timeout_brake_current']

    @classmethod
    def from_values(cls, values: Mapping[str, Any], prefix: str = 'vesc.') -> 'VescConfig':
        """Take ``prefix + name`` entries of flat parameter values; the rest keep defaults."""
        given = {f.name: values[prefix + f.name] for f in fields(cls) if prefix + f.name in values}
        if 'si_motor_poles' in given:
            given['si_motor_poles'] = int(given['si_motor_poles'])
        return replace(cls(), **given)

    @property
    def pole_pairs(self) -> int:
        """Pole pairs: ERPM = mechanical rpm x pole pairs."""
        return self.si_motor_poles // 2

    @property
    def torque_constant(self) -> float:
        """N m per A of q current: 1.5 x pole pairs x flux linkage (amplitude-invariant FOC)."""
        return 1.5 * self.pole_pairs * self.foc_motor_flux_linkage


@dataclass(frozen=True)
class Rotor:
    """The mechanics behind the controller (the present plant's values)."""

    inertia_kg_m2: float = 2.5e-3     # physics/motor.py motor.rotor_inertia_kg_m2
    friction_nm_s: float = 1.0e-5     # motor.friction_nm_s


def _map(x: float, in_min: float, in_max: float, out_min: float, out_max: float) -> float:
    # utils_map
    return (x - in_min) * (out_max - out_min) / (in_max - in_min) + out_min


def _sign(x: float) -> float:
    # The firmware's SIGN(): 1 for x >= 0 (a motor at rest reports its current as positive).
    return -1.0 if x < 0.0 else 1.0


@dataclass(frozen=True)
class VescStatus:
    """What the controller reports (STATUS, STATUS_4, STATUS_5 values), firmware-signed."""

    erpm: float
    current: float          # A, SIGN(vq * iq) * |I|
    duty: float             # SIGN(vq) * |mod| * 2/sqrt(3)
    current_in: float       # A, battery side
    temp_fet: float
    temp_motor: float
    v_in: float
    tachometer: int
    fault: str


class VescFirmware:
    """One controller and its motor, stepped at the speed PID's rate.

    Commands (:meth:`set_rpm`, :meth:`set_current`, :meth:`set_brake_current`,
    :meth:`set_duty`) act as the firmware's ``mcpwm_foc_set_*`` and feed its timeout;
    :meth:`advance` runs the control cycles up to a time; :meth:`status` is what STATUS says.
    ``v_in``, ``temp_fet`` and ``temp_motor`` are the controller's surroundings, set by the
    owner (a test, a fault, a bench).
    """

    def __init__(self, config: VescConfig | None = None, rotor: Rotor | None = None,
                 v_in: float = 24.0, temperature: float = 30.0) -> None:
        """Start off (coasting), at rest, with no command yet: booted at the first advance."""
        self.config = config or VescConfig()
        self.rotor = rotor or Rotor()
        self.v_in, self.temp_fet, self.temp_motor = v_in, temperature, temperature
        self.omega = 0.0            # rotor, rad/s (mechanical)
        self.running = False        # MC_STATE_RUNNING: the modulation is on
        self.mode = 'none'          # control mode: none, speed, current, brake, duty
        self.iq_set = 0.0
        self.duty_set = 0.0
        self.speed_command = 0.0    # m_speed_command_rpm (ERPM)
        self.speed_set = 0.0        # m_speed_pid_set_rpm, the ramped set-point (ERPM)
        self.i_term = self.prev_error = self.d_filter = 0.0
        self.iq = self.vq = 0.0
        self.tachometer = 0.0
        self.fault = 'FAULT_CODE_NONE'
        #: the motor's phases deliver nothing (a wire off, a burnt winding): the controller
        #: runs on and reports, no current flows and the rotor coasts
        self.motor_open = False
        self.timeouts = 0
        self.time: float | None = None
        self._last_command = -math.inf
        self._has_timeout = False

    # -- commands (mcpwm_foc_set_*) -------------------------------------------------------------
    def set_rpm(self, erpm: float, now: float) -> None:
        """SET_RPM: ramp the speed set-point towards ``erpm`` (ERPM)."""
        c = self.config
        if c.s_pid_ramp_erpms_s > 0.0 and (self.mode != 'speed' or not self.running):
            self.speed_set = self.erpm          # the ramp starts where the motor is
        self.speed_command = erpm
        self.mode = 'speed'
        if not self.running and abs(erpm) >= c.s_pid_min_erpm:
            self.running = True
        self._commanded(now)

    def set_current(self, current: float, now: float) -> None:
        """SET_CURRENT: a q current, A (below ``cc_min_current`` the motor is released)."""
        self._set_iq('current', current, now)

    def set_brake_current(self, current: float, now: float) -> None:
        """SET_CURRENT_BRAKE: a current against the rotation, A."""
        self._set_iq('brake', current, now)

    def set_duty(self, duty: float, now: float) -> None:
        """SET_DUTY: a duty cycle (-1 .. 1)."""
        self.mode, self.duty_set, self.running = 'duty', duty, True
        self._commanded(now)

    def _set_iq(self, mode: str, current: float, now: float, command: bool = True) -> None:
        self.mode, self.iq_set = mode, current
        if abs(current) >= self.config.cc_min_current:
            self.running = True
        if command:
            self._commanded(now)

    def _commanded(self, now: float) -> None:
        self._last_command = now               # timeout_reset()
        self._has_timeout = False

    # -- the control cycle ----------------------------------------------------------------------
    @property
    def erpm(self) -> float:
        """Electrical rpm of the rotor (signed)."""
        return self.omega * self.config.pole_pairs * 30.0 / math.pi

    @property
    def dt(self) -> float:
        """One control cycle, s (the speed PID's period)."""
        return 1.0 / self.config.sp_pid_loop_rate_hz

    def advance(self, now: float, load_torque: float = 0.0) -> None:
        """Run the control cycles up to ``now`` against ``load_torque`` (N m, opposing +omega)."""
        if self.time is None:
            self.time = now
            # timeout_init: the timeout counts from boot, not from the beginning of time.
            self._last_command = max(self._last_command, now)
        while self.time + self.dt <= now + 1e-12:
            self.time += self.dt
            self.step(self.time, load_torque)

    def step(self, now: float, load_torque: float = 0.0) -> None:
        """One control cycle at ``now``: timeout, limits, the current, the rotor."""
        c, dt = self.config, self.dt
        # timeout.c (its thread runs every 10 ms; at 1 kHz the difference is < 10 ms).
        if c.timeout_msec > 0.0 and (now - self._last_command) * 1000.0 > c.timeout_msec:
            if not self._has_timeout:
                self.timeouts += 1
            self._set_iq('brake', c.timeout_brake_current, now, command=False)
            self._has_timeout = True
        self._check_faults()
        bemf = self.omega * c.pole_pairs * c.foc_motor_flux_linkage
        if self.running and not self.motor_open:
            self.iq, self.vq = self._current(dt, bemf)
        elif self.running:
            self._current(dt, bemf)                 # the loops run on, to no effect
            self.iq, self.vq = 0.0, bemf
        else:
            # Off, the firmware reads the phase voltages: vq is the back-EMF.
            self.iq, self.vq, self.i_term = 0.0, bemf, 0.0
        r = self.rotor
        torque = c.torque_constant * self.iq - r.friction_nm_s * self.omega - load_torque
        before = self.omega
        self.omega += torque / r.inertia_kg_m2 * dt
        if not self.running and before != 0.0 and (self.omega > 0.0) != (before > 0.0):
            self.omega = 0.0                    # drag stops a coasting rotor, never reverses it
        self.tachometer += 0.5 * (before + self.omega) * c.pole_pairs * 3.0 / math.pi * dt

    def _check_faults(self) -> None:
        c = self.config
        fault = 'FAULT_CODE_NONE'
        if self.v_in < c.l_min_vin:
            fault = 'FAULT_CODE_UNDER_VOLTAGE'
        elif self.v_in > c.l_max_vin:
            fault = 'FAULT_CODE_OVER_VOLTAGE'
        elif self.temp_fet > c.l_temp_fet_end - 0.1:
            fault = 'FAULT_CODE_OVER_TEMP_FET'
        elif self.temp_motor > c.l_temp_motor_end - 0.1:
            fault = 'FAULT_CODE_OVER_TEMP_MOTOR'
        if fault != 'FAULT_CODE_NONE':
            # mc_interface_fault_stop: the modulation stops; a later command starts it again.
            self.running, self.mode, self.iq_set = False, 'none', 0.0
        self.fault = fault

    def current_limits(self) -> tuple[float, float, float, float]:
        """Return (lo_current_min, lo_current_max, lo_in_current_min, lo_in_current_max), A.

        ``update_override_limits``: the temperature derating of both limits, the ERPM limit,
        and the battery cut of the input current.
        """
        c = self.config
        lo_min, lo_max = c.l_current_min, c.l_current_max
        for temp, start, end in ((self.temp_fet, c.l_temp_fet_start, c.l_temp_fet_end),
                                 (self.temp_motor, c.l_temp_motor_start, c.l_temp_motor_end)):
            if temp < start + 0.1:
                continue
            maxc = 0.0 if temp > end - 0.1 else _map(
                temp, start, end, max(abs(c.l_current_max), abs(c.l_current_min)), 0.0)
            lo_min = -min(abs(lo_min), maxc)
            lo_max = min(lo_max, maxc)
        lo_max = erpm_current_max(lo_max, self.erpm, c.l_current_max, c.l_max_erpm,
                                  c.l_min_erpm, c.l_erpm_start)
        if self.v_in > c.l_battery_cut_start - 0.1:
            in_max = c.l_in_current_max
        elif self.v_in < c.l_battery_cut_end + 0.1:
            in_max = 0.0
        else:
            in_max = _map(self.v_in, c.l_battery_cut_start, c.l_battery_cut_end,
                          c.l_in_current_max, 0.0)
        return lo_min, lo_max, c.l_in_current_min, in_max

    def _current(self, dt: float, bemf: float) -> tuple[float, float]:
        """Return (iq, vq) of this cycle, in A and V."""
        c = self.config
        lo_min, lo_max, in_min, in_max = self.current_limits()
        omega_e = self.omega * c.pole_pairs
        duty = NO_DUTY
        if self.mode == 'speed':
            iq = self._speed_pid(dt) * lo_max
            if abs(self.speed_set) < c.s_pid_min_erpm:
                duty = 0.0                              # brake when set ERPM < min ERPM
        elif self.mode == 'duty':
            duty, iq = clamp(self.duty_set, -c.l_max_duty, c.l_max_duty), 0.0
        elif self.mode == 'brake':
            iq = -_sign(omega_e) * abs(self.iq_set)
            # "Keep all phases shorted (duty == 0) until the braking current reaches the set
            # or maximum value": never active braking, so a braked rotor stops, not reverses.
            if abs(bemf) / c.foc_motor_r < abs(self.iq_set):
                duty = 0.0
        else:
            iq = self.iq_set
        if self.mode in ('current', 'brake') and abs(self.iq_set) < c.cc_min_current:
            self.running, self.mode = False, 'none'     # the modulation stops: coasting
            return 0.0, bemf
        return limited_current(iq, duty, self.vq, bemf, lo_min, lo_max, in_min, in_max,
                               self.v_in, c.l_max_duty, c.foc_motor_r)

    def _speed_pid(self, dt: float) -> float:
        """foc_run_pid_control_speed: return the output (-1 .. 1), a fraction of lo_current_max."""
        c = self.config
        self.speed_set = ramp_step(self.speed_set, self.speed_command, c.s_pid_ramp_erpms_s, dt,
                                   c.l_min_erpm, c.l_max_erpm)
        output, self.i_term, self.prev_error, self.d_filter = speed_pid(
            self.speed_set, self.erpm, self.i_term, self.prev_error, self.d_filter, c.s_pid_kp,
            c.s_pid_ki, c.s_pid_kd, c.s_pid_kd_filter, c.s_pid_min_erpm, dt)
        return output

    # -- what it reports ------------------------------------------------------------------------
    def status(self) -> VescStatus:
        """Return the values STATUS, STATUS_4 and STATUS_5 carry now."""
        iq = self.iq if self.running else 0.0
        # At duty 0 vq is 0; the duty PI brings it there from the back-EMF's side, so the
        # sign of a braking current is read on that side.
        vq = self.vq if self.vq != 0.0 else self.omega
        return VescStatus(
            erpm=self.erpm,
            current=_sign(vq * iq) * abs(iq),
            duty=clamp(self.vq * SQRT3 / self.v_in, -1.0, 1.0),
            current_in=1.5 * self.vq * iq / self.v_in,
            temp_fet=self.temp_fet, temp_motor=self.temp_motor, v_in=self.v_in,
            tachometer=int(self.tachometer), fault=self.fault)
