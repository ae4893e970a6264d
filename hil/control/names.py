"""The controllers by name, and the rig-file table each is designed from (no numerics: the
file loaders and the CLI check names without importing python-control or scipy)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Literal, get_args

if TYPE_CHECKING:
    from hil.config.rigfile import RigFile

ControllerName = Literal["standard", "lte", "accel-loop", "sdf-lqr", "dob", "dob-ff", "sdf-ff"]
CONTROLLER_NAMES: tuple[str, ...] = get_args(ControllerName)
# the [controllers.<table>] each name is designed from (all start from [controllers.standard])
CONTROLLER_TABLES = {
    "standard": "standard",
    "lte": "standard",
    "accel-loop": "accel_loop",
    "sdf-lqr": "sdf_lqr",
    "dob": "dob",
    "dob-ff": "dob_ff",
    "sdf-ff": "sdf_ff",
}


def missing_table(spec: RigFile, name: str) -> str | None:
    """Why the rig file cannot build controller ``name`` - its ``[controllers.X]`` table is
    missing - or None. The one check of it (runs, campaigns, tuning, design)."""
    table = CONTROLLER_TABLES[name]
    if getattr(spec.controllers, table) is None:
        return f"controller {name!r} needs a [controllers.{table}] table"
    return None


def torque_limit(spec: RigFile, axis: str) -> float:
    """The axis's peak torque, N m: its output limit through the drive gain."""
    ax = getattr(spec.axes, axis)
    return ax.output_limit_v * ax.drive_gain_nm_per_v
