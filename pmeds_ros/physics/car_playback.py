"""Play a whole command sequence through the compiled kernel in one call, recording states.

Stepping a schedule from Python costs ~2 us per call on top of the ~0.5 us step; playing the
rows of a precomputed command array inside the kernel removes that, so a 27 s schedule runs in
about 15 ms: fast enough for a calibration to fly the paper's schedules in its loop.
"""

from __future__ import annotations

import numpy as np

from pmeds_ros.jit import njit
from pmeds_ros.physics import car_kernel as k


@njit
def play(state: np.ndarray, inputs: np.ndarray, p: np.ndarray, table: np.ndarray,
         out: np.ndarray, dt: float, commands: np.ndarray, every: int,
         record: np.ndarray) -> None:
    """Step N cars once per row of ``commands`` (T, N, 4), recording the state every ``every``.

    ``record`` (T // every + 1, N, N_STATE) receives the state before steps 0, every, 2 every,
    ... and, in its last row, the state after the last step.
    """
    ds = np.zeros(k.N_STATE)
    n_cars = state.shape[0]
    r = 0
    for t in range(commands.shape[0]):
        if t % every == 0:
            record[r] = state
            r += 1
        for c in range(n_cars):
            for i in range(4):
                inputs[c, k.I_CMD + i] = commands[t, c, i]
            k._step_car(state[c], inputs[c], p, table, out[c], dt, 1, ds)
    record[record.shape[0] - 1] = state
