"""Rig and profile files: every shipped file validates; bad files name file, field and range."""

import re

import pytest
from click.testing import CliRunner

from hil.cli.main import main
from hil.config.rigfile import load_rig
from hil.config.validation import ConfigError

from .conftest import PROFILES

SHIPPED = sorted(PROFILES.glob("**/*.toml"))


def test_hil_check_passes_on_every_shipped_file():
    result = CliRunner().invoke(main, ["check", *map(str, SHIPPED)])
    assert result.exit_code == 0, result.output
    assert result.output.count("ok ") == len(SHIPPED)


def mutate(tmp_path, pattern, replacement, name="rig.toml"):
    text = (PROFILES / "rigs" / "simulated.toml").read_text()
    new = re.sub(pattern, replacement, text, count=1, flags=re.M)
    assert new != text
    path = tmp_path / name
    path.write_text(new)
    return path


CASES = [
    (
        "negative inertia",
        r"inertia_kgm2 = 0\.04",
        "inertia_kgm2 = -0.04",
        "axes.az.inertia_kgm2",
        "-0.04",
        "> 0 and <= 100",
    ),
    ("unknown key", r"^\[loop\]", "[loop]\nspeed = 3", "loop.speed", "unknown key", "rate_hz"),
    (
        "11 channels",
        r'^  \{ sensor = "P3", axis = "z".*\n',
        "",
        "accelerometers.channels",
        "11 entries",
        "exactly 12 entries",
    ),
    (
        "13 channels",
        r'^(  \{ sensor = "P3", axis = "z".*\n)',
        r"\1\1",
        "accelerometers.channels",
        "13 entries",
        "exactly 12 entries",
    ),
    (
        "output over 10 V",
        r"output_limit_v = 10\.0",
        "output_limit_v = 12.5",
        "axes.az.output_limit_v",
        "12.5",
        "<= 10",
    ),
]


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_bad_rig_file_names_file_field_value_and_range(tmp_path, case):
    _, pattern, repl, field, value, allowed = case
    path = mutate(tmp_path, pattern, repl)
    with pytest.raises(ConfigError) as info:
        load_rig(path)
    msg = str(info.value)
    assert str(path) in msg and f"`{field}`" in msg and value in msg and allowed in msg
    result = CliRunner().invoke(main, ["check", str(path)])
    assert result.exit_code == 2
    result = CliRunner().invoke(
        main,
        ["run", "--rig", str(path), "--axis", "az", "--profile", "yaw-1hz", "--duration", "0.1"],
    )
    assert result.exit_code == 2 and field in result.output


def test_bad_profile_file_is_refused(tmp_path):
    path = tmp_path / "yaw-1hz.toml"
    path.write_text(
        (PROFILES / "disturbances" / "yaw-1hz.toml")
        .read_text()
        .replace("frequency_hz = 1.0", "frequency_hz = -1.0")
    )
    result = CliRunner().invoke(main, ["check", str(path)])
    assert result.exit_code == 2
    assert "frequency_hz" in result.output and "-1.0" in result.output and "> 0" in result.output


def test_delay_may_be_a_fraction_of_a_substep(tmp_path):
    """A fitted delay is rarely whole substeps: the plant reads between two history rows
    (tests/test_fit_plant.py checks the reading)."""
    path = mutate(tmp_path, r"accel_delay_s = 0\.00075", "accel_delay_s = 0.0008")
    assert load_rig(path).spec.plant.accel_delay_s == 0.0008


def test_bench_rig_needs_daq_channels(tmp_path):
    text = (PROFILES / "rigs" / "bench.toml").read_text().replace(', daq_channel = "Dev1/ai3"', "")
    path = tmp_path / "bench.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=r"missing on accelerometers.channels \[3\]"):
        load_rig(path)
