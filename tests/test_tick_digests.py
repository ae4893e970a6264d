"""Same seed, same bytes: the `/hil/tick` messages of shipped profile x controller runs equal the
digests recorded in tests/data/tick-digests.json (`python tools/tick_digests.py --check` checks
all 154). A change that means to change the numbers re-records them (`--write`) and says why; a
change of structure (issue 24's registries, issue 25's batches) must leave them alone."""

import json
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
