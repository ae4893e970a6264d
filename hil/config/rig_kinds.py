"""Rig kinds as the rig file sees them: what each kind requires of the file.

The object behind each ``hil.rigs`` entry point (:class:`hil.rig.kind.RigKind`, defined with its
driver under ``drivers/`` or in a plug-in package) declares the rig-file tables it needs and
refuses, its own rules, the faults it can inject, whether it is hardware (a campaign's runs one
at a time, confirmed first), whether a Dask worker may run it, and the shipped rig files
``hil rig new`` starts one from. The rig file, the fault plans, the campaign and the CLI ask the
kind; none of them compares kind names.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol, runtime_checkable

from hil.config.registry import RIG_GROUP, Registry

if TYPE_CHECKING:
    from hil.config.rigfile import RigFile


@runtime_checkable
class RigKindSchema(Protocol):
    """What the rig file, fault plans, campaigns and ``hil rig new`` ask of a rig kind."""

    name: str
    summary: str
    requires: tuple[str, ...]  # rig-file tables it needs ("plant", "serial", ...)
    refuses: tuple[str, ...]  # tables it takes none of
    faults: frozenset[str]  # the fault kinds it can inject (hil.config.faults)
    hardware: bool  # real hardware: a campaign runs it one run at a time, after a confirmation
    dask: bool  # a Dask worker may run it (no device of this machine's)
    templates: tuple[str, ...]  # shipped rig files (profiles/rigs/NAME.toml) of this kind

    def check(self, spec: RigFile) -> str | None:
        """Its own rules on a rig file that has its tables: None, or the problem in one line."""
        ...


def _not_a_kind(kind: object) -> str | None:
    if not isinstance(kind, RigKindSchema):
        return "not a rig kind (needs name, requires, refuses, faults, hardware, dask, templates, check)"
    return None


RIG_KINDS: Registry[RigKindSchema] = Registry(RIG_GROUP, "rig kind", _not_a_kind)
"""Every rig kind, by the rig file's ``kind`` (``simulated``, ``bench``, ``bench-sim``)."""


def rig_kind(name: str) -> RigKindSchema:
    return RIG_KINDS.get(name)


def rig_templates() -> dict[str, str]:
    """{template name: its rig kind} of every registered kind's shipped rig files."""
    return {t: name for name, kind in RIG_KINDS.items() for t in kind.templates}
