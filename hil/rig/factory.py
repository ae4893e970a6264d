"""The one place that builds a rig from a rig file.

Rig kinds register under the ``hil.rigs`` entry-point group (pyproject.toml; the registry is
:data:`hil.config.rig_kinds.RIG_KINDS`), so this package never imports :mod:`drivers`
(dependencies point one way, drivers -> hil).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from hil.config.registry import UnknownKind
from hil.config.rig_kinds import RIG_KINDS
from hil.errors import NoDriverError
from hil.rig.kind import RigKind

__all__ = ["NoDriverError", "build_rig"]

if TYPE_CHECKING:
    from hil.config.rigfile import LoadedRig
    from hil.rig.interface import Rig


def build_rig(
    rig: LoadedRig,
    base_motion,
    seed: int,
    faults=None,
    loop_start_s: float = 0.0,
    realtime: bool = False,
) -> Rig:
    """A rig of the file's kind. ``base_motion`` drives the software plant's base, ``seed`` its
    noise, ``faults`` (a :class:`hil.config.faults.FaultPlan`) what it does wrong on purpose, timed from
    ``loop_start_s``; ``realtime`` paces a software plant by the wall clock instead of virtual
    time. Hardware rigs take the same arguments and use what applies to them."""
    try:
        kind = RIG_KINDS.get(rig.spec.kind)
    except UnknownKind:
        kind = None
    if not isinstance(kind, RigKind):
        raise NoDriverError(
            f"{rig.path}: field `kind` = {rig.spec.kind!r}: no driver installed for this rig "
            f"kind (installed: {', '.join(RIG_KINDS.names()) or 'none'})"
        )
    return kind.build(rig.spec, base_motion, seed, faults, loop_start_s, realtime)
