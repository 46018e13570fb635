"""Optional numba JIT for the physics kernels (plain-Python fallback without numba).

The car's step kernel is written as scalar loops over cars and wheels so that numba compiles
it to machine code (about 1-2 us per car-step) and the same source still runs, slowly, as
ordinary Python when numba is missing or ``NUMBA_DISABLE_JIT=1`` is set.  Compiled code is
cached on disk (``cache=True``), so only the first run after an edit pays the compile time.

numba checks a cached kernel against its own source file only, not against the functions of
other modules compiled into it: after an edit of ``car_kernel.py``, ``car_playback.play`` would
load machine code built from the old kernel.  So on import this module drops the package's
cached kernels when its sources are not those they were built from (a hash of every ``.py``
file, kept in ``pmeds_ros/__pycache__/numba-sources.sha1``), unless ``NUMBA_CACHE_DIR`` names a
cache of the user's.  The cache stays beside the sources (numba's own place): the nodes import
the package through colcon's ``build/`` symlink and the tools from the checkout, one cache.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any, Callable

try:
    import numba as _numba
    from numba import prange
except ImportError:   # pragma: no cover - numba is an optional dependency
    _numba = None
    prange = range

PACKAGE = Path(__file__).resolve().parent
#: Where the hash of the sources the cached kernels were built from is kept.
SOURCES_STAMP = PACKAGE / '__pycache__' / 'numba-sources.sha1'


def sources_digest() -> str:
    """Return a hash of the package's Python sources (paths and contents)."""
    digest = hashlib.sha1()
    for path in sorted(PACKAGE.rglob('*.py')):
        digest.update(str(path.relative_to(PACKAGE)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def drop_stale_caches() -> bool:
    """Delete the package's cached kernels if the sources changed since; return whether."""
    if _numba is None or os.environ.get('NUMBA_CACHE_DIR'):
        return False
    digest = sources_digest()
    try:
        if SOURCES_STAMP.read_text() == digest:
            return False
    except OSError:
        pass
    try:
        for cached in PACKAGE.rglob('__pycache__/*.nb[ic]'):
            cached.unlink(missing_ok=True)
        SOURCES_STAMP.parent.mkdir(exist_ok=True)
        fresh = SOURCES_STAMP.with_name(f'{SOURCES_STAMP.name}.{os.getpid()}')
        fresh.write_text(digest)
        fresh.replace(SOURCES_STAMP)
    except OSError:
        return False        # a read-only install: numba keeps a cache of its own elsewhere
    return True


drop_stale_caches()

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
