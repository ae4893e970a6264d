"""The fit's residuals: every log's windows replayed on a candidate plant, against what the
bench recorded (gyro rates, accelerometer volts, encoder angles), each in units of its noise."""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hil.config.rigfile import RigFile
from hil.config.validation import validate
from hil.fit.logs import FitLog
from hil.fit.parameters import write_values
from hil.fit.replay import LogArrays, PlantModel, observer_gains

WARMUP_TICKS = 500  # a window's start before its residuals count (the replay converges in ~0.3 s)
SWEEP_WINDOWS = 14  # sweep frequencies replayed, log-spaced over the sweep
MAX_MEASURE_TICKS = 1000
RUN_TICKS = 10000  # the first 10 s of a stabilization run (it starts at rest)
RAMP_SETTLE_TICKS = 1000  # after a friction run's ramp, before its legs' residuals count
ENCODER_SIGMA_RAD = 20e-6
"""The encoder residual's scale: the replay's angle error from its window start and the
friction dead band (tens of urad at the true plant, tools/bench_fit.py), not the 0.3 urad count."""


@dataclass(frozen=True)
class Window:
    k0: int  # replay from
    kc: int  # residuals from
    k1: int  # to (exclusive)
    encoder: bool  # the encoder angle residual counts (runs from rest, not mid-sweep windows)
    role: str = (
        "run"  # sweep | ramp (a friction run's break-away) | legs (its constant rates) | run
    )


def windows(log: FitLog, focus: tuple[int, ...] = ()) -> list[Window]:
    """Where a log is replayed: a sweep at log-spaced frequencies and at the segments in
    ``focus`` (each segment's measuring part, after a warm-up), a friction or stabilization run
    from its start at rest."""
    n = len(log.t)
    if log.procedure == "sweep":
        segs = log.sweep_segments()
        if not segs:
            return []
        spread = np.round(np.linspace(0, len(segs) - 1, SWEEP_WINDOWS)).astype(int)
        pick = np.unique([*spread, *(i for i in focus if 0 <= i < len(segs))])
        out = []
        for i in pick:
            _, m0, m1, _ = segs[i]
            m1 = min(m1, m0 + MAX_MEASURE_TICKS, n)
            if m1 > m0:
                out.append(Window(max(0, m0 - WARMUP_TICKS), m0, m1, False, "sweep"))
        return out
    if log.procedure == "friction":
        # the break-away ramp (the stiction alone: the scan cuts it at the break-away) and, a
        # second after it, the constant-rate legs (the Coulomb friction, the unbalance)
        from hil.fit.start import ramp_ticks

        ramp = ramp_ticks(log)
        legs = [Window(0, min(ramp + RAMP_SETTLE_TICKS, n - 1) if ramp else 0, n, True, "legs")]
        return ([Window(0, 0, ramp, True, "ramp")] if ramp else []) + legs
    if log.procedure == "run":
        return [Window(0, 0, min(n, RUN_TICKS), True)]
    return []  # a noise run: its variances are measured directly


def mode_segments(arrays: LogArrays, spec: RigFile) -> tuple[int, ...]:
    """The sweep segments at its structural mode: the recorded response's peak and notch above
    the rigid band, with their neighbours (a damping ratio of 0.05 is a half-power band of 10 %,
    two or three stepped frequencies: the log-spaced windows alone may miss it, and then the
    damping is a guess between local minima - measured, 40 % off)."""
    from hil.fit.start import RIGID_HZ, responses

    f, _, ha = responses(arrays, spec)
    above = np.nonzero(f > RIGID_HZ)[0] if len(f) >= 3 else np.array([], dtype=int)
    if above.size == 0:
        return ()
    mag = np.abs(ha[above])
    out = []
    for k in (int(above[np.argmax(mag)]), int(above[np.argmin(mag)])):
        out += [k - 1, k, k + 1]
    return tuple(out)


class Problem:
    """Residuals of the logs' windows for values of the parameters named in ``names``."""

    def __init__(self, data: dict, source: str, logs: list[FitLog], sigma: tuple[float, float]):
        """``data``: the start rig file's data; ``sigma``: the gyro (deg/s) and channel (V)
        noise standard deviations the residuals are divided by."""
        self.data0 = data
        self.source = source
        spec = self.spec(data)
        self.gains = observer_gains(spec)
        self.items = []
        for log in logs:
            arrays = LogArrays.of(log, spec)
            focus = mode_segments(arrays, spec) if log.procedure == "sweep" else ()
            wins = windows(log, focus)
            if wins:
                self.items.append((arrays, wins))
        self.sigma_gyro, self.sigma_accel = sigma
        self.evaluations = 0

    def spec(self, data: dict) -> RigFile:
        return validate(RigFile, data, self.source)

    def data_for(self, values: dict[str, float]) -> dict:
        data = copy.deepcopy(self.data0)
        write_values(data, values)
        return data

    def model(self, values: dict[str, float]) -> PlantModel:
        self.evaluations += 1
        return PlantModel(self.spec(self.data_for(values)))

    def log_residuals(
        self, model: PlantModel, arrays: LogArrays, wins: Sequence[Window], roles=None
    ) -> np.ndarray:
        """The residuals of a log's windows (those of ``roles`` only, if given)."""
        parts = []
        for w in wins:
            if roles is not None and w.role not in roles:
                continue
            accel, gyro, q = model.replay(arrays, w.k0, w.k1, self.gains)
            parts.extend(self.window_residuals(arrays, w, accel, gyro, q))
        return np.concatenate(parts)

    def residuals(self, values: dict[str, float]) -> np.ndarray:
        model = self.model(values)
        return np.concatenate([self.log_residuals(model, a, w) for a, w in self.items])

    def window_residuals(self, arrays: LogArrays, w: Window, accel, gyro, q) -> list[np.ndarray]:
        log, c = arrays.log, w.kc - w.k0
        rg = (log.gyro_dps[w.kc : w.k1] - gyro[c:]) / self.sigma_gyro
        ra = log.accel_v[w.kc : w.k1] - accel[c:]
        ra = (ra - ra.mean(axis=0)) / self.sigma_accel  # the channels' unknown offsets
        # channel by channel, each a time series (the intervals read its autocorrelation)
        out = [rg.T.ravel(), ra.T.ravel()]
        if w.encoder:
            out.append(((arrays.enc[w.kc : w.k1] - q[c:]) / ENCODER_SIGMA_RAD).T.ravel())
        return out
