"""The compiled flight step against its numpy reference (the same allocation, to rounding)."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.optimize import lsq_linear

from lsq_cases import random_bounded_lsq
from pmeds_ros.control.allocation import bounded_lsq
from pmeds_ros.control.compiled import bounded_normal_lsq, law_of
from pmeds_ros.control.flight import FlightController
from pmeds_ros.control.supervisor_params import checked_values
from pmeds_ros.conventions import hover_rpm
from pmeds_ros.edw.model import make_edw_model
from pmeds_ros.jit import HAVE_NUMBA

pytestmark = pytest.mark.skipif(not HAVE_NUMBA, reason='numba not installed: numpy path only')


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 2 ** 31 - 1))
def test_bounded_normal_lsq_is_bounded_lsq(seed):
    a, b, lo, hi = random_bounded_lsq(seed)
    x = np.empty(4)
    iterations = bounded_normal_lsq(a.T @ a, a.T @ b, lo, hi, x)
    ref, ref_iterations = bounded_lsq(a, b, lo, hi)
    assert np.all(x >= lo) and np.all(x <= hi)
    cost, ref_cost = np.sum((a @ x - b) ** 2), np.sum((a @ ref - b) ** 2)
    assert abs(cost - ref_cost) <= 1e-9 * (1.0 + ref_cost)
    bvls = lsq_linear(a, b, bounds=(lo, hi + 1e-15), method='bvls', tol=1e-12).x
    assert cost <= np.sum((a @ bvls - b) ** 2) + 1e-9 * (1.0 + ref_cost)
    # The same active-set path, step for step (ill-conditioned draws may part in the last
    # iteration on a tie of rounding: allow one).
    assert abs(iterations - ref_iterations) <= 1


@pytest.fixture(scope='module', params=['thin_sheet', 'finite_plate'])
def controller(request, car_values):
    values = checked_values({}, car_values, None)
    model = make_edw_model(car_values, request.param)
    flight = FlightController(values, model)
    assert law_of(model) is not None
    return flight


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2 ** 31 - 1))
def test_compiled_allocation_is_the_numpy_one(controller, seed):
    """Random flight states, slack and tight bounds: rpm to 1e-6, wrench to 1e-9 relative."""
    rng = np.random.default_rng(seed)
    working = rng.uniform(1500.0, 4500.0)
    command = hover_rpm(working) + rng.normal(0.0, 200.0, 4)
    speeds = list(rng.uniform(-0.5, 3.0) + rng.normal(0.0, 0.05, 4))
    lateral = list(rng.normal(0.0, 0.05, 4))
    gaps = rng.uniform(0.004, 0.014, 4)
    change = list(rng.normal(0.0, [5.0, 20.0, 2.0, 1.0, 1.0]))
    magnitude = working + rng.normal(0.0, 50.0)
    dt, margin = float(rng.choice([0.005, 0.05])), bool(rng.integers(2))
    args = (command, speeds, lateral, gaps, change, magnitude, dt, margin)
    ref = controller._allocate(*args)
    fast = controller._allocate_compiled(*args)
    lo, hi = controller.bounds(command, dt, np.array(speeds), margin)
    assert np.all(fast.rpm >= lo - 1e-9) and np.all(fast.rpm <= hi + 1e-9)
    assert np.allclose(fast.rpm, ref.rpm, rtol=0.0, atol=1e-6), (fast.rpm - ref.rpm)
    scale = 1.0 + np.abs(ref.predicted)
    assert np.all(np.abs(fast.predicted - ref.predicted) <= 1e-9 * scale)
    assert np.all(np.abs(fast.residual - ref.residual) <= 1e-9 * scale)
    assert fast.iterations == ref.iterations


def test_polynomial_model_stays_on_numpy(car_values):
    assert law_of(make_edw_model(car_values, 'polynomial')) is None
