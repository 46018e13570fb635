"""Optional numba JIT for the physics kernels (plain-Python fallback without numba).

The car's step kernel is written as scalar loops over cars and wheels so that numba compiles
it to machine code (about 1-2 us per car-step) and the same source still runs, slowly, as
ordinary Python when numba is missing or ``NUMBA_DISABLE_JIT=1`` is set.  Compiled code is
cached on disk (``cache=True``), so only the first run after an edit pays the compile time.

numba checks a cached kernel against its own source file only, not against the functions of
other modules compiled into it: after an edit of ``car_kernel.py``, ``car_playback.play`` would
load machine code built from the old kernel.  So the cache lives in a directory named by a hash
of the package's sources (:func:`cache_dir`, under ``~/.cache/pmeds_ros``; the newest few are
kept), unless ``NUMBA_CACHE_DIR`` names one.
"""

from __future__ import annotations

import hashlib
import os
import shutil
from pathlib import Path
from typing import Any, Callable

try:
    import numba as _numba
    from numba import prange
except ImportError:   # pragma: no cover - numba is an optional dependency
    _numba = None
    prange = range

#: Cache directories of other source versions kept beside the present one.
KEEP_CACHES = 3


def cache_dir() -> Path:
    """Return the numba cache directory of this version of the package's sources."""
    package = Path(__file__).resolve().parent
    digest = hashlib.sha1()
    for path in sorted(package.rglob('*.py')):
        digest.update(str(path.relative_to(package)).encode())
        digest.update(path.read_bytes())
    base = Path(os.environ.get('XDG_CACHE_HOME', Path.home() / '.cache')) / 'pmeds_ros'
    return base / f'numba-{digest.hexdigest()[:16]}'


def _use_cache_dir() -> None:
    if _numba is None or os.environ.get('NUMBA_CACHE_DIR'):
        return
    try:
        here = cache_dir()
        here.mkdir(parents=True, exist_ok=True)
        os.utime(here)
        others = sorted((d for d in here.parent.glob('numba-*') if d != here),
                        key=lambda d: d.stat().st_mtime, reverse=True)
        for old in others[KEEP_CACHES:]:
            shutil.rmtree(old, ignore_errors=True)
    except OSError:
        return          # no writable cache: numba finds a place of its own
    _numba.config.CACHE_DIR = str(here)


_use_cache_dir()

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
