#!/usr/bin/env python3
"""The serial card's emulator on its own: a software plant's gyro and encoder frames on a pty.

Prints the pseudo-terminal's path, then streams one frame per tick at the rig's loop rate on
the wall clock (the plant's base moves with --profile, its outputs held at zero) until Ctrl-C
or --duration. Point a rig file's ``serial.port`` (or any serial tool) at the printed path to
exercise the real pyserial driver, e.g. a bench rig whose NI part is on a real card.

    python tools/card_emulator.py [--rig FILE] [--profile NAME] [--corrupt F] [--duration S]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from drivers.card_emulator import CardEmulator
from drivers.simulated import SimulatedRig
from hil.profiles.loader import at_rest, find_profile
from hil.rig.interface import RawSample
from hil.config.rigfile import load_rig
from drivers.serial_frames import FrameFormat

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rig", default=str(ROOT / "profiles/rigs/bench-sim.toml"))
    ap.add_argument("--profile", default=None)
    ap.add_argument(
        "--corrupt", type=float, default=0.0, help="fraction of bytes with a bit flipped"
    )
    ap.add_argument("--duration", type=float, default=0.0, help="seconds (0: until Ctrl-C)")
    args = ap.parse_args()
    spec = load_rig(args.rig).spec
    base = find_profile(args.profile).base_arrays() if args.profile else at_rest()
    rig = SimulatedRig(spec, base, 1, realtime=True)
    fmt = FrameFormat.from_rig(spec) if spec.serial else FrameFormat()
    emu = CardEmulator(fmt, args.corrupt)
    print(emu.port, flush=True)
    sample = RawSample()
    rig.arm()
    t_end = time.monotonic() + args.duration if args.duration else float("inf")
    try:
        while time.monotonic() < t_end:
            rig.tick_source.wait()
            rig.read(sample)
            emu.send(sample.gyro_dps, sample.encoder_counts)
    except KeyboardInterrupt:
        pass
    finally:
        rig.close()
        emu.close()
        print(f"sent {emu.sent} frames, dropped {emu.dropped} (no reader)")


if __name__ == "__main__":
    main()
