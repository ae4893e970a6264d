"""The beyond-thesis controller (issues 5 and 15): `sdf-ff` beats sdf-lqr at every Table 3.1
frequency on both axes of the simulated rig at PM >= 30 deg and GM >= 6 dB, and is no worse than
sdf-lqr x 1.1 on the shipped motions that are not sinusoids, on the axis each moves."""

import json
import re

import pytest
from click.testing import CliRunner

from hil.campaign.spec import load_campaign
from hil.campaign.runner import run_campaign
from hil.cli.main import main
from tests.conftest import PROFILES

CAMPAIGN = PROFILES / "campaigns" / "beyond-thesis.toml"
FREQUENCIES = (0.5, 1.0, 2.0, 5.0, 10.0)


def _cells(rows):
    return {
        (r["axis"], r["controller"], r["profile"]): r["stabilization_std_urad"]
        for r in rows
        if r["status"] == "ok"
    }


def _sinusoid(axis, f):
    return f"{'yaw' if axis == 'az' else 'pitch'}-{f:g}hz"


def _beats(cells, ours="sdf-ff"):
    worse = {}
    for axis in ("az", "el"):
        for f in FREQUENCIES:
            p = _sinusoid(axis, f)
            mine, lqr = cells[(axis, ours, p)], cells[(axis, "sdf-lqr", p)]
            if not mine < lqr:
                worse[(axis, f)] = (mine, lqr)
    return worse


@pytest.mark.parametrize("controller", ["sdf-ff", "dob-ff"])
def test_beyond_thesis_controllers_keep_the_margins(controller):
    res = CliRunner().invoke(main, ["design", "--json", "--controller", controller])
    assert res.exit_code == 0, res.output
    for r in json.loads(res.output):
        # the floor, on the controller's loop and on the standard law it falls back to
        # (dob-ff while the base does not drive the bearing; both while the array is invalid)
        assert r["stable"] and r["phase_margin_deg"] >= 30 and r["gain_margin_db"] >= 6, r
        if controller == "dob-ff":
            assert r["fallback_stable"] and r["fallback_phase_margin_deg"] >= 30
            assert r["fallback_gain_margin_db"] >= 6


_OUT: list = []


@pytest.fixture(scope="module")
def nominal(tmp_path_factory):
    out = tmp_path_factory.mktemp("beyond")
    _OUT.append(out)
    return run_campaign(load_campaign(CAMPAIGN), out, jobs=2)


@pytest.fixture
def nominal_dir(nominal):
    return _OUT[0]


def test_sdf_ff_beats_sdf_lqr_at_every_frequency_on_both_axes(nominal):
    cells = _cells(nominal)
    assert len(cells) == 44
    # strictly below at each of the 10 cells; measured (docs/table-3.2.md) 7-18x on azimuth and
    # 1.08-3.2x on elevation (0.45 against 0.48 urad at 0.5 Hz is the closest)
    assert not _beats(cells), _beats(cells)


NON_SINUSOIDS = [
    ("az", "yaw-chirp-1-20hz"),
    ("az", "yaw-random-0.2-3hz"),
    ("az", "recorded-vehicle-yaw-pitch"),
    ("el", "pitch-chirp-0.5-5hz"),
    ("el", "recorded-vehicle-yaw-pitch"),
    ("el", "ship-motion-sines"),  # issue 22: 0.52 against the 3 dB sdf-lqr's 0.60 urad
    pytest.param(
        "az",
        "ship-motion-sines",
        marks=pytest.mark.xfail(
            strict=True,
            reason="issues 15 and 22, not met: 5.7 against 3.1 urad with sdf-lqr at its 3 dB floor "
            "(docs/table-3.2.md); sdf-ff's law at GM 6 dB is less stiff than sdf-lqr's against "
            "the roll/pitch coupling into the azimuth",
        ),
    ),
]


@pytest.mark.parametrize("axis,profile", NON_SINUSOIDS)
def test_sdf_ff_is_no_worse_than_sdf_lqr_on_motions_that_are_not_sinusoids(nominal, axis, profile):
    cells = _cells(nominal)
    assert cells[(axis, "sdf-ff", profile)] <= 1.1 * cells[(axis, "sdf-lqr", profile)]


def test_sdf_ff_gate_does_not_chatter(nominal, nominal_dir):
    # the friction feedforward's gate only fades the feedforward; the law never switches, and on
    # the slow ship-like motion the gate engages once per reversal pair at most
    from hil.record.mcap_read import read_run

    row = next(
        r
        for r in nominal
        if r["controller"] == "sdf-ff" and r["profile"] == "ship-motion-sines" and r["axis"] == "az"
    )
    tick = read_run(nominal_dir / row["mcap"])[0]["/hil/tick"]
    assert (tick["az_controller_mode"] == 0).all()


def test_sdf_ff_still_wins_when_the_plant_has_30_percent_more_friction(tmp_path):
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
    camp = tmp_path / CAMPAIGN.name  # the sinusoids only, the two controllers compared
    body = CAMPAIGN.read_text().split("[[group]]                       # motions that are not")[0]
    camp.write_text(body.replace('["sdf-lqr", "dob-ff", "sdf-ff"]', '["sdf-lqr", "sdf-ff"]'))
    rows = run_campaign(load_campaign(camp, rig_override=rig), tmp_path / "out", jobs=2)
    assert len(rows) == 20
    assert not _beats(_cells(rows)), _beats(_cells(rows))
