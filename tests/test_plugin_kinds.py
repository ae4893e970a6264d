"""Kinds defined under ``tests/plugins`` and registered without touching ``hil/``, each as
CONTRIBUTING.md's recipe has it: a controller (:mod:`tests.plugins.pi_rate`: accepted by the rig
file, designed, tuned, run and listed), a rig kind (:mod:`tests.plugins.lab_rig`: its tables,
rule, faults, hardware and Dask flags asked by the rig file, fault plans and campaigns) and a
profile kind (:mod:`tests.plugins.burst`: checked, listed and run). In-process by a
``register`` call, and in fresh processes by the entry points of a plug-in distribution (a
``.dist-info`` on PYTHONPATH, as ``pip install`` of a plug-in package leaves)."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
import subprocess
import tomllib

import pytest
from click.testing import CliRunner

from hil.cli.main import main
from hil.config.controllers import CONTROLLERS
from hil.config.registry import PluginError
from hil.config.rigfile import RigFile, load_rig
from hil.config.validation import ConfigError, validate
from tests.conftest import HIL, PROFILES, ROOT
from tests.plugins import burst, lab_rig, pi_rate


@pytest.fixture
def registered():
    CONTROLLERS.register("pi-rate", pi_rate.KIND)
    yield pi_rate.KIND
    CONTROLLERS.unregister("pi-rate")


def _rig(tmp_path, extra: str = pi_rate.RIG_TABLES):
    path = tmp_path / "pi.toml"
    path.write_text((PROFILES / "rigs" / "simulated.toml").read_text() + extra)
    return path


def test_the_rig_file_checks_a_registered_kinds_table(tmp_path, registered):
    spec = load_rig(_rig(tmp_path)).spec
    assert spec.controllers.pi_rate.az.kp == 5.0
    bad = _rig(tmp_path, pi_rate.RIG_TABLES.replace("kp = 5.0", "kp = -1.0"))
    with pytest.raises(ConfigError) as err:
        load_rig(bad)
    text = str(err.value)
    assert "controllers.pi_rate.az.kp" in text and "-1.0" in text, text
    assert "allowed: > 0 and <= 1000000.0" in text, text  # the kind's own bounds


def test_an_unregistered_table_is_refused_naming_the_tables_there_are(tmp_path):
    with pytest.raises(ConfigError) as err:
        load_rig(_rig(tmp_path))
    text = str(err.value)
    assert "controllers.pi_rate" in text and "unknown key" in text and "sdf_lqr" in text, text


def test_the_kind_is_designed_tuned_and_run(tmp_path, registered):
    from hil.control.loop_model import design_report
    from hil.control.tuning import tune

    spec = load_rig(_rig(tmp_path)).spec
    rows = {r["axis"]: r for r in design_report(spec, controllers=["pi-rate"])}
    assert set(rows) == {"az", "el"}
    for r in rows.values():
        assert r["stable"] and r["gains"]["kp"] > 0 and "kv" not in r["gains"]
        assert r["phase_margin_deg"] > 20 and r["gain_margin_db"] > 3  # a sane ~20 Hz PI
        assert all(v > 0 for v in r["predicted_std_urad"].values())  # linear: predicted
    values, tuned = tune(spec, "az", "pi-rate", pm=40.0, gm=8.0, max_evaluations=30)
    pm, gm = values["margins"]["pi-rate"]
    assert pm >= 40.0 - 0.5 and gm >= 8.0 - 0.1, values  # the minimums, within the rounding
    assert tuned.controllers.pi_rate.az.kp != spec.controllers.pi_rate.az.kp
    res = CliRunner().invoke(
        main,
        ["run", "--rig", str(_rig(tmp_path)), "--controller", "pi-rate", "--axis", "az",
         "--profile", "yaw-1hz", "--duration", "3", "--log", str(tmp_path / "pi.mcap"), "--json"],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    err = out["stabilization_std_urad"]
    assert out["controller"] == "pi-rate" and math.isfinite(err) and 0 < err < 1000, out
    # a law of its own has no compiled step: it runs tick by tick, and the run says so
    assert out["batched"] is False and "declares no compiled step" in res.stderr


def test_a_kind_that_is_not_one_is_refused_by_name():
    with pytest.raises(PluginError, match="not a controller kind"):
        CONTROLLERS.register("half", object())
    assert "half" not in CONTROLLERS
    with pytest.raises(PluginError, match="registered twice"):
        CONTROLLERS.register("standard", pi_rate.KIND)


@pytest.fixture
def plugin_path(tmp_path):
    """PYTHONPATH with a plug-in distribution declaring ``pi-rate`` under ``hil.controllers``."""
    site = tmp_path / "site"
    info = site / "hil_test_plugins-0.1.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: hil-test-plugins\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(
        "[hil.controllers]\npi-rate = tests.plugins.pi_rate:KIND\n\n"
        "[hil.rigs]\nlab-sim = tests.plugins.lab_rig:KIND\n\n"
        "[hil.profile_kinds]\nburst = tests.plugins.burst:BurstProfile\n"
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(site), str(ROOT)]))
    return env


def _hil(args: list[str], env) -> subprocess.CompletedProcess:
    return subprocess.run(
        [*HIL, *args], env=env, cwd=ROOT, capture_output=True, text=True, timeout=600
    )


def test_an_installed_plugin_is_listed_designed_tuned_and_run(tmp_path, plugin_path):
    rig = str(_rig(tmp_path))
    r = _hil(["--help"], plugin_path)
    assert r.returncode == 0 and "pi-rate" in r.stdout.split("Controllers")[1], r.stdout
    r = _hil(["run", "--help"], plugin_path)
    assert "pi-rate" in r.stdout, r.stdout
    r = _hil(["check", rig], plugin_path)
    assert r.returncode == 0, r.stdout + r.stderr
    r = _hil(
        ["design", "--rig", rig, "--controller", "pi-rate", "--axis", "el", "--json"], plugin_path
    )
    assert r.returncode == 0, r.stderr
    (row,) = json.loads(r.stdout)
    assert row["controller"] == "pi-rate" and row["stable"], row
    r = _hil(
        ["design", "--rig", rig, "--tune", "--controller", "pi-rate", "--axis", "az",
         "--pm", "40", "--gm", "8", "--evaluations", "20", "--json"],
        plugin_path,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    (row,) = json.loads(r.stdout)
    assert row["tuned"] is not None and row["phase_margin_deg"] >= 39.5, row
    r = _hil(
        ["run", "--rig", rig, "--controller", "pi-rate", "--profile", "pitch-1hz", "--axis",
         "el", "--duration", "2", "--log", str(tmp_path / "el.mcap"), "--json"],
        plugin_path,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["controller"] == "pi-rate"
    # without the plug-in the same file is refused, naming the table
    r = _hil(["check", rig], dict(plugin_path, PYTHONPATH=str(ROOT)))
    assert r.returncode == 2 and "controllers.pi_rate" in r.stdout + r.stderr


def test_a_plugin_that_cannot_load_is_one_line_naming_it(tmp_path, plugin_path):
    info = next((tmp_path / "site").glob("*.dist-info"))
    (info / "entry_points.txt").write_text(
        "[hil.controllers]\nbroken = tests.plugins.nowhere:KIND\n"
    )
    r = _hil(["check", str(PROFILES / "rigs" / "simulated.toml")], plugin_path)
    assert r.returncode == 2, r.stdout + r.stderr
    assert (
        "broken" in r.stderr and "tests.plugins.nowhere" in r.stderr and "Traceback" not in r.stderr
    )


@pytest.fixture
def lab_kinds():
    from hil.config.rig_kinds import RIG_KINDS
    from hil.profiles.loader import PROFILE_KINDS

    RIG_KINDS.register("lab-sim", lab_rig.KIND)
    PROFILE_KINDS.register("burst", burst.BurstProfile)
    yield
    RIG_KINDS.unregister("lab-sim")
    PROFILE_KINDS.unregister("burst")


def _lab_rig(tmp_path, extra: str = "") -> str:
    text = (PROFILES / "rigs" / "simulated.toml").read_text()
    text = text.replace('kind = "simulated"', 'kind = "lab-sim"', 1) + extra
    path = tmp_path / "lab.toml"
    path.write_text(text)
    return str(path)


def test_a_registered_rig_kind_is_asked_by_the_rig_file_fault_plans_and_campaigns(
    tmp_path, lab_kinds
):
    from hil.campaign.runner import CampaignInterrupted, run_campaign
    from hil.campaign.spec import load_campaign
    from hil.config.faults import load_faults

    assert load_rig(_lab_rig(tmp_path)).spec.kind == "lab-sim"
    data = tomllib.loads(Path(_lab_rig(tmp_path)).read_text())
    bench = tomllib.loads((PROFILES / "rigs" / "bench.toml").read_text())
    for change, problem in (
        ({"daq": bench["daq"]}, "a lab-sim rig takes no [daq] table"),
        ({"safety": {"max_stall_ms": 80}}, "safety.max_stall_ms = 80: a lab-sim rig stops"),
    ):
        with pytest.raises(ConfigError) as err:
            validate(RigFile, {**data, **change}, "lab.toml")
        assert problem in str(err.value), str(err.value)
    plan = tmp_path / "stuck.toml"
    plan.write_text('[[faults]]\nkind = "channel_stuck"\nchannel = 0\nstart_s = 1.0\n')
    with pytest.raises(
        ConfigError, match="a lab-sim rig cannot inject it .allowed on lab-sim: compute_stall"
    ):
        load_faults(plan, "lab-sim")
    (tmp_path / "c").mkdir()
    camp = tmp_path / "c" / "lab.toml"
    camp.write_text(
        f'name = "lab"\nrig = "{_lab_rig(tmp_path)}"\nduration_s = 1.0\nsettle_s = 0.2\n'
        '[[group]]\naxes = ["az"]\ncontrollers = ["standard"]\nprofiles = ["yaw-1hz", "yaw-2hz"]\n'
    )
    checked = load_campaign(camp)
    asked = []
    with pytest.raises(CampaignInterrupted):  # hardware: one at a time, asked before each
        run_campaign(
            checked, tmp_path / "o", jobs=4, confirm=lambda run: asked.append(run) and False
        )
    assert len(asked) == 1
    res = CliRunner().invoke(
        main, ["campaign", str(camp), "--executor", "dask-local", "--yes", "--no-report"]
    )
    assert res.exit_code == 2 and "a lab-sim rig's runs go one at a time" in res.output


def test_a_registered_profile_kind_is_checked_and_run(tmp_path, lab_kinds):
    from hil.profiles.loader import load_profile

    path = tmp_path / "burst-2hz.toml"
    path.write_text(burst.PROFILE.format(name="burst-2hz"))
    prof = load_profile(path)
    pos = prof.tables()["yaw"][0]
    assert abs(pos).max() == pytest.approx(2.0 * math.pi / 180, rel=2e-3)  # half of 4 deg p-p
    assert prof.summary()["frequency_hz"] == 2.0
    assert prof.base_arrays().active_dofs() == [0]
    bad = tmp_path / "burst-bad.toml"
    bad.write_text(burst.PROFILE.format(name="burst-bad").replace("cycles = 6", "cycles = 1"))
    with pytest.raises(ConfigError, match="cycles"):
        load_profile(bad)
    res = CliRunner().invoke(
        main,
        ["run", "--profile", str(path), "--axis", "az", "--duration", "4", "--json",
         "--log", str(tmp_path / "b.mcap")],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    assert json.loads(res.output)["stabilization_std_urad"] > 0


def test_installed_rig_and_profile_kinds_run_in_a_fresh_process(tmp_path, plugin_path):
    prof = tmp_path / "burst-2hz.toml"
    prof.write_text(burst.PROFILE.format(name="burst-2hz"))
    rig = _lab_rig(tmp_path)
    r = _hil(["check", rig, str(prof)], plugin_path)
    assert r.returncode == 0 and "lab-sim rig" in r.stdout and "burst profile" in r.stdout, (
        r.stdout + r.stderr
    )
    r = _hil(["rig", "new", "--help"], plugin_path)
    assert r.returncode == 0
    r = _hil(
        ["run", "--rig", rig, "--profile", str(prof), "--axis", "az", "--duration", "2", "--json",
         "--log", str(tmp_path / "lab.mcap")],
        plugin_path,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["profile"] == "burst-2hz" and out["stabilization_std_urad"] > 0


def test_an_unregistered_kind_is_one_line_naming_the_field_and_the_registered_ones(tmp_path):
    camp = tmp_path / "c.toml"
    camp.write_text(
        'name = "c"\nrig = "simulated"\n[[group]]\naxes = ["az"]\ncontrollers = ["bogus"]\n'
        'profiles = ["yaw-1hz"]\n'
    )
    rig = tmp_path / "hexapod.toml"
    rig.write_text(
        (PROFILES / "rigs" / "simulated.toml")
        .read_text()
        .replace('kind = "simulated"', 'kind = "hexapod"', 1)
    )
    res = CliRunner().invoke(main, ["check", str(camp), str(rig)])
    assert res.exit_code == 2 and "Traceback" not in res.output
    assert (
        "field `group.0.controllers.0` = 'bogus': allowed standard, lte, accel-loop, sdf-lqr, "
        "dob, dob-ff, sdf-ff" in res.output
    ), res.output
    assert (
        "field `kind` = 'hexapod': no rig kind 'hexapod' is installed (allowed: bench, "
        "bench-sim, simulated)" in res.output
    ), res.output
