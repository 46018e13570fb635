"""Fault injection for the physics_sim node: parameters as data, parsed and checked (no rclpy).

The node's ``fault.*`` parameters can change at run time; :func:`parse_faults` turns their
values into a :class:`Faults` (one fault kind per height sensor and per motor, as the car model
takes them) or says precisely why they are refused.  A push impulse is applied once by the
node, which then sets its parameter back to zero.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

from pmeds_ros.conventions import N_WHEELS, WHEELS
from pmeds_ros.params import ParamSpec

FAULT_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec('fault.sensor_dead', (), 'height sensors that read nothing (NaN), by wheel name '
              f'({", ".join(WHEELS)})',
              dynamic_typing=True),
    ParamSpec('fault.sensor_stuck', (), 'height sensors that repeat their last reading, by '
              'wheel name',
              dynamic_typing=True),
    ParamSpec('fault.sensor_bias_m', (0.0, 0.0, 0.0, 0.0),
              'extra bias of each height sensor, LF RF LR RR (m, |bias| <= 0.05; 0 = none)'),
    ParamSpec('fault.sensor_noise_factor', (1.0, 1.0, 1.0, 1.0),
              'noise multiplier of each height sensor, LF RF LR RR (0-1000; 1 = normal)'),
    ParamSpec('fault.motor_failed', (), 'motors without torque (they coast), by wheel name',
              dynamic_typing=True),
    ParamSpec('fault.motor_cap_rpm', (0.0, 0.0, 0.0, 0.0),
              'speed cap of each motor, LF RF LR RR (rpm >= 0; 0 = none)'),
    ParamSpec('fault.push_impulse_ns', (0.0, 0.0),
              'horizontal push [x, y] in base_link (N s, each |value| <= 50), applied once over '
              'fault.push_duration_s when set; the node then resets it to [0, 0]'),
    ParamSpec('fault.push_duration_s', 0.01, 'duration over which a push impulse acts (s)',
              1e-3, 1.0),
)
#: The fault parameters whose value is a list of wheel names (string arrays).
WHEEL_LIST_PARAMS = tuple(s.name for s in FAULT_PARAMS if s.default == ())

MAX_BIAS_M = 0.05
MAX_NOISE_FACTOR = 1000.0
MAX_IMPULSE_NS = 50.0


@dataclass(frozen=True)
class Faults:
    """Parsed fault state.

    :ivar sensor: per wheel, ``(kind, value)`` for the car's sensor model ('dead', 'stuck',
        'biased' with the bias in m, 'noisy' with the factor) or ``(None, 0.0)``.
    :ivar motor: per wheel, ``('failed', 0.0)``, ``('capped', cap_rpm)`` or ``(None, 0.0)``.
    :ivar push_impulse_ns: (x, y) impulse in base_link (N s); (0, 0) when none.
    :ivar push_duration_s: time over which the impulse acts (s).
    """

    sensor: tuple[tuple[str | None, float], ...] = ((None, 0.0),) * N_WHEELS
    motor: tuple[tuple[str | None, float], ...] = ((None, 0.0),) * N_WHEELS
    push_impulse_ns: tuple[float, float] = (0.0, 0.0)
    push_duration_s: float = 0.01

    def active(self) -> list[tuple[str, str]]:
        """Return ``(name, message)`` of every active fault, for diagnostics."""
        found = []
        for wheel, (kind, value) in zip(WHEELS, self.sensor):
            if kind is not None:
                detail = {'dead': 'reads nothing (NaN)', 'stuck': 'repeats its last reading',
                          'biased': f'biased by {value:+.4f} m',
                          'noisy': f'noise x{value:g}'}[kind]
                found.append((f'fault height sensor {wheel} {kind}', f'injected: {detail}'))
        for wheel, (kind, value) in zip(WHEELS, self.motor):
            if kind == 'failed':
                found.append((f'fault motor {wheel} failed', 'injected: no torque, coasting'))
            elif kind == 'capped':
                found.append((f'fault motor {wheel} capped', f'injected: capped at {value:g} rpm'))
        return found


def _wheel_names(name: str, value: Any) -> set[int]:
    """Return wheel indices of a name list; None, [] or '' mean none; 'a,b' is accepted."""
    if value is None or value == '':
        return set()
    if isinstance(value, str):
        value = [v.strip() for v in value.split(',') if v.strip()]
    if isinstance(value, (bytes, bytearray)) or not isinstance(value, Sequence):
        raise ValueError(f'{name} must be a list of wheel names, got {value!r}')
    indices = set()
    for item in value:
        if not isinstance(item, str) or item not in WHEELS:
            raise ValueError(f'{name}: unknown wheel {item!r}; known: {", ".join(WHEELS)}')
        indices.add(WHEELS.index(item))
    return indices


def _numbers(name: str, value: Any, count: int, lo: float, hi: float) -> tuple[float, ...]:
    try:
        numbers = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f'{name} must be {count} numbers, got {value!r}') from None
    if len(numbers) != count:
        raise ValueError(f'{name} must be {count} numbers, got {len(numbers)}')
    for v in numbers:
        if not (math.isfinite(v) and lo <= v <= hi):
            raise ValueError(f'{name}: {v} is outside [{lo:g}, {hi:g}]')
    return numbers


def parse_faults(values: Mapping[str, Any], rpm_limit: float = math.inf) -> Faults:
    """Check the ``fault.*`` values and return the faults they describe.

    Missing keys take their defaults.  A sensor may carry one fault at a time (the car's
    sensor model holds one kind per sensor), so e.g. dead and biased together is refused.

    :param values: parameter values.
    :param rpm_limit: largest accepted motor cap (rpm).
    :raises ValueError: with the reason, for any bad value or conflicting combination.
    """
    v = {s.name: s.default for s in FAULT_PARAMS}
    v.update({k: val for k, val in values.items() if k in v})
    dead = _wheel_names('fault.sensor_dead', v['fault.sensor_dead'])
    stuck = _wheel_names('fault.sensor_stuck', v['fault.sensor_stuck'])
    failed = _wheel_names('fault.motor_failed', v['fault.motor_failed'])
    bias = _numbers('fault.sensor_bias_m', v['fault.sensor_bias_m'], N_WHEELS,
                    -MAX_BIAS_M, MAX_BIAS_M)
    noise = _numbers('fault.sensor_noise_factor', v['fault.sensor_noise_factor'], N_WHEELS,
                     0.0, MAX_NOISE_FACTOR)
    cap = _numbers('fault.motor_cap_rpm', v['fault.motor_cap_rpm'], N_WHEELS, 0.0, rpm_limit)
    push = _numbers('fault.push_impulse_ns', v['fault.push_impulse_ns'], 2,
                    -MAX_IMPULSE_NS, MAX_IMPULSE_NS)
    duration = float(v['fault.push_duration_s'])
    if not (math.isfinite(duration) and duration > 0.0):
        raise ValueError(f'fault.push_duration_s must be positive, got {duration}')

    sensor = []
    for i, wheel in enumerate(WHEELS):
        kinds = [(kind, value) for kind, value, on in (
            ('dead', 0.0, i in dead), ('stuck', 0.0, i in stuck),
            ('biased', bias[i], bias[i] != 0.0), ('noisy', noise[i], noise[i] != 1.0)) if on]
        if len(kinds) > 1:
            raise ValueError(f'height sensor {wheel} has more than one fault '
                             f'({", ".join(k for k, _ in kinds)}); set one at a time')
        sensor.append(kinds[0] if kinds else (None, 0.0))
    motor = []
    for i, wheel in enumerate(WHEELS):
        if i in failed and cap[i] > 0.0:
            raise ValueError(f'motor {wheel} is both failed and capped; set one at a time')
        motor.append(('failed', 0.0) if i in failed else
                     ('capped', cap[i]) if cap[i] > 0.0 else (None, 0.0))
    return Faults(tuple(sensor), tuple(motor), (push[0], push[1]), duration)
