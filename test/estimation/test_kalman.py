"""The plane filter: exact discretisation, and scalar updates equal to the batch update."""

import numpy as np
from scipy.linalg import expm

from pmeds_ros.conventions import plane_jacobian, wheel_positions
from pmeds_ros.estimation.kalman import (constant_acceleration, discretise, N_STATES,
                                         oscillator, PlaneFilter)


def test_constant_acceleration_discretises_to_the_textbook_white_jerk_model():
    dt = 0.005
    f, q = discretise(*constant_acceleration([2.0, 3.0, 4.0]), dt)
    assert np.allclose(f[0, [0, 3, 6]], [1.0, dt, dt * dt / 2])
    # Heave block of Q for jerk density 2: 2 * [[dt^5/20, dt^4/8, dt^3/6], ...].
    block = q[np.ix_([0, 3, 6], [0, 3, 6])]
    textbook = 2.0 * np.array([[dt ** 5 / 20, dt ** 4 / 8, dt ** 3 / 6],
                               [dt ** 4 / 8, dt ** 3 / 3, dt ** 2 / 2],
                               [dt ** 3 / 6, dt ** 2 / 2, dt]])
    assert np.allclose(block, textbook, rtol=1e-9, atol=0.0)
    assert q[0, 1] == 0.0          # axes independent


def test_undamped_oscillator_model_swings_about_its_level_at_its_frequency():
    a, qc = oscillator([6.0, 5.0, 7.0], [0.0] * 3, [0.0] * 3, [0.0] * 3)
    period = 1.0 / 6.0
    f, q = discretise(a, qc, period)
    x = np.zeros(N_STATES)
    x[0], x[6] = 0.0081, 0.0073          # heave 0.8 mm above its level
    assert np.allclose(f @ x, x, atol=1e-12)        # one full period later: back where it was
    half = expm(a * period / 2) @ x
    assert np.isclose(half[0], 0.0073 - 0.0008)
    assert np.allclose(q, 0.0)


def test_process_noise_is_symmetric_positive_definite():
    for model in (constant_acceleration([1.0, 10.0, 10.0]),
                  oscillator([6.0] * 3, [0.05] * 3, [1e-3] * 3, [1e-8] * 3)):
        _, q = discretise(*model, 0.005)
        assert np.allclose(q, q.T)
        assert np.linalg.eigvalsh(q).min() > 0.0


def test_scalar_updates_in_sequence_equal_one_batch_update():
    rng = np.random.default_rng(3)
    kf = PlaneFilter(*oscillator([6.0] * 3, [0.05] * 3, [1e-3] * 3, [1e-8] * 3))
    root = rng.normal(size=(N_STATES, N_STATES)) * 1e-3
    kf.reset(rng.normal(size=N_STATES) * 1e-3, root @ root.T + 1e-9 * np.eye(N_STATES))
    kf.predict(0.005)
    x0, p0 = kf.x.copy(), kf.P.copy()
    h3 = plane_jacobian(*wheel_positions(0.4, 0.26).T)
    z = rng.normal(size=4) * 1e-4
    r = 1e-8
    for i in range(4):
        assert kf.gated_update(h3[i], r, z[i] - h3[i] @ kf.x[:3], 25.0)
    h = np.zeros((4, N_STATES))
    h[:, :3] = h3
    gain = p0 @ h.T @ np.linalg.inv(h @ p0 @ h.T + r * np.eye(4))
    assert np.allclose(kf.x, x0 + gain @ (z - h @ x0), rtol=1e-8, atol=1e-15)
    assert np.allclose(kf.P, p0 - gain @ h @ p0, rtol=1e-6, atol=1e-15)


def test_gate_refuses_a_reading_beyond_it_and_leaves_the_state_alone():
    kf = PlaneFilter(*constant_acceleration([1.0] * 3))
    kf.reset(np.zeros(N_STATES), np.eye(N_STATES) * 1e-8)
    h = np.array([1.0, -0.2, 0.13])
    s = h @ h * 1e-8 + 1e-8               # innovation variance
    assert not kf.gated_update(h, 1e-8, 5.01 * np.sqrt(s), 25.0)
    assert np.array_equal(kf.x, np.zeros(N_STATES))
    assert kf.gated_update(h, 1e-8, 4.99 * np.sqrt(s), 25.0)
    assert kf.x[0] > 0.0


def test_predict_reuses_its_matrices_for_a_steady_rate_and_ignores_non_positive_steps():
    kf = PlaneFilter(*constant_acceleration([1.0] * 3))
    kf.reset(np.zeros(N_STATES), np.eye(N_STATES))
    kf.predict(0.0)
    kf.predict(-0.1)
    assert np.array_equal(kf.P, np.eye(N_STATES))
    for _ in range(10):
        kf.predict(0.005)
    assert len(kf._cache) == 1
