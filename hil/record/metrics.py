"""The thesis's figure of merit (3.5), computed as a consumer of the per-tick record stream.

Stabilization error: the integral of the measured (fused) inertial rate of the stabilized axis
(see :mod:`hil.loop.fused_loop`); its standard deviation over the run after a settling time, in
microradians. The same statistic of the raw-gyro integral is reported as a diagnostic, and on a
rig with ground truth (the software plant) the true inertial angle's, clearly named.
"""

from __future__ import annotations

import math

import numpy as np

from hil.record import layout as R
from hil.rig.interface import Status
from hil.units import rad_to_urad


SAFE_STATE = int(Status.SAFE_STATE)


class RunningStd:
    """Mean and variance over blocks (Chan et al. parallel update; stable for long runs)."""

    def __init__(self) -> None:
        self.n = 0
        self.mean = 0.0
        self.m2 = 0.0

    def add(self, values: np.ndarray) -> None:
        nb = values.size
        if nb == 0:
            return
        mb = float(values.mean())
        m2b = float(((values - mb) ** 2).sum())
        n = self.n + nb
        delta = mb - self.mean
        self.mean += delta * nb / n
        self.m2 += m2b + delta * delta * self.n * nb / n
        self.n = n

    @property
    def std(self) -> float:
        return math.sqrt(self.m2 / self.n) if self.n else float("nan")


class StabilizationMetric:
    """Std of the stabilization error (and of the true angle) of one axis after ``settle_s``."""

    def __init__(self, axis: str, settle_s: float) -> None:
        self.axis = axis
        self.settle_s = settle_s
        self._err_col = R.INDEX[f"{axis}_stabilization_error"]
        self._gyro_col = R.INDEX[f"{axis}_gyro_integral"]
        self._truth_col = R.INDEX[f"{axis}_true_angle"]
        self.start_t: float | None = None  # time of the first loop tick
        self.error = RunningStd()
        self.gyro = RunningStd()
        self.truth = RunningStd()

    def consume(self, block: np.ndarray) -> None:
        if self.start_t is None and len(block):
            self.start_t = float(block[0, R.T])
        if self.start_t is None:
            return
        keep = block[:, R.T] >= self.start_t + self.settle_s - 1e-9
        keep &= (block[:, R.STATUS].astype(np.int64) & SAFE_STATE) == 0  # the safe-stop row
        rows = block[keep]
        self.error.add(rows[:, self._err_col])
        self.gyro.add(rows[:, self._gyro_col])
        truth = rows[:, self._truth_col]
        if truth.size and not np.isnan(truth[0]):
            self.truth.add(truth)

    def close(self) -> None:
        pass

    def summary(self) -> dict:
        return {
            "stabilization_std_urad": rad_to_urad(self.error.std),
            "gyro_integral_std_urad": rad_to_urad(self.gyro.std),
            "true_angle_std_urad": rad_to_urad(self.truth.std) if self.truth.n else None,
            "samples": self.error.n,
        }
