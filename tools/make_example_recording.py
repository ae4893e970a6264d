#!/usr/bin/env python3
"""Write the example recording profiles/disturbances/recorded/vehicle-yaw-pitch.csv.

A stand-in for a real recorder's file (same format): 20 s at 200 Hz of band-limited yaw and
pitch with sensor noise, reproducible from a fixed seed. Replace it with a real recording.
"""

from pathlib import Path

import numpy as np

OUT = (
    Path(__file__).resolve().parent.parent / "profiles/disturbances/recorded/vehicle-yaw-pitch.csv"
)


def main() -> None:
    rng = np.random.default_rng(2026)
    fs, n = 200.0, 4001
    t = np.arange(n) / fs
    cols = {}
    for name, rms, hi in (("yaw_deg", 0.8, 1.5), ("pitch_deg", 0.4, 3.0)):
        spec = np.fft.rfft(rng.standard_normal(n))
        f = np.fft.rfftfreq(n, 1 / fs)
        spec[(f < 0.1) | (f > hi)] = 0
        x = np.fft.irfft(spec, n)
        cols[name] = x * rms / x.std() + rng.normal(0, 0.002, n)
    OUT.parent.mkdir(parents=True, exist_ok=True)
    with OUT.open("w") as fh:
        fh.write("# example recording (synthetic, tools/make_example_recording.py): deg\n")
        fh.write("time_s,yaw_deg,pitch_deg\n")
        for i in range(n):
            fh.write(f"{t[i]:.4f},{cols['yaw_deg'][i]:.5f},{cols['pitch_deg'][i]:.5f}\n")


if __name__ == "__main__":
    main()
