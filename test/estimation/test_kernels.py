"""The compiled Kalman kernels against their numpy / plain-Python references."""

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings, strategies as st

from pmeds_ros.conventions import plane_jacobian
from pmeds_ros.estimation.config import EstimatorConfig
from pmeds_ros.estimation.estimator import GapEstimator, MESSAGE_FIELDS, vertical_gap
from pmeds_ros.estimation.kalman import N_STATES, oscillator, PlaneFilter
from pmeds_ros.estimation.kernels import (COMPILED, gated_height_update,
                                          gated_update_in_place, health,
                                          predict_gated_height_update, predict_in_place)
from pmeds_ros.estimation.synthetic import corrupt, motion, ranges_of, replay, SENSOR_RATE_HZ

needs_numba = pytest.mark.skipif(not COMPILED, reason='numba missing or its JIT disabled')
CFG = EstimatorConfig.from_params()
MODEL = oscillator([6.0, 4.5, 7.0], [0.05] * 3, [3e-4, 7e-3, 4e-3], [1e-8, 2e-7, 1e-7])
SEEDS = st.integers(0, 2**32 - 1)


def random_filter(seed: int) -> PlaneFilter:
    """Return a numpy-reference filter in a random state with a covariance like the real one."""
    rng = np.random.default_rng(seed)
    kf = PlaneFilter(*MODEL, compiled=False)
    scale = np.array([1e-4, 1e-3, 1e-3, 1e-2, 1e-1, 1e-1, 1e-4, 1e-3, 1e-3])
    root = rng.normal(size=(N_STATES, N_STATES)) * scale[:, None]
    kf.reset(rng.normal(size=N_STATES) * scale, root @ root.T + np.diag(scale ** 2) * 1e-3)
    return kf


def close(a, b, rtol=1e-9):
    """Agreement to float rounding, relative to the largest entry (sums run in other orders)."""
    a, b = np.asarray(a), np.asarray(b)
    return np.allclose(a, b, rtol=0.0, atol=rtol * max(1e-300, float(np.max(np.abs(b)))))


@needs_numba
@settings(max_examples=100, deadline=None)
@given(seed=SEEDS, dt=st.floats(1e-5, 0.1))
def test_predict_kernel_is_f_p_ft_plus_q(seed, dt):
    kf = random_filter(seed)
    f, q = kf.matrices(dt)
    x, p = kf.x.copy(), kf.P.copy()
    kf.predict(dt)                                 # the numpy reference
    predict_in_place(f, q, x, p)
    assert close(x, kf.x) and close(p, kf.P)


@needs_numba
def test_predict_kernel_skips_zeros_of_f_but_keeps_a_non_finite_covariance_non_finite():
    kf = random_filter(1)
    f, q = kf.matrices(0.005)
    p = kf.P.copy()
    p[7, 2] = math.nan
    predict_in_place(f, q, kf.x.copy(), p)
    assert not math.isfinite(health(kf.x, p)[0])


@needs_numba
@settings(max_examples=200, deadline=None)
@given(seed=SEEDS, full=st.booleans(), noise_std=st.floats(1e-6, 1e-3),
       sigmas=st.floats(-8.0, 8.0))
def test_scalar_update_kernel_matches_the_numpy_reference(seed, full, noise_std, sigmas):
    # exactly on the 5-sigma gate the two may round to either side of it (seen: sigmas=5.0)
    assume(abs(abs(sigmas) - 5.0) > 1e-6)
    kf = random_filter(seed)
    rng = np.random.default_rng(seed + 1)
    h = rng.normal(size=N_STATES if full else 3)
    s = float(h @ kf.P[:len(h), :len(h)] @ h) + noise_std ** 2
    innovation = sigmas * math.sqrt(s)             # either side of the gate at 5 sigma
    x, p = kf.x.copy(), kf.P.copy()
    applied = kf.gated_update(h, noise_std ** 2, innovation, 25.0)
    z, kernel_applied = gated_update_in_place(x, p, h, noise_std ** 2, innovation, 25.0)
    assert kernel_applied == applied and z == pytest.approx(kf.last_z, rel=1e-9)
    assert close(x, kf.x) and close(p, kf.P)


@needs_numba
@settings(max_examples=200, deadline=None)
@given(seed=SEEDS, sensor=st.integers(0, 3), range_m=st.floats(0.002, 0.08),
       step=st.one_of(st.none(), st.floats(1e-4, 0.02)))
def test_height_reading_kernels_match_the_estimators_plain_python(seed, sensor, range_m, step):
    kf = random_filter(seed)
    h = plane_jacobian(CFG.sensor_xy[:, 0], CFG.sensor_xy[:, 1])[sensor]
    base = kf.x[:3].tolist()
    rng = np.random.default_rng(seed)
    base_gap = 0.0073 + rng.normal() * 1e-3
    offset = float(CFG.mount_offset[sensor])
    noise_var = 1e-8
    x, p = kf.x.copy(), kf.P.copy()
    if step is not None:
        kf.predict(step)
    # the reference: GapEstimator._fuse's plain-Python innovation, the numpy update
    heave, pitch, roll = kf.x[:3].tolist()
    predicted = (base_gap + (heave - base[0]) + h[1] * (pitch - base[1])
                 + h[2] * (roll - base[2]))
    innovation = vertical_gap(range_m, offset, pitch, roll) - predicted
    applied = kf.gated_update(h, noise_var, innovation, 25.0)
    args = (h, noise_var, 25.0, range_m, offset, base_gap, *base)
    if step is None:
        z, kernel_applied = gated_height_update(x, p, *args)
    else:
        z, kernel_applied = predict_gated_height_update(*kf.matrices(step), x, p, *args)
    assert kernel_applied == applied and z == pytest.approx(kf.last_z, rel=1e-6, abs=1e-9)
    assert close(x, kf.x) and close(p, kf.P)


@settings(max_examples=300, deadline=None)
@given(dts=st.lists(st.floats(1e-6, 0.05), min_size=1, max_size=12))
def test_the_matrices_of_an_interval_are_those_of_its_rounded_key(dts):
    kf = PlaneFilter(*MODEL)
    for dt in dts + dts[::-1]:                     # the recent-key shortcut, and misses
        assert kf.matrices(dt) is kf._cache[round(dt, 5)]


@needs_numba
@settings(max_examples=12, deadline=None)
@given(seed=SEEDS, model=st.sampled_from(['oscillator', 'constant_acceleration']),
       kind=st.sampled_from(['hover', 'accelerate', 'liftoff']),
       skew_ms=st.sampled_from([0.0, 1.5, 4.0]))
def test_the_estimator_compiled_follows_its_numpy_reference(seed, model, kind, skew_ms):
    """Same readings, same estimates: to well under a nanometre of gap on the oscillator
    model, to 50 nm on the constant-acceleration one (its covariance spans 20 decades, so a
    sum taken in another order moves its estimate by a few nm, numpy against itself too)."""
    cfg = EstimatorConfig.from_params({'estimator.process_model': model})
    t = np.arange(400) / SENSOR_RATE_HZ
    plane, _ = motion(kind, t)
    rng = np.random.default_rng(seed)
    z = corrupt(ranges_of(plane, cfg), rng, 1e-4, 0.01, nan_rate=0.005)
    present = rng.random(z.shape) > 0.02
    estimates = []
    for compiled in (True, False):
        est = GapEstimator(cfg, compiled=compiled)
        assert est.filter.compiled == compiled
        out = replay(est, t + skew_ms * 1e-3 * (np.arange(len(t)) % 2), z, present)
        estimates.append((out, est.rejections, est.restarts))
    (fast, fast_rejections, fast_restarts), (ref, ref_rejections, ref_restarts) = estimates
    assert fast_rejections == ref_rejections and fast_restarts == ref_restarts
    tol = 1e-12 if model == 'oscillator' else 5e-8
    for a, b in zip(fast, ref):
        assert (a.stamp_s, a.valid, a.sensors_used) == (b.stamp_s, b.valid, b.sensors_used)
        for name in MESSAGE_FIELDS[:-2]:
            # m and rad; the rates 1000 times more (per s over a filter time of ~1 ms)
            scale = 1e3 if name.endswith('rate') else 1.0
            assert getattr(a, name) == pytest.approx(getattr(b, name), rel=0.0,
                                                     abs=tol * scale), name


def test_without_the_compiled_kernels_the_filter_runs_its_numpy_reference():
    kf = PlaneFilter(*MODEL, compiled=False)
    assert not kf.compiled and kf.predict == kf._predict_numpy
    assert PlaneFilter(*MODEL).compiled == COMPILED
