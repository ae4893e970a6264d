"""Digests of the `/hil/tick` bytes of every shipped profile x controller: the record that a
change of structure changed no number (same seed, same bytes).

Each run: virtual time, seed 1, 2 s, the profile's axis (yaw: az, pitch: el, others both), the
default rig; the digest is SHA-256 over every `/hil/tick` message's data in log order.

    python tools/tick_digests.py --write tests/data/tick-digests.json   # before a change
    python tools/tick_digests.py --check tests/data/tick-digests.json   # after it: exit 1 on a difference
    python tools/tick_digests.py --check tests/data/tick-digests.json --only yaw-1hz/az/lte ...

The bytes are the same on every machine (docs/reproducibility.md): check them under other CPU
features with e.g. ``NPY_DISABLE_CPU_FEATURES="AVX2 FMA3" NUMBA_CPU_NAME=generic
GLIBC_TUNABLES=glibc.cpu.hwcaps=-AVX2,-FMA OPENBLAS_CORETYPE=Nehalem`` in front.

`tests/test_tick_digests.py` checks a subset of them on every CI run.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

DURATION_S = 2.0


def cases() -> list[tuple[str, str, str]]:
    """(profile, axis, controller) of every shipped profile and controller."""
    from hil.config.paths import profiles_dir
    from hil.config.controllers import controller_names

    out = []
    for path in sorted((profiles_dir() / "disturbances").glob("*.toml")):
        name = path.stem
        axes = (
            ("az",)
            if name.startswith("yaw")
            else ("el",)
            if name.startswith("pitch")
            else ("az", "el")
        )
        for axis in axes:
            for controller in controller_names():
                out.append((name, axis, controller))
    return out


def digest(profile: str, axis: str, controller: str, folder: Path) -> str:
    """SHA-256 of the run's `/hil/tick` message bytes."""
    from mcap.reader import make_reader

    from hil.profiles.loader import find_profile
    from hil.config.rigfile import load_rig
    from hil.config.paths import profiles_dir
    from hil.loop.run import RunRequest, run_test

    log = folder / f"{profile}-{axis}-{controller}.mcap"
    req = RunRequest(
        rig=load_rig(profiles_dir() / "rigs" / "simulated.toml"),
        profile=find_profile(profile),
        axis=axis,
        controller=controller,
        duration_s=DURATION_S,
        settle_s=0.5,
        seed=1,
        log_path=log,
    )
    run_test(req)
    h = hashlib.sha256()
    with open(log, "rb") as fh:
        for _s, _c, m in make_reader(fh).iter_messages(topics=["/hil/tick"], log_time_order=True):
            h.update(m.data)
    log.unlink()
    return h.hexdigest()


def digests(selected=None) -> dict[str, str]:
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for profile, axis, controller in selected or cases():
            out[f"{profile}/{axis}/{controller}"] = digest(profile, axis, controller, Path(tmp))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    group = ap.add_mutually_exclusive_group(required=True)
    group.add_argument("--write", type=Path, help="write the digests to this JSON file")
    group.add_argument("--check", type=Path, help="compare with this JSON file")
    ap.add_argument("--only", nargs="+", metavar="PROFILE/AXIS/CONTROLLER", help="these cases")
    args = ap.parse_args()
    selected = None
    if args.only and args.write:
        print("--only checks a subset; --write records every case")
        return 2
    if args.only:
        known = {"/".join(c): c for c in cases()}
        unknown = [k for k in args.only if k not in known]
        if unknown:
            print(f"unknown cases: {', '.join(unknown)} (allowed: {', '.join(sorted(known))})")
            return 2
        selected = [known[k] for k in args.only]
    now = digests(selected)
    if args.write:
        args.write.parent.mkdir(parents=True, exist_ok=True)
        args.write.write_text(json.dumps(now, indent=1, sort_keys=True) + "\n")
        print(f"{len(now)} digests written to {args.write}")
        return 0
    before = json.loads(args.check.read_text())
    changed = sorted(k for k in now if before.get(k) != now[k])
    if args.write is None and selected is None:
        changed += sorted(k for k in before if k not in now)  # a case recorded, no longer run
    print(f"{len(now) - len(changed)} of {len(now)} runs byte-identical")
    for k in changed:
        print(f"  differs: {k}")
    return 1 if changed else 0


if __name__ == "__main__":
    sys.exit(main())
