"""Keyboard teleop as data: keys to Twist targets and supervisor requests (no rclpy, no tty).

The moving and speed keys are teleop_twist_keyboard's (non-holonomic), so hands that know it
know this; our car adds lift off, land and emergency stop.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

#: key -> (linear.x direction, angular.z direction), as teleop_twist_keyboard.
MOVE_KEYS: dict[str, tuple[int, int]] = {
    'u': (1, 1), 'i': (1, 0), 'o': (1, -1),
    'j': (0, 1), 'k': (0, 0), 'l': (0, -1),
    'm': (-1, -1), ',': (-1, 0), '.': (-1, 1),
}
#: key -> (speed factor, turn factor), as teleop_twist_keyboard.
SPEED_KEYS: dict[str, tuple[float, float]] = {
    'q': (1.1, 1.1), 'z': (0.9, 0.9),
    'w': (1.1, 1.0), 'x': (0.9, 1.0),
    'e': (1.0, 1.1), 'c': (1.0, 0.9),
}
LEVITATE_KEY = 'L'    # supervisor/levitate true: lift off and hover
LAND_KEY = 'D'        # supervisor/levitate false: land ("down")
ESTOP_KEY = ' '       # supervisor/estop
QUIT_KEYS = ('\x03', '\x04')   # Ctrl-C, Ctrl-D

HELP = """\
pmeds_ros keyboard teleop (plain Twist on cmd_vel)
---------------------------------------------------
Moving:           u    i    o
                  j    k    l        k (or any other key): stop
                  m    ,    .
q/z: all speeds x1.1 / x0.9   w/x: linear only   e/c: angular only
L: lift off (levitate)   D: land   SPACE: EMERGENCY STOP   Ctrl-C: quit
"""


@dataclass(frozen=True)
class TeleopState:
    """The current target directions and speed scales."""

    speed: float = 0.5     # m/s per unit of linear direction
    turn: float = 1.0      # rad/s per unit of angular direction
    x: int = 0
    th: int = 0

    @property
    def twist(self) -> tuple[float, float]:
        """The (linear.x, angular.z) target this state sends."""
        return (self.x * self.speed, self.th * self.turn)


@dataclass(frozen=True)
class KeyResult:
    """What a key press asks for: ``twist``, ``levitate``, ``land``, ``estop`` or ``quit``."""

    state: TeleopState
    action: str


def handle_key(state: TeleopState, key: str, max_speed: float = 2.0,
               max_turn: float = 2.0) -> KeyResult:
    """Apply one key press.

    Unknown keys stop the car, as in teleop_twist_keyboard; lift off, land and estop also
    zero the target so that nothing drives off the moment the car is up.

    :param max_speed: the speed scale never grows above this, m/s.
    :param max_turn: the turn scale never grows above this, rad/s.
    """
    if key in QUIT_KEYS:
        return KeyResult(replace(state, x=0, th=0), 'quit')
    if key in (LEVITATE_KEY, LAND_KEY, ESTOP_KEY):
        action = {LEVITATE_KEY: 'levitate', LAND_KEY: 'land', ESTOP_KEY: 'estop'}[key]
        return KeyResult(replace(state, x=0, th=0), action)
    if key in MOVE_KEYS:
        x, th = MOVE_KEYS[key]
        return KeyResult(replace(state, x=x, th=th), 'twist')
    if key in SPEED_KEYS:
        fs, ft = SPEED_KEYS[key]
        return KeyResult(replace(state, speed=min(state.speed * fs, max_speed),
                                 turn=min(state.turn * ft, max_turn)), 'twist')
    return KeyResult(replace(state, x=0, th=0), 'twist')


def status_line(state: TeleopState) -> str:
    """Return the one-line state shown after each key."""
    vx, wz = state.twist
    return (f'speed {state.speed:.2f} m/s  turn {state.turn:.2f} rad/s  '
            f'-> linear.x {vx:+.2f}  angular.z {wz:+.2f}')
