"""The report's verdict against Table 3.2 (issue 22): each cell pass or fail, the calibrated
column marked as fits, the thesis's ordering per frequency, elevation below azimuth, totals."""

from hil.campaign.report import collect, ordering, verdict
from hil.thesis import FREQUENCIES_HZ, REFERENCES, THESIS_CONTROLLERS

T32 = REFERENCES["table-3.2"]


def _rows(scale):
    """One ok row per Table 3.2 cell, ours = thesis x scale(axis, controller, f)."""
    return [
        {
            "status": "ok",
            "profile_kind": "sinusoid",
            "axis": axis,
            "controller": c,
            "frequency_hz": f,
            "profile": f"p-{f}",
            "stabilization_std_urad": T32[(axis, c, f)] * scale(axis, c, f),
            "thesis_urad": T32[(axis, c, f)],
        }
        for axis in ("az", "el")
        for c in THESIS_CONTROLLERS
        for f in FREQUENCIES_HZ
    ]


VALIDATION = {"tolerance": 0.3, "calibrated_hz": [1.0], "band": "the band holds 31 of 40"}


def test_the_thesis_itself_passes_every_line():
    data = collect(_rows(lambda *k: 1.0))
    text = "\n".join(verdict(data, VALIDATION, "thesis Table 3.2 (simulation)"))
    assert "**fail**" not in text
    assert "calibrated on 1 Hz (8 of 8 fits within)" in text
    assert "32 of 32 predicted cells within +-30 %" in text
    assert "the band holds 31 of 40" in text
    assert "the ordering holds at 5 of 5 frequencies on az" in text
    assert "el < az at 5 of 5" in text
    assert "docs/table-3.2.md" in text


def test_misses_are_named_and_counted():
    # the azimuth lte 1.5x at 10 Hz (a miss, and the ordering there: lte above standard), the
    # elevation sdf-lqr 0.69x at 2 Hz (just outside), the el standard 1 Hz fit 2x
    def scale(axis, c, f):
        if (axis, c, f) == ("az", "lte", 10.0):
            return 1.5
        if (axis, c, f) == ("el", "sdf-lqr", 2.0):
            return 0.69
        if (axis, c, f) == ("el", "standard", 1.0):
            return 2.0
        if (axis, c, f) == ("el", "accel-loop", 1.0):
            return 1.3  # on the edge: passes
        return 1.0

    data = collect(_rows(scale))
    assert ordering(data["az"]) == {0.5: True, 1.0: True, 2.0: True, 5.0: True, 10.0: False}
    text = "\n".join(verdict(data, VALIDATION, "Table 3.2"))
    assert "30 of 32 predicted cells within +-30 %" in text
    assert "(7 of 8 fits within)" in text
    assert "x1.50 **fail**" in text and "x0.69 **fail**" in text and "x2.00 **fail** (fit)" in text
    assert "x1.30 pass (fit)" in text
    assert "the ordering holds at 4 of 5 frequencies on az" in text
    assert "10 Hz **fail**" in text


def test_elevation_above_azimuth_fails_that_frequency():
    data = collect(_rows(lambda axis, c, f: 20.0 if (axis, f) == ("el", 5.0) else 1.0))
    text = "\n".join(verdict(data, None, "Table 3.2"))
    assert "el < az at 4 of 5" in text
    assert "5 Hz **fail**" in text
    assert "40 of 40 cells" not in text  # the 5 Hz elevation cells miss: 36 of 40
    assert "36 of 40 cells within +-30 %" in text
