"""Issue 5's last line: a controller beyond the thesis that beats sdf-lqr at every Table 3.1
frequency on both axes of the simulated rig, with PM >= 30 deg and GM >= 6 dB."""

import json
import re

import pytest
from click.testing import CliRunner

from hil.campaign.spec import load_campaign
from hil.campaign.runner import run_campaign
from hil.cli.main import main
from tests.conftest import PROFILES

CAMPAIGN = PROFILES / "campaigns" / "beyond-thesis.toml"


def _cells(rows):
    return {
        (r["axis"], r["controller"], r["frequency_hz"]): r["stabilization_std_urad"]
        for r in rows
        if r["status"] == "ok"
    }


def _beats(cells):
    worse = {}
    for axis in ("az", "el"):
        for f in (0.5, 1.0, 2.0, 5.0, 10.0):
            ours, lqr = cells[(axis, "dob-ff", f)], cells[(axis, "sdf-lqr", f)]
            if not ours < lqr:
                worse[(axis, f)] = (ours, lqr)
    return worse


def test_dob_ff_keeps_the_margins_in_both_modes():
    res = CliRunner().invoke(main, ["design", "--json", "--controller", "dob-ff"])
    assert res.exit_code == 0, res.output
    for r in json.loads(res.output):
        # the floor, on the observer's loop and on the standard law it falls back to
        assert r["stable"] and r["phase_margin_deg"] >= 30 and r["gain_margin_db"] >= 6, r
        assert r["fallback_stable"] and r["fallback_phase_margin_deg"] >= 30
        assert r["fallback_gain_margin_db"] >= 6


@pytest.fixture(scope="module")
def nominal(tmp_path_factory):
    out = tmp_path_factory.mktemp("beyond")
    return run_campaign(load_campaign(CAMPAIGN), out, jobs=2)


def test_dob_ff_beats_sdf_lqr_at_every_frequency_on_both_axes(nominal):
    cells = _cells(nominal)
    assert len(cells) == 30
    # strictly below at each of the 10 cells; measured margins are 2.5-7x on azimuth and
    # 1.2-2.4x on elevation (README), so seed-to-seed noise cannot flip one
    assert not _beats(cells), _beats(cells)
    # and the friction feedforward is what does it: dob-ff is below dob everywhere too
    for (axis, ctl, f), v in cells.items():
        if ctl == "dob-ff":
            assert v < cells[(axis, "dob", f)]


def test_dob_ff_still_wins_when_the_plant_has_30_percent_more_friction(tmp_path):
    # the feedforward keeps the identified friction (0.14 / 0.011 N m); the plant's bearings
    # get 30 % more, and sdf-lqr runs on the same plant
    text = (PROFILES / "rigs" / "simulated.toml").read_text()
    for old in ("0.140", "0.011"):
        new = f"{float(old) * 1.3:.4f}"
        text, n = re.subn(
            rf"^(coulomb_friction_nm|stiction_nm) = {old}", rf"\1 = {new}", text, flags=re.M
        )
        assert n == 2
    rig = tmp_path / "rig.toml"
    rig.write_text(text)
    camp = tmp_path / CAMPAIGN.name  # without dob: the two controllers compared
    camp.write_text(
        CAMPAIGN.read_text().replace('["sdf-lqr", "dob", "dob-ff"]', '["sdf-lqr", "dob-ff"]')
    )
    rows = run_campaign(load_campaign(camp, rig_override=rig), tmp_path / "out", jobs=2)
    assert len(rows) == 20
    assert not _beats(_cells(rows)), _beats(_cells(rows))
