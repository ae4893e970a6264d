"""A rig kind: what it asks of the rig file (:class:`hil.config.rig_kinds.RigKindSchema`) and how
its driver is built (:meth:`RigKind.build`). The object behind each ``hil.rigs`` entry point."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

if TYPE_CHECKING:
    from hil.config.faults import FaultPlan
    from hil.config.rigfile import RigFile
    from hil.rig.interface import Rig


@runtime_checkable
class RigKind(Protocol):
    """A registered rig kind (see :mod:`hil.config.rig_kinds` for the declarations)."""

    name: str
    summary: str
    requires: tuple[str, ...]
    refuses: tuple[str, ...]
    faults: frozenset[str]
    hardware: bool
    dask: bool
    templates: tuple[str, ...]

    def check(self, spec: RigFile) -> str | None: ...

    def build(
        self,
        spec: RigFile,
        base_motion: Any,
        seed: int,
        faults: FaultPlan | None,
        loop_start_s: float,
        realtime: bool,
    ) -> Rig:
        """Its driver for ``spec`` (``base_motion``, ``seed``, ``faults`` for a software plant;
        a hardware rig uses what applies to it)."""
        ...


class RigKindBase:
    """Defaults a rig kind overrides: no tables required or refused, no faults, not hardware,
    Dask allowed, no templates, no rules of its own."""

    name = ""
    summary = ""
    requires: tuple[str, ...] = ()
    refuses: tuple[str, ...] = ()
    faults: frozenset[str] = frozenset()
    hardware = False
    dask = True
    templates: tuple[str, ...] = ()

    def check(self, spec: RigFile) -> str | None:
        return None
