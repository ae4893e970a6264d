"""What single-bit correction does to damaged serial frames: how many bad frames it turns into
accepted ones, and how wrong those are, with and without the plausibility check.

    python tools/measure_frame_correction.py [--frames 71428] [--seed 1]

A smooth gyro/encoder motion (the card's frames of a 1 Hz, 2 deg yaw at 1 kHz) is sent with
every frame damaged: 1 bit flipped (what correction is for), 2-6 bits flipped, or its body
replaced by random bytes. Prints, per damage kind, the frames accepted and how many of those
carry wrong values (max gyro error, deg/s), for: correction with the plausibility check (the
decoder), correction without it (the decoder before the check, for comparison), no correction.
"""

from __future__ import annotations

import argparse
import dataclasses
import math

import numpy as np

from drivers.serial_frames import FrameDecoder, FrameEncoder, FrameFormat


def motion(n: int) -> list[tuple[tuple[float, float, float], tuple[int, int]]]:
    t = np.arange(n) * 1e-3
    rate = 2.0 * math.pi * 1.0 * np.cos(2 * math.pi * t)  # deg/s of a 2 deg 1 Hz yaw
    counts = np.rint(2.0 * np.sin(2 * math.pi * t) / 360 * 20_480_000).astype(int)
    return [((0.01 * r, 0.02, r), (int(c), 100)) for r, c in zip(rate, counts)]


def damage(frame: bytes, kind: str, rng: np.random.Generator) -> bytes:
    b = bytearray(frame)
    if kind == "random":
        b[2:] = rng.integers(0, 256, len(b) - 2, dtype=np.uint8).tobytes()
        return bytes(b)
    flips = int(kind)
    for bit in rng.choice(np.arange(16, 28 * 8), flips, replace=False):
        b[bit // 8] ^= 1 << (bit % 8)
    return bytes(b)


def measure(fmt: FrameFormat, truth, kind: str, seed: int, plausible: bool = True) -> dict:
    enc = FrameEncoder(fmt)
    rng = np.random.default_rng(seed)
    dec = FrameDecoder(fmt)
    if not plausible:  # the decoder before the check: every syndrome hit accepted
        dec._plausible = lambda *a: True  # type: ignore[method-assign]
    accepted = wrong = 0
    worst = 0.0
    for i, (g, e) in enumerate(truth):
        if i % 10 == 0:  # one good frame in ten keeps the last accepted frame current
            dec.feed(enc.encode(i, g, e))
            continue
        for f in dec.feed(damage(enc.encode(i, g, e), kind, rng)):
            accepted += 1
            err = max(abs(a - b) for a, b in zip(f.gyro_dps, g))
            if err > 1e-4 or f.encoder_counts != e or f.seq != i & 0xFFFF:
                wrong += 1
                worst = max(worst, err)
    bad = sum(1 for i in range(len(truth)) if i % 10)
    return {
        "damaged": bad,
        "accepted": accepted,
        "wrong": wrong,
        "worst_gyro_error_dps": worst,
        "implausible_rejected": dec.implausible,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=71428)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    truth = motion(args.frames)
    on = FrameFormat(correct_single_bit=True, max_encoder_step_counts=(56_889, 20_480))
    print(
        f"{'damage':<8} {'decoder':<26} {'damaged':>8} {'accepted':>9} {'wrong':>6} "
        f"{'worst dps':>10}"
    )
    for kind in ("1", "2", "3", "4", "6", "random"):
        for name, fmt, plausible in (
            ("correction + plausibility", on, True),
            ("correction alone", on, False),
            ("no correction", dataclasses.replace(on, correct_single_bit=False), True),
        ):
            r = measure(fmt, truth, kind, args.seed, plausible)
            print(
                f"{kind + (' bit' if kind != 'random' else ''):<8} {name:<26} "
                f"{r['damaged']:>8} {r['accepted']:>9} {r['wrong']:>6} "
                f"{r['worst_gyro_error_dps']:>10.3g}"
            )


if __name__ == "__main__":
    main()
