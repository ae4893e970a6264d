"""The options several commands share, declared once (names, types, ranges and defaults)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Iterable

import click

AXES = ("az", "el")
FILE = click.Path(dir_okay=False, path_type=Path)
FOLDER = click.Path(file_okay=False, path_type=Path)
EXISTING_FILE = click.Path(dir_okay=False, exists=True, path_type=Path)


class FiniteRange(click.FloatRange):
    """A float range that refuses NaN (which every comparison lets through) and infinities."""

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        import math

        out = super().convert(value, param, ctx)
        if not math.isfinite(out):
            self.fail(f"{value!r} is not a finite number", param, ctx)
        return out


def rig(help: str = "Rig file (default: profiles/rigs/simulated.toml).") -> Any:
    return click.option("--rig", "rig_path", type=FILE, default=None, help=help)


def axis(required: bool = True, help: str = "Axis under test.") -> Any:
    return click.option("--axis", type=click.Choice(AXES), required=required, help=help)


def seed() -> Any:
    return click.option(
        "--seed", type=int, default=1, show_default=True, help="Seed of the software plant."
    )


def as_json(help: str = "Print the result as one JSON object.") -> Any:
    return click.option("--json", "as_json", is_flag=True, help=help)


def path(flag: str, dest: str, help: str, folder: bool = False, **kw: Any) -> Any:
    """A file (or, with ``folder``, a folder) option; ``kw`` as for :func:`click.option`."""
    kw.setdefault("default", None)
    return click.option(flag, dest, type=FOLDER if folder else FILE, help=help, **kw)


def number(
    flag: str,
    low: float,
    high: float | None,
    default: float | None,
    help: str,
    dest: str | None = None,
    low_open: bool = False,
) -> Any:
    """A number option within [low, high] (``low_open``: low itself excluded)."""
    decls = (flag, dest) if dest else (flag,)
    kind = click.IntRange if isinstance(low, int) and isinstance(default, int) else FiniteRange
    rng = kind(min=low, max=high, min_open=low_open)
    return click.option(
        *decls, type=rng, default=default, show_default=default is not None, help=help
    )


class LiveChoice(click.Choice):
    """A choice among names read when the option is parsed or its help shown (a registry's:
    a plug-in's kinds are choices too)."""

    def __init__(self, names: Callable[[], Iterable[str]], what: str) -> None:
        self._names = names
        self.name = what
        super().__init__([])

    @property  # type: ignore[override]
    def choices(self) -> list[str]:
        return list(self._names())

    @choices.setter
    def choices(self, _value) -> None:  # click.Choice's __init__ assigns it
        pass


def _controller_names() -> tuple[str, ...]:
    from hil.config.controllers import controller_names

    return controller_names()


def controller(default: str | None, help: str | None = None) -> Any:
    return click.option(
        "--controller",
        type=LiveChoice(_controller_names, "controller"),
        default=default,
        show_default=default is not None,
        help=help,
    )


def _rig_id(ctx: click.Context, param: click.Parameter, value: str | None) -> str | None:
    if value is None:
        return None
    from hil.record.telemetry import check_rig_id

    try:
        return check_rig_id(value)
    except ValueError as exc:
        raise click.BadParameter(str(exc)) from None


def rig_id(default: str | None = "gimbal", help: str | None = None) -> Any:
    """``--rig-id``: one chunk of a Zenoh key (the rig file's ``telemetry.rig_id`` rule)."""
    return click.option(
        "--rig-id",
        default=default,
        show_default=default is not None,
        help=help,
        callback=_rig_id,
    )


def zenoh_config(required: bool, help: str) -> Any:
    return click.option(
        "--config", "config_file", type=EXISTING_FILE, required=required, default=None, help=help
    )


def rig_endpoint() -> Any:
    """``--connect ENDPOINT`` and ``--config FILE``: how a client reaches a rig over Zenoh."""

    def both(f: Any) -> Any:
        f = zenoh_config(False, "A Zenoh JSON5 config file (replaces the loopback defaults).")(f)
        return click.option(
            "--connect",
            default="tcp/127.0.0.1:7447",
            show_default=True,
            help="The rig's endpoint (loopback unless --config says otherwise).",
        )(f)

    return both
