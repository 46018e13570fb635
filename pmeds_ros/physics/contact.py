"""Auxiliary wheels: the stiff, damped contact that carries the car when it is down.

Four small wheels stand below the magnet plane.  Their bottoms are placed so that the car at
rest, its weight shared equally, sits with the magnets exactly at ``car.resting_gap_m`` (the
tyres' static deflection is built into the wheel height, as one would size them).  The plate
pushes back only while a wheel touches it (never pulls), with a spring-damper normal force;
rolling friction opposes the contact's forward motion and lateral friction its sideways
motion, both Coulomb laws smoothed over ``car.aux_friction_speed_m_s`` so the fixed-step
integrator stays stable.

The function is numba-compilable (see :mod:`pmeds_ros.jit`).
"""

from __future__ import annotations

import math

from pmeds_ros.jit import njit


@njit
def aux_wheel_force(depth: float, v_forward: float, v_lateral: float, v_down: float,
                    stiffness: float, damping: float, rolling_friction: float,
                    lateral_friction: float,
                    friction_speed: float) -> tuple[float, float, float]:
    """Return (forward, lateral, normal) force of the plate on one auxiliary wheel, N.

    :param depth: how far the wheel's unloaded bottom is below the plate surface (m); <= 0
        means no contact.
    :param v_forward: contact velocity along the car's heading (m/s).
    :param v_lateral: contact velocity across the heading, in the plate plane (m/s).
    :param v_down: downward velocity of the contact point (m/s).
    :param stiffness: contact stiffness (N/m).
    :param damping: contact damping (N s/m).
    :param rolling_friction: rolling-resistance coefficient (force / normal force).
    :param lateral_friction: lateral friction coefficient.
    :param friction_speed: speed over which Coulomb friction is smoothed (m/s).
    """
    if not depth > 0.0:
        return 0.0, 0.0, 0.0
    normal = max(0.0, stiffness * depth + damping * v_down)
    forward = -rolling_friction * normal * math.tanh(v_forward / friction_speed)
    lateral = -lateral_friction * normal * math.tanh(v_lateral / friction_speed)
    return forward, lateral, normal
