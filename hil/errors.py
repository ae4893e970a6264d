"""The one error every layer may raise for input it cannot use (a data file, a log, a results
file): it names the file and each problem, and every command turns it into exit 2. A top-level
module because the lowest layers (the MCAP reader in :mod:`hil.record`) raise it as well as the
file loaders of :mod:`hil.config`, which sit above them.
"""

from __future__ import annotations

from pathlib import Path


class ConfigError(ValueError):
    """A data file that cannot be used. ``str()`` is the full, multi-line operator message."""

    def __init__(self, path: Path | str, problems: list[str]) -> None:
        self.path = str(path)
        self.problems = problems
        super().__init__("\n".join(f"{self.path}: {p}" for p in problems))
