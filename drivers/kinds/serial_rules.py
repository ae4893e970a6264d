"""A rule the kinds with the serial gyro/encoder card share."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from hil.config.rigfile import RigFile


def one_frame_per_tick(spec: RigFile) -> str | None:
    """The card sends one frame per tick, so the filter cannot run faster than the loop."""
    if spec.estimator.rate_hz is not None and spec.estimator.rate_hz != spec.loop.rate_hz:
        return (
            f"estimator.rate_hz = {spec.estimator.rate_hz}: a {spec.kind} rig's serial gyro "
            "card sends one frame per tick, so the filter cannot run faster than the loop "
            f"(allowed: loop.rate_hz = {spec.loop.rate_hz})"
        )
    return None
