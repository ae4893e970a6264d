"""``recorded``: base motion from a CSV file (``file``, relative to the profile): a time column
(t, time or time_s, seconds) and any of yaw, pitch, roll (deg), x, y, z (m), resampled by a cubic
spline, optionally low-pass filtered, tapered in and out over ``taper_s`` and held still after
its end."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import Field

from hil.config.validation import ConfigError, read_text_file
from hil.profiles.profile import MOTIONS, Profile, unit_scale
from hil.profiles.tables import FINE_DT, table, taper

CSV_COLUMNS = {  # recorded-motion CSV header -> DOF; rotations in degrees, translations in metres
    "yaw": "yaw",
    "yaw_deg": "yaw",
    "pitch": "pitch",
    "pitch_deg": "pitch",
    "roll": "roll",
    "roll_deg": "roll",
    "x": "surge",
    "x_m": "surge",
    "surge": "surge",
    "surge_m": "surge",
    "y": "sway",
    "y_m": "sway",
    "sway": "sway",
    "sway_m": "sway",
    "z": "heave",
    "z_m": "heave",
    "heave": "heave",
    "heave_m": "heave",
}
TIME_COLUMNS = ("t", "time", "time_s", "t_s")
MAX_CSV_BYTES = 64 * 2**20
MAX_RECORDING_S = 3600.0


def recorded_table(
    time_s: np.ndarray, value: np.ndarray, lowpass_hz: float | None, taper_s: float = 0.5
) -> np.ndarray:
    """A recorded trajectory (strictly increasing times, any spacing) resampled by a cubic
    spline, optionally low-pass filtered (zero-phase Butterworth, 4th order) before it is
    differentiated, taken relative to its first sample and tapered at both ends."""
    from scipy.interpolate import CubicSpline  # here: 0.6 s of imports a sine profile skips
    from scipy.signal import butter, sosfiltfilt

    dt = FINE_DT
    t = np.arange(int(math.floor((time_s[-1] - time_s[0]) / dt)) + 1) * dt
    pos = CubicSpline(time_s - time_s[0], value)(t)
    if lowpass_hz is not None and len(pos) > 30:
        sos = butter(4, lowpass_hz, fs=1.0 / dt, output="sos")
        pos = sosfiltfilt(sos, pos)
    pos = (pos - pos[0]) * taper(len(pos), dt, taper_s)
    return table(pos)


class RecordedProfile(Profile):
    kind: Literal["recorded"]
    file: Annotated[str, Field(min_length=1)]
    lowpass_hz: float | None = Field(default=None, gt=0, le=500)
    taper_s: Annotated[float, Field(ge=0, le=60)] = 0.5

    def tables(self) -> dict[str, np.ndarray]:
        t, columns = self.read_recording()
        return {
            m: recorded_table(t, v * unit_scale(m), self.lowpass_hz, self.taper_s)
            for m, v in columns.items()
        }

    def motions(self) -> list[str]:
        return sorted(self.read_recording()[1], key=MOTIONS.index)

    def recording_path(self) -> Path:
        p = Path(self.file)
        if not p.is_absolute() and self._source is not None:
            p = self._source.parent / p
        return p

    def read_recording(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """(time s, {motion: values in deg or m}) from the CSV file; errors name file and column."""
        path = self.recording_path()
        src = self._source or path
        try:
            text = read_text_file(path, MAX_CSV_BYTES, "CSV file")
        except ConfigError as exc:
            raise ConfigError(
                src, [f"field `file` = {self.file!r}: {p}" for p in exc.problems]
            ) from None
        try:
            rows = [
                (n, r)
                for n, r in enumerate(csv.reader(text.splitlines()), start=1)
                if r and not r[0].lstrip().startswith("#")
            ]
        except csv.Error as exc:
            raise ConfigError(path, [f"not a CSV file: {exc}"]) from None
        if len(rows) < 3:
            raise ConfigError(path, ["needs a header row and at least two samples"])
        header = [h.strip().lower() for h in rows[0][1]]
        tcols = [i for i, h in enumerate(header) if h in TIME_COLUMNS]
        unknown = [h for h in header if h not in CSV_COLUMNS and h not in TIME_COLUMNS]
        if len(tcols) != 1 or unknown or len(set(header)) != len(header):
            raise ConfigError(
                path,
                [
                    f"header {rows[0][1]}: allowed one time column "
                    f"({', '.join(TIME_COLUMNS)}) and any of "
                    f"{', '.join(sorted(set(CSV_COLUMNS)))}, each once"
                    + (f"; unknown: {', '.join(unknown)}" if unknown else "")
                ],
            )
        data = np.empty((len(rows) - 1, len(header)))
        for k, (line, r) in enumerate(rows[1:]):
            if len(r) != len(header):
                raise ConfigError(
                    path,
                    [
                        f"line {line}: {len(r)} values (allowed: "
                        f"{len(header)}, one per header column)"
                    ],
                )
            for j, x in enumerate(r):
                try:
                    v = float(x)
                except ValueError:
                    raise ConfigError(
                        path, [f"line {line}, column {header[j]}: {x!r} is not a number"]
                    ) from None
                if not math.isfinite(v):
                    raise ConfigError(
                        path, [f"line {line}, column {header[j]}: {x!r} (allowed: a finite number)"]
                    )
                data[k, j] = v
        t = data[:, tcols[0]]
        dt = np.diff(t)
        if not (dt > 0).all():
            bad = int(np.argmin(dt > 0)) + 1
            raise ConfigError(
                path,
                [f"column {header[tcols[0]]}: must increase strictly (line {rows[bad + 1][0]})"],
            )
        if t[-1] - t[0] > MAX_RECORDING_S:
            raise ConfigError(
                path,
                [
                    f"column {header[tcols[0]]}: spans {t[-1] - t[0]:g} s "
                    f"(allowed: at most {MAX_RECORDING_S} s)"
                ],
            )
        columns = {CSV_COLUMNS[h]: data[:, i] for i, h in enumerate(header) if h in CSV_COLUMNS}
        if not columns:
            raise ConfigError(path, ["no motion column"])
        if len(set(columns)) != sum(h in CSV_COLUMNS for h in header):
            raise ConfigError(path, [f"header {rows[0][1]}: a motion named twice"])
        return t, columns
