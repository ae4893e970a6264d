"""Building a controller from a rig file: ``make_controller(name, axis, spec, dt)`` asks the
registered kind (:mod:`hil.control.kind`); every gain is computed by the kind's module from the
rig file's parameters and weights. The filter every acceleration feedback may take, the notch at
a structural resonance, is here.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from hil.config.controllers import missing_table
from hil.control.filter_sections import notch
from hil.control.kind import Controller, controller_kind

if TYPE_CHECKING:
    from hil.config.rigfile import RigFile


def accel_notch(hz: float, q: float, dt: float):
    """A notch on the acceleration feedback at a structural resonance (None when hz = 0)."""
    if hz <= 0:
        return None

    return notch(hz, q, 1.0 / dt)


def make_controller(name: str, axis: str, spec: RigFile, dt: float) -> Controller:
    """A per-axis controller of the registered kind ``name``, from the rig file, at ``dt``."""
    kind = controller_kind(name)
    why = missing_table(spec, name)
    if why:
        raise ValueError(why)
    return kind.build(spec, axis, dt)
