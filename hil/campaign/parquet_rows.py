"""A campaign's rows as they finish: ``results.parquet`` (pyarrow, one column per field and per
swept parameter) and ``results.jsonl`` (one JSON object per line, flushed per row).

The Parquet file is written in row groups while the campaign runs and gets its footer when the
campaign ends (a campaign killed mid-way leaves it unreadable; ``--resume`` rewrites it). The
JSON Lines file is the crash-safe record: every finished row is on disk once its line is, and
``--resume`` reads it back (a torn last line is skipped).
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

RESULTS_PARQUET = "results.parquet"
RESULTS_JSONL = "results.jsonl"

_TEXT: tuple[str, ...] = ("run_id", "axis", "controller", "profile", "profile_kind", "motion")
_TEXT += ("status", "reason", "mcap", "key")
_FLOAT: tuple[str, ...] = ("frequency_hz", "amplitude_pp_deg", "duration_s", "settle_s")
_FLOAT += ("stabilization_std_urad", "gyro_integral_std_urad", "true_angle_std_urad")
_FLOAT += ("realtime_factor", "thesis_urad", "ratio", "wall_s")
_INT: tuple[str, ...] = ("seed", "sample")


def _arrow_type(value: Any):
    import pyarrow as pa

    if isinstance(value, (list, tuple)):
        inner = _arrow_type(value[0]) if len(value) else pa.float64()
        return pa.list_(inner)
    if isinstance(value, bool):
        return pa.bool_()
    if isinstance(value, (int, float)):
        return pa.float64()
    return pa.string()


def schema_for(example_params: dict[str, Any]):
    """The Parquet schema: the fixed result fields, then ``p.<path>`` / ``draw.<name>`` columns
    typed from one sample's values (numbers as float64, lists as lists)."""
    import pyarrow as pa

    fields = [pa.field(k, pa.string()) for k in _TEXT]
    fields += [pa.field(k, pa.float64()) for k in _FLOAT]
    fields += [pa.field(k, pa.int64()) for k in _INT]
    fields += [pa.field("events", pa.list_(pa.string()))]
    fields += [pa.field("trace_t_s", pa.list_(pa.float64()))]
    fields += [pa.field("trace_error_urad", pa.list_(pa.float64()))]
    fields += [pa.field(k, _arrow_type(v)) for k, v in example_params.items()]
    return pa.schema(fields)


def _flat(row: dict, schema) -> dict:
    out = {k: row.get(k) for k in schema.names}
    trace = row.get("error_trace")
    if trace:
        out["trace_t_s"] = trace["t_s"]
        out["trace_error_urad"] = trace["error_urad"]
    for k in _FLOAT:
        v = out.get(k)
        if v is not None:
            out[k] = float(v)
    for name in schema.names:
        v = out.get(name)
        if name.startswith(("p.", "draw.")) and isinstance(v, (int, float)):
            if not isinstance(v, bool):
                out[name] = float(v)
    return out


class ParquetRows:
    """Rows into ``results.parquet``, a row group every ``group_rows`` rows or ``group_s``
    seconds; :meth:`close` writes the footer."""

    def __init__(
        self,
        path: Path,
        example_params: dict[str, Any],
        group_rows: int = 256,
        group_s: float = 5.0,
    ) -> None:
        self.path = path
        self.schema = schema_for(example_params)
        self.group_rows = group_rows
        self.group_s = group_s
        self._buf: list[dict] = []
        self._writer: Any = None
        self._last = time.monotonic()

    def add(self, row: dict) -> None:
        self._buf.append(_flat(row, self.schema))
        if len(self._buf) >= self.group_rows or time.monotonic() - self._last > self.group_s:
            self.flush()

    def flush(self) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        self._last = time.monotonic()
        writer = self._writer
        if writer is None:
            writer = self._writer = pq.ParquetWriter(str(self.path), self.schema)
        if self._buf:
            writer.write_table(pa.Table.from_pylist(self._buf, schema=self.schema))
            self._buf = []

    def close(self) -> None:
        """The last row group and the footer; the writer is released even when they fail (a
        full disk), so nothing is left for the garbage collector to try again (pyarrow's
        ``__del__`` would, printing "Exception ignored ...")."""
        try:
            self.flush()
        except BaseException:
            self._release()
            raise
        writer, self._writer = self._writer, None
        if writer is not None:
            try:
                writer.close()
            except BaseException:
                writer.is_open = False
                raise

    def _release(self) -> None:
        writer, self._writer = self._writer, None
        if writer is not None:
            try:
                writer.close()
            except Exception:  # noqa: BLE001 - the flush's error is the one reported
                pass
            writer.is_open = False


class JsonLines:
    """``results.jsonl``: a header line naming the campaign, then one line per finished row."""

    def __init__(self, path: Path, header: dict) -> None:
        self.path = path
        self._fh = open(path, "w")
        self._write({"campaign": header})

    def _write(self, obj: dict) -> None:
        self._fh.write(json.dumps(obj, default=str) + "\n")
        self._fh.flush()

    def add(self, row: dict) -> None:
        self._write(row)

    def close(self) -> None:
        self._fh.close()


def read_json_lines(path: Path) -> tuple[dict | None, list[dict]]:
    """(the header's campaign table, the rows) of a ``results.jsonl``; a torn line is skipped,
    a row out of shape is a ConfigError naming the file, the line and the field."""
    from hil.campaign.rows import campaign_problems, row_problems
    from hil.config.validation import ConfigError

    if not path.is_file():
        return None, []
    header, rows = None, []
    with open(path) as fh:
        for i, line in enumerate(fh):
            try:
                obj = json.loads(line)
            except json.JSONDecodeError:
                continue  # the line being written when the campaign was killed
            if i == 0 and isinstance(obj, dict) and isinstance(obj.get("campaign"), dict):
                header = obj["campaign"]
                problems = campaign_problems(header)
            elif isinstance(obj, dict) and isinstance(obj.get("run_id"), str):
                rows.append(obj)
                problems = row_problems(f"line {i + 1}", obj)
            else:
                continue
            if problems:
                raise ConfigError(path, problems)
    return header, rows
