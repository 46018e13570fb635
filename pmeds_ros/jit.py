"""Optional numba JIT for the physics kernels (plain-Python fallback without numba).

The car's step kernel is written as scalar loops over cars and wheels so that numba compiles
it to machine code (about 1-2 us per car-step) and the same source still runs, slowly, as
ordinary Python when numba is missing or ``NUMBA_DISABLE_JIT=1`` is set.  Compiled code is
cached on disk (``cache=True``), so only the first run after an edit pays the compile time.
"""

from __future__ import annotations

from typing import Any, Callable

try:
    import numba as _numba
    from numba import prange
except ImportError:   # pragma: no cover - numba is an optional dependency
    _numba = None
    prange = range

#: True when the kernels run compiled.
HAVE_NUMBA = _numba is not None


def njit(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Compile ``fn`` with numba in nopython mode and disk cache, or return it unchanged.

    ``error_model='numpy'`` makes a division by zero give inf/NaN as numpy does, instead of
    raising, so that the kernels behave the same compiled and interpreted.
    """
    if _numba is None:
        return fn
    return _numba.njit(cache=True, error_model='numpy')(fn)


def jitable(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Let compiled kernels call ``fn`` (numba compiles it into them); from Python it is ``fn``.

    One law written once serves the numpy path and every kernel that needs it.
    """
    if _numba is None:
        return fn
    from numba.extending import register_jitable
    return register_jitable(fn)


def njit_parallel(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Like :func:`njit`, with ``prange`` loops spread over the CPU cores."""
    if _numba is None:
        return fn
    return _numba.njit(cache=True, error_model='numpy', parallel=True)(fn)
