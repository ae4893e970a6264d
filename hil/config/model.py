"""The base of every data file's tables (pydantic), and the per-axis table."""

from __future__ import annotations

from typing import Generic, TypeVar

from pydantic import BaseModel, ConfigDict

AxisT = TypeVar("AxisT")


class StrictModel(BaseModel):
    """Every data file's tables: unknown keys refused, NaN and infinity refused in every number
    (a NaN limit compares false and would switch its protection off)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class PerAxis(StrictModel, Generic[AxisT]):
    """A table with one entry per gimbal axis: ``az`` and ``el``."""

    az: AxisT
    el: AxisT
