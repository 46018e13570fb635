"""Power bookkeeping and efficiencies of EDWs, each efficiency named by its definition.

Per wheel, with s_e = omega r_slip - v_x the slip speed (see :mod:`pmeds_ros.edw.model`):

- shaft power = torque x omega = thrust r_slip omega = thrust v_x + thrust s_e;
- thrust power = thrust v_x (work done on the car forward), lateral power = lateral v_y
  (<= 0: the lateral eddy drag takes it from the car's motion);
- eddy loss = thrust loss + lateral loss = thrust s_e - lateral v_y (>= 0 for the physical
  models: one harmonic dissipates drag times slip).  The books balance:
  shaft + (-lateral power) = thrust power + eddy loss.

Efficiencies:

- :func:`paper_edw_efficiency` (paper eq. 1-2): P_EDW = T n / 9550 kW with T = F_T R_o (F_T
  read as |thrust|), eta = P_EDW / (P_EDW + P_loss).  With one harmonic it is
  R_o omega / (R_o omega + |s_e|): at rest R_o / (R_o + r_slip) = 54 % whatever the rpm, where
  the paper's FEM gives 59.5 % and > 80 % above 4500 rpm (its loss saturates, ours scales with
  the slip).  At 15 m/s, holding the hover slip, we get ~70 % against the paper's 82.9 %.
- :func:`induction_efficiency`: thrust power / shaft power = v_x / (v_x + s_e), the
  efficiency of an induction machine (0 at rest; negative while braking).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from pmeds_ros.conventions import rpm_to_rad_s
from pmeds_ros.edw.model import EdwForces, EdwModel


class WheelPower(NamedTuple):
    """Power flows of one or many EDWs, W (arrays of the forces' shape)."""

    shaft_w: np.ndarray
    thrust_w: np.ndarray
    lateral_w: np.ndarray
    thrust_loss_w: np.ndarray
    lateral_loss_w: np.ndarray
    eddy_loss_w: np.ndarray


def wheel_power(forces: EdwForces, rpm: np.ndarray | float, v_x: np.ndarray | float,
                v_y: np.ndarray | float, slip_radius_m: float) -> WheelPower:
    """Return the power flows of EDWs from their forces and motion.

    :param forces: the model's forces at (rpm, v_x, v_y, gap).
    :param rpm: signed wheel rpm.
    :param v_x: plate-relative forward velocity of the wheel centre, m/s.
    :param v_y: plate-relative lateral velocity of the wheel centre, m/s.
    :param slip_radius_m: radius at which the thrust acts on the shaft (the model's r_slip), m.
    """
    thrust = np.asarray(forces.thrust_n)
    lateral = np.asarray(forces.lateral_n)
    shaft = thrust * slip_radius_m * rpm_to_rad_s(np.asarray(rpm, dtype=float))
    thrust_w = thrust * np.asarray(v_x, dtype=float)
    lateral_w = lateral * np.asarray(v_y, dtype=float)
    thrust_loss = shaft - thrust_w          # = thrust s_e
    lateral_loss = -lateral_w
    return WheelPower(shaft, thrust_w, lateral_w, thrust_loss, lateral_loss,
                      thrust_loss + lateral_loss)


def car_totals(power: WheelPower) -> WheelPower:
    """Sum per-wheel power flows over the last axis (the four wheels)."""
    return WheelPower(*(np.sum(p, axis=-1) for p in power))


def _ratio(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    num, den = np.broadcast_arrays(np.asarray(num, dtype=float), np.asarray(den, dtype=float))
    return np.divide(num, den, out=np.zeros(num.shape), where=den > 0.0)


def paper_edw_efficiency(thrust_n: np.ndarray, rpm: np.ndarray | float,
                         thrust_loss_w: np.ndarray, outer_radius_m: float) -> np.ndarray:
    """Return the paper's EDW efficiency P_EDW / (P_EDW + P_loss), 0 where both vanish.

    :param thrust_n: thrust (the paper's load force F_T), N.
    :param rpm: signed wheel rpm.
    :param thrust_loss_w: eddy loss of the thrust, W.
    :param outer_radius_m: R_o, the paper's torque arm, m.
    """
    p_edw = np.abs(thrust_n) * outer_radius_m * np.abs(rpm) / 9.549296585513721
    return _ratio(p_edw, p_edw + np.abs(thrust_loss_w))


def induction_efficiency(power: WheelPower) -> np.ndarray:
    """Return thrust power / shaft power (0 at rest or with no shaft power; < 0 braking)."""
    return _ratio(power.thrust_w, power.shaft_w)


def efficiency_at(model: EdwModel, speed_m_s: np.ndarray | float, relative_rpm: float = 3500.0,
                  gap_m: float = 0.010) -> tuple[np.ndarray, np.ndarray]:
    """Return (paper EDW efficiency, induction efficiency) of a wheel driving at a speed.

    The wheel keeps the slip of ``relative_rpm`` at rest, as the paper's Figure 22 does by
    raising the rpm with the translation speed.

    :param model: EDW model.
    :param speed_m_s: plate-relative forward speed, m/s.
    :param relative_rpm: rpm whose slip is held.
    :param gap_m: air gap, m.
    """
    v = np.asarray(speed_m_s, dtype=float)
    rpm = relative_rpm + v / rpm_to_rad_s(1.0) / model.slip_radius_m
    forces = model.forces(rpm, v, 0.0, gap_m)
    power = wheel_power(forces, rpm, v, 0.0, model.slip_radius_m)
    return (paper_edw_efficiency(forces.thrust_n, rpm, power.thrust_loss_w,
                                 model.outer_radius_m),
            induction_efficiency(power))
