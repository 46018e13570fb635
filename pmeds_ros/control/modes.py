"""Supervisor modes (uint8 constants in the order of the SupervisorStatus message), status."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum


class Mode(IntEnum):
    """Operating mode; values mirror ``pmeds_msgs/SupervisorStatus`` constants 0..6."""

    IDLE = 0
    LIFTOFF = 1
    HOVER = 2
    DRIVE = 3
    LANDING = 4
    FAULT = 5
    ESTOP = 6


#: Modes in which the car is (meant to be) levitating under closed-loop control.
LEVITATING = frozenset((Mode.HOVER, Mode.DRIVE))
#: Modes in which Twists are acted on.
ACCEPTS_TWIST = LEVITATING


def mode_name(mode: int) -> str:
    """Return the message constant's name of ``mode`` (``'UNKNOWN'`` when out of range)."""
    try:
        return Mode(mode).name
    except ValueError:
        return 'UNKNOWN'


@dataclass
class SupervisorStatus:
    """What the supervisor reports each step (``pmeds_msgs/SupervisorStatus`` and more)."""

    mode: int
    mode_name: str
    target_speed: float
    measured_speed: float
    target_yaw_rate: float
    faults: list[str]
    brake: bool = False
    phase: str = ''
    goal_speed: float = 0.0
    goal_yaw_rate: float = 0.0
    counters: dict[str, int] = field(default_factory=dict)
    #: targets the car cannot reach and the supervisor does not chase (not faults), e.g.
    #: ``'speed limited by thrust while turning'``
    limits: list[str] = field(default_factory=list)
