"""The errors a command turns into its exit code, in one light module (no numpy, no numba: the
CLI catches them without importing the layers that raise them).

:class:`ConfigError` is the one error every layer may raise for input it cannot use (a data
file, a log, a results file): it names the file and each problem, exit 2. A top-level module
because the lowest layers (the MCAP reader in :mod:`hil.record`) raise it as well as the file
loaders of :mod:`hil.config`, which sit above them. The others are raised where their modules
say (re-exported there).
"""

from __future__ import annotations

from pathlib import Path


class ConfigError(ValueError):
    """A data file that cannot be used. ``str()`` is the full, multi-line operator message."""

    def __init__(self, path: Path | str, problems: list[str]) -> None:
        self.path = str(path)
        self.problems = problems
        super().__init__("\n".join(f"{self.path}: {p}" for p in problems))


class RunSetupError(ValueError):
    """The run cannot start as asked (log path, telemetry port): nothing was built or armed."""


class EnvelopeExceeded(ValueError):
    """A profile beyond the motion platform's envelope (:mod:`hil.profiles.envelope`)."""

    def __init__(self, profile: str, violations: list[str]) -> None:
        self.violations = violations
        super().__init__(
            f"profile {profile!r} exceeds the motion platform's envelope: "
            + "; ".join(violations)
            + " (run anyway with --allow-envelope)"
        )


class NoDriverError(RuntimeError):
    """No rig driver is installed for a rig file's kind (:mod:`hil.rig.factory`)."""


class LoopFault(RuntimeError):
    """The loop stopped before its last tick; ``reason`` is the one-line explanation,
    ``by_operator`` whether the operator asked for it (a signal, Ctrl-C, a remote abort): a stop,
    not a fault of the rig."""

    def __init__(self, reason: str, tick: int, by_operator: bool = False) -> None:
        super().__init__(f"run stopped at tick {tick}: {reason}")
        self.reason = reason
        self.tick = tick
        self.by_operator = by_operator

    def __reduce__(self):  # picklable, so a worker process (or a Dask/Ray worker) can return it
        return (type(self), (self.reason, self.tick, self.by_operator))
