"""numba tooling shared by every compiled module: the one decorator and the disk-cache
housekeeping.

Nothing is compiled at import: each kernel compiles on its first call and is cached on
disk (``cache=True``: next to its source file, else in the user's cache directory; where
neither is writable, it compiles in memory, once per process).
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Iterable
from pathlib import Path
from types import ModuleType
from typing import Any, Literal

import numba


def jit(function: Callable[..., Any], inline: Literal["always", "never"] = "never") -> Any:
    """``numba.njit`` with the disk cache where a cache directory is writable, IEEE
    arithmetic (``error_model="numpy"``: inf and nan as in numpy, no ZeroDivisionError
    checks) and no fast-math.

    numba looks for a cache directory next to the source file, then in the user's cache
    directory, and raises at decoration when it finds none (a read-only install without a
    writable home): then the kernel compiles in memory, once per process.
    """
    try:
        return numba.njit(function, cache=True, fastmath=False, error_model="numpy", inline=inline)
    except RuntimeError as error:
        if "cannot cache" not in str(error):
            raise
        return numba.njit(function, cache=False, fastmath=False, error_model="numpy", inline=inline)


def inlined(function: Callable[..., Any]) -> Any:
    """:func:`jit`, inlined into its callers (otherwise numba compiles a call, which
    passes every array as a dozen arguments, in the innermost loops)."""
    return jit(function, inline="always")


def drop_stale_cache(module_file: str, dispatcher: Any, dependencies: Iterable[ModuleType]) -> None:
    """Delete the disk cache of the kernels of ``module_file`` when the source of a
    module they call into or take constants from (``dependencies``) has changed since it
    was written.

    numba invalidates a cached kernel when its own file changes, not when a kernel it
    calls from another file does (that one's machine code is inside the cached kernel),
    nor when a constant it imports changes. A digest of the dependencies' sources (and
    numba's version) is kept beside the cache, as ``<module>.dependencies``; on a
    mismatch the module's ``.nbi`` / ``.nbc`` files go and the kernels compile afresh.
    ``dispatcher`` is any of the module's kernels (it names the cache folder). Nothing
    happens where there is no disk cache.
    """
    cache = getattr(dispatcher, "_cache", None)
    folder = getattr(cache, "_cache_path", None)
    if not folder:
        return
    digest = hashlib.sha256(numba.__version__.encode())
    for module in dependencies:
        if module.__file__ is not None:  # a built-in module has no source to hash
            digest.update(Path(module.__file__).read_bytes())
    stem = Path(module_file).stem
    record = Path(folder) / f"{stem}.dependencies"
    try:
        if record.exists() and record.read_text() == digest.hexdigest():
            return
        for path in Path(folder).glob(f"{stem}.*"):
            if path.suffix in (".nbi", ".nbc"):
                path.unlink()
        record.write_text(digest.hexdigest())
    except OSError:  # a read-only cache folder: numba does not write there either
        return
