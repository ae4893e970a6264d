"""Same seed, same bytes, on every machine: the `/hil/tick` messages of shipped profile x
controller runs equal the digests recorded in tests/data/tick-digests.json (`python
tools/tick_digests.py --check` checks all 154). A change that means to change the numbers
re-records them (`--write`) and says why; a change of structure must leave them alone.

The digests do not depend on the CPU (docs/reproducibility.md): every number a run is made of
comes from IEEE-754 operations that every machine rounds alike (hil.portable_math,
hil.portable_linalg, hil.control.filter_sections). The second test holds them to that in a
process whose libm, numpy, OpenBLAS and numba all take other code paths than this one's."""

import json
import os
import platform
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import ROOT

sys.path.insert(0, str(ROOT / "tools"))

import tick_digests  # noqa: E402

RECORDED = json.loads((ROOT / "tests" / "data" / "tick-digests.json").read_text())
SUBSET = [
    (profile, axis, controller)
    for profile, axis, controller in tick_digests.cases()
    if (profile, axis) in (("yaw-1hz", "az"), ("pitch-5hz", "el"), ("yaw-chirp-1-20hz", "az"))
]


def test_the_subset_covers_every_controller_and_the_record_every_case():
    from hil.config.controllers import controller_names

    assert {c for _p, _a, c in SUBSET} == set(controller_names())
    assert set(RECORDED) == {f"{p}/{a}/{c}" for p, a, c in tick_digests.cases()}


@pytest.mark.parametrize("profile, axis, controller", SUBSET)
def test_tick_bytes_are_the_recorded_ones(tmp_path: Path, profile, axis, controller):
    got = tick_digests.digest(profile, axis, controller, tmp_path)
    assert got == RECORDED[f"{profile}/{axis}/{controller}"]


def other_cpu_paths(cache: Path) -> dict[str, str]:
    """An environment in which every CPU-dispatched library takes another path than by
    default: glibc's libm without its FMA/AVX2 variants, numpy without its AVX2/FMA/AVX-512
    loops, OpenBLAS on an older core's kernels, numba compiling for a generic CPU (in a cache
    of its own)."""
    env = dict(os.environ, NUMBA_CPU_NAME="generic", NUMBA_CACHE_DIR=str(cache))
    if platform.machine() in ("x86_64", "AMD64"):
        env["NPY_DISABLE_CPU_FEATURES"] = "AVX2 FMA3 AVX512F AVX512CD AVX512_SKX"
        env["GLIBC_TUNABLES"] = "glibc.cpu.hwcaps=-AVX2,-FMA,-AVX512F"
        env["OPENBLAS_CORETYPE"] = "Nehalem"
    return env


# one case per controller, over the three profiles (a sine, a chirp through the tables, both axes)
OTHER_PATHS = ["yaw-1hz/az/standard", "yaw-1hz/az/sdf-lqr", "pitch-5hz/el/lte",
               "pitch-5hz/el/accel-loop", "pitch-5hz/el/sdf-ff", "yaw-chirp-1-20hz/az/dob",
               "yaw-chirp-1-20hz/az/dob-ff"]  # fmt: skip


def test_other_cpu_code_paths_give_the_same_bytes(tmp_path: Path):
    assert {k.split("/")[2] for k in OTHER_PATHS} == {c for _p, _a, c in SUBSET}
    res = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "tick_digests.py"), "--check",
         str(ROOT / "tests" / "data" / "tick-digests.json"), "--only", *OTHER_PATHS],
        env=other_cpu_paths(tmp_path / "numba"), cwd=ROOT, capture_output=True, text=True,
        timeout=600,
    )  # fmt: skip
    assert res.returncode == 0, res.stdout + res.stderr
    assert f"{len(OTHER_PATHS)} of {len(OTHER_PATHS)} runs byte-identical" in res.stdout
