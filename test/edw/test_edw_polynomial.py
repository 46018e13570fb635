"""The paper's polynomial fits: transcription, documented sign problem, domain handling."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest

from pmeds_ros.edw import polynomial
from pmeds_ros.edw.model import PolynomialDomainWarning, make_edw_model
from pmeds_ros.params import load_params_file

CONFIG = Path(__file__).resolve().parents[2] / 'config'

# The printed lines (paper lines 59-60) with '-' restored where no '+' is printed and
# negative powers of ten: an independent transcription of the same text.
FL = ('0.13*x - 2.23e-5*x**2 - 0.02*x*y + 1.39e-9*x**3 + 2.78e-6*x**2*y + 1.35e-3*x*y**2'
      ' - 1.43e-10*x**3*y - 1.28e-7*x**2*y**2 - 4.65e-5*x*y**3 + 4.01e-12*x**3*y**2'
      ' + 2.12e-9*x**2*y**3 + 6.63e-7*x*y**4')
FD = ('0.13*x - 6.14e-5*x**2 - 0.02*x*y + 1.16e-8*x**3 + 5.90e-6*x**2*y + 8.48e-4*x*y**2'
      ' - 9.44e-13*x**4 - 7.67e-10*x**3*y - 2.00e-7*x**2*y**2 - 1.97e-5*x*y**3'
      ' + 2.31e-17*x**5 + 3.63e-14*x**4*y + 1.17e-11*x**3*y**2 + 2.52e-9*x**2*y**3'
      ' + 1.37e-7*x*y**4')


@pytest.fixture(scope='module')
def values():
    return load_params_file(CONFIG / 'prototype.yaml')


def test_coefficients_match_the_printed_text():
    x, y = np.meshgrid(np.linspace(0, 6000, 13), np.linspace(5, 15, 11))
    np.testing.assert_allclose(polynomial.lift_n(x, y), eval(FL), rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(polynomial.thrust_n(x, y), eval(FD), rtol=1e-12, atol=1e-9)


def test_lift_is_plausible_but_thrust_turns_negative():
    # lift: about the car's weight share at the hover point, saturating with rpm
    assert 20.0 < polynomial.lift_n(3500, 12.3) < 30.0
    assert polynomial.lift_n(6000, 10) - polynomial.lift_n(4000, 10) < 0.2 * \
        polynomial.lift_n(4000, 10)
    # the lost-sign problem: Fd < 0 above ~2000 rpm at 5 mm, against the paper's text
    assert polynomial.thrust_n(1200, 5) > 0.0 > polynomial.thrust_n(2500, 5)


def test_model_takes_relative_rpm(values):
    model = make_edw_model(values, 'polynomial')
    v = 1.0
    rpm = 3500.0 + v / model.slip_radius_m * 60 / (2 * math.pi)
    moving = model.forces(rpm, v, 0.0, 0.01)
    still = model.forces(3500.0, 0.0, 0.0, 0.01)
    assert moving.lift_n == pytest.approx(still.lift_n, rel=1e-9)
    assert moving.lift_n == pytest.approx(polynomial.lift_n(3500.0, 10.0), rel=1e-9)


def test_inside_the_domain_no_warning(values):
    model = make_edw_model(values, 'polynomial')
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        model.forces(np.linspace(-6000, 6000, 7), 0.0, 0.0, np.linspace(0.005, 0.015, 7))


@pytest.mark.parametrize('rpm, gap', [(6500.0, 0.01), (3000.0, 0.004), (3000.0, 0.02)])
def test_outside_the_domain_warns_or_raises(values, rpm, gap):
    with pytest.warns(PolynomialDomainWarning):
        make_edw_model(values, 'polynomial').forces(rpm, 0.0, 0.0, gap)
    strict = make_edw_model({**values, 'edw.out_of_domain': 'raise'}, 'polynomial')
    with pytest.raises(ValueError, match='domain'):
        strict.forces(rpm, 0.0, 0.0, gap)


def test_clamping_is_continuous_at_the_domain_edges(values):
    model = make_edw_model(values, 'polynomial')
    eps, eps_m = 1e-6, 1e-9
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', PolynomialDomainWarning)
        for rpm_a, rpm_b, gap_a, gap_b in ((6000 - eps, 6000 + eps, 0.01, 0.01),
                                           (3000, 3000, 0.005 - eps_m, 0.005 + eps_m),
                                           (3000, 3000, 0.015 - eps_m, 0.015 + eps_m)):
            a = model.forces(rpm_a, 0, 0, gap_a)
            b = model.forces(rpm_b, 0, 0, gap_b)
            assert a.lift_n == pytest.approx(b.lift_n, abs=1e-3)
            assert a.thrust_n == pytest.approx(b.thrust_n, abs=1e-3)
