#!/usr/bin/env python3
"""Gains of the standard PII2 controller (eq. 2.106) for a target crossover, and their margins.

Design rule used for profiles/rigs/*.toml: w_c = 2 pi f_c, kp = J w_c (unity loop gain of
kp/(J s) at w_c), integral zero ki/kp = w_c/2.5, double-integral kv/kp = (w_c/4)^2. On the
software plant (compliance, sensor delays and bandwidth, drive, the thesis's Kalman filter, the
1 kHz hold) f_c = 40 / 42 Hz give 35 / 36 deg phase margin, near the thesis's 32 / 37 deg
(3.4.1). Margins by python-control.

    python tools/tune_standard.py [--rig FILE] [--fc-az HZ] [--fc-el HZ]
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from hil.control.loop_model import analyze
from hil.config.rigfile import PII2Gains, load_rig

ROOT = Path(__file__).resolve().parent.parent


def design(inertia: float, fc: float) -> PII2Gains:
    wc = 2 * math.pi * fc
    kp = inertia * wc
    return PII2Gains(kp=kp, ki=kp * wc / 2.5, kv=kp * (wc / 4) ** 2)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rig", default=str(ROOT / "profiles/rigs/simulated.toml"))
    ap.add_argument("--fc-az", type=float, default=40.0, help="design frequency, azimuth, Hz")
    ap.add_argument("--fc-el", type=float, default=42.0, help="design frequency, elevation, Hz")
    args = ap.parse_args()
    spec = load_rig(args.rig).spec
    for axis in ("az", "el"):
        inertia = getattr(spec.axes, axis).inertia_kgm2
        fc = args.fc_az if axis == "az" else args.fc_el
        for label, gains in (
            ("rig file", getattr(spec.controllers.standard, axis)),
            (f"design fc={fc:g} Hz", design(inertia, fc)),
        ):
            a = analyze("standard", axis, spec, gains)
            print(
                f"{axis} {label:>18}: kp={gains.kp:.6g} ki={gains.ki:.6g} kv={gains.kv:.6g}  "
                f"PM {a.phase_margin_deg:.1f} deg  GM {a.gain_margin_db:.1f} dB  "
                f"crossover {a.crossover_hz:.1f} Hz  {'stable' if a.stable else 'UNSTABLE'}"
            )


if __name__ == "__main__":
    main()
