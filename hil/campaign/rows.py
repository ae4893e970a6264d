"""The rows of a campaign's results files (results.json, results.jsonl), checked before use: a
hand-edited or corrupt row is one message naming its field and the allowed values, never an
internal error deep in the report or a resume that trusts a log outside the folder."""

from __future__ import annotations

import math
from pathlib import Path

ROW_TEXT_FIELDS = ("run_id", "status", "axis", "controller", "profile")
ROW_STATUSES = ("ok", "failed", "aborted", "rejected")
ROW_NUMBER_FIELDS = (
    "stabilization_std_urad",
    "thesis_urad",
    "ratio",
    "frequency_hz",
    "wall_s",
    "settle_s",
    "duration_s",
    "seed",
)


def row_problems(where: str, row) -> list[str]:
    """What makes ``row`` (a results.json or results.jsonl row at ``where``) unusable: the
    text fields, the axis, status and controller from their sets, every number finite, the
    figure of merit >= 0 (or absent on a run that did not finish), the log a relative path
    inside the campaign folder."""
    from hil.config.controllers import controller_names

    if not isinstance(row, dict) or not all(isinstance(row.get(k), str) for k in ROW_TEXT_FIELDS):
        return [
            f"field `{where}`: not a result row (needs the text fields "
            f"{', '.join(ROW_TEXT_FIELDS)})"
        ]
    for key, allowed in (
        ("axis", ("az", "el")),
        ("status", ROW_STATUSES),
        ("controller", controller_names()),
    ):
        if row[key] not in allowed:
            return [f"field `{where}.{key}` = {row[key][:80]!r}: allowed {', '.join(allowed)}"]
    for key in ROW_NUMBER_FIELDS:
        v = row.get(key)
        if v is not None and (
            isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)
        ):
            return [f"field `{where}.{key}` = {v!r}: not a finite number"]
    value = row.get("stabilization_std_urad")
    if value is not None and value < 0:
        return [f"field `{where}.stabilization_std_urad` = {value!r}: allowed >= 0"]
    if value is None and row["status"] == "ok":
        return [f"field `{where}.stabilization_std_urad`: missing on a run with status ok"]
    log = row.get("mcap")
    if log is not None and (not isinstance(log, str) or not inside_folder(log)):
        return [
            f"field `{where}.mcap` = {log!r}: allowed a relative path inside the campaign "
            "folder (mcap/NAME.mcap) or the absolute path of a --log-dir log"
        ]
    return []


def inside_folder(relative: str) -> bool:
    """Whether a log path written in a results file is one a campaign writes: relative to the
    campaign folder without ``..`` (``mcap/NAME.mcap``), or absolute (``--log-dir``; a resume
    trusts such a log only inside its own log folder: :meth:`ResultStore.completed`)."""
    p = Path(relative)
    return bool(relative) and (p.is_absolute() or ".." not in p.parts) and "\\" not in relative


def campaign_problems(camp: dict) -> list[str]:
    """What makes a results file's campaign table unusable by the report (the sweep's spec)."""
    sweep = camp.get("sweep")
    if sweep is None:
        return []
    if not isinstance(sweep, dict):
        return ["field `campaign.sweep`: not a table"]
    spec = sweep.get("spec_urad")

    def ok(v) -> bool:
        return not isinstance(v, bool) and isinstance(v, (int, float)) and 0 < v < math.inf

    good = (
        spec is None
        or ok(spec)
        or (
            isinstance(spec, dict)
            and all(
                a in ("az", "el")
                and (ok(v) or (isinstance(v, dict) and all(ok(x) for x in v.values())))
                for a, v in spec.items()
            )
        )
    )
    if not good:
        return [
            f"field `campaign.sweep.spec_urad` = {str(spec)[:80]!r}: allowed a number > 0, or "
            "per axis (az, el) a number or a table of profile = number"
        ]
    return []
