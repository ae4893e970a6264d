"""`hil identify noise` on the simulated rig (thesis 3.2.1-3.2.2)."""

import json

import pytest
from click.testing import CliRunner

from hil.cli.main import main


def test_identify_noise_recovers_the_configured_covariances(tmp_path):
    res = CliRunner().invoke(
        main, ["identify", "noise", "--duration", "20", "--out", str(tmp_path), "--json"]
    )
    assert res.exit_code == 0, res.output
    signals = {s["name"]: s for s in json.loads(res.output)["signals"]}
    for axis in "xyz":
        # within 10 % (issue 3); 20 000 samples estimate a variance to 1 % (1 sigma)
        assert signals[f"gyro_{axis}"]["variance"] == pytest.approx(0.0054, rel=0.10)
        assert signals[f"alpha_{axis}"]["variance"] == pytest.approx(58.25, rel=0.10)
        # white and Gaussian by construction: the tests must not reject at 0.1 %
        assert signals[f"gyro_{axis}"]["ljung_box_p"] > 1e-3
        assert signals[f"alpha_{axis}"]["normality_p"] > 1e-3
        assert (tmp_path / f"noise_gyro_{axis}.png").stat().st_size > 5000
        assert (tmp_path / f"noise_alpha_{axis}.png").exists()


def test_ljung_box_equals_the_reference_implementation():
    """The statistic and p-value of statsmodels' acorr_ljungbox (0.14, lags=[20]) on these two
    seeded series, recorded before statsmodels left the dependencies: white noise (p ~ 0.045)
    and a 3-point moving average of it (strongly autocorrelated). 1e-9: the same arithmetic."""
    import numpy as np

    from hil.identify.noise import ljung_box

    rng = np.random.default_rng(5)
    x = rng.standard_normal(2000)
    y = np.convolve(rng.standard_normal(2100), np.ones(3) / 3, mode="valid")[:2000]
    q, p = ljung_box(x, 20)
    assert q == pytest.approx(31.849759360209244, rel=1e-9)
    assert p == pytest.approx(0.04492575276002889, rel=1e-9)
    q, p = ljung_box(y, 20)
    assert q == pytest.approx(1192.715405813644, rel=1e-9)
    assert p == pytest.approx(2.701044424344687e-240, rel=1e-6)


def test_no_dependency_pulls_pandas_or_statsmodels():
    # the package's requirements, followed through the installed metadata (markers evaluated,
    # extras not taken): statsmodels was dropped, and nothing else brings pandas (~150 MB)
    import importlib.metadata as md
    import re

    from packaging.requirements import Requirement

    seen: set[str] = set()
    todo = ["hil-gimbal"]
    while todo:
        name = todo.pop()
        key = re.sub(r"[-_.]+", "-", name).lower()
        if key in seen:
            continue
        seen.add(key)
        try:
            reqs = md.requires(name) or []
        except md.PackageNotFoundError:
            continue
        for text in reqs:
            req = Requirement(text)
            if req.marker is None or req.marker.evaluate({"extra": ""}):
                todo.append(req.name)
    assert "numpy" in seen and "eclipse-zenoh" in seen and "foxglove-sdk" in seen
    assert not {"pandas", "statsmodels"} & seen, sorted(seen)
