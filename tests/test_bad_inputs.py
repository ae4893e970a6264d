"""Hostile inputs (each once ended in a traceback): ``hil check`` rejects what ``hil run`` would
crash on, and every command ends in exit 2 with one message naming the file - never a
traceback (the commands run with HIL_DEBUG set, so an unexpected exception reaches the test)."""

import math
import os
import random
from pathlib import Path

import pytest
from click.testing import CliRunner

from hil.cli.main import main
from tests.conftest import hil_argv, PROFILES

SIM = PROFILES / "rigs" / "simulated.toml"
BENCH_SIM = PROFILES / "rigs" / "bench-sim.toml"


def invoke(args):
    res = CliRunner(env={"HIL_DEBUG": "1"}).invoke(main, [str(a) for a in args])
    if res.exception is not None and not isinstance(res.exception, SystemExit):
        raise AssertionError(f"traceback from hil {args}:\n{res.output}") from res.exception
    return res


def recorded(tmp_path, csv_text: str | bytes | None, name="rec", link=None) -> Path:
    csv = tmp_path / f"{name}.csv"
    if link:
        csv.symlink_to(link)
    elif isinstance(csv_text, bytes):
        csv.write_bytes(csv_text)
    else:
        csv.write_text(csv_text)
    prof = tmp_path / f"{name}.toml"
    prof.write_text(f'name = "{name}"\nkind = "recorded"\nfile = "{csv.name}"\n')
    return prof


CSV_CASES = {
    "missing column": ("t,yaw\n0,0\n1\n2,3\n", "line 3: 1 values"),
    "nan": ("t,yaw\n0,0\n1,nan\n2,3\n", "finite"),
    "text": ("t,yaw\n0,0\n1,abc\n2,3\n", "'abc' is not a number"),
    "one row": ("t,yaw\n0,0\n", "at least two samples"),
    "non-monotonic": ("t,yaw\n0,0\n2,1\n1,3\n", "must increase strictly"),
    "100000 s in 2 rows": ("t,yaw\n0,0\n100000,1\n", "at most 3600"),
    "binary": (bytes(range(256)) * 4, "not UTF-8"),
    "no time column": ("yaw,pitch\n0,0\n1,1\n2,2\n", "one time column"),
    "duplicate column": ("t,yaw,yaw\n0,0,0\n1,1,1\n2,2,2\n", "each once"),
}


@pytest.mark.parametrize("case", list(CSV_CASES))
def test_bad_recordings_are_refused_by_check_and_run(tmp_path, case):
    text, words = CSV_CASES[case]
    prof = recorded(tmp_path, text)
    for args in (
        ["check", prof],
        ["run", "--axis", "az", "--profile", prof, "--duration", "2", "--log", tmp_path / "x.mcap"],
    ):
        res = invoke(args)
        assert res.exit_code == 2 and words in res.output, (args, res.output)
    assert not (tmp_path / "x.mcap").exists()


def test_a_recording_that_is_a_link_to_dev_zero_is_refused_without_reading_it(tmp_path):
    prof = recorded(tmp_path, None, link="/dev/zero")
    res = invoke(["check", prof])
    assert res.exit_code == 2 and "not a regular file" in res.output


@pytest.mark.parametrize(
    "body, words",
    [
        (
            'kind = "random"\nmotion = "yaw"\nband_hz = [0.2, 3.0]\nlength_s = 0.001\nrms_deg = 0.1\n',
            "length_s",
        ),
        (
            'kind = "chirp"\nmotion = "yaw"\nf_start_hz = 1.0\nf_end_hz = 2.0\nsweep_s = 3e-5\n'
            "amplitude_pp_deg = 0.1\n",
            "sweep_s",
        ),
        (
            'kind = "random"\nmotion = "yaw"\nband_hz = [0.2, 0.3]\nlength_s = 1.0\nrms_deg = 0.1\n',
            "holds no frequency",
        ),
    ],
)
def test_profiles_a_run_could_not_build_are_refused(tmp_path, body, words):
    prof = tmp_path / "p.toml"
    prof.write_text('name = "p"\n' + body)
    for args in (
        ["check", prof],
        ["run", "--axis", "az", "--profile", prof, "--duration", "2", "--log", tmp_path / "x.mcap"],
    ):
        res = invoke(args)
        assert res.exit_code == 2 and words in res.output, (args, res.output)


@pytest.mark.parametrize(
    "content, words",
    [
        ("\ufeffkind = 1\n".encode("utf-16"), "not UTF-8"),
        (os.urandom(64) + b"\xff", "not UTF-8"),
        (("a = " + "[" * 3000 + "]" * 3000 + "\n").encode(), "nested too deeply"),
        (b"kind = 'simulated'\nname = 'x'\n[axes\n", "not valid TOML"),
        (b"", "field `kind`"),
    ],
)
def test_unreadable_rig_files(tmp_path, content, words):
    rig = tmp_path / "rig.toml"
    rig.write_bytes(content)
    for args in (
        ["check", rig],
        ["run", "--rig", rig, "--axis", "az", "--profile", "yaw-1hz"],
        ["design", "--rig", rig],
        ["identify", "sweep", "--rig", rig, "--axis", "az"],
    ):
        res = invoke(args)
        assert res.exit_code == 2 and words in res.output, (args, res.output)


def test_paths_that_are_folders_or_too_long(tmp_path):
    long = tmp_path / ("x" * 300 + ".toml")
    folder = tmp_path / "folder.toml"
    folder.mkdir()
    for args in (
        ["check", long],
        ["check", folder],
        ["run", "--rig", long, "--axis", "az", "--profile", "yaw-1hz"],
        ["run", "--axis", "az", "--profile", "x" * 300],
        ["run", "--axis", "az", "--profile", folder],
        ["run", "--rig", folder, "--axis", "az", "--profile", "yaw-1hz"],
    ):
        res = invoke(args)
        assert res.exit_code == 2, (args, res.output)


def test_a_bench_sim_rig_with_a_real_port_is_refused(tmp_path):
    rig = tmp_path / "bs.toml"
    rig.write_text(BENCH_SIM.read_text().replace('port = "pty"', 'port = "/dev/ttyUSB0"'))
    assert '"/dev/ttyUSB0"' in rig.read_text()
    res = invoke(["check", rig])
    assert res.exit_code == 2 and "serial.port" in res.output and "'pty'" in res.output


def test_a_fault_this_rig_kind_cannot_inject_is_refused(tmp_path):
    plan = tmp_path / "plan.toml"
    plan.write_text('[[faults]]\nkind = "card_stopped"\nstart_s = 1.0\n')
    res = invoke(
        hil_argv(
            "run --axis az --profile yaw-1hz --duration 2 --faults",
            plan,
            "--log",
            tmp_path / "x.mcap",
        )
    )
    assert res.exit_code == 2 and "a simulated rig cannot inject it" in res.output
    res = invoke(["check", plan, "--rig", SIM])
    assert res.exit_code == 2 and "card_stopped" in res.output
    assert invoke(["check", plan, "--rig", BENCH_SIM]).exit_code == 0


def _log(tmp_path) -> Path:
    log = tmp_path / "good.mcap"
    assert (
        invoke(
            ["run", "--axis", "az", "--profile", "yaw-1hz", "--duration", "2", "--log", log]
        ).exit_code
        == 0
    )
    return log


def test_hostile_logs_for_replay_and_salvage(tmp_path):
    good = _log(tmp_path).read_bytes()
    rng = random.Random(3)
    flipped = bytearray(good)
    for _ in range(8):
        flipped[rng.randrange(200, len(good) - 200)] ^= 1 << rng.randrange(8)
    cases = {
        "empty": b"",
        "random": os.urandom(4096),
        "truncated": good[: len(good) // 3],
        "bit-flipped": bytes(flipped),
        "text": b"hello\n",
    }
    for name, data in cases.items():
        f = tmp_path / f"{name}.mcap"
        f.write_bytes(data)
        res = invoke(["replay", "--offline", f, "--out", tmp_path / f"{name}-out.mcap"])
        assert res.exit_code == 2 and len(res.output.strip().splitlines()) == 1, (name, res.output)
        res = invoke(["salvage", f, "--out", tmp_path / f"{name}-salvaged.mcap"])
        if name == "truncated":  # what salvage is for: the complete chunks are kept
            assert res.exit_code == 0 and "ticks (" in res.output, res.output
            continue
        if name == "bit-flipped" and res.exit_code == 0:  # the chunks before the damage
            assert "CRCValidationError" in res.output or "Error" in res.output, res.output
            continue
        assert res.exit_code == 2 and len(res.output.strip().splitlines()) == 1, (name, res.output)
        assert not (tmp_path / f"{name}-salvaged.mcap").exists()  # nothing written


def test_a_replayed_log_with_non_finite_signals_is_refused(tmp_path):
    import numpy as np

    from hil.record import layout as R
    from hil.record.mcap_write import McapRunLog
    from hil.record.mcap_read import read_run

    src = _log(tmp_path)
    ticks, meta = read_run(src)
    from hil.loop.replay import rows_of

    rows = rows_of(ticks["/hil/tick"])
    rows[500, R.GYRO_DPS + 1] = math.nan  # what a flipped exponent bit decodes to
    bad = tmp_path / "nan.mcap"
    log = McapRunLog(bad, meta["run"], with_truth=True)
    log.consume(np.ascontiguousarray(rows))
    for name in ("zeroing", "result"):
        log.add_metadata(name, meta[name])
    log.close()
    res = invoke(["replay", "--offline", bad, "--out", tmp_path / "o.mcap"])
    assert res.exit_code == 2 and "tick 500: gyro_dps is not finite" in res.output


def test_an_unexpected_error_is_one_line_without_debug(tmp_path, monkeypatch):
    import hil.loop.run

    def broken(req):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr("hil.cli.run.run_outcome", broken)
    res = CliRunner().invoke(main, ["run", "--axis", "az", "--profile", "yaw-1hz"])
    assert res.exit_code == 3 and "internal error" in res.output and "--debug" in res.output
    assert "Traceback" not in res.output and len(res.output.strip().splitlines()) == 1
    res = CliRunner().invoke(main, ["--debug", "run", "--axis", "az", "--profile", "yaw-1hz"])
    assert isinstance(res.exception, ZeroDivisionError)  # --debug lets it through
    assert hil.loop.run.run_outcome is not broken


def test_bench_realtime_checks_its_controller_and_rig_before_running(tmp_path):
    # both refused in one line with exit 2 before anything is built (the controller used to be
    # a free string, checked only once the run was being assembled)
    res = CliRunner().invoke(main, hil_argv("bench realtime --duration 1 --controller nope"))
    assert res.exit_code == 2 and "nope" in res.output
    bad = tmp_path / "rig.toml"
    bad.write_text("kind = 'simulated'\n[loop]\nrate_hz = -1\n")
    res = CliRunner().invoke(main, hil_argv("bench realtime --duration 1 --rig", bad))
    assert res.exit_code == 2 and "rate_hz" in res.output and "Traceback" not in res.output


# --- issue 23: bad input that ended in "internal error" (exit 3) -------------------------

ZENOH_MISSING_DICTIONARY = """{
  mode: "peer",
  connect: { endpoints: ["tcp/127.0.0.1:7447"] },
  listen: { endpoints: [] },
  scouting: { multicast: { enabled: false }, gossip: { enabled: false } },
  transport: { auth: { usrpwd: { user: "viewer", password: "x",
                                 dictionary_file: "/nonexistent/credentials.txt" } } },
}
"""


@pytest.mark.parametrize(
    "command",
    ["monitor --once --config", "bridge foxglove --duration 1 --config", "abort --config"],
)
def test_a_zenoh_config_that_cannot_open_a_session_is_bad_input(tmp_path, command):
    cfg = tmp_path / "bad.json5"
    cfg.write_text(ZENOH_MISSING_DICTIONARY)  # parses; the session cannot open
    res = invoke(hil_argv(command, cfg))
    assert res.exit_code == 2, res.output
    assert str(cfg) in res.output and "dictionary file" in res.output
    assert len(res.output.strip().splitlines()) == 1


@pytest.mark.parametrize("rig_id", ["", "$*", "x?y", "#", "a/b"])
@pytest.mark.parametrize("command", ["bridge foxglove --duration 1", "abort", "monitor --once"])
def test_rig_ids_that_are_not_one_key_chunk_are_bad_input(rig_id, command):
    res = invoke(hil_argv(command) + ["--rig-id", rig_id])
    assert res.exit_code == 2 and "--rig-id" in res.output, res.output
    assert len(res.output.strip().splitlines()) == 1


@pytest.mark.parametrize("value", ["nan", "inf", "-1", "0"])
@pytest.mark.parametrize("command", ["bridge foxglove", "monitor"])
def test_a_duration_that_is_not_a_positive_finite_number_is_bad_input(value, command):
    res = invoke(hil_argv(command, "--duration", value))
    assert res.exit_code == 2 and "--duration" in res.output, res.output


@pytest.mark.parametrize(
    "endpoint", ["tcp/bogus:::1", "tcp/127.0.0.1:99999", "tcp/127.0.0.1:", "udp/10.0.0.1:7447", "x"]
)
def test_a_bad_or_remote_endpoint_is_bad_input(endpoint):
    for args in (["monitor", "--once"], ["monitor", "--once", "--json"]):
        res = invoke(args + ["--connect", endpoint])
        assert res.exit_code == 2 and "endpoint" in res.output, (args, res.output)


def _sweep_campaign(tmp_path, parameter: str) -> Path:
    camp = tmp_path / "bad.toml"
    camp.write_text(
        'name = "bad"\nrig = "simulated"\nduration_s = 1.0\nsettle_s = 0.2\nlog = "summary"\n'
        '[[group]]\naxes = ["az"]\ncontrollers = ["standard"]\nprofiles = ["yaw-1hz"]\n'
        '[sweep]\nsamples = 3\n[[sweep.parameter]]\npath = "plant.gyro_delay_s"\n' + parameter
    )
    return camp


@pytest.mark.parametrize(
    "parameter, words",
    [
        ('distribution = "lognormal"\nmu = 800.0\nsigma = 1.0\n', "beyond a float"),
        ('distribution = "normal"\nmean = 1.0\nstd = 0.1\nstep = 1e-320\n', "step = 1e-320"),
        ('distribution = "choice"\nvalues = [1, "a", true]\n', "mixed kinds"),
    ],
)
def test_sweep_parameters_that_overflow_or_mix_kinds_are_refused_by_check_and_campaign(
    tmp_path, parameter, words
):
    camp = _sweep_campaign(tmp_path, parameter)
    for args in (["check", camp], ["campaign", camp, "--out", tmp_path / "out"]):
        res = invoke(args)
        assert res.exit_code == 2 and words in res.output, (args, res.output)
    assert not (tmp_path / "out").exists()


def test_a_huge_value_rounded_to_a_small_step_is_kept_not_an_overflow(tmp_path):
    from hil.campaign.sweep import _stepped

    assert _stepped(1e300, 1e-12) == 1e300 and _stepped(0.00061, 0.000125) == 0.000625
    camp = _sweep_campaign(tmp_path, 'distribution = "normal"\nmean = 1e300\nstd = 1e299\n')
    res = invoke(["check", camp])  # every sample rejected (beyond the field's range), no crash
    assert res.exit_code == 0 and "3 rejected" in res.output, res.output


@pytest.fixture(scope="module")
def campaign_folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("camp") / "c"
    camp = out.parent / "c.toml"
    camp.write_text(
        'name = "c"\nrig = "simulated"\nduration_s = 1.5\nsettle_s = 0.5\n'
        '[[group]]\naxes = ["az", "el"]\ncontrollers = ["standard"]\nprofiles = ["yaw-1hz"]\n'
    )
    res = invoke(["campaign", camp, "--out", out])
    assert res.exit_code == 0, res.output
    return camp, out


HOSTILE_ROWS = {
    "null figure": (lambda d: d["runs"][0].update(stabilization_std_urad=None), "missing"),
    "1e400": (lambda d: d["runs"][0].update(stabilization_std_urad=math.inf), "not a finite"),
    "roll": (lambda d: d["runs"][0].update(axis="roll"), "allowed az, el"),
    "html controller": (lambda d: d["runs"][0].update(controller="<b>x</b>"), "allowed standard"),
    "spec x": (lambda d: d["campaign"].update(sweep={"spec_urad": "x"}), "spec_urad"),
    "log outside": (lambda d: d["runs"][0].update(mcap="../../elsewhere.mcap"), "inside the"),
}


@pytest.mark.parametrize("case", list(HOSTILE_ROWS))
def test_a_hand_edited_results_file_is_bad_input_for_report_and_resume(
    tmp_path, campaign_folder, case
):
    import json
    import shutil

    camp, src = campaign_folder
    out = tmp_path / "c"
    shutil.copytree(src, out)
    edit, words = HOSTILE_ROWS[case]
    doc = json.loads((out / "results.json").read_text())
    edit(doc)
    (out / "results.json").write_text(json.dumps(doc).replace("Infinity", "1e400"))
    (out / "results.jsonl").unlink()
    for fmt in ("md", "html"):
        res = invoke(["report", out, "--format", fmt])
        assert res.exit_code == 2 and words in res.output, (fmt, res.output)
        assert "results.json" in res.output and len(res.output.strip().splitlines()) == 1
    res = invoke(["campaign", camp, "--out", out, "--resume"])
    assert res.exit_code == 2 and words in res.output, res.output


def test_a_run_id_that_starts_with_html_is_shown_as_text(tmp_path, campaign_folder):
    import json
    import shutil

    _camp, src = campaign_folder
    out = tmp_path / "c"
    shutil.copytree(src, out)
    doc = json.loads((out / "results.json").read_text())
    doc["runs"][0] |= {"run_id": "<script>alert(1)</script>", "status": "failed", "reason": "<i>"}
    (out / "results.json").write_text(json.dumps(doc))
    (out / "results.jsonl").unlink()
    res = invoke(["report", out, "--format", "html"])
    assert res.exit_code == 0, res.output
    html = (out / "report.html").read_text()
    assert "<script>alert" not in html and "alert(1)" in html


def test_rig_new_refuses_a_name_with_a_newline_and_leaves_nothing(tmp_path):
    out = tmp_path / "x\ny.toml"
    res = invoke(["rig", "new", "--from", "simulated", out])
    assert res.exit_code == 2 and "control characters" in res.output, res.output
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_a_failed_rig_new_write_leaves_no_file_for_the_retry_to_call_existing(tmp_path):
    import resource
    import subprocess

    from tests.conftest import HIL, ROOT

    out = tmp_path / "r.toml"

    def limit():  # a write of more than 1 kB fails (EFBIG), as on a full disk
        resource.setrlimit(resource.RLIMIT_FSIZE, (1024, 1024))

    res = subprocess.run(
        HIL + ["rig", "new", "--from", "simulated", str(out)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        preexec_fn=limit,
    )
    assert res.returncode == 2 and "cannot write" in res.stderr, res.stderr
    assert list(tmp_path.iterdir()) == []
    again = invoke(["rig", "new", "--from", "simulated", out])
    assert again.exit_code == 0 and out.is_file(), again.output


@pytest.mark.parametrize("sync", [0, 0xFFFF])
def test_serial_frame_settings_under_which_silence_is_a_frame_are_refused(tmp_path, sync):
    text = BENCH_SIM.read_text()
    bad = tmp_path / "rig.toml"
    bad.write_text(text.replace("sync = 0xA55A", f"sync = {sync}\ncrc_init = 0", 1))
    res = invoke(["check", bad])
    assert res.exit_code == 2 and "sync" in res.output and "stuck line" in res.output, res.output


def test_two_mb_of_zeros_decode_as_nothing_and_no_counter_goes_negative():
    from drivers.serial_frames import FrameDecoder, FrameEncoder, FrameFormat

    fmt = FrameFormat()
    dec = FrameDecoder(fmt)
    for _ in range(64):
        assert dec.feed(bytes(32768)) == []
    assert dec.frames == 0 and dec.garbage_bytes == 2 * 2**20 and dec.sequence_gaps == 0
    # the same frame twice is a repeated frame, not 65535 lost ones
    frame = FrameEncoder(fmt).encode(7, (0.0, 0.0, 0.0), (0, 0), 0)
    assert len(dec.feed(frame + frame)) == 2
    assert dec.sequence_gaps == 0 and dec.repeated_frames == 1 and dec.garbage_bytes >= 0


def test_salvage_of_a_complete_log_says_so_and_writes_nothing(tmp_path):
    log = tmp_path / "done.mcap"
    res = invoke(["run", "--axis", "az", "--profile", "yaw-1hz", "--duration", "1.5", "--log", log])
    assert res.exit_code == 0, res.output
    res = invoke(["salvage", log, "--out", tmp_path / "copy.mcap"])
    assert res.exit_code == 0 and "already complete" in res.output, res.output
    assert not (tmp_path / "copy.mcap").exists()


def test_monitor_once_plain_prints_key_values_not_python_dicts():
    from hil.cli.live import plain_status

    line = plain_status(
        {
            "rig_id": "g",
            "state": "running",
            "torque_limit_nm": {"az": 9.3, "el": 1.8199999999999998},
        }
        | {"fault": None}
    )
    assert (
        line == "rig_id=g  state=running  torque_limit_nm.az=9.3  torque_limit_nm.el=1.82  fault=-"
    )
    assert "{" not in line


@pytest.mark.parametrize(
    "args",
    [
        ["run", "--axis", "xx", "--profile", "yaw-1hz", "--json"],
        ["run", "--axis", "az", "--bogus", "--json"],
        ["nosuchcommand", "--json"],
        ["abort", "--rig-id", "", "--json"],
        ["run", "--axis", "az", "--profile", "yaw-1hzz", "--json"],
    ],
)
def test_with_json_every_error_is_one_json_object_on_stdout_and_nothing_on_stderr(args):
    import json
    import subprocess

    from tests.conftest import HIL, ROOT

    res = subprocess.run(HIL + args, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert res.returncode == 2, res
    assert res.stderr == "", res.stderr
    doc = json.loads(res.stdout)
    assert doc["exit_code"] == 2 and doc["error"]
    plain = subprocess.run(
        HIL + [a for a in args if a != "--json"], cwd=ROOT, capture_output=True, text=True
    )
    assert plain.returncode == 2 and plain.stdout == ""
    assert len(plain.stderr.strip().splitlines()) == 1, plain.stderr  # one line, also for usage


def test_abort_json_answers_in_json(tmp_path):
    import json

    cfg = tmp_path / "operator.json5"
    from tests.conftest import free_port

    port = free_port()
    cfg.write_text((PROFILES / "zenoh" / "operator.json5").read_text().replace("7447", str(port)))
    res = invoke(["abort", "--config", cfg, "--timeout", "0.5", "--json"])
    assert res.exit_code == 2
    doc = json.loads(res.stdout)
    assert "not accepted" in doc["error"] and doc["exit_code"] == 2


def test_report_html_json_names_the_embedded_figures(tmp_path, campaign_folder):
    import json
    import shutil

    _camp, src = campaign_folder
    out = tmp_path / "c"
    shutil.copytree(src, out)
    res = invoke(["report", out, "--format", "html", "--json"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert doc["format"] == "html" and doc["images"]
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") == len(doc["images"])


def test_check_of_a_profile_says_when_no_envelope_was_checked():
    res = invoke(["check", "--rig", BENCH_SIM, PROFILES / "disturbances" / "yaw-0.5hz.toml"])
    assert res.exit_code == 0 and "no platform envelope checked" in res.output, res.output
