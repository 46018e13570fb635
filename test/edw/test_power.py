"""Power bookkeeping and the two named efficiencies."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from pmeds_ros.edw.model import MU0, make_edw_model
from pmeds_ros.edw.power import (car_totals, efficiency_at, induction_efficiency,
                                 paper_edw_efficiency, wheel_power)
from pmeds_ros.params import load_params_file

CONFIG = Path(__file__).resolve().parents[2] / 'config'


@pytest.fixture(scope='module')
def values():
    return load_params_file(CONFIG / 'prototype.yaml')


@settings(max_examples=150, deadline=None)
@given(rpm=st.floats(-7000, 7000), v_x=st.floats(-20, 20), v_y=st.floats(-3, 3),
       gap=st.floats(0.003, 0.03))
def test_books_balance_and_losses_are_never_negative(values, rpm, v_x, v_y, gap):
    for name in ('thin_sheet', 'finite_plate'):
        model = make_edw_model(values, name)
        f = model.forces(rpm, v_x, v_y, gap)
        p = wheel_power(f, rpm, v_x, v_y, model.slip_radius_m)
        torque = f.thrust_n * model.slip_radius_m
        assert p.shaft_w == pytest.approx(torque * rpm * 2 * math.pi / 60, rel=1e-12, abs=1e-12)
        # shaft power and the car's lost lateral kinetic energy feed thrust work and eddy loss
        assert p.shaft_w - p.lateral_w == pytest.approx(p.thrust_w + p.eddy_loss_w,
                                                        rel=1e-9, abs=1e-9)
        assert p.thrust_loss_w == pytest.approx(f.thrust_n * f.slip_speed_m_s, rel=1e-9,
                                                abs=1e-9)
        assert p.thrust_loss_w >= 0.0 and p.lateral_loss_w >= 0.0


def test_thin_sheet_loss_is_drag_times_slip(values):
    model = make_edw_model(values, 'thin_sheet')
    v = model.values
    w = 2.0 * v['edw.slip_scale'] / (MU0 * v['plate.conductivity_s_per_m']
                                     * v['plate.thickness_m'])
    rpm = np.linspace(100, 6000, 60)
    f = model.forces(rpm, 0.0, 0.0, 0.0)
    p = wheel_power(f, rpm, 0.0, 0.0, model.slip_radius_m)
    s = rpm * 2 * math.pi / 60 * model.slip_radius_m
    np.testing.assert_allclose(p.eddy_loss_w, v['edw.f0_n'] * w * s * s / (s * s + w * w),
                               rtol=1e-12)


def test_induction_efficiency_is_speed_over_field_speed(values):
    model = make_edw_model(values, 'finite_plate')
    v = np.array([0.0, 1.0, 5.0, 15.0])
    rpm = 3500.0 + v / model.slip_radius_m * 60 / (2 * math.pi)
    f = model.forces(rpm, v, 0.0, 0.01)
    p = wheel_power(f, rpm, v, 0.0, model.slip_radius_m)
    eta = induction_efficiency(p)
    np.testing.assert_allclose(eta, v / (v + f.slip_speed_m_s), rtol=1e-12)
    assert eta[0] == 0.0
    # plugging (a front wheel in hover while the car moves forward): shaft power goes in,
    # the thrust works against the motion, so the efficiency is negative
    brake = model.forces(-3000.0, 2.0, 0.0, 0.01)
    p = wheel_power(brake, -3000.0, 2.0, 0.0, model.slip_radius_m)
    assert p.shaft_w > 0.0 and induction_efficiency(p) < 0.0


def test_paper_efficiency_at_rest_is_set_by_the_radii(values):
    for name in ('thin_sheet', 'finite_plate'):
        model = make_edw_model(values, name)
        eta_paper, eta_im = efficiency_at(model, 0.0)
        r_o, r_s = model.outer_radius_m, model.slip_radius_m
        assert eta_paper == pytest.approx(r_o / (r_o + r_s), rel=1e-9)
        assert eta_im == 0.0
        speeds = np.array([0.0, 1.1, 5.0, 15.0])
        eta_paper, eta_im = efficiency_at(model, speeds)
        assert np.all(np.diff(eta_paper) > 0.0) and np.all(np.diff(eta_im) > 0.0)
        assert np.all(eta_paper >= eta_im)


def test_efficiencies_vanish_without_power():
    assert paper_edw_efficiency(np.array(0.0), 0.0, np.array(0.0), 0.05) == 0.0


def test_car_totals_sum_the_four_wheels(values):
    model = make_edw_model(values)
    rpm = np.array([[-3500.0, -3500.0, 3000.0, 3000.0]] * 3)
    v = np.array([[0.0], [0.5], [1.0]])
    p = wheel_power(model.forces(rpm, v, 0.0, 0.012), rpm, v, 0.0, model.slip_radius_m)
    total = car_totals(p)
    assert total.shaft_w.shape == (3,)
    np.testing.assert_allclose(total.thrust_w, p.thrust_w.sum(axis=1))
    assert np.all(total.eddy_loss_w > 0.0)
