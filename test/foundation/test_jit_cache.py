"""numba's cached kernels are dropped when the package's sources change.

numba checks a cached kernel against its own file only: a kernel that compiles in a function of
another module (car_playback.play calling car_kernel._step_car) would otherwise load machine
code of the old callee after an edit of it.  Run on a copy of a package, not on ours, so that
the suite's own caches stay warm.
"""

import pytest

from pmeds_ros import jit

pytestmark = pytest.mark.skipif(not jit.HAVE_NUMBA, reason='without numba nothing is cached')


@pytest.fixture
def package(tmp_path, monkeypatch):
    root = tmp_path / 'pkg'
    (root / 'physics' / '__pycache__').mkdir(parents=True)
    (root / 'physics' / 'kernel.py').write_text('X = 1\n')
    (root / 'physics' / 'playback.py').write_text('Y = 2\n')
    monkeypatch.setattr(jit, 'PACKAGE', root)
    monkeypatch.setattr(jit, 'SOURCES_STAMP', root / '__pycache__' / 'numba-sources.sha1')
    monkeypatch.delenv('NUMBA_CACHE_DIR', raising=False)
    return root


def _cached(root):
    cache = root / 'physics' / '__pycache__'
    files = [cache / 'playback.play-16.py311.nbi', cache / 'playback.play-16.py311.1.nbc']
    for f in files:
        f.write_bytes(b'machine code')
    return files


def test_caches_built_from_other_sources_are_dropped_and_current_ones_kept(package):
    stale = _cached(package)
    assert jit.drop_stale_caches()                      # no stamp yet: unknown sources
    assert not any(f.exists() for f in stale)
    assert jit.SOURCES_STAMP.read_text() == jit.sources_digest()
    current = _cached(package)                          # built from these sources
    assert not jit.drop_stale_caches()
    assert all(f.exists() for f in current)
    (package / 'physics' / 'kernel.py').write_text('X = 3\n')    # an edit of the callee
    assert jit.drop_stale_caches()
    assert not any(f.exists() for f in current)
    assert (package / 'physics' / 'kernel.py').exists()          # sources untouched


def test_a_cache_of_the_users_own_is_left_alone(package, monkeypatch):
    stale = _cached(package)
    monkeypatch.setenv('NUMBA_CACHE_DIR', str(package / 'elsewhere'))
    assert not jit.drop_stale_caches()
    assert all(f.exists() for f in stale)
