"""Fault injection plans for the software plant (data; ``hil check`` validates them).

A plan is a TOML file with ``[[faults]]`` entries, each active from ``start_s`` to ``end_s``
(loop time; no end = to the end of the run):

- ``channel_stuck``: accelerometer ``channel`` holds the value it had when the fault began;
- ``channel_dropped``: the channel reads 0 V (a broken wire);
- ``channel_saturated``: the channel reads its positive range;
- ``noise_burst``: the noise of ``signal`` ('accel' or 'gyro') is multiplied by ``factor``;
- ``gyro_frame_loss``: no new gyro/encoder frame: the rates hold and the sample is flagged stale;
- ``delay_step``: the gyro and accelerometer delays grow by ``delay_s``;
- ``nan_value``: gyro ``channel`` (0-2) reads NaN (a broken conversion);
- ``encoder_jump``: the ``axis`` encoder reads ``offset_deg`` more (over-angle, over-speed);
- ``disturbance_torque``: ``torque_nm`` acts on the ``axis`` bearing (drives the command to
  its limit);
- ``driver_exception``: the rig's read raises (a driver failing);
- ``compute_stall``: each tick's read takes ``stall_s`` longer (overruns on the wall clock);
- ``card_stopped``: the serial card emulator stops sending frames (bench-sim rig);
- ``card_corruption``: the emulator flips a bit in ``fraction`` of the bytes (bench-sim rig).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal, get_args

from pydantic import Field, model_validator

from hil.config.model import StrictModel
from hil.config.validation import ConfigError, load_model

FaultKind = Literal[
    "channel_stuck",
    "channel_dropped",
    "channel_saturated",
    "noise_burst",
    "gyro_frame_loss",
    "delay_step",
    "nan_value",
    "encoder_jump",
    "disturbance_torque",
    "driver_exception",
    "compute_stall",
    "card_stopped",
    "card_corruption",
]


def _given(value) -> bool:
    return value is not None


_NEEDS = {  # fault kind: (the field it needs, what is allowed, whether a value is usable)
    "channel_stuck": ("channel", "0 to 11", _given),
    "channel_dropped": ("channel", "0 to 11", _given),
    "channel_saturated": ("channel", "0 to 11", _given),
    "noise_burst": ("signal", "'accel' or 'gyro'", _given),
    "delay_step": ("delay_s", "> 0 and <= 0.04 s", _given),
    "nan_value": ("channel", "gyro 0 to 2", lambda c: c is not None and c <= 2),
    "encoder_jump": ("axis", "'az' or 'el'", _given),
    "disturbance_torque": ("axis", "'az' or 'el'", _given),
}


class Fault(StrictModel):
    kind: FaultKind
    start_s: Annotated[float, Field(ge=0, le=86400)] = 0.0
    end_s: float | None = Field(default=None, gt=0, le=86400)
    channel: int | None = Field(default=None, ge=0, le=11)
    signal: Literal["accel", "gyro"] | None = None
    factor: Annotated[float, Field(gt=0, le=1e6)] = 10.0
    delay_s: float | None = Field(default=None, gt=0, le=0.04)
    axis: Literal["az", "el"] | None = None
    offset_deg: Annotated[float, Field(ge=-360, le=360)] = 0.0
    torque_nm: Annotated[float, Field(ge=-100, le=100)] = 0.0
    stall_s: Annotated[float, Field(ge=0, le=1.0)] = 0.0
    fraction: Annotated[float, Field(ge=0, le=1.0)] = 0.0

    @model_validator(mode="after")
    def _needs(self) -> Fault:
        field, allowed, ok = _NEEDS.get(self.kind, (None, "", None))
        if field is not None and ok is not None and not ok(getattr(self, field)):
            raise ValueError(f"a {self.kind} fault needs {field} (allowed: {allowed})")
        if self.end_s is not None and self.end_s <= self.start_s:
            raise ValueError(f"end_s = {self.end_s} is not after start_s = {self.start_s}")
        return self

    def active(self, t: float) -> bool:
        return t >= self.start_s and (self.end_s is None or t < self.end_s)

    def due(self, t_prev: float, t: float) -> bool:
        """Whether a read at ``t`` (the previous read at ``t_prev``) applies this fault.

        Active at ``t``, or its whole window fell between the two reads (ticks skipped on the
        wall clock): a one-off fault such as a stall then happens once, on the first read after
        its window, instead of never.
        """
        if self.active(t):
            return True
        return self.end_s is not None and t_prev < self.start_s and t >= self.end_s


class FaultPlan(StrictModel):
    faults: Annotated[list[Fault], Field(max_length=1000)] = []


FAULT_KINDS: frozenset[str] = frozenset(get_args(FaultKind))
"""Every injectable fault."""
CARD_FAULTS = frozenset({"card_stopped", "card_corruption"})
"""The faults of the serial card emulator (a rig kind with one can inject them)."""


def check_rig_kind(plan: FaultPlan, rig_kind: str, path: Path | str) -> None:
    """Refuse a fault the rig kind cannot produce (a plan silently half-ignored is a lie): the
    kind declares its faults (:attr:`hil.config.rig_kinds.RigKindSchema.faults`)."""
    from hil.config.rig_kinds import RIG_KINDS

    allowed = RIG_KINDS.get(rig_kind).faults if rig_kind in RIG_KINDS else frozenset()
    problems = [
        f"field `faults.{i}.kind` = {f.kind!r}: a {rig_kind} rig cannot inject it "
        f"(allowed on {rig_kind}: {', '.join(sorted(allowed)) or 'none'})"
        for i, f in enumerate(plan.faults)
        if f.kind not in allowed
    ]
    if problems:
        raise ConfigError(path, problems)


def load_faults(path: Path | str, rig_kind: str | None = None) -> FaultPlan:
    """A validated fault plan; with ``rig_kind``, also checked against what that rig can do."""
    plan = load_model(FaultPlan, path)
    if rig_kind is not None:
        check_rig_kind(plan, rig_kind, path)
    return plan
