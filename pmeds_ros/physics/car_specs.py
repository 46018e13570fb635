"""The ``car.*`` parameters as data: plain ParamSpecs, no compiled model behind them.

Their own module so that a node needing a few of them (the supervisor) declares exactly these
without importing the numba car model; :mod:`pmeds_ros.physics.car_params` re-exports them
with the cross-checks and the kernel's packing.
"""

from __future__ import annotations

from typing import Any, Mapping

from pmeds_ros.conventions import N_WHEELS
from pmeds_ros.params import ParamSpec

CAR_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec('car.mass_kg', 9.2, 'total mass of the car (kg)', 1e-3, 1e6),
    ParamSpec('car.wheelbase_m', 0.40, 'front-rear EDW spacing (m)', 1e-3, 100.0),
    ParamSpec('car.track_m', 0.26, 'left-right EDW spacing (m)', 1e-3, 100.0),
    ParamSpec('car.resting_gap_m', 0.005, 'EDW air gap with the car on its auxiliary wheels (m)',
              0.0, 1.0),
    ParamSpec('car.gravity_m_s2', 9.80665, 'gravitational acceleration (m/s^2)', 0.0, 100.0),
    ParamSpec('car.cg_height_m', 0.05, 'CG height above the magnet plane (m)', -10.0, 10.0),
    ParamSpec('car.inertia_xx_kg_m2', 0.12, 'roll inertia about the CG (kg m^2)', 1e-6, 1e7),
    ParamSpec('car.inertia_yy_kg_m2', 0.28, 'pitch inertia about the CG (kg m^2)', 1e-6, 1e7),
    ParamSpec('car.inertia_zz_kg_m2', 0.38, 'yaw inertia about the CG (kg m^2)', 1e-6, 1e7),
    ParamSpec('car.heave_damping_ns_m', 5.0,
              'total vertical damping of the EDWs, shared by the four wheels (N s/m); EDS has '
              'almost none', 0.0, 1e7),
    ParamSpec('car.aux_x_m', 0.15, 'auxiliary wheels at x = +-aux_x (m)', 0.0, 100.0),
    ParamSpec('car.aux_y_m', 0.10, 'auxiliary wheels at y = +-aux_y (m)', 0.0, 100.0),
    ParamSpec('car.aux_stiffness_n_m', 2.0e5, 'contact stiffness per auxiliary wheel (N/m)',
              1.0, 1e10),
    ParamSpec('car.aux_damping_ns_m', 950.0, 'contact damping per auxiliary wheel (N s/m)',
              0.0, 1e8),
    ParamSpec('car.aux_rolling_friction', 0.02, 'rolling-resistance coefficient', 0.0, 2.0),
    ParamSpec('car.aux_lateral_friction', 0.8, 'lateral friction coefficient', 0.0, 5.0),
    ParamSpec('car.aux_friction_speed_m_s', 0.05,
              'speed over which the Coulomb friction is smoothed (m/s)', 1e-4, 10.0),
    ParamSpec('car.physics_rate_hz', 1000.0, 'fixed physics step rate (Hz)', 100.0, 1e6),
)

_DEFAULTS = {spec.name: spec.default for spec in CAR_PARAMS}


def weight_share_n(values: Mapping[str, Any]) -> float:
    """Return one EDW's share of the car's weight, m g / 4 (N): what each wheel lifts in hover.

    The wheels stand symmetric about the CG, so the shares are equal.

    :param values: parameter values; ``car.mass_kg`` and ``car.gravity_m_s2`` take their
        defaults where missing.
    """
    mass = float(values.get('car.mass_kg', _DEFAULTS['car.mass_kg']))
    gravity = float(values.get('car.gravity_m_s2', _DEFAULTS['car.gravity_m_s2']))
    return mass * gravity / N_WHEELS
