"""The one place that builds a rig from a rig file.

Drivers register under the ``hil.rigs`` entry-point group by rig kind (pyproject.toml), so this
package never imports :mod:`drivers` (dependencies point one way, drivers -> hil).
"""

from __future__ import annotations

from importlib.metadata import entry_points

from typing import TYPE_CHECKING

from hil.errors import NoDriverError

__all__ = ["NoDriverError", "available_kinds", "build_rig"]

if TYPE_CHECKING:  # only the types: the rig layer sits below the file loaders
    from hil.config.rigfile import LoadedRig
    from hil.rig.interface import Rig


def available_kinds() -> list[str]:
    return sorted(ep.name for ep in entry_points(group="hil.rigs"))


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
    kind = rig.spec.kind
    for ep in entry_points(group="hil.rigs"):
        if ep.name == kind:
            return ep.load()(rig.spec, base_motion, seed, faults, loop_start_s, realtime=realtime)
    raise NoDriverError(
        f"{rig.path}: field `kind` = {kind!r}: no driver installed for this rig kind "
        f"(installed: {', '.join(available_kinds()) or 'none'})"
    )
