"""One registry per extensible kind (controllers, rig kinds, profile kinds).

A kind is one module plus a registration: an entry point in its package's metadata (the
built-in kinds are ``hil``'s own, in ``pyproject.toml``; a plug-in package declares its own under
the same group), or :meth:`Registry.register` in-process. The registry loads a group's entry
points the first time it is asked, so the file loaders know every kind without importing the
layers that define them (the schema sits at the bottom; the kinds import it).
"""

from __future__ import annotations

from importlib.metadata import entry_points
from typing import Callable, Generic, TypeVar

T = TypeVar("T")

CONTROLLER_GROUP = "hil.controllers"
"""The entry-point group of controller kinds (:mod:`hil.control.kind`)."""
RIG_GROUP = "hil.rigs"
"""The entry-point group of rig kinds (:mod:`hil.config.rig_kinds`, :mod:`hil.rig.kind`)."""
PROFILE_GROUP = "hil.profile_kinds"
"""The entry-point group of disturbance-profile kinds (:mod:`hil.profiles.profile`)."""


class PluginError(ValueError):
    """A registered kind that cannot be loaded, or two kinds under one name."""


class UnknownKind(ValueError):
    """A name no registered kind has; says which names there are."""


class Registry(Generic[T]):
    """Kinds by name from the entry-point group ``group`` and :meth:`register` calls.

    ``what`` names the kind in messages ("controller"); ``check`` says why an object is not a
    kind (None when it is); ``rank`` orders :meth:`names` (then by name).
    """

    def __init__(
        self,
        group: str,
        what: str,
        check: Callable[[object], str | None] | None = None,
        rank: Callable[[T], int] | None = None,
    ) -> None:
        self.group, self.what = group, what
        self._check, self._rank = check, rank
        self._kinds: dict[str, T] = {}
        self._loaded = False
        self.generation = 0  # changes whenever the set of kinds does (caches key on it)

    def register(self, name: str, kind: T) -> T:
        """Add ``kind`` under ``name`` (the same object twice is a no-op); returns it."""
        self._load()
        self._add(name, kind, f"register({name!r})")
        return kind

    def unregister(self, name: str) -> None:
        """Remove a kind registered in-process (tests; a no-op for an unknown name)."""
        if self._kinds.pop(name, None) is not None:
            self.generation += 1

    def get(self, name: str) -> T:
        """The kind called ``name``; :class:`UnknownKind` naming the registered ones."""
        self._load()
        try:
            return self._kinds[name]
        except (KeyError, TypeError):
            raise UnknownKind(
                f"{self.what} {name!r} is not registered (allowed: {', '.join(self.names())})"
            ) from None

    def names(self) -> tuple[str, ...]:
        """Every registered name, by rank, then alphabetically."""
        self._load()
        rank = self._rank
        return tuple(sorted(self._kinds, key=lambda n: (rank(self._kinds[n]) if rank else 0, n)))

    def items(self) -> list[tuple[str, T]]:
        return [(n, self._kinds[n]) for n in self.names()]

    def __contains__(self, name: object) -> bool:
        self._load()
        return isinstance(name, str) and name in self._kinds  # a file's [1, 2] is no kind

    def _load(self) -> None:
        if self._loaded:
            return
        self._loaded = True
        for ep in entry_points(group=self.group):
            try:
                kind = ep.load()
            except Exception as exc:  # a plug-in's own import error, named, not a traceback
                self._loaded = False
                raise PluginError(
                    f"{self.what} {ep.name!r} ({self.group} entry point {ep.value}) cannot be "
                    f"loaded: {type(exc).__name__}: {exc}"
                ) from exc
            self._add(ep.name, kind, f"{self.group} entry point {ep.value}")

    def _add(self, name: str, kind: T, where: str) -> None:
        known = self._kinds.get(name)
        if known is kind:
            return
        if known is not None:
            raise PluginError(f"{self.what} {name!r} ({where}) is registered twice")
        why = self._check(kind) if self._check else None
        if why:
            raise PluginError(f"{self.what} {name!r} ({where}): {why}")
        self._kinds[name] = kind
        self.generation += 1


def declared_names(group: str) -> list[str]:
    """The names an entry-point group declares, without loading one (``hil --help``)."""
    return [ep.name for ep in entry_points(group=group)]
