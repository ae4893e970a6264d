"""``sines``: a sum of sine components, each in its own DOF (e.g. a ship's motion)."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field

from hil.profiles.profile import MOTIONS, Profile, SineComponent


class SinesProfile(Profile):
    kind: Literal["sines"]
    components: Annotated[list[SineComponent], Field(min_length=1, max_length=1000)]

    def sines(self) -> list[SineComponent]:
        return list(self.components)

    def motions(self) -> list[str]:
        return sorted({c.motion for c in self.components}, key=MOTIONS.index)
