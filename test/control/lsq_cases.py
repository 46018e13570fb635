"""Random bounded least-squares problems for the allocation tests."""

import numpy as np


def random_bounded_lsq(seed):
    """Return a random bounded least-squares problem ``(a, b, lo, hi)`` of four unknowns.

    Badly scaled columns, some bounds fixing their unknown (``lo == hi``): the cases an
    active-set solver gets wrong first.
    """
    rng = np.random.default_rng(seed)
    m = int(rng.integers(4, 10))
    a = rng.normal(size=(m, 4)) * rng.choice([1e-2, 1.0, 100.0], size=4)
    b = rng.normal(size=m) * rng.choice([0.1, 10.0])
    lo = rng.normal(size=4) - rng.random(4) * 2.0
    hi = lo + rng.random(4) * 3.0 * rng.choice([0.0, 1.0], size=4)
    return a, b, lo, hi
