"""Cached kernels that call kernels of other files, kept in step with them.

numba keys a cached kernel on its own source file only: change a kernel it calls in another
file (the plant, the sensing, a control law) and the cache goes on giving the old code, with no
error (measured: a callee's ``x + 1.0`` changed to ``x + 10.0`` left the caller's cached result
as it was). :func:`drop_if_stale` hashes the callees' sources into a stamp beside the caller's
cache and drops the caller's cached kernels when the stamp changes, so they compile again.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def drop_if_stale(dispatchers, depends: tuple[str, ...]) -> None:
    """Drop the cache files of ``dispatchers`` (numba ``cache=True`` kernels of one module)
    when the sources ``depends`` (paths from the repository root) changed since they were
    cached. Never fatal: a cache it cannot read or write is numba's to rebuild."""
    h = hashlib.sha256()
    for rel in depends:
        try:
            h.update((ROOT / rel).read_bytes())
        except OSError:
            h.update(rel.encode())
    stamp = h.hexdigest()[:16]
    try:
        cache = dispatchers[0]._cache  # numba's FunctionCache: where this module's kernels are
        folder = Path(cache._impl.locator.get_cache_path())
        prefix = Path(dispatchers[0].py_func.__code__.co_filename).stem + "."
        mark = folder / f"{prefix}depends"
        if mark.is_file() and mark.read_text() == stamp:
            return
        folder.mkdir(parents=True, exist_ok=True)
        for f in folder.glob(f"{prefix}*.nb[ic]"):
            f.unlink(missing_ok=True)
        tmp = folder / f"{prefix}depends.{os.getpid()}"
        tmp.write_text(stamp)
        os.replace(tmp, mark)
    except (AttributeError, OSError, IndexError):
        pass
