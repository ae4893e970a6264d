"""What every command shares: the exit codes, the one-line failure, the default rig file."""

from __future__ import annotations

import contextlib
import sys
from pathlib import Path

import click

from hil.errors import ConfigError


EXIT_BAD_INPUT = 2
EXIT_FAULT = 3
EXIT_STOPPED_BEFORE_ARMING = 130
RIG_COMMANDS = frozenset({"run", "campaign", "identify", "bench"})
"""Commands that drive a rig: a signal only sets the stop flag there (hil.rig.stop)."""


JSON_KEY = "hil.json"
"""The root context's ``meta`` key set when the command line holds ``--json`` (HilGroup)."""


def json_errors() -> bool:
    """Whether this command was given ``--json``: then an error is one JSON object on stdout."""
    ctx = click.get_current_context(silent=True)
    return bool(ctx is not None and ctx.find_root().meta.get(JSON_KEY))


def fail(message: str, code: int = EXIT_BAD_INPUT, **extra) -> None:
    """The one way a command ends on an error, in one place: without ``--json`` one line on
    stderr; with ``--json`` one JSON object on stdout (``{"error": ..., "exit_code": ...}``, with
    ``file`` and ``problems`` for a file that cannot be used) and nothing on stderr, so a
    script reads stdout alone, the result or the error. Then the exit code."""
    if json_errors():
        import json

        click.echo(json.dumps({"error": message, "exit_code": code} | extra, default=str))
    else:
        click.echo(message, err=True)
    sys.exit(code)


def one_line(exc: BaseException) -> str:
    text = str(exc).strip() or type(exc).__name__
    return text if len(text) < 4000 else text[:4000] + " ..."


def default_rig_path() -> Path:
    from hil.config.paths import profiles_dir

    return profiles_dir() / "rigs" / "simulated.toml"


def rig_or_exit(rig_path: Path | None):
    """The rig file (default: the simulated rig), or exit 2 with the validation message."""
    from hil.config.rigfile import load_rig

    try:
        return load_rig(rig_path or default_rig_path())
    except ConfigError as exc:
        fail(str(exc))


class Steps:
    """What :func:`working` yields: call it to mark one step done; :meth:`say` names what is
    being done now (the bar's text, e.g. the design and its evaluations so far)."""

    def __init__(self, bar=None, task=None, label: str = "") -> None:
        self._bar, self._task, self.label = bar, task, label

    def __call__(self) -> None:
        if self._bar is not None:
            self._bar.advance(self._task)

    def say(self, text: str) -> None:
        if self._bar is not None:
            self._bar.update(self._task, description=f"{self.label}: {text}")


@contextlib.contextmanager
def working(label: str, total: int | None = None):
    """Progress on stderr for a command that works for seconds: on a terminal a spinner (a bar
    over ``total`` steps) with the elapsed time, gone when done (transient), so an error is
    still the command's one line; nothing when stderr is not a terminal. Yields a
    :class:`Steps`."""
    from rich.console import Console

    console = Console(stderr=True)
    if not console.is_terminal:  # a script or a log file: the result (or the one line) alone
        yield Steps()
        return
    from rich import progress as rp

    columns = [rp.SpinnerColumn(), rp.TextColumn("{task.description}")]
    if total:
        columns += [rp.BarColumn(), rp.MofNCompleteColumn()]
    columns.append(rp.TimeElapsedColumn())
    with rp.Progress(*columns, console=console, transient=True) as bar:
        task = bar.add_task(label, total=total)
        yield Steps(bar, task, label)
