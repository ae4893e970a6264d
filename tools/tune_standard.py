#!/usr/bin/env python3
"""Gains of the standard PII2 controller (eq. 2.106) for a target crossover, and their margins.

Design rule used for profiles/rigs/*.toml: crossover w_c = 2 pi f_c, kp = J w_c (unity loop
gain of kp/(J s) at w_c), integral zero ki/kp = w_c/2.5, double-integral kv/kp = (w_c/4)^2.
f_c = 50 Hz gives ~30 deg phase margin on the discrete 1 kHz loop with the 1.5 ms delay and the
thesis's Kalman filter (thesis 3.4's rule of thumb). Margins by python-control.

    python tools/tune_standard.py [--rig FILE] [--fc HZ]
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from hil.loop_response import default_omega, margins, standard_open_loop
from hil.rigfile import PII2Gains, load_rig

ROOT = Path(__file__).resolve().parent.parent


def design(inertia: float, fc: float) -> PII2Gains:
    wc = 2 * math.pi * fc
    kp = inertia * wc
    return PII2Gains(kp=kp, ki=kp * wc / 2.5, kv=kp * (wc / 4) ** 2)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rig", default=str(ROOT / "profiles/rigs/simulated.toml"))
    ap.add_argument("--fc", type=float, default=50.0, help="target crossover, Hz")
    args = ap.parse_args()
    spec = load_rig(args.rig).spec
    dt = 1.0 / spec.loop.rate_hz
    delay = spec.plant.gyro_delay_s if spec.plant else 0.0015
    om = default_omega(dt)
    for axis in ("az", "el"):
        inertia = getattr(spec.axes, axis).inertia_kgm2
        for label, gains in (("rig file", getattr(spec.controllers.standard, axis)),
                             (f"design fc={args.fc:g} Hz", design(inertia, args.fc))):
            m = margins(om, standard_open_loop(om, dt, inertia, gains, spec.estimator, delay))
            print(f"{axis} {label:>18}: kp={gains.kp:.6g} ki={gains.ki:.6g} kv={gains.kv:.6g}  "
                  f"PM {m['phase_margin_deg']:.1f} deg  GM {m['gain_margin_db']:.1f} dB  "
                  f"crossover {m['crossover_hz']:.1f} Hz")


if __name__ == "__main__":
    main()
