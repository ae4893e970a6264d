"""Disturbance profiles (``profiles/disturbances/*.toml``) and the base motion they describe.

A profile is data: motion of the platform base in 6 DOF, rotations about the axes' centre and
translations (thesis 3.5, Table 3.1: yaw for azimuth tests, pitch for elevation tests).
:meth:`DisturbanceProfile.base_arrays` is its form for the software plant; on the bench the same
profile drives the motion platform.
"""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path
from typing import Annotated, Literal, TypeVar

import numpy as np
from pydantic import Field, PrivateAttr, model_validator

from typing import TYPE_CHECKING
from hil.config.model import StrictModel
from hil.units import DEG
from hil.config.validation import ConfigError, load_model, read_text_file

if TYPE_CHECKING:  # the plant's modules (scipy, numba) load when a motion is built, not before
    from hil.plant.model import BaseMotionArrays

T = TypeVar("T")
MOTIONS = ("yaw", "pitch", "roll", "surge", "sway", "heave")
"""Base DOFs in the plant's order: rotations about the axes' centre, then translations."""
ROTATIONS = MOTIONS[:3]

Motion = Literal["yaw", "pitch", "roll", "surge", "sway", "heave"]


class SineComponent(StrictModel):
    motion: Motion
    frequency_hz: Annotated[float, Field(gt=0, le=200)]
    amplitude_pp: Annotated[
        float,
        Field(gt=0, le=100, description="peak-to-peak; deg for rotations, m for translations"),
    ]
    phase_deg: Annotated[float, Field(ge=-360, le=360)] = 0.0


KINDS = ("sinusoid", "sines", "chirp", "random", "recorded")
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


def _given(value: T | None) -> T:
    """A field the profile's kind requires: present once the model validated (``_shape``)."""
    assert value is not None, "a field its kind requires is missing (validated on load)"
    return value


class DisturbanceProfile(StrictModel):
    """A base-motion profile (thesis 3.5, 4.2), one of:

    - ``sinusoid``: one DOF (Table 3.1); ``sines``: a sum of components;
    - ``chirp``: one DOF swept from ``f_start_hz`` to ``f_end_hz`` over ``sweep_s`` (``law``
      linear or log), peak-to-peak amplitude as for a sinusoid;
    - ``random``: band-limited Gaussian motion of one DOF, ``rms_deg``/``rms_m`` inside
      ``band_hz``, ``length_s`` long, reproducible from ``seed``;
    - ``recorded``: base motion from a CSV file (``file``, relative to the profile): a time
      column (t, time or time_s, seconds) and any of yaw, pitch, roll (deg), x, y, z (m).

    Chirp, random and recorded motions are tapered in and out over ``taper_s`` and held still
    after their end.
    """

    name: Annotated[str, Field(min_length=1)]
    kind: Literal["sinusoid", "sines", "chirp", "random", "recorded"]
    motion: Motion | None = None
    frequency_hz: float | None = Field(default=None, gt=0, le=200)
    amplitude_pp_deg: float | None = Field(
        default=None, gt=0, le=90, description="peak-to-peak, degrees"
    )
    amplitude_pp_m: float | None = Field(
        default=None, gt=0, le=10, description="peak-to-peak, metres"
    )
    phase_deg: Annotated[float, Field(ge=-360, le=360)] = 0.0
    components: list[SineComponent] = []
    f_start_hz: float | None = Field(default=None, gt=0, le=200)
    f_end_hz: float | None = Field(default=None, gt=0, le=200)
    sweep_s: float | None = Field(default=None, ge=0.1, le=3600)
    law: Literal["linear", "log"] = "linear"
    rms_deg: float | None = Field(default=None, gt=0, le=45)
    rms_m: float | None = Field(default=None, gt=0, le=5)
    band_hz: (
        tuple[Annotated[float, Field(ge=0, le=200)], Annotated[float, Field(gt=0, le=200)]] | None
    ) = None
    length_s: float | None = Field(default=None, ge=1.0, le=3600)
    seed: Annotated[int, Field(ge=0, le=2**63 - 1)] = 0
    file: str | None = None
    lowpass_hz: float | None = Field(default=None, gt=0, le=500)
    taper_s: Annotated[float, Field(ge=0, le=60)] = 0.5
    description: str = ""
    _source: Path | None = PrivateAttr(default=None)

    @model_validator(mode="after")
    def _shape(self) -> DisturbanceProfile:
        needs = {
            "sinusoid": ("motion", "frequency_hz"),
            "chirp": ("motion", "f_start_hz", "f_end_hz", "sweep_s"),
            "random": ("motion", "band_hz", "length_s"),
            "recorded": ("file",),
            "sines": (),
        }[self.kind]
        missing = [f for f in needs if getattr(self, f) is None]
        if missing:
            raise ValueError(f"a {self.kind} profile needs {', '.join(missing)}")
        rot = self.motion in ROTATIONS
        if self.kind in ("sinusoid", "chirp"):
            if rot and self.amplitude_pp_deg is None:
                raise ValueError(f"a {self.motion} {self.kind} needs amplitude_pp_deg")
            if not rot and self.amplitude_pp_m is None:
                raise ValueError(f"a {self.motion} {self.kind} needs amplitude_pp_m")
        if self.kind == "random":
            if rot and self.rms_deg is None:
                raise ValueError(f"a {self.motion} random profile needs rms_deg")
            if not rot and self.rms_m is None:
                raise ValueError(f"a {self.motion} random profile needs rms_m")
            band = _given(self.band_hz)
            if band[0] >= band[1]:
                raise ValueError(f"band_hz = {list(band)}: allowed [low, high] with low < high")
        if self.kind == "sines" and not self.components:
            raise ValueError("a sines profile needs at least one entry in components")
        if self.kind != "sines" and self.components:
            raise ValueError(f"a {self.kind} profile takes no components (use kind = 'sines')")
        return self

    def sines(self) -> list[SineComponent]:
        """The sine components (sinusoid and sines profiles; empty for the tabulated kinds)."""
        if self.kind == "sines":
            return list(self.components)
        if self.kind != "sinusoid":
            return []
        amp = self.amplitude_pp_deg if self.motion in ROTATIONS else self.amplitude_pp_m
        return [
            SineComponent(
                motion=_given(self.motion),
                frequency_hz=_given(self.frequency_hz),
                amplitude_pp=_given(amp),
                phase_deg=self.phase_deg,
            )
        ]

    def tables(self) -> dict[str, np.ndarray]:
        """{motion: (3, N) SI value/rate/acceleration every TABLE_DT} of the tabulated kinds."""
        from hil.plant.base_motion import chirp_table, random_table, recorded_table

        rot = self.motion in ROTATIONS
        scale = DEG if rot else 1.0
        if self.kind == "chirp":
            amp = 0.5 * _given(self.amplitude_pp_deg if rot else self.amplitude_pp_m) * scale
            table = chirp_table(
                amp,
                _given(self.f_start_hz),
                _given(self.f_end_hz),
                _given(self.sweep_s),
                self.law,
                self.taper_s,
            )
            return {_given(self.motion): table}
        if self.kind == "random":
            rms = _given(self.rms_deg if rot else self.rms_m) * scale
            table = random_table(
                rms, _given(self.band_hz), _given(self.length_s), self.seed, self.taper_s
            )
            return {_given(self.motion): table}
        if self.kind == "recorded":
            t, columns = self.read_recording()
            return {
                m: recorded_table(
                    t, v * (DEG if m in ROTATIONS else 1.0), self.lowpass_hz, self.taper_s
                )
                for m, v in columns.items()
            }
        return {}

    def recording_path(self) -> Path:
        p = Path(_given(self.file))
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

    def base_arrays(self) -> BaseMotionArrays:
        """The profile in SI for the software plant (rad for rotations, m for translations)."""
        from hil.plant.base_motion import TABLE_DT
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

    def motions(self) -> list[str]:
        if self.kind == "sines":
            return sorted({c.motion for c in self.components}, key=MOTIONS.index)
        if self.kind == "recorded":
            return sorted(self.read_recording()[1], key=MOTIONS.index)
        return [_given(self.motion)]

    def summary(self) -> dict:
        """Name, kind, motion(s), frequency (sinusoids; None otherwise) and peak-to-peak
        amplitude in the motion's unit (sinusoids and chirps; None otherwise)."""
        first = self.sines()[0] if self.kind == "sinusoid" else None
        motions = self.motions()
        amp = (
            first.amplitude_pp
            if first
            else ((self.amplitude_pp_deg or self.amplitude_pp_m) if self.kind == "chirp" else None)
        )
        return {
            "name": self.name,
            "kind": self.kind,
            "motion": "+".join(motions),
            "frequency_hz": first.frequency_hz if first else None,
            "amplitude_pp": amp,
            "amplitude_unit": "deg" if motions[0] in ROTATIONS else "m",
        }


def at_rest() -> BaseMotionArrays:
    """No base motion (identification at rest)."""
    from hil.plant.model import BaseMotionArrays

    return BaseMotionArrays([])


def profiles_dir(start: Path | None = None) -> Path:
    """The shipped ``profiles/`` folder: $HIL_PROFILES, ./profiles, or the source checkout's."""
    env = os.environ.get("HIL_PROFILES")
    if env:
        return Path(env)
    cwd = Path.cwd() / "profiles"
    if (cwd / "rigs").is_dir():
        return cwd
    return Path(__file__).resolve().parents[2] / "profiles"  # hil/config/profiles.py -> root


def runs_dir() -> Path:
    """Where commands write their outputs by default (logs, campaign folders, plots): $HIL_RUNS,
    else ``./runs``."""
    env = os.environ.get("HIL_RUNS")
    return Path(env) if env else Path("runs")


def profile_files() -> list[Path]:
    return sorted((profiles_dir() / "disturbances").glob("*.toml"))


def load_profile(path: Path | str) -> DisturbanceProfile:
    p = Path(path)
    prof = load_model(DisturbanceProfile, p)
    prof._source = p
    if prof.name != p.stem:
        raise ConfigError(p, [f"field `name` = {prof.name!r}: must equal the file name {p.stem!r}"])
    return prof


def find_profile(name_or_path: str) -> DisturbanceProfile:
    """A profile by name (``yaw-1hz``) from the shipped folder, or by path to a TOML file."""
    p = Path(name_or_path)
    try:
        is_path = p.suffix == ".toml" or p.exists()
    except OSError as exc:  # a name too long for the file system
        raise ConfigError(p, [f"cannot use as a profile name or path ({exc.strerror})"]) from None
    if is_path:
        return load_profile(p)
    candidate = profiles_dir() / "disturbances" / f"{name_or_path}.toml"
    if len(candidate.name) > 255 or "/" in name_or_path or not candidate.exists():
        known = ", ".join(f.stem for f in profile_files())
        raise ConfigError(candidate, [f"no profile named {name_or_path!r} (known: {known})"])
    return load_profile(candidate)
