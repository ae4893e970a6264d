"""Identification procedures on any rig (thesis 3.1, 3.2.1). Noise: 20 s at rest, outputs at zero."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hil.noise_id import NoiseStats, analyze_signal, plot_noise
from hil.profiles import at_rest
from hil.rig_factory import build_rig
from hil.rigfile import LoadedRig
from hil.scheduler import acquire_at_rest
from hil.sensing import InertialSensing
from hil.units import DEG


def identify_noise(rig_file: LoadedRig, duration_s: float, seed: int,
                   out_dir: Path | None) -> list[NoiseStats]:
    """Record the rig at rest and analyze the gyro rates and the array angular accelerations."""
    spec = rig_file.spec
    fs = spec.loop.rate_hz
    n = int(round(duration_s * fs))
    rig = build_rig(rig_file, at_rest(), seed)
    sensing = InertialSensing(spec)
    gyro = np.zeros((n, 3))
    alpha = np.zeros((n, 3))
    i = 0

    def sink(sample) -> None:
        nonlocal i
        sensing.update(sample)
        gyro[i] = sample.gyro_dps
        alpha[i] = sensing.alpha
        i += 1

    try:
        rig.arm()
        acquire_at_rest(rig, n, sink)
    finally:
        rig.safe()
        rig.close()
    alpha_deg = alpha / DEG
    est = spec.estimator
    results = []
    for k, axis in enumerate("xyz"):
        results.append(analyze_signal(f"gyro_{axis}", "deg/s", gyro[:, k], fs, est.r_rate_dps2))
    for k, axis in enumerate("xyz"):
        results.append(analyze_signal(f"alpha_{axis}", "deg/s^2", alpha_deg[:, k], fs,
                                      est.r_accel_dps2))
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        series = {f"gyro_{a}": gyro[:, k] for k, a in enumerate("xyz")}
        series.update({f"alpha_{a}": alpha_deg[:, k] for k, a in enumerate("xyz")})
        for r in results:
            plot_noise(out_dir / f"noise_{r.name}.png", r.name, r.unit, series[r.name], fs)
    return results
