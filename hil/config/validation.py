"""Loading TOML data files into validated models, with errors that name file, field, value and range.

Validation is pydantic's; this module only turns its errors into one operator-readable message
per problem: ``FILE: field `a.b` = VALUE: what is wrong (allowed: RANGE)``.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any, TypeVar

import annotated_types
import pydantic

from hil.errors import ConfigError

__all__ = [
    "ConfigError",
    "describe_errors",
    "load_model",
    "read_text_file",
    "read_toml",
    "validate",
]

M = TypeVar("M", bound=pydantic.BaseModel)


MAX_FILE_BYTES = 4 * 2**20
"""The largest rig, profile, campaign or fault file read (the shipped ones are under 10 KB)."""


def read_text_file(path: Path | str, max_bytes: int = MAX_FILE_BYTES, what: str = "file") -> str:
    """The UTF-8 text of a regular file of at most ``max_bytes``, or a ConfigError saying why
    not (missing, a folder, a device or pipe, too large, unreadable, not UTF-8 text)."""
    p = Path(path)
    try:
        if not p.exists():
            raise ConfigError(p, [f"{what} not found"])
        if p.is_dir():
            raise ConfigError(p, [f"is a folder (allowed: a {what})"])
        if not p.is_file():
            raise ConfigError(
                p, [f"is not a regular file (allowed: a {what}, not a device or pipe)"]
            )
        size = p.stat().st_size
        if size > max_bytes:
            raise ConfigError(p, [f"{size} bytes (allowed: a {what} of at most {max_bytes})"])
        with p.open("rb") as fh:
            data = fh.read(max_bytes + 1)
    except OSError as exc:
        raise ConfigError(p, [f"cannot read: {exc.strerror or exc}"]) from None
    if len(data) > max_bytes:
        raise ConfigError(
            p, [f"more than {max_bytes} bytes (allowed: a {what} of at most {max_bytes})"]
        )
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(
            p, [f"not UTF-8 text (byte {exc.start}: {exc.reason}); allowed: a UTF-8 text file"]
        ) from None


def read_toml(path: Path | str) -> dict[str, Any]:
    p = Path(path)
    text = read_text_file(p, what="TOML file")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(p, [f"not valid TOML: {exc}"]) from None
    except RecursionError:
        raise ConfigError(p, ["not usable TOML: nested too deeply"]) from None


def validate(model: type[M], data: dict[str, Any], path: Path | str) -> M:
    try:
        return model.model_validate(data)
    except pydantic.ValidationError as exc:
        raise ConfigError(path, describe_errors(model, exc)) from None
    except RecursionError:
        raise ConfigError(path, ["nested too deeply to validate"]) from None


def describe_errors(model: type[pydantic.BaseModel], exc: pydantic.ValidationError) -> list[str]:
    """One operator-readable line per problem of a validation error (at most 50)."""
    return [_describe(model, dict(err)) for err in exc.errors()[:50]]


def load_model(model: type[M], path: Path | str) -> M:
    return validate(model, read_toml(path), path)


def _describe(model: type[pydantic.BaseModel], err: dict[str, Any]) -> str:
    loc = [str(part) for part in err["loc"]]
    field = ".".join(loc) if loc else "(top level)"
    error_type = err["type"]
    value = err.get("input")
    if error_type == "extra_forbidden":
        parent = _field_model(model, err["loc"][:-1])
        allowed = ", ".join(sorted(parent.model_fields)) if parent else "see the documentation"
        return f"field `{field}`: unknown key (allowed keys: {allowed})"
    if error_type == "missing":
        return f"field `{field}`: missing (required)"
    if error_type == "value_error" and isinstance(value, dict):  # a cross-field rule of a table
        msg = err["msg"].removeprefix("Value error, ")
        return f"{msg}" if not loc else f"table `{field}`: {msg}"
    allowed = _allowed_range(model, err["loc"])
    shown = _show(value)
    text = f"field `{field}` = {shown}: {err['msg'].removeprefix('Value error, ')}"
    if allowed:
        text += f" (allowed: {allowed})"
    return text


def _show(value: Any) -> str:
    if isinstance(value, list):
        return f"a list of {len(value)} entries"
    if isinstance(value, dict):
        return "a table"
    return repr(value)


def _field_model(model: type[pydantic.BaseModel], loc: tuple) -> type[pydantic.BaseModel] | None:
    """The model class reached by following ``loc`` (list indices and discriminator tags skipped)."""
    current: Any = model
    for part in loc:
        if not (isinstance(current, type) and issubclass(current, pydantic.BaseModel)):
            return None
        if isinstance(part, int):
            continue
        info = current.model_fields.get(part)
        if info is None:
            continue  # a union tag such as 'simulated' in the error location
        current = _resolved(_unwrap(info.annotation))
    if isinstance(current, type) and issubclass(current, pydantic.BaseModel):
        return current
    return None


def _resolved(model: Any) -> Any:
    """A table whose fields are built at validation time (``[controllers]``: the registered
    kinds') as its built model (its ``schema_model()``)."""
    hook = getattr(model, "schema_model", None)
    return hook() if callable(hook) else model


def _unwrap(annotation: Any) -> Any:
    """list[X] / dict[str, X] / X | None -> X, for walking the model tree."""
    args = getattr(annotation, "__args__", None)
    if args:
        for arg in reversed(args):
            if isinstance(arg, type) and issubclass(arg, pydantic.BaseModel):
                return arg
    return annotation


def _allowed_range(model: type[pydantic.BaseModel], loc: tuple) -> str:
    """Human-readable constraints of the field at ``loc`` (bounds, lengths, choices)."""
    if not loc:
        return ""
    parent = _field_model(model, tuple(p for p in loc[:-1]))
    if parent is None:
        return ""
    name = loc[-1]
    if isinstance(name, int):  # an entry of a list field: use the list's item constraints
        name = next((p for p in reversed(loc[:-1]) if isinstance(p, str)), None)
        parent = _field_model(model, tuple(loc[: max(i for i, p in enumerate(loc) if p == name)]))
        if parent is None:
            return ""
    info = parent.model_fields.get(name) if isinstance(name, str) else None
    if info is None:
        return ""
    parts: list[str] = []
    lo: str | None = None
    hi: str | None = None
    lengths: dict[str, Any] = {
        type(m).__name__: m
        for m in info.metadata
        if isinstance(m, (annotated_types.MinLen, annotated_types.MaxLen))
    }
    if (
        "MinLen" in lengths
        and "MaxLen" in lengths
        and lengths["MinLen"].min_length == lengths["MaxLen"].max_length
    ):
        parts.append(f"exactly {lengths['MinLen'].min_length} entries")
        lengths = {}
    for meta in info.metadata:
        if isinstance(meta, annotated_types.Gt):
            lo = f"> {meta.gt}"
        elif isinstance(meta, annotated_types.Ge):
            lo = f">= {meta.ge}"
        elif isinstance(meta, annotated_types.Lt):
            hi = f"< {meta.lt}"
        elif isinstance(meta, annotated_types.Le):
            hi = f"<= {meta.le}"
        elif isinstance(meta, annotated_types.MinLen) and lengths:
            parts.append(f"at least {meta.min_length} entries")
        elif isinstance(meta, annotated_types.MaxLen) and lengths:
            parts.append(f"at most {meta.max_length} entries")
    if lo and hi:
        parts.insert(0, f"{lo} and {hi}")
    elif lo or hi:
        parts.insert(0, lo or hi or "")
    choices = getattr(info.annotation, "__args__", None)
    if getattr(info.annotation, "__origin__", None) is not None and str(info.annotation).startswith(
        "typing.Literal"
    ):
        parts.append("one of " + ", ".join(repr(c) for c in choices or ()))
    if info.description:
        parts.append(info.description)
    return "; ".join(parts)
