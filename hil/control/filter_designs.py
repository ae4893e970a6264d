"""Filter designs remembered across processes: a controller's filters (the load torque
estimator's Butterworth, the binomial Q filters, the resonance notches) are designed by
``scipy.signal`` once per machine, not once per process.

Importing ``scipy.signal`` costs ~1.4 s here (it imports ``scipy.stats`` and parses docstrings
for its array-API decorators); a campaign's worker paid it at its first run of a filtered
controller, a ``hil run`` every time. A design is a pure function of its arguments and of
scipy's version, so its second-order sections are kept in a JSON file under the user's cache
folder (floats written exactly, by their shortest repr) and read back bit for bit. A folder that
cannot be written only means the design is computed again next time.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from importlib.metadata import version
from pathlib import Path

import numpy as np

_MEMORY: dict[str, list] = {}
_LOADED = False


def _file() -> Path:
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "hil"
    return base / f"filter-designs-scipy-{version('scipy')}.json"


def _load() -> None:
    global _LOADED
    _LOADED = True
    try:
        data = json.loads(_file().read_text())
    except (OSError, ValueError):
        return
    if isinstance(data, dict):
        _MEMORY.update({k: v for k, v in data.items() if isinstance(v, list)})


def _save() -> None:
    path = _file()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(_MEMORY, sort_keys=True))
        os.replace(tmp, path)  # whole or not at all: a reader never sees half a file
    except OSError:
        pass


def remembered(name: str, args: tuple, design: Callable[[], np.ndarray]) -> np.ndarray:
    """``design()`` (second-order sections), or the sections it gave for ``name`` and ``args``
    before, on this machine, with this scipy."""
    if not _LOADED:
        _load()
    key = f"{name}{tuple(repr(float(a)) if isinstance(a, float) else a for a in args)}"
    got = _MEMORY.get(key)
    if got is not None:
        return np.array(got, dtype=float).reshape(-1, 6)
    sos = np.asarray(design(), dtype=float)
    _MEMORY[key] = sos.tolist()
    _save()
    return sos
