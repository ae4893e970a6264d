"""Where the shipped data files are, and where commands write their outputs by default."""

from __future__ import annotations

import os
from pathlib import Path


def profiles_dir(start: Path | None = None) -> Path:
    """The shipped ``profiles/`` folder: $HIL_PROFILES, ./profiles, or the source checkout's."""
    env = os.environ.get("HIL_PROFILES")
    if env:
        return Path(env)
    cwd = Path.cwd() / "profiles"
    if (cwd / "rigs").is_dir():
        return cwd
    return Path(__file__).resolve().parents[2] / "profiles"  # hil/config/paths.py -> root


def runs_dir() -> Path:
    """Where commands write their outputs by default (logs, campaign folders, plots): $HIL_RUNS,
    else ``./runs``."""
    env = os.environ.get("HIL_RUNS")
    return Path(env) if env else Path("runs")
