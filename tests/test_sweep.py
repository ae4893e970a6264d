"""Sweep campaigns: samples of rig parameters as jobs, on the local pool and on a real Dask
cluster (``distributed.LocalCluster``, two worker processes on 127.0.0.1), with a worker
killed mid-sweep; rejected samples, log modes, results.parquet, --resume and the robustness
report."""

from __future__ import annotations

import json
import os
import signal
import threading

import numpy as np
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from hil.campaign.runner import run_campaign
from hil.campaign.spec import load_campaign
from hil.cli.main import main

SWEEP = """
name = "{name}"
rig = "simulated"
duration_s = {duration}
settle_s = 0.5
log = "{log}"

[[group]]
axes = ["az"]
controllers = ["standard", "sdf-lqr"]
profiles = ["yaw-1hz"]

[sweep]
samples = {samples}
seed = 11
method = "{method}"
spec_urad = 40.0

[[sweep.parameter]]
name = "friction"
path = ["axes.az.coulomb_friction_nm", "axes.az.stiction_nm"]
distribution = "scale"
low = 0.7
high = 1.5

[[sweep.parameter]]
name = "gyro delay"
path = "plant.gyro_delay_s"
distribution = "uniform"
low = 0.0005
high = 0.0015
step = 0.000125

[[sweep.parameter]]
name = "inertia"
path = ["plant.azimuth.inertia_kgm2", "plant.elevation.inertia_kgm2"]
distribution = "scale"
low = 0.9
high = 1.1
"""

TIMING = ("wall_s", "realtime_factor")  # wall-clock figures: the only fields that may differ


def sweep_file(
    tmp_path, name="sweep", samples=8, duration=2.0, log="summary", method="sobol", extra=""
):
    path = tmp_path / f"{name}.toml"
    path.write_text(
        SWEEP.format(name=name, samples=samples, duration=duration, log=log, method=method) + extra
    )
    return path


def comparable(rows):
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rows]


@pytest.fixture(scope="module")
def local_rows(tmp_path_factory):
    """The reference: the sweep on the local process pool."""
    tmp = tmp_path_factory.mktemp("local")
    checked = load_campaign(sweep_file(tmp))
    return run_campaign(checked, tmp / "out", jobs=2)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    from distributed import LocalCluster

    c = LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        local_directory=str(tmp_path_factory.mktemp("dask")),  # not the temp folder's own
    )
    yield c
    c.close()


def test_same_seed_same_samples_and_values_in_range(tmp_path):
    a = load_campaign(sweep_file(tmp_path, method="lhs"))
    b = load_campaign(sweep_file(tmp_path, method="lhs"))
    assert [r.overrides for r in a.runs] == [r.overrides for r in b.runs]
    assert len(a.runs) == 16 and len({r.run_id for r in a.runs}) == 16
    for r in a.runs:
        o = dict(r.overrides)
        d = dict(r.draws)
        assert 0.0005 <= o["plant.gyro_delay_s"] <= 0.0015
        assert (
            abs(o["plant.gyro_delay_s"] / 0.000125 - round(o["plant.gyro_delay_s"] / 0.000125))
            < 1e-6
        )
        assert 0.7 <= d["friction"] <= 1.5 and 0.9 <= d["inertia"] <= 1.1
        # the shared draw scales both friction fields and every tensor entry by one factor
        az = a.rig.spec.axes.az
        assert o["axes.az.coulomb_friction_nm"] == pytest.approx(
            az.coulomb_friction_nm * d["friction"], rel=1e-12
        )
        assert o["axes.az.stiction_nm"] / o["axes.az.coulomb_friction_nm"] == pytest.approx(
            az.stiction_nm / az.coulomb_friction_nm
        )
        t = np.array(o["plant.azimuth.inertia_kgm2"])
        np.testing.assert_allclose(
            t, np.array(a.rig.spec.plant.azimuth.inertia_kgm2) * d["inertia"], rtol=1e-12
        )


def test_rows_on_a_dask_cluster_equal_the_local_pool(tmp_path, local_rows, cluster):
    """``--executor dask --scheduler ADDRESS`` on a real two-process cluster."""
    out = tmp_path / "dask"
    args = ["campaign", str(sweep_file(tmp_path)), "--out", str(out), "--no-report"]
    args += ["--executor", "dask", "--scheduler", cluster.scheduler_address, "--json"]
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 0, result.output
    rows = json.loads(result.output.splitlines()[-1])["runs"]
    assert len(rows) == 16 and all(r["status"] == "ok" for r in rows)
    assert comparable(rows) == comparable(local_rows)
    # every overridden value is in the row, and a summary log kept a decimated error trace
    r = rows[0]
    assert {
        "sample",
        "p.plant.gyro_delay_s",
        "p.axes.az.coulomb_friction_nm",
        "draw.inertia",
    } <= set(r)
    assert r["mcap"] is None and not (out / "mcap").exists()
    table = pq.read_table(out / "results.parquet")
    assert table.num_rows == 16
    assert {"p.plant.gyro_delay_s", "draw.friction", "trace_error_urad"} <= set(table.column_names)
    trace = table.column("trace_error_urad").to_pylist()[0]
    assert len(trace) == 100  # 2 s at 50 points per second


def test_a_killed_worker_loses_no_row_and_duplicates_none(tmp_path, local_rows, cluster):
    from distributed import Client

    client = Client(cluster.scheduler_address)
    pids = list(client.run(os.getpid).values())
    killed = threading.Event()
    done = []

    def on_event(kind, info):
        if kind == "done":
            done.append(info["row"]["run_id"])
            if len(done) == 3 and not killed.is_set():
                os.kill(pids[0], signal.SIGKILL)  # a worker process dies with a job in hand
                killed.set()

    checked = load_campaign(sweep_file(tmp_path))
    try:
        rows = run_campaign(
            checked, tmp_path / "out", executor=client.get_executor(pure=False), on_event=on_event
        )
    finally:
        client.close()
    assert killed.is_set()
    assert sorted(done) == sorted(r["run_id"] for r in local_rows)  # each once
    assert comparable(rows) == comparable(local_rows)
    lines = (tmp_path / "out" / "results.jsonl").read_text().splitlines()[1:]
    assert sorted(json.loads(x)["run_id"] for x in lines) == sorted(done)


def test_a_sample_outside_a_fields_range_is_rejected_and_the_sweep_goes_on(tmp_path):
    extra = """
[[sweep.parameter]]
name = "coulomb only"
path = "axes.el.coulomb_friction_nm"
distribution = "uniform"
low = 0.0
high = 0.02
"""
    path = sweep_file(tmp_path, samples=6, duration=1.0, log="none", extra=extra)
    checked = load_campaign(path)
    # el stiction is 0.011 N m: coulomb friction above it is refused by the rig file's rule
    assert checked.rejected and len(checked.rejected) < 6
    rows = run_campaign(checked, tmp_path / "out", jobs=2)
    rej = [r for r in rows if r["status"] == "rejected"]
    assert len(rej) == 2 * len(checked.rejected)
    for r in rej:
        assert "stiction_nm" in r["reason"] and "coulomb_friction_nm" in r["reason"]
        assert r["p.axes.el.coulomb_friction_nm"] > 0.011
    ok = [r for r in rows if r["status"] == "ok"]
    assert len(ok) + len(rej) == 12 and all("error_trace" not in r for r in ok)


@pytest.mark.parametrize(
    "change, words",
    [
        (
            'path = "plant.gyro_delay_s"',
            ["sweep.parameter.1.path", "plant.gyro_delay_sx", "no such field"],
        ),
        ("low = 0.0005", ["sweep.parameter.1", "above high"]),
        ('distribution = "uniform"', ["sweep.parameter.1", "needs mean, std"]),
    ],
)
def test_a_malformed_sweep_fails_before_any_run(tmp_path, change, words):
    text = sweep_file(tmp_path).read_text()
    bad = {
        'path = "plant.gyro_delay_s"': 'path = "plant.gyro_delay_sx"',
        "low = 0.0005": "low = 0.002",
        'distribution = "uniform"': 'distribution = "normal"',
    }[change]
    path = tmp_path / "sweep.toml"
    path.write_text(text.replace(change, bad, 1))
    out = tmp_path / "out"
    result = CliRunner().invoke(main, ["campaign", str(path), "--out", str(out)])
    assert result.exit_code == 2
    assert str(path) in result.output
    for w in words:
        assert w in result.output
    assert not out.exists()
    neg = text.replace(
        'distribution = "uniform"\nlow = 0.0005\nhigh = 0.0015',
        'distribution = "normal"\nmean = 0.001\nstd = -0.0001',
        1,
    )
    path.write_text(neg)
    result = CliRunner().invoke(main, ["check", str(path)])
    assert result.exit_code == 2 and "std = -0.0001 (allowed: > 0)" in result.output


def test_full_logs_go_to_log_dir_and_resume_completes_a_sweep(tmp_path):
    path = sweep_file(tmp_path, samples=3, duration=1.0, log="full")
    logs = tmp_path / "shared-logs"
    out = tmp_path / "out"
    checked = load_campaign(path)
    rows = run_campaign(checked, out, jobs=2, log_dir=logs)
    assert all(r["status"] == "ok" for r in rows)
    for r in rows:
        assert os.path.isabs(r["mcap"]) and os.path.isfile(r["mcap"])
        assert r["mcap"].startswith(str(logs))
    # lose the last sample's rows from both results files, as a kill between writes would
    doc = json.loads((out / "results.json").read_text())
    doc["runs"] = [r for r in doc["runs"] if r["sample"] != 2]
    (out / "results.json").write_text(json.dumps(doc))
    lines = (out / "results.jsonl").read_text().splitlines()
    keep = [lines[0]] + [x for x in lines[1:] if json.loads(x)["sample"] != 2]
    (out / "results.jsonl").write_text("\n".join(keep) + '\n{"run_id": "torn')
    started = []
    again = run_campaign(
        load_campaign(path),
        out,
        jobs=2,
        resume=True,
        log_dir=logs,
        on_event=lambda k, i: started.append(i) if k == "start" else None,
    )
    assert started[0] == {"total": 6, "skipped": 4}
    assert comparable(again) == comparable(rows)
    assert pq.read_table(out / "results.parquet").num_rows == 6


def test_the_robustness_report(tmp_path, local_rows):
    out = tmp_path / "local-report"
    path = sweep_file(tmp_path, samples=24, duration=1.5)  # >= 20: percentiles and rho
    run_campaign(load_campaign(path), out, jobs=2)
    result = CliRunner().invoke(main, ["report", str(out)])
    assert result.exit_code == 0, result.output
    md = (out / "report.md").read_text()
    assert "## Robustness over the sampled plants" in md and "Sensitivity" in md
    assert "ten worst samples" in md
    for name in ("cdf-az-yaw-1hz.png", "box-az.png"):
        assert (out / "report" / name).stat().st_size > 5000
    res = json.loads((out / "robustness.json").read_text())
    groups = {g["controller"]: g for g in res["groups"]}
    assert set(groups) == {"standard", "sdf-lqr"}
    for g in groups.values():
        v = np.array(g["values_urad"])
        assert g["median_urad"] == pytest.approx(np.median(v))
        assert g["p5_urad"] <= g["median_urad"] <= g["p95_urad"] <= g["worst_urad"]
        assert g["yield"] == pytest.approx(np.mean(v <= 40.0))
        assert set(g["sensitivity"]) == {"friction", "gyro delay", "inertia"}
    # the friction the stabilization error grows with, on the standard loop (thesis 3.5:
    # friction is the disturbance torque the controllers reject)
    assert groups["standard"]["sensitivity"]["friction"]["rho"] > 0.5
    # the parameter columns say their units: a scale is a factor, a delay in seconds
    assert "friction (x)" in md and "gyro delay (s)" in md and "Few samples" not in md
    assert res["units"] == {"friction": "x", "gyro delay": "s", "inertia": "x"}


def test_a_sweep_of_few_samples_says_so_and_flags_the_likely_unstable(tmp_path):
    from hil.campaign import robustness

    out = tmp_path / "few"
    run_campaign(load_campaign(sweep_file(tmp_path, samples=4, duration=1.5)), out, jobs=2)
    result = CliRunner().invoke(main, ["report", str(out)])
    assert result.exit_code == 0, result.output
    md = (out / "report.md").read_text()
    assert "**Few samples:**" in md and "fewer than 20" in md
    res = json.loads((out / "robustness.json").read_text())
    for g in res["groups"]:  # n = 4: no "p95", no rho of +-1 by chance
        assert g["few_samples"] and g["p95_urad"] is None and g["sensitivity"] == {}
    # a sample 10x its group's median: flagged, in the analysis and the worst-samples table
    rows = [
        {
            "axis": "az",
            "controller": "standard",
            "profile": "p",
            "status": "ok",
            "sample": i,
            "run_id": f"r{i}",
            "stabilization_std_urad": v,
        }
        for i, v in enumerate([20.0] * 24 + [900.0])
    ]
    a = robustness.analyse(rows, 40.0)
    assert a["groups"][0]["likely_unstable"] == [24] and a["worst"]["az"][0]["likely_unstable"]
    assert "**Likely unstable:** 1 samples" in "\n".join(robustness.markdown(a, str))


@pytest.mark.parametrize(
    "args, words",
    [
        (["--executor", "dask"], "needs --scheduler"),
        (["--executor", "dask", "--scheduler", "foo bar"], "not an address"),
        (["--scheduler", "tcp://127.0.0.1:8786"], "--scheduler is for --executor dask"),
    ],
)
def test_a_bad_executor_choice_is_refused_before_any_run(tmp_path, args, words):
    out = tmp_path / "out"
    cmd = ["campaign", str(sweep_file(tmp_path, samples=2, duration=1.0)), "--out", str(out)]
    result = CliRunner().invoke(main, cmd + args)
    assert result.exit_code == 2 and words in result.output, result.output
    assert not out.exists()


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL])
def test_a_dask_local_campaign_stops_with_every_worker_at_once(tmp_path, sig):
    """``--executor dask-local``: a stop (SIGINT) ends the campaign and its local cluster's
    worker processes, the runs in flight stopped at their next tick (exit 3, they were armed);
    a kill -9 of the campaign takes the workers with it (their death signal)."""
    import subprocess
    import time

    from tests.conftest import HIL, ROOT, child_pids, still_running

    camp = sweep_file(tmp_path, samples=4, duration=900.0, log="summary")
    proc = subprocess.Popen(
        HIL
        + ["campaign", str(camp), "--out", str(tmp_path / "out")]
        + ["--executor", "dask-local", "--jobs", "2", "--no-report"],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        kids = child_pids(proc.pid, at_least=2)
        assert len(kids) >= 2, kids
        time.sleep(4.0)  # the workers are running their first 900 s runs
        t0 = time.monotonic()
        proc.send_signal(sig)
        code = proc.wait(timeout=60)
        took = time.monotonic() - t0
        if sig == signal.SIGINT:
            # 0.96 s here on a quiet machine (the 2 s), 5.1 s with two CPU hogs on the
            # 2 cores; the failure guarded against lets the 900 s runs in flight go on (tens
            # of seconds each) or waits for them up to 120 s
            assert code == 3 and took < 10.0, (code, took, proc.stderr.read()[-500:])
        assert not still_running(kids, within_s=2.5)
    finally:
        proc.kill()
        proc.wait()
