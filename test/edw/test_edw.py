"""Physics of the EDW force models: symmetry, signs, limits, continuity, robustness."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from pmeds_ros.edw.model import (MU0, amplitude_n, equilibrium_gap, make_edw_model,
                                 slip_vector)
from pmeds_ros.params import load_params_file

CONFIG = Path(__file__).resolve().parents[2] / 'config'
PHYSICAL = ('thin_sheet', 'finite_plate')
ALL = PHYSICAL + ('polynomial',)


@pytest.fixture(scope='module')
def values():
    return load_params_file(CONFIG / 'prototype.yaml')


@pytest.fixture(scope='module', params=ALL)
def any_model(request, values):
    return make_edw_model(values, request.param)


@pytest.fixture(scope='module', params=PHYSICAL)
def physical(request, values):
    return make_edw_model(values, request.param)


def test_equal_and_opposite_rpm_give_equal_lift_and_opposite_thrust(any_model):
    rpm = np.linspace(100.0, 5900.0, 30)
    gap = np.linspace(0.005, 0.015, 30)
    plus = any_model.forces(rpm, 0.0, 0.0, gap)
    minus = any_model.forces(-rpm, 0.0, 0.0, gap)
    np.testing.assert_allclose(plus.lift_n, minus.lift_n, rtol=1e-12)
    np.testing.assert_allclose(plus.thrust_n, -minus.thrust_n, rtol=1e-12)
    assert np.all(plus.lift_n > 0.0)


@settings(max_examples=200, deadline=None)
@given(rpm=st.floats(-8000, 8000), v_x=st.floats(-30, 30), v_y=st.floats(-5, 5),
       gap=st.floats(0.0, 0.05))
def test_thrust_follows_slip_and_lateral_force_opposes_sideslip(values, rpm, v_x, v_y, gap):
    for name in PHYSICAL:
        f = make_edw_model(values, name).forces(rpm, v_x, v_y, gap)
        s_e = float(f.slip_speed_m_s)
        assert f.lift_n >= 0.0
        assert f.thrust_n * s_e >= 0.0
        assert f.lateral_n * v_y <= 0.0
        if abs(s_e) > 1e-3:
            assert np.sign(f.thrust_n) == np.sign(s_e)


def test_slip_uses_the_slip_radius(physical):
    r = physical.slip_radius_m
    rpm = 3000.0
    v_sync = rpm * 2 * math.pi / 60 * r
    f = physical.forces(rpm, v_sync, 0.0, 0.01)
    assert abs(f.slip_speed_m_s) < 1e-12 and abs(f.thrust_n) < 1e-9
    assert physical.forces(rpm, v_sync - 0.1, 0.0, 0.01).thrust_n > 0.0
    assert physical.forces(rpm, v_sync + 0.1, 0.0, 0.01).thrust_n < 0.0


def test_forces_are_continuous_across_zero_rpm_and_zero_slip(any_model):
    eps = 1e-7
    for rpm in (-eps, 0.0, eps):
        f = any_model.forces(rpm, 0.0, 0.0, 0.01)
        assert abs(f.lift_n) < 1e-6 and abs(f.thrust_n) < 1e-6
    # steps of 1 rpm change the forces by a small amount only, through zero too
    rpm = np.arange(-50.0, 51.0)
    f = any_model.forces(rpm, 0.0, 0.0, 0.01)
    assert np.max(np.abs(np.diff(f.thrust_n))) < 0.2
    assert np.max(np.abs(np.diff(f.lift_n))) < 0.2


def test_lift_falls_with_gap_and_saturates_with_rpm(physical):
    gap = np.linspace(0.0, 0.1, 200)
    lift = physical.forces(3500.0, 0.0, 0.0, gap).lift_n
    assert np.all(np.diff(lift) < 0.0)
    rpm = np.linspace(10.0, 60000.0, 400)
    lift = physical.forces(rpm, 0.0, 0.0, 0.01).lift_n
    assert np.all(np.diff(lift) > 0.0)
    f0 = physical.values['edw.f0_n']
    assert lift[-1] < f0


@pytest.mark.filterwarnings('ignore::pmeds_ros.edw.model.PolynomialDomainWarning')
def test_inputs_of_any_size_give_finite_forces(any_model):
    big = [0.0, 1e-300, 1.0, 1e6, 1e300, -1e300, np.inf, -np.inf]
    grid = np.meshgrid(big, big, big, [0.0, 1e-9, 0.005, 1e3, 1e300, np.inf, -1.0],
                       indexing='ij')
    f = any_model.forces(*grid)
    for arr in f:
        assert np.all(np.isfinite(arr))
    assert np.all(f.lift_n >= 0.0)


def test_batched_forces_match_single_evaluation(physical):
    rng = np.random.default_rng(3)
    rpm = rng.uniform(-6000, 6000, (1000, 4))
    v_x = rng.uniform(-5, 5, (1000, 1))
    v_y = rng.uniform(-1, 1, (1000, 4))
    gap = rng.uniform(0.004, 0.02, (1000, 4))
    f = physical.forces(rpm, v_x, v_y, gap)
    assert f.lift_n.shape == (1000, 4)
    for i, j in ((0, 0), (517, 3), (999, 2)):
        one = physical.forces(rpm[i, j], v_x[i, 0], v_y[i, j], gap[i, j])
        assert one.thrust_n == pytest.approx(f.thrust_n[i, j], rel=1e-12)
        assert one.lateral_n == pytest.approx(f.lateral_n[i, j], rel=1e-12)


def test_thin_sheet_is_reitz_law(values):
    model = make_edw_model(values, 'thin_sheet')
    v = model.values
    w = 2.0 * v['edw.slip_scale'] / (MU0 * v['plate.conductivity_s_per_m']
                                     * v['plate.thickness_m'])
    gap = 0.011
    f0 = v['edw.f0_n'] * (v['edw.outer_radius_m'] / (v['edw.outer_radius_m'] + gap)) ** (
        2 * (v['edw.pole_pairs'] + 1) * v['edw.decay_factor'])
    s = 2000 * 2 * math.pi / 60 * model.slip_radius_m - 0.5
    f = model.forces(2000.0, 0.5, 0.0, gap)
    assert f.lift_n == pytest.approx(f0 * s * s / (s * s + w * w), rel=1e-12)
    assert f.thrust_n == pytest.approx(f0 * s * w / (s * s + w * w), rel=1e-12)
    # thrust peaks where the slip equals w
    rpm = np.linspace(10, 6000, 20000)
    peak = rpm[np.argmax(model.forces(rpm, 0.0, 0.0, gap).thrust_n)]
    assert peak * 2 * math.pi / 60 * model.slip_radius_m == pytest.approx(w, rel=1e-3)


def test_finite_plate_tends_to_thin_sheet_and_to_semi_infinite_plate(values):
    thin = {**values, 'plate.thickness_m': 1e-4}
    fp = make_edw_model(thin, 'finite_plate')
    ts = make_edw_model(thin, 'thin_sheet')
    # the thin-sheet law holds while k b |q| << 1, here up to ~200 rpm
    rpm = np.linspace(1.0, 200.0, 50)
    a, b = fp.forces(rpm, 0, 0, 0.01), ts.forces(rpm, 0, 0, 0.01)
    np.testing.assert_allclose(a.thrust_n, b.thrust_n, rtol=0.03)
    np.testing.assert_allclose(a.lift_n, b.lift_n, rtol=0.03)
    thick = make_edw_model({**values, 'plate.thickness_m': 1.0}, 'finite_plate')
    v = thick.values
    gap = 0.01
    k = v['edw.pole_pairs'] / (v['edw.outer_radius_m'] + gap)
    x = np.logspace(-2, 3, 400)
    s = x * k * v['edw.slip_scale'] / (MU0 * v['plate.conductivity_s_per_m'])
    rpm = s / thick.slip_radius_m * 60 / (2 * math.pi)
    f = thick.forces(rpm, 0, 0, gap)
    q = np.sqrt(1 + 1j * x)
    r = (q - 1) / (q + 1)
    f0 = f.lift_n[-1] / r.real[-1]
    np.testing.assert_allclose(f.lift_n, f0 * r.real, rtol=1e-9)
    np.testing.assert_allclose(f.thrust_n, f0 * r.imag, rtol=1e-9)
    assert x[np.argmax(f.thrust_n)] == pytest.approx(4.1, rel=0.05)


def test_lateral_drag_is_isotropic_with_unit_ratio(values):
    model = make_edw_model({**values, 'edw.lateral_slip_ratio': 1.0}, 'finite_plate')
    s = 2.0
    rpm = s / model.slip_radius_m * 60 / (2 * math.pi)
    along = model.forces(rpm, 0.0, 0.0, 0.01)
    sideways = model.forces(0.0, 0.0, s, 0.01)
    assert sideways.lift_n == pytest.approx(along.lift_n, rel=1e-12)
    assert sideways.lateral_n == pytest.approx(-along.thrust_n, rel=1e-12)
    assert sideways.thrust_n == 0.0


def test_rpm_jacobian_matches_analytic_thin_sheet(values):
    model = make_edw_model(values, 'thin_sheet')
    rpm, gap = 2500.0, 0.012
    d = model.d_forces_d_rpm(rpm, 0.0, 0.0, gap)
    h = 1e-3
    hi, lo = model.forces(rpm + h, 0, 0, gap), model.forces(rpm - h, 0, 0, gap)
    assert d.thrust_n == pytest.approx((hi.thrust_n - lo.thrust_n) / (2 * h), rel=1e-5)
    assert d.thrust_n < 0.0 < d.lift_n   # above the thrust peak
    dg = model.d_forces_d_gap(rpm, 0.0, 0.0, gap)
    assert dg.lift_n < 0.0


def test_equilibrium_gap_balances_lift(physical):
    rpm = np.array([-3500.0, 800.0, 6000.0])
    gap = equilibrium_gap(physical, rpm, 20.0, hi_m=0.1)
    np.testing.assert_allclose(physical.forces(rpm, 0, 0, gap).lift_n, 20.0, rtol=1e-9)
    assert equilibrium_gap(physical, 10.0, 100.0) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize('change, words', [
    ({'edw.model': 'maglev'}, 'edw.model'),
    ({'edw.slip_radius_m': 0.02}, 'edw.slip_radius_m'),
    ({'edw.inner_radius_m': 0.06}, 'edw.inner_radius_m'),
    ({'plate.thickness_m': -0.01}, 'plate.thickness_m'),
    ({'edw.f0_n': 'big'}, 'edw.f0_n'),
])
def test_bad_parameters_are_refused_with_their_name(values, change, words):
    with pytest.raises(ValueError, match=words):
        make_edw_model({**values, **change})


def test_physical_kernels_compile_with_numba_and_agree(physical):
    from pmeds_ros.jit import njit
    compiled = njit(physical.kernel)
    rng = np.random.default_rng(5)
    args = (rng.uniform(-6000, 6000, 64), rng.uniform(-3, 3, 64), rng.uniform(-1, 1, 64),
            rng.uniform(0.0, 0.03, 64))
    for got, want in zip(compiled(*args, *physical.kernel_args), physical.forces(*args)):
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)


def test_helpers_agree_with_the_kernels(physical):
    rpm, v_x, v_y, gap = np.array([2500.0, -800.0]), 0.7, -0.3, np.array([0.004, 0.02])
    s_e, s_y = slip_vector(rpm, v_x, v_y, physical.slip_radius_m,
                           physical.values['edw.lateral_slip_ratio'])
    f = physical.forces(rpm, v_x, v_y, gap)
    np.testing.assert_allclose(f.slip_speed_m_s, s_e, rtol=1e-14)
    np.testing.assert_allclose(f.lateral_n / f.thrust_n, s_y / s_e, rtol=1e-12)
    v = physical.values
    f0 = amplitude_n(gap, v['edw.f0_n'], v['edw.pole_pairs'], v['edw.outer_radius_m'],
                     v['edw.decay_factor'])
    assert np.all(f.lift_n < f0)
