"""The fixed-step integrator against scipy's solve_ivp on the same derivatives.

The motor controllers are discrete (one VESC cycle per step, test_motor.py); here the wheels
follow their commands continuously (the ``followed`` mode of CAN in the loop), so the reference
integrates the same equations.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pmeds_ros.conventions import hover_rpm
from pmeds_ros.params import load_params_file
from pmeds_ros.physics import car_kernel as k
from pmeds_ros.physics.car import CarSim

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / 'config' / 'prototype.yaml'
COMMAND = [-3500.0, -3500.0, 3000.0, 3500.0]   # accelerate and turn while the heave rings


def kicked_hover():
    sim = CarSim(load_params_file(CONFIG))
    sim.reset(wheel_rpm=hover_rpm(3500.0))
    sim.x[0, k.S_POS + 2] += 5e-4
    sim.x[0, k.S_CMD:k.S_CMD + 4] = COMMAND
    for wheel in range(4):
        sim.set_motor_fault(wheel, 'followed')
    return sim


def test_semi_implicit_euler_at_1khz_tracks_a_tight_reference():
    sim = kicked_hover()
    x0 = sim.x[0].copy()
    out = np.zeros((1, k.N_OUTPUT))
    ds = np.zeros((1, k.N_STATE))

    def rhs(_t, y):
        k.evaluate(y.reshape(1, -1), sim.inputs, sim.params, sim.force_map.table, out, ds)
        return ds[0].copy()

    ref = solve_ivp(rhs, (0.0, 1.0), x0, method='DOP853', rtol=1e-9, atol=1e-12,
                    t_eval=np.arange(1, 11) * 0.1)
    ours = []
    for _ in range(10):
        sim.step(0.001, None, n_steps=100)
        ours.append(sim.x[0].copy())
    ours = np.array(ours)
    ref_y = ref.y.T
    heave_err = np.max(np.abs(ours[:, k.S_POS + 2] - ref_y[:, k.S_POS + 2]))
    assert heave_err < 0.05 * 5e-4                       # 5 % of the kick
    x_err = np.max(np.abs(ours[:, k.S_POS] - ref_y[:, k.S_POS]))
    assert x_err < 0.01 * abs(ref_y[-1, k.S_POS])        # 1 % of the distance run
    yaw_ref = 2 * np.arctan2(ref_y[-1, k.S_QUAT + 3], ref_y[-1, k.S_QUAT])
    assert sim.state.yaw == pytest.approx(yaw_ref, rel=0.01)
    np.testing.assert_allclose(ours[:, k.S_WHEEL:k.S_WHEEL + 4],
                               ref_y[:, k.S_WHEEL:k.S_WHEEL + 4], rtol=1e-3)


def test_plain_python_fallback_gives_the_compiled_result():
    script = (
        'import json, sys\n'
        f'sys.path.insert(0, {str(ROOT)!r})\n'
        'from pmeds_ros.params import load_params_file\n'
        'from pmeds_ros.physics.car import CarSim\n'
        f'sim = CarSim(load_params_file({str(CONFIG)!r}))\n'
        f'sim.step(0.001, {COMMAND!r}, n_steps=60)\n'
        'print(json.dumps(sim.x[0].tolist()))\n')
    env = {**os.environ, 'NUMBA_DISABLE_JIT': '1'}
    result = subprocess.run([sys.executable, '-c', script], env=env, capture_output=True,
                            text=True, timeout=120, check=True)
    interpreted = np.array(json.loads(result.stdout))
    sim = CarSim(load_params_file(CONFIG))
    sim.step(0.001, COMMAND, n_steps=60)
    np.testing.assert_allclose(interpreted, sim.x[0], rtol=1e-9, atol=1e-12)
