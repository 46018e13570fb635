"""Wrench maps, the bounded least-squares solver and the allocation."""

import numpy as np
from hypothesis import given, settings, strategies as st
from scipy.optimize import lsq_linear

from lsq_cases import random_bounded_lsq

from pmeds_ros.control.allocation import (allocate, bounded_lsq, lift_map, thrust_map, wrench,
                                          wrench_jacobian)
from pmeds_ros.control.force_model import linearise, min_slip_rpm
from pmeds_ros.conventions import LF, LR, RF, RR, hover_rpm, wheel_positions

POS = wheel_positions(0.40, 0.26)


def test_wrench_signs_follow_rep103():
    unit = np.eye(4)
    # Forward thrust on the left wheels turns the car right (negative yaw).
    assert wrench(np.zeros(4), unit[LF] + unit[LR], POS)[2] < 0
    # Lift at the front raises the nose: negative pitch moment (positive pitch is nose down).
    assert wrench(unit[LF] + unit[RF], np.zeros(4), POS)[3] < 0
    # Lift on the left raises the left side: positive roll moment.
    assert wrench(unit[LF] + unit[LR], np.zeros(4), POS)[4] > 0
    w = wrench(np.full(4, 20.0), np.array([-8.0, -8.0, 8.0, 8.0]), POS)
    assert np.allclose(w, [80.0, 0.0, 0.0, 0.0, 0.0])
    assert lift_map(POS).shape == thrust_map(POS).shape == (5, 4)


def test_jacobian_matches_finite_difference_of_model(edw_model):
    rpm = hover_rpm(3500.0) + np.array([30.0, -20.0, -200.0, 50.0])
    v = np.full(4, 0.8)
    gaps = np.array([0.009, 0.0095, 0.0088, 0.0091])
    wf = linearise(edw_model, rpm, rpm, v, np.zeros(4), gaps)
    jac = wrench_jacobian(wf.dlift_drpm, wf.dthrust_drpm, POS)

    def w(n):
        f = edw_model.forces(n, v, np.zeros(4), gaps)
        return wrench(f.lift_n, f.thrust_n, POS)
    for i in range(4):
        step = np.eye(4)[i] * 1.0
        assert np.allclose(jac[:, i], (w(rpm + step) - w(rpm - step)) / 2.0, rtol=1e-3,
                           atol=1e-7)
    assert np.allclose(wf.lift, edw_model.forces(rpm, v, 0.0, gaps).lift_n)


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 2 ** 31 - 1))
def test_bounded_lsq_matches_scipy_bvls(seed):
    a, b, lo, hi = random_bounded_lsq(seed)
    x, _ = bounded_lsq(a, b, lo, hi)
    assert np.all(x >= lo) and np.all(x <= hi)
    ref = lsq_linear(a, b, bounds=(lo, hi + 1e-15), method='bvls', tol=1e-12).x
    cost, ref_cost = np.sum((a @ x - b) ** 2), np.sum((a @ ref - b) ** 2)
    assert cost <= ref_cost + 1e-9 * (1.0 + ref_cost)


def test_allocate_hits_reachable_wrench_and_respects_bounds(edw_model):
    n0 = hover_rpm(3500.0)
    gaps = np.full(4, 0.009)
    wf = linearise(edw_model, n0, n0, np.zeros(4), np.zeros(4), gaps)
    f0 = wrench(wf.lift, wf.thrust, POS)
    jac = wrench_jacobian(wf.dlift_drpm, wf.dthrust_drpm, POS)
    delta = np.array([-100.0, -60.0, -150.0, -190.0])
    wanted = f0 + jac @ delta
    weights = np.array([10.0, 10.0, 40.0, 2.0, 20.0])
    big = np.full(4, 1e4)
    res = allocate(f0, jac, wanted, weights, n0, n0, 1e-6, -big, big)
    assert np.allclose(res.rpm, n0 + delta, atol=1.0)
    lo, hi = n0 - 20.0, n0 + 20.0
    res = allocate(f0, jac, wanted, weights, n0, n0, 1e-6, lo, hi)
    assert np.all(res.rpm >= lo - 1e-9) and np.all(res.rpm <= hi + 1e-9)
    assert np.linalg.norm(res.residual) > 0


def test_thrust_is_asked_for_by_front_rear_difference(edw_model):
    """Forward thrust: front wheels faster (less backward drag), rear slower (paper)."""
    n0 = hover_rpm(3500.0)
    wf = linearise(edw_model, n0, n0, np.zeros(4), np.zeros(4), np.full(4, 0.009))
    f0 = wrench(wf.lift, wf.thrust, POS)
    jac = wrench_jacobian(wf.dlift_drpm, wf.dthrust_drpm, POS)
    wanted = f0 + np.array([0.0, 2.0, 0.0, 0.0, 0.0])
    res = allocate(f0, jac, wanted, np.array([10.0, 10.0, 40.0, 0.0, 20.0]), n0, n0, 1e-4,
                   n0 - 3000.0, n0 + 3000.0)
    d = res.rpm - n0
    assert d[LR] < 0 and d[RR] < 0          # rear |rpm| drops
    assert d[LF] < 0 and d[RF] < 0          # front |rpm| rises (front rpm is negative)
    assert np.isclose(res.predicted[1], f0[1] + 2.0, atol=0.05)


def test_min_slip_lifts_the_share(edw_model):
    n = min_slip_rpm(edw_model, 25.0, 0.007, 6000.0)
    lift = edw_model.forces(np.array([n, n - 5.0]), 0.0, 0.0, 0.007).lift_n
    assert lift[0] >= 25.0 > lift[1]
