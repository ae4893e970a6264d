"""What the thesis's margins alone allow (issue 22): ``hil design --band`` keeps only designs
within the margin window, is reproducible for a seed, and holds the thesis's cells."""

import json

import pytest

from hil.control.band import band, band_rows
from hil.control.loop_model import analyze
from hil.control.design_space import space_of, with_values
from hil.thesis import REFERENCES
from tests.conftest import invoke_hil


def test_every_kept_design_lies_in_the_window_and_the_band_spans_them(sim_rig):
    b = band(sim_rig.spec, "el", "lte", samples=2, refine=1)
    assert b.found >= 2 and b.samples == 3 + 10  # the rig's design, 2 Sobol' points, 10 steps
    for variables, margins, cells in b.designs[:4]:
        space = space_of("lte")
        table, values = space.apply(sim_rig.spec, "el", {**space.fixed, **variables})
        a = analyze("lte", "el", with_values(sim_rig.spec, table, "el", **values))
        # the band reads margins on 800 frequencies, the report on 2000: the same to 1e-2
        assert a.stable and a.phase_margin_deg == pytest.approx(margins[0], abs=0.02)
        assert abs(a.phase_margin_deg - 40.0) <= 3.0 + 0.02 and abs(a.gain_margin_db - 7.0) <= 1.02
        assert all(lo <= c <= hi for lo, c, hi in zip(b.low, cells, b.high))
    again = band(sim_rig.spec, "el", "lte", samples=2, refine=1)
    assert again.low == b.low and again.high == b.high  # the same seed, the same band
    rows = band_rows(b, REFERENCES["table-3.2"])
    assert [r["frequency_hz"] for r in rows] == [0.5, 1.0, 2.0, 5.0, 10.0]
    assert all(
        r["inside"] == (r["band_urad"][0] <= r["thesis_urad"] <= r["band_urad"][1]) for r in rows
    )


def test_band_json_rows_and_the_widest_window_where_the_thesis_one_is_empty():
    # the azimuth sdf-lqr has no design within 24 +- 3 deg / 3 +- 1 dB (the 160 Hz mode): its
    # band comes from +-6 / +-2, and the row says so
    res = invoke_hil("design --band --axis az --controller sdf-lqr --samples 2 --json")
    assert res.exit_code == 0, res.output
    rows = json.loads(res.output)
    assert len(rows) == 5
    for r in rows:
        assert set(r) >= {
            "axis",
            "controller",
            "frequency_hz",
            "band_urad",
            "thesis_urad",
            "inside",
        }
        assert r["window"] == [24.0, 3.0, 6.0, 2.0] and r["designs"] > 0


def test_band_refuses_a_controller_the_thesis_gives_no_margins_for():
    res = invoke_hil("design --band --controller sdf-ff")
    assert res.exit_code == 2 and "no thesis margins" in res.output
