"""Physics speed: one car against real time and against solve_ivp, and a batch of 1000 cars.

Run ``.venv/bin/python bench/bench_physics.py [--config config/prototype.yaml]``.  It prints:

1. one car at the physics rate (1 kHz), one ``step()`` call per step as the physics_sim node
   makes them, in chunks of 10 steps, and a whole schedule in one ``play()`` call: simulated
   seconds per wall second (goal >= 200);
2. the same model under ``scipy.integrate.solve_ivp`` (RK45, same compiled derivatives) at the
   loosest tolerance that is as accurate as our 1 kHz semi-implicit Euler against a DOP853
   reference, and the wall-time ratio (goal: ours >= 5x faster).  The motor controllers are
   discrete (one VESC cycle per step), which no ODE solver integrates, so here the wheels
   follow their commands continuously (the ``followed`` mode of CAN in the loop);
3. 1000 cars stepped together: car-steps per second (goal >= 1e6);
4. the force map's relative error against the EDW model and the JIT start-up time.

Each timing is the best of ``REPEATS`` runs (as timeit does): other processes only ever make
a run slower, so the minimum is the machine's speed.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from pmeds_ros.conventions import hover_rpm
from pmeds_ros.edw.forcemap import map_error
from pmeds_ros.paper.schedules import get_schedule
from pmeds_ros.params import load_params_file
from pmeds_ros.physics import car_kernel as k
from pmeds_ros.physics.car import CarBatch, CarSim

ROOT = Path(__file__).resolve().parents[1]
SPAN_S = 2.0
REPEATS = 5


def best_wall(run) -> float:
    """Return the shortest wall time of ``REPEATS`` calls of ``run()`` (s)."""
    walls = []
    for _ in range(REPEATS):
        start = time.perf_counter()
        run()
        walls.append(time.perf_counter() - start)
    return min(walls)


COMMAND = [-3500.0, -3500.0, 3000.0, 3500.0]


def single_car(values: dict, chunk: int) -> float:
    """Return simulated s per wall s flying schedule 4.2 (commands changing every step)."""
    sim = CarSim(values)
    dt = sim.dt_s
    commands = get_schedule('4.2').rpm(np.arange(0.0, 17.0, dt * chunk))
    sim.step(dt, commands[0], n_steps=chunk)   # warm

    def run() -> None:
        sim.reset()
        for c in commands:
            sim.step(dt, c, n_steps=chunk)
    return len(commands) * chunk * dt / best_wall(run)


def kicked(values: dict) -> CarSim:
    """Return a car in hover at 3500 rpm, heave kicked 0.5 mm, rear wheels commanded apart."""
    sim = CarSim(values)
    sim.reset(wheel_rpm=hover_rpm(3500.0))
    sim.x[0, k.S_POS + 2] += 5e-4
    sim.x[0, k.S_CMD:k.S_CMD + 4] = COMMAND
    return _followed(sim)


def spin_up(values: dict) -> CarSim:
    """Return a car at rest on its auxiliary wheels, wheels commanded straight to drive."""
    sim = CarSim(values)
    sim.x[0, k.S_CMD:k.S_CMD + 4] = COMMAND
    return _followed(sim)


def _followed(sim: CarSim) -> CarSim:
    """Let each wheel follow its command continuously (see the module's docstring, 2.)."""
    for wheel in range(4):
        sim.set_motor_fault(wheel, 'followed')
    return sim


SCENARIOS = {
    'hover kicked 0.5 mm, rear 3000/3500 rpm': kicked,
    'spin-up from rest: aux contact, lift-off': spin_up,
}


def solve_ivp_comparison(values: dict, name: str) -> None:
    """Print our error and time against solve_ivp's at matched accuracy."""
    sim = SCENARIOS[name](values)
    x0 = sim.x[0].copy()
    out = np.zeros((1, k.N_OUTPUT))
    ds = np.zeros((1, k.N_STATE))
    calls = [0]

    def rhs(_t: float, y: np.ndarray) -> np.ndarray:
        calls[0] += 1
        k.evaluate(y.reshape(1, -1), sim.inputs, sim.params, sim.force_map.table, out, ds)
        return ds[0].copy()

    t_eval = np.linspace(0.01, SPAN_S, 200)
    ref = solve_ivp(rhs, (0.0, SPAN_S), x0, method='DOP853', rtol=1e-11, atol=1e-14,
                    t_eval=t_eval).y.T
    watch = [k.S_POS + 2, k.S_POS]          # heave (m) and forward position (m)

    def errors(y: np.ndarray) -> tuple[float, float]:
        return tuple(float(np.max(np.abs(y[:, j] - ref[:, j]))) for j in watch)

    def error(y: np.ndarray) -> float:
        return max(errors(y))

    n_sub = int(round(0.01 / sim.dt_s))
    ours = []

    def run_ours() -> None:
        ours.clear()
        sim.x[0] = x0
        for _ in t_eval:
            sim.step(sim.dt_s, None, n_steps=n_sub)
            ours.append(sim.x[0].copy())
    ours_wall = best_wall(run_ours)
    ours_err = error(np.array(ours))
    heave_err, x_err = errors(np.array(ours))
    print(f'{name}, {SPAN_S} s:')
    print(f'  ours (semi-implicit Euler, 1 kHz): error heave {heave_err * 1e6:.2f} um, '
          f'x {x_err * 1e6:.2f} um (x runs {ref[-1, k.S_POS]:.3f} m), '
          f'wall {ours_wall * 1e3:.2f} ms')
    for rtol in 10.0 ** -np.arange(2.0, 8.01, 0.25):
        calls[0] = 0

        def run_ivp(rtol: float = rtol) -> np.ndarray:
            return solve_ivp(rhs, (0.0, SPAN_S), x0, method='RK45', rtol=rtol,
                             atol=rtol * 1e-3, t_eval=t_eval).y.T
        err = error(run_ivp())
        n_calls = calls[0]
        wall = best_wall(run_ivp)
        print(f'  solve_ivp RK45 rtol={rtol:.1e}: error {err * 1e6:9.2f} um, '
              f'{n_calls:6d} rhs calls, wall {wall * 1e3:8.2f} ms')
        if err <= ours_err:
            # Paired runs see the same machine load: the median ratio is the robust figure.
            ratios = [best_wall(run_ivp) / best_wall(run_ours) for _ in range(5)]
            print(f'  solve_ivp at matched accuracy takes {np.median(ratios):.1f}x our time '
                  f'(median of paired runs, range {min(ratios):.1f}-{max(ratios):.1f}; '
                  'goal >= 5x)')
            return
    print('  solve_ivp did not reach our accuracy in the tolerances tried')


def batch(values: dict, n_cars: int = 1000, n_steps: int = 300) -> float:
    """Return car-steps per second of ``n_cars`` stepped together."""
    cars = CarBatch(values, n_cars=n_cars)
    commands = np.tile(hover_rpm(3500.0), (n_cars, 1))
    commands[:, 2] -= np.linspace(0.0, 500.0, n_cars)
    cars.step(cars.dt_s, commands, n_steps=10)
    wall = best_wall(lambda: cars.step(cars.dt_s, commands, n_steps=n_steps))
    return n_cars * n_steps / wall


def main() -> None:
    """Print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--config', type=Path, default=ROOT / 'config' / 'prototype.yaml')
    values = load_params_file(parser.parse_args().config)
    start = time.perf_counter()
    sim = CarSim(values)
    sim.step(sim.dt_s, COMMAND)
    print(f'start-up (force map + JIT, cached): {time.perf_counter() - start:.2f} s')
    print(f'force map relative error vs {sim.model.name}: '
          f'{map_error(sim.model, sim.force_map):.1e}')
    for chunk in (1, 10):
        rate = single_car(values, chunk)
        print(f'one car, {chunk:2d} step(s) per call: {rate:7.0f}x real time (goal >= 200x)')
    schedule = get_schedule('4.3')
    commands = schedule.rpm(np.arange(0.0, schedule.duration_s, sim.dt_s))
    wall = best_wall(lambda: CarSim(values).play(None, commands, record_every=10))
    print(f'one car, schedule 4.3 played in one call (recording at 100 Hz): '
          f'{schedule.duration_s / wall:7.0f}x real time')
    for name in SCENARIOS:
        solve_ivp_comparison(values, name)
    rate = batch(values)
    print(f'1000 cars together: {rate:.3g} car-steps/s (goal >= 1e6)')


if __name__ == '__main__':
    main()
