"""Per-wheel motor-controller table: which VESC drives which wheel, and how.

Wheel order comes from :mod:`pmeds_ros.conventions`.  ``direction`` maps our signed wheel rpm
(positive by the right-hand rule about base_link +y) onto the motor's own positive sense, so a
motor mounted mirror-wise on the right side of the car gets ``-1``.  Check every direction on
the car with a slow spin before flying.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

from pmeds_ros.conventions import WHEELS
from pmeds_ros.params import ParamSpec

_DEFAULT_IDS = (1, 2, 3, 4)
# Left motors face outwards one way, right motors the other (mirror mounting).
_DEFAULT_DIRECTIONS = (1, -1, 1, -1)


@dataclass(frozen=True)
class WheelMotor:
    """One wheel's controller: its CAN id, sense, pole pairs and limits."""

    wheel: str
    controller_id: int
    direction: int
    pole_pairs: int
    rpm_limit: float
    current_limit: float
    brake_current: float

    def erpm(self, wheel_rpm: float) -> float:
        """Return the electrical rpm in the motor's sense for a signed wheel rpm."""
        return wheel_rpm * self.direction * self.pole_pairs

    def wheel_rpm(self, erpm: float) -> float:
        """Return the signed wheel rpm (DESIGN section 2) for the motor's electrical rpm."""
        return erpm * self.direction / self.pole_pairs


def _wheel_specs(index: int, wheel: str) -> tuple[ParamSpec, ...]:
    prefix = f'wheels.{wheel}.'
    return (
        ParamSpec(prefix + 'controller_id', _DEFAULT_IDS[index],
                  f'VESC CAN id (App Settings > General > VESC ID) of the {wheel} motor',
                  min=0, max=254),
        ParamSpec(prefix + 'direction', _DEFAULT_DIRECTIONS[index],
                  f'+1 or -1: sign that maps the {wheel} wheel rpm onto its motor\'s own sense',
                  min=-1, max=1),
        ParamSpec(prefix + 'motor_pole_pairs', 7,
                  f'motor pole pairs of the {wheel} motor (ERPM = rpm x pole pairs; 14 poles = 7)',
                  min=1, max=50),
        ParamSpec(prefix + 'rpm_limit', 6000.0,
                  f'largest |rpm| the {wheel} wheel may be commanded (paper range 0-6000 rpm)',
                  min=0.0, max=20000.0),
        # 60 A (the firmware's own l_current_max): 1.5 N m with its default motor, what the
        # supervisor's 4000 rpm/s slew and damping ask of a 2.5e-3 kg m^2 rotor; at 20 A
        # (0.5 N m) a CAN in the loop flight ends in FAULT (docs/lockstep.md).
        ParamSpec(prefix + 'current_limit', 60.0,
                  f'motor current (A) above which the {wheel} motor is reported overloaded; '
                  'set the VESC Motor Current Max to the same value',
                  min=0.0, max=300.0),
        ParamSpec(prefix + 'brake_current', 5.0,
                  f'brake current (A) of SET_CURRENT_BRAKE for the {wheel} motor',
                  min=0.0, max=300.0),
    )


#: Every per-wheel parameter, ``wheels.<wheel>.<field>``.
WHEEL_PARAMS: tuple[ParamSpec, ...] = tuple(
    spec for i, wheel in enumerate(WHEELS) for spec in _wheel_specs(i, wheel))


def wheel_table(values: Mapping[str, Any]) -> tuple[WheelMotor, ...]:
    """Build the four wheels' table, in wheel order, from flat parameter values.

    Missing keys take their defaults.

    :raises ValueError: with every problem found: a value out of range, a direction that is
        not +1 or -1, a brake current above the current limit, or two wheels sharing an id.
    """
    problems = []
    motors = []
    for wheel in WHEELS:
        def get(field: str, wheel: str = wheel) -> Any:
            spec = _SPEC_BY_NAME[f'wheels.{wheel}.{field}']
            value = values.get(spec.name, spec.default)
            problem = spec.check(value)
            if problem:
                problems.append(problem)
            elif isinstance(spec.default, int) and value != int(value):
                problems.append(f'{spec.name} must be an integer, got {value!r}')
            return value

        motor = WheelMotor(wheel, int(get('controller_id')), int(get('direction')),
                           int(get('motor_pole_pairs')), float(get('rpm_limit')),
                           float(get('current_limit')), float(get('brake_current')))
        if motor.direction not in (1, -1):
            problems.append(f'wheels.{wheel}.direction must be +1 or -1, got {motor.direction}')
        if motor.brake_current > motor.current_limit:
            problems.append(f'wheels.{wheel}.brake_current {motor.brake_current} A exceeds its '
                            f'current_limit {motor.current_limit} A')
        motors.append(motor)
    ids = [m.controller_id for m in motors]
    for m in motors:
        if ids.count(m.controller_id) > 1:
            problems.append(f'wheels.{m.wheel}.controller_id {m.controller_id} is shared with '
                            'another wheel')
    if problems:
        raise ValueError('; '.join(dict.fromkeys(problems)))
    return tuple(motors)


_SPEC_BY_NAME = {spec.name: spec for spec in WHEEL_PARAMS}
