"""Compile the numba kernels the nodes run, into numba's on-disk cache (``scripts/setup.sh``).

A kernel is compiled the first time a process calls it and cached beside its source; on a
fresh install that first time is a node's start-up (physics_sim: the car; supervisor: the
flight allocation; gap_estimator: the Kalman filter), where it costs tens of seconds on a
small machine.  Run once after
installing: ``python -m pmeds_ros.tools.precompile [params.yaml]``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from pmeds_ros.params import load_params_file

CONFIG = Path(__file__).resolve().parents[2] / 'config' / 'prototype.yaml'


def main(argv: list[str] | None = None) -> int:
    """Build a simulated car, a supervisor and a gap estimator (compiling what they use)."""
    from pmeds_ros.jit import HAVE_NUMBA
    if not HAVE_NUMBA:
        print('precompile: numba not installed, nothing to compile (kernels run as Python)')
        return 0
    argv = sys.argv[1:] if argv is None else argv
    values = load_params_file(argv[0] if argv else CONFIG)
    start = time.monotonic()
    from pmeds_ros.physics.car import CarBatch, CarSim, PARALLEL_FROM_CARS
    from pmeds_ros.sim.snapshot import SnapshotReader
    command = [-1000.0, -1000.0, 1000.0, 1000.0]
    sim = CarSim(values)
    sim.step(None, command, 2)
    SnapshotReader(sim).read()
    sim.play(None, np.array([command] * 2))           # the tools' and calibration's playback
    CarBatch(values, n_cars=PARALLEL_FROM_CARS).step(None, command, 2)   # many cars at once
    car = time.monotonic()
    from pmeds_ros.control.supervisor import Supervisor
    Supervisor(values)        # compiles or loads the flight kernel as it is built
    flight = time.monotonic()
    from pmeds_ros.estimation.config import EstimatorConfig
    from pmeds_ros.estimation.estimator import GapEstimator
    GapEstimator(EstimatorConfig.from_params(values))   # likewise the Kalman kernels
    done = time.monotonic()
    print(f'precompile: car kernels {car - start:.1f} s, flight kernel {flight - car:.1f} s, '
          f'estimator kernels {done - flight:.1f} s (cached: later starts load them)')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
