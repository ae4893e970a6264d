"""The thesis's filter figures (3.2.3, 3.2.4) and the analysis that reproduces them (issue 3)."""

import json
import math

import numpy as np
import pytest
from click.testing import CliRunner

from hil.cli.main import main
from hil.estimation.kalman import FusedRateFilter
from hil.estimation.filter_analysis import analyze, motion_response, output_variances, steady_state


def cli_json(*args):
    res = CliRunner().invoke(main, ["analyze", "filter", *args, "--json"])
    assert res.exit_code == 0, res.output
    return json.loads(res.output)


def test_fused_filter_reproduces_the_thesis_acceleration_variance():
    r = cli_json("--q", "1e9", "--r-rate", "0.0054", "--r-accel", "58.25")
    for key in (
        "rate_var",
        "accel_var",
        "rate_bw_3db_hz",
        "rate_bw_90deg_hz",
        "accel_bw_3db_hz",
        "accel_bw_90deg_hz",
        "dt",
    ):
        assert key in r
    assert r["dt"] == 2e-4  # the thesis's 5 kHz step reproduces its figures
    # within 5 % of the thesis's 38.64 (issue 3's acceptance)
    assert r["accel_var"] == pytest.approx(38.64, rel=0.05)
    # the rate figure is reported beside the thesis's, with the discrepancy explained
    assert r["thesis_rate_var"] == 0.00022 and "twice ours" in r["note"]
    assert r["rate_var"] == pytest.approx(0.00011, rel=0.02)


def test_rate_only_filter_reproduces_the_thesis_figures():
    # within 5 % of the thesis's 38.6 and 0.00022 (issue 3's acceptance)
    assert cli_json("--rate-only", "--q", "125000")["accel_var"] == pytest.approx(38.6, rel=0.05)
    assert cli_json("--rate-only", "--q", "750")["rate_var"] == pytest.approx(0.00022, rel=0.05)


def test_fused_filter_has_the_higher_bandwidth_at_equal_output_noise():
    inf = math.inf
    fused = analyze(2e-4, 1e9, 0.0054, 58.25)
    ro_accel = analyze(2e-4, 125000, 0.0054, 58.25, rate_only=True)  # equal accel noise
    ro_rate = analyze(2e-4, 750, 0.0054, 58.25, rate_only=True)  # equal rate noise
    # Fig. 3.14: the rate-only filter passes -90 deg before 60 Hz, the fused one not below 2 kHz
    assert ro_accel["accel_bw_90deg_hz"] < 60
    assert (fused["accel_bw_90deg_hz"] or inf) > ro_accel["accel_bw_90deg_hz"]
    assert (fused["rate_bw_90deg_hz"] or inf) >= (ro_rate["rate_bw_90deg_hz"] or inf)
    # Fig. 3.15: bandwidth (-3 dB or -90 deg, whichever first) of the rate output
    assert fused["rate_bandwidth_hz"] > 10 * ro_rate["rate_bandwidth_hz"]
    assert fused["accel_bandwidth_hz"] > 10 * ro_accel["accel_bandwidth_hz"]


@pytest.mark.parametrize(
    "dt,q,r_rate,r_accel,rate_only",
    [
        (1e-3, 1e9, 0.0054, 58.25, False),
        (5e-4, 3e7, 0.02, 10.0, False),
        (2e-3, 2e4, 0.001, 1.0, True),
    ],
)
def test_any_dt_q_r_gives_what_the_discrete_filter_gives(dt, q, r_rate, r_accel, rate_only):
    """The analytic variances and responses against the running hot-path filter itself."""
    f = steady_state(dt, q, r_rate, None if rate_only else r_accel, rate_only)
    rate_var, accel_var = output_variances(f)
    rng = np.random.default_rng(11)
    n = 60000
    kf = FusedRateFilter(dt, q, r_rate, r_accel, rate_only)  # degree units in, SI inside
    zr = rng.standard_normal(n) * math.sqrt(r_rate) * math.pi / 180
    za = rng.standard_normal(n) * math.sqrt(r_accel) * math.pi / 180
    out = np.zeros((n, 2))
    for k in range(n):
        kf.step(zr[k], za[k])
        out[k] = kf.rate, kf.accel
    got = out[2000:].var(axis=0) / (math.pi / 180) ** 2
    # Monte Carlo of 58 000 correlated samples: 6 % covers the estimate's spread with margin
    assert got[0] == pytest.approx(rate_var, rel=0.06)
    assert got[1] == pytest.approx(accel_var, rel=0.06)
    # frequency response at one frequency: drive the filter with a clean sinusoidal motion
    freq = 0.05 / dt
    kf = FusedRateFilter(dt, q, r_rate, r_accel, rate_only)
    t = np.arange(8000) * dt
    w = 2 * math.pi * freq
    est = np.zeros(t.size)
    for k in range(t.size):
        kf.step(math.sin(w * t[k]), w * math.cos(w * t[k]))
        est[k] = kf.rate
    ref = np.exp(1j * w * t[4000:])
    measured = 2j * np.mean(est[4000:] * np.conj(ref))  # est = Im(H exp(jwt)) -> phasor H
    h_rate, _ = motion_response(f, np.array([freq]))
    assert measured == pytest.approx(h_rate[0], abs=2e-3)


def test_dt_option_changes_the_figures():
    a = cli_json("--dt", "0.001")
    b = cli_json("--dt", "0.0002")
    assert a["dt"] == 0.001 and a["accel_var"] == pytest.approx(53.45, rel=0.01)
    assert b["accel_var"] < a["accel_var"]


def test_plot_is_written(tmp_path):
    out = tmp_path / "bode.png"
    cli_json("--plot", str(out))
    assert out.stat().st_size > 10000


def test_bad_option_is_refused():
    res = CliRunner().invoke(main, ["analyze", "filter", "--q", "-1"])
    assert res.exit_code == 2 and "--q" in res.output


def test_no_step_or_q_convention_reproduces_all_four_thesis_figures():
    from hil.estimation.filter_analysis import convention_table
    from hil.thesis import THESIS_FILTER

    def close(v, ref):
        return abs(v / ref - 1) <= 0.05  # the 5 % of issue 3's acceptance

    rows = convention_table()
    keys = ("fused_rate_var", "fused_accel_var", "rate_only_accel_var", "rate_only_rate_var")
    thesis = (
        THESIS_FILTER["fused_rate_var"],
        THESIS_FILTER["fused_accel_var"],
        THESIS_FILTER["rate_only_accel_var"],
        THESIS_FILTER["rate_only_rate_var"],
    )
    hits = [[close(r[k], t) for k, t in zip(keys, thesis)] for r in rows]
    assert not any(all(h) for h in hits)
    # Q per step at 0.2 ms reproduces the other three (the docstring's claim)
    best = next(r for r in rows if r["dt"] == 2e-4 and r["q_convention"] == "per step")
    assert [close(best[k], t) for k, t in zip(keys, thesis)] == [False, True, True, True]
