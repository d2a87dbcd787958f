"""numba's disk cache is dropped when a kernel's dependencies in other files change."""

from __future__ import annotations

import types
import warnings

import pytest

from rwoa._numba import drop_stale_cache, jit


def test_stale_cache_is_dropped_when_a_dependency_changes(tmp_path):
    cache = tmp_path / "cache"
    cache.mkdir()
    dispatcher = types.SimpleNamespace(_cache=types.SimpleNamespace(_cache_path=str(cache)))
    source = tmp_path / "dependency.py"
    source.write_text("x = 1\n")
    dependency = types.SimpleNamespace(__file__=str(source))

    def write_cache():
        for name in ("mod.f-3.py311.nbi", "mod.f-3.py311.1.nbc", "other.g-1.py311.nbi"):
            (cache / name).write_text("compiled")

    def names():
        return sorted(p.name for p in cache.iterdir() if p.suffix in (".nbi", ".nbc"))

    write_cache()
    drop_stale_cache("/somewhere/mod.py", dispatcher, [dependency])  # no record yet: drop
    assert names() == ["other.g-1.py311.nbi"]
    write_cache()
    drop_stale_cache("/somewhere/mod.py", dispatcher, [dependency])  # unchanged: keep
    assert names() == ["mod.f-3.py311.1.nbc", "mod.f-3.py311.nbi", "other.g-1.py311.nbi"]
    source.write_text("x = 2\n")
    drop_stale_cache("/somewhere/mod.py", dispatcher, [dependency])  # changed: drop
    assert names() == ["other.g-1.py311.nbi"]


def test_no_disk_cache_is_left_alone():
    drop_stale_cache("mod.py", object(), [])  # a dispatcher without a cache: no error


def _triple(value):
    return 3.0 * value


def test_kernels_compile_without_a_writable_cache_directory(monkeypatch):
    # numba raises at decoration where no cache directory is writable (a read-only
    # install without a writable home): rwoa._numba.jit then compiles in memory, silently
    import numba

    monkeypatch.setattr(numba.config, "CACHE_LOCATOR_CLASSES", "UserProvidedCacheLocator")
    monkeypatch.setattr(numba.config, "CACHE_DIR", "")
    with pytest.raises(RuntimeError, match="cannot cache"):
        numba.njit(cache=True)(_triple)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        kernel = jit(_triple)
        assert kernel(2.0) == 6.0
    assert type(kernel._cache).__name__ == "NullCache"
