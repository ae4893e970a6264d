"""What every disturbance profile is, whatever its kind: :class:`Profile`.

A profile is data: motion of the platform base in 6 DOF, rotations about the axes' centre and
translations (thesis 3.5, Table 3.1: yaw for azimuth tests, pitch for elevation tests). A kind
gives its motion as sums of sines (:meth:`Profile.sines`) and/or tables of samples
(:meth:`Profile.tables`); :meth:`Profile.base_arrays` is their form for the software plant, and
on the bench the same profile drives the motion platform.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Literal, TypeVar

import numpy as np
from pydantic import Field, PrivateAttr

from hil.config.model import StrictModel
from hil.config.validation import ConfigError
from hil.units import DEG

if TYPE_CHECKING:  # the plant's modules (scipy, numba) load when a motion is built, not before
    from hil.plant.model import BaseMotionArrays

T = TypeVar("T")
MOTIONS = ("yaw", "pitch", "roll", "surge", "sway", "heave")
"""Base DOFs in the plant's order: rotations about the axes' centre, then translations."""
ROTATIONS = MOTIONS[:3]

Motion = Literal["yaw", "pitch", "roll", "surge", "sway", "heave"]

TABLE_DT = 1e-3
"""Sample interval of the tabulated kinds' tables (s); the plant interpolates linearly."""


class SineComponent(StrictModel):
    motion: Motion
    frequency_hz: Annotated[float, Field(gt=0, le=200)]
    amplitude_pp: Annotated[
        float,
        Field(gt=0, le=100, description="peak-to-peak; deg for rotations, m for translations"),
    ]
    phase_deg: Annotated[float, Field(ge=-360, le=360)] = 0.0


def unit_scale(motion: str) -> float:
    """SI per file unit of a DOF: rad per deg for rotations, 1 for translations (m)."""
    return DEG if motion in ROTATIONS else 1.0


class Profile(StrictModel):
    """The fields and the base motion every kind shares; a kind adds ``kind: Literal[...]``,
    its fields, and :meth:`sines` and/or :meth:`tables`, :meth:`motions` and :meth:`summary`."""

    name: Annotated[str, Field(min_length=1)]
    kind: str
    description: str = ""
    _source: Path | None = PrivateAttr(default=None)

    def sines(self) -> list[SineComponent]:
        """The sine components of its motion (none by default)."""
        return []

    def tables(self) -> dict[str, np.ndarray]:
        """{motion: (3, N) SI value/rate/acceleration every TABLE_DT} (none by default)."""
        return {}

    def motions(self) -> list[str]:
        """The DOFs it moves, in :data:`MOTIONS` order."""
        raise NotImplementedError

    def summary(self) -> dict:
        """Name, kind, motion(s), frequency and peak-to-peak amplitude (None where the kind has
        none) in the motion's unit (``hil profiles``)."""
        motions = self.motions()
        return {
            "name": self.name,
            "kind": self.kind,
            "motion": "+".join(motions),
            "frequency_hz": None,
            "amplitude_pp": None,
            "amplitude_unit": "deg" if motions[0] in ROTATIONS else "m",
        }

    def base_arrays(self) -> BaseMotionArrays:
        """The profile in SI for the software plant (rad for rotations, m for translations)."""
        from hil.plant.model import BaseMotionArrays

        comps = []
        for c in self.sines():
            dof = MOTIONS.index(c.motion)
            scale = DEG if dof < 3 else 1.0
            comps.append(
                (dof, 0.5 * c.amplitude_pp * scale, 2 * math.pi * c.frequency_hz, c.phase_deg * DEG)
            )
        tables = self.tables()
        if not tables:
            return BaseMotionArrays(comps)
        n = max(v.shape[1] for v in tables.values())
        table = np.zeros((3, 6, n))
        for motion, v in tables.items():
            d = MOTIONS.index(motion)
            table[:, d, : v.shape[1]] = v
            table[0, d, v.shape[1] :] = v[0, -1]
        return BaseMotionArrays(comps, table=table, table_dt=TABLE_DT)

    def check_readable(self) -> None:
        """Build the base motion as a run would (reads a recording, draws a random motion),
        so a profile that cannot be used fails here with its file named, before any rig."""
        try:
            self.base_arrays()
        except ConfigError:
            raise
        except (ValueError, ArithmeticError, MemoryError) as exc:
            raise ConfigError(
                self._source or self.name, [f"cannot build the motion: {exc}"]
            ) from None


def given(value: T | None) -> T:
    """A field a kind's own check requires: present once the model validated."""
    assert value is not None, "a field its kind requires is missing (validated on load)"
    return value
