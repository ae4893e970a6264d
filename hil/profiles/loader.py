"""Loading disturbance profiles: the kinds' registry and the profile files.

A profile file's ``kind`` picks the registered kind's model (:data:`PROFILE_KINDS`, entry points
under ``hil.profile_kinds``), which validates the whole file: its own fields, bounds and rules,
unknown keys refused, every problem naming the file and the field.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from hil.config.paths import profiles_dir
from hil.config.registry import PROFILE_GROUP, Registry
from hil.config.validation import ConfigError, read_toml, validate
from hil.profiles.profile import Profile

if TYPE_CHECKING:
    from hil.plant.model import BaseMotionArrays


def _not_a_kind(kind: object) -> str | None:
    if not (isinstance(kind, type) and issubclass(kind, Profile)):
        return "not a profile kind (a subclass of hil.profiles.profile.Profile)"
    return None


PROFILE_KINDS: Registry[type[Profile]] = Registry(PROFILE_GROUP, "profile kind", _not_a_kind)
"""Every disturbance-profile kind's model, by its ``kind`` name."""


def parse_profile(data: Any, source: Path | str = "(profile)") -> Profile:
    """A validated profile of the registered kind ``data["kind"]``; :class:`ConfigError`
    naming ``source`` and the field otherwise."""
    kinds = ", ".join(PROFILE_KINDS.names())
    kind = data.get("kind") if isinstance(data, dict) else None
    if not isinstance(kind, str) or kind not in PROFILE_KINDS:
        shown = "missing" if kind is None else f"= {kind!r}"
        raise ConfigError(source, [f"field `kind` {shown}: allowed {kinds}"])
    prof = validate(PROFILE_KINDS.get(kind), data, source)
    if isinstance(source, Path):
        prof._source = source
    return prof


def load_profile(path: Path | str) -> Profile:
    p = Path(path)
    prof = parse_profile(read_toml(p), p)
    if prof.name != p.stem:
        raise ConfigError(p, [f"field `name` = {prof.name!r}: must equal the file name {p.stem!r}"])
    return prof


def profile_files() -> list[Path]:
    return sorted((profiles_dir() / "disturbances").glob("*.toml"))


def find_profile(name_or_path: str) -> Profile:
    """A profile by name (``yaw-1hz``) from the shipped folder, or by path to a TOML file."""
    p = Path(name_or_path)
    try:
        is_path = p.suffix == ".toml" or p.exists()
    except OSError as exc:  # a name too long for the file system
        raise ConfigError(p, [f"cannot use as a profile name or path ({exc.strerror})"]) from None
    if is_path:
        return load_profile(p)
    candidate = profiles_dir() / "disturbances" / f"{name_or_path}.toml"
    if len(candidate.name) > 255 or "/" in name_or_path or not candidate.exists():
        known = ", ".join(f.stem for f in profile_files())
        raise ConfigError(candidate, [f"no profile named {name_or_path!r} (known: {known})"])
    return load_profile(candidate)


def at_rest() -> BaseMotionArrays:
    """No base motion (identification at rest)."""
    from hil.plant.model import BaseMotionArrays

    return BaseMotionArrays([])
