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
