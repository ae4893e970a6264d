"""Running a checked campaign: parallel on the software plant, one at a time on a bench.

Every run is an independent job (:func:`execute_run`: a :class:`~hil.campaign.spec.CampaignRun` and
an output folder in, one result row out), so any ``concurrent.futures.Executor`` can run them:
a local process pool by default, or a distributed engine's executor (``dask.distributed``'s
``Client.get_executor()``) for large sweeps. Results land in ``results.json`` and
``results.csv`` as each run finishes (written whole, atomically), each run's MCAP log in
``mcap/``; ``resume`` skips the runs already completed with the same parameters and rig file.
A failed run is recorded with its reason and the campaign goes on. On a bench rig the runs go
one after another in this process, each armed only after ``confirm()``; Ctrl-C stops the
current run through the scheduler's safe path and leaves the completed ones recorded.
"""

from __future__ import annotations

import csv
import io
import json
import multiprocessing
import os
import signal
import threading
import time
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Callable

from hil.rig import stop as hil_stop
from hil.rig.children import die_with_parent
from hil.campaign.parquet_rows import (
    RESULTS_JSONL,
    RESULTS_PARQUET,
    JsonLines,
    ParquetRows,
    read_json_lines,
)
from hil.campaign.executors import clear_workers, stop_workers
from hil.campaign.rows import campaign_problems, inside_folder, row_problems
from hil.campaign.sweep import thawed
from hil.campaign.spec import CampaignRun, CheckedCampaign, file_digest, reference_of
from hil.thesis import thesis_value
from hil.config.rig_kinds import rig_kind
from hil.config.validation import ConfigError

IN_FLIGHT = threading.Event()
"""Set in a campaign worker while a run is in flight: a worker orphaned by its runner waits for
that run's safe stop before it leaves (:func:`_orphaned`)."""

REPORT_TRACE_S = 5.0
"""Seconds of stabilization error after settling that each run keeps for the report's trace
figures (Figs 3.31-3.46), in its row: the report draws them without reading the MCAP logs."""

RESULTS_JSON = "results.json"
RESULTS_CSV = "results.csv"
CSV_FIELDS = (
    "run_id",
    "axis",
    "controller",
    "profile",
    "frequency_hz",
    "amplitude_pp_deg",
    "seed",
    "duration_s",
    "stabilization_std_urad",
    "thesis_urad",
    "ratio",
    "status",
    "reason",
    "wall_s",
    "mcap",
)


class CampaignInterrupted(Exception):
    """The operator stopped the campaign (Ctrl-C / SIGTERM); completed runs are recorded."""


def default_jobs() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def execute_run(
    run: CampaignRun, out_dir: str, rig_text: str | None = None, log_dir: str | None = None
) -> dict:
    """Run one job and return its result row; never raises for a failed run (status 'failed'
    with the reason). Called in worker processes (a local pool or a Dask cluster's workers):
    imports are local, arguments picklable. ``rig_text``: the campaign's rig file as the client
    read it (remote workers need no shared file system); a sweep sample's values are set in it
    in memory. ``log_dir``: where a full log goes (default ``out_dir/mcap``); the row names it
    relative to ``out_dir`` when it lies there, else absolute."""
    from hil.campaign.warm_rigs import campaign_rig
    from hil.profiles.loader import find_profile
    from hil.loop.run import RunRequest, run_test
    from hil.loop.scheduler import LoopFault

    out = Path(out_dir)
    mcap = (Path(log_dir) if log_dir else out / "mcap") / f"{run.run_id}.mcap"
    full = run.log == "full"
    row = base_row(run, "failed", "", _log_name(mcap, out) if full else None)
    t0 = time.perf_counter()
    IN_FLIGHT.set()
    try:
        hil_stop.check("before the run started")
        if full:
            mcap.parent.mkdir(parents=True, exist_ok=True)
        profile = find_profile(run.profile)
        row |= _profile_fields(profile.summary())
        rig = campaign_rig(run, rig_text)
        req = RunRequest(
            rig=rig,
            profile=profile,
            axis=run.axis,
            controller=run.controller,
            duration_s=run.duration_s,
            settle_s=run.settle_s,
            seed=run.seed,
            log_path=mcap,
            allow_envelope=run.allow_envelope,
            log_mode=run.log,
            # a grid's report draws each run's trace; a sweep's draws distributions
            report_trace_s=REPORT_TRACE_S if run.sample is None else 0.0,
        )
        row |= _result_fields(run_test(req))
    except LoopFault as exc:
        if hil_stop.requested():
            row |= {"status": "aborted", "reason": f"{exc.reason}; outputs at 0 V"}
        else:
            row["reason"] = f"loop fault: {exc.reason}"
    except hil_stop.StopRequested as exc:
        row |= {"status": "aborted", "reason": str(exc)}
    except Exception as exc:  # noqa: BLE001 - a failed run is recorded, the campaign goes on
        row["reason"] = f"{type(exc).__name__}: {exc}"
    finally:
        IN_FLIGHT.clear()
    if full and not mcap.exists():
        row["mcap"] = None  # stopped before its log was opened (or a setup error)
    row["wall_s"] = time.perf_counter() - t0
    return row


def _profile_fields(summary: dict) -> dict:
    """A row's profile columns from the profile's summary."""
    return {
        "profile_kind": summary["kind"],
        "motion": summary["motion"],
        "frequency_hz": summary["frequency_hz"],
        "amplitude_pp_deg": summary["amplitude_pp"] if summary["amplitude_unit"] == "deg" else None,
    }


def _result_fields(result) -> dict:
    """A finished run's row columns (its figures, events and trace), status ok."""
    fields = {
        "stabilization_std_urad": result.stabilization_std_urad,
        "gyro_integral_std_urad": result.gyro_integral_std_urad,
        "true_angle_std_urad": result.true_angle_std_urad,
        "realtime_factor": result.realtime_factor,
        "events": result.events,
        "status": "ok",
    }
    if "error_trace" in result.extra:
        fields["error_trace"] = result.extra["error_trace"]
    return fields


def _log_name(mcap: Path, out: Path) -> str:
    try:
        return str(mcap.relative_to(out))
    except ValueError:
        return str(mcap.resolve())


def base_row(run: CampaignRun, status: str, reason: str, mcap: str | None = None) -> dict:
    """A result row's identity and outcome, before any figure: the run's parameters, and for a
    sweep sample its index, every value it sets (``p.<path>``) and its draws (``draw.<name>``)."""
    row = {
        "run_id": run.run_id,
        "axis": run.axis,
        "controller": run.controller,
        "profile": run.profile_name,
        "seed": run.seed,
        "duration_s": run.duration_s,
        "settle_s": run.settle_s,
        "mcap": mcap,
        "stabilization_std_urad": None,
        "status": status,
        "reason": reason,
    }
    if run.sample is not None:
        row["sample"] = run.sample
        row |= {f"p.{path}": thawed(v) for path, v in run.overrides}
        row |= {f"draw.{name}": v for name, v in run.draws}
    return row


def rejected_row(run: CampaignRun, why: str) -> dict:
    """The row of a sweep sample that puts a field outside its allowed range (not run)."""
    return base_row(run, "rejected", why) | {"wall_s": 0.0}


def _worker_init(stop_cell, parent_pid: int) -> None:
    """A campaign worker: the runner's stop flag is shared with it (the run in flight stops at
    its next tick, safely), its own SIGINT/SIGTERM/SIGHUP set the same flag, and the kernel
    sends it SIGTERM when the runner dies (``kill -9``): no worker outlives its campaign."""
    hil_stop.install(memoryview(stop_cell).cast("B"))
    die_with_parent(parent_pid, signal.SIGTERM, _orphaned)


def _orphaned() -> None:
    """The runner is gone: stop the run in flight through the flag (safely, at its next tick)
    and wait for it, then the worker leaves - an idle pool worker would otherwise wait for
    work forever."""
    hil_stop.request()
    deadline = time.monotonic() + 60
    while IN_FLIGHT.is_set() and time.monotonic() < deadline:
        time.sleep(0.05)


class ResultStore:
    """A campaign's rows in its output folder: ``results.jsonl`` and ``results.parquet`` as each
    row finishes (:mod:`hil.campaign.parquet_rows`), and ``results.json`` / ``results.csv``
    rewritten whole (atomically): after every row up to ``WHOLE_EVERY_ROW`` planned rows, at
    most every ``WHOLE_EVERY_S`` above, and not at all above ``WHOLE_MAX`` (a sweep of many
    thousand rows keeps the Parquet and JSON Lines files only)."""

    WHOLE_EVERY_ROW = 500
    WHOLE_EVERY_S = 2.0
    WHOLE_MAX = 5000

    def __init__(self, out_dir: Path, checked: CheckedCampaign) -> None:
        self.out = out_dir
        self.checked = checked
        self.rig_digest = file_digest(checked.rig.path)
        self.campaign_digest = file_digest(checked.path)
        self.order = {r.run_id: i for i, r in enumerate(checked.runs)}
        self.rows: dict[str, dict] = {}
        self.log_dir: Path | str | None = None  # where full logs go (--log-dir), if not mcap/
        self._last_whole = 0.0
        self._jsonl: JsonLines | None = None
        self._parquet: ParquetRows | None = None

    def header(self) -> dict:
        camp = self.checked.campaign
        head = {
            "name": camp.name,
            "file": str(self.checked.path),
            "file_digest": self.campaign_digest,
            "rig": str(self.checked.rig.path),
            "rig_kind": self.checked.rig.spec.kind,
            "reference": reference_of(camp),
            "validation": camp.validation.model_dump(),
            "runs_planned": len(self.order),
            "envelope_overrides": self.checked.envelope,
            "log": camp.log,
        }
        if camp.sweep is not None:
            head["sweep"] = camp.sweep.model_dump()
        return head

    def _check_identity(self, path: Path, camp: dict) -> None:
        mine = self.checked.campaign.name
        if camp.get("name") != mine or camp.get("file_digest") != self.campaign_digest:
            what = (
                f"campaign {camp.get('name')!r}"
                if camp.get("name") != mine
                else f"campaign {mine!r} from a different file (digest "
                f"{camp.get('file_digest')} != {self.campaign_digest})"
            )
            raise ConfigError(
                path,
                [
                    f"holds the results of {what}; --resume completes only "
                    f"the same campaign file {self.checked.path} (allowed: "
                    "its own output folder; choose another --out)"
                ],
            )

    def load_previous(self) -> dict[str, dict]:
        """The rows of this folder's ``results.json`` and ``results.jsonl`` (empty when there is
        none; the JSON Lines rows, written as each run finished, complete a ``results.json``
        written less often); a ConfigError naming the file when it is not this campaign's (name
        and file digest) or not readable."""
        path = self.out / RESULTS_JSON
        rows: dict[str, dict] = {}
        if path.exists():
            data = read_results(path)
            self._check_identity(path, data["campaign"])
            rows = {row["run_id"]: row for row in data["runs"]}
        head, lines = read_json_lines(self.out / RESULTS_JSONL)
        if head is not None:
            self._check_identity(self.out / RESULTS_JSONL, head)
            rows |= {row["run_id"]: row for row in lines}
        return rows

    def completed(self, previous: dict[str, dict], run: CampaignRun) -> dict | None:
        row = previous.get(run.run_id)
        if (
            row
            and row.get("status") == "ok"
            and row.get("key") == run.key(self.rig_digest)
            and (
                run.log != "full"
                or (isinstance(row.get("mcap"), str) and self._own_log(row["mcap"]))
            )
        ):
            return row
        return None

    def _own_log(self, name: str) -> bool:
        """A log this campaign wrote: a file inside its folder or its log folder (a row that
        points elsewhere, hand-edited or copied, is run again)."""
        if not inside_folder(name):
            return False
        path = (self.out / name).resolve()
        homes = [self.out.resolve()] + ([Path(self.log_dir).resolve()] if self.log_dir else [])
        return path.is_file() and any(path.is_relative_to(h) for h in homes)

    def open(self) -> None:
        """Start the streamed files with the rows already known (a resumed campaign's)."""
        self._jsonl = JsonLines(self.out / RESULTS_JSONL, self.header())
        first = self.checked.runs[0] if self.checked.runs else None
        example = {}
        if first is not None and first.sample is not None:
            example = {f"p.{k}": v for k, v in first.overrides}
            example |= {f"draw.{k}": v for k, v in first.draws}
        self._parquet = ParquetRows(self.out / RESULTS_PARQUET, example)
        for row in self.sorted_rows():
            self._jsonl.add(row)
            self._parquet.add(row)

    def record(self, run: CampaignRun, row: dict) -> None:
        ref = reference_of(self.checked.campaign)
        thesis = thesis_value(
            ref, run.axis, run.controller, row.get("frequency_hz"), row.get("amplitude_pp_deg")
        )
        value = row.get("stabilization_std_urad")
        row |= {
            "key": run.key(self.rig_digest),
            "thesis_urad": thesis,
            "ratio": value / thesis if thesis and value is not None else None,
        }
        self.rows[run.run_id] = row
        if self._jsonl is not None:
            self._jsonl.add(row)
        if self._parquet is not None:
            self._parquet.add(row)
        planned = len(self.order)
        if planned <= self.WHOLE_EVERY_ROW or (
            time.monotonic() - self._last_whole > self.WHOLE_EVERY_S
        ):
            self.write()

    def sorted_rows(self) -> list[dict]:
        return sorted(self.rows.values(), key=lambda r: self.order.get(r["run_id"], 1 << 30))

    def close(self) -> None:
        """The last whole results.json / results.csv; the Parquet footer. Every file is closed
        whatever fails first (a full disk): the first error is raised after."""
        closers = [self.write]
        closers += [self._parquet.close] if self._parquet is not None else []
        closers += [self._jsonl.close] if self._jsonl is not None else []
        first: BaseException | None = None
        for close in closers:
            try:
                close()
            except BaseException as exc:  # noqa: BLE001 - raised below, after the others
                first = first or exc
        if first is not None:
            raise first

    def write(self) -> None:
        self._last_whole = time.monotonic()
        if len(self.order) > self.WHOLE_MAX:
            return
        rows = [
            {k: v for k, v in r.items() if k != "error_trace"} for r in self.sorted_rows()
        ]  # traces are in results.parquet / results.jsonl
        doc = {"campaign": self.header(), "runs": rows}
        _atomic_write(self.out / RESULTS_JSON, json.dumps(doc, indent=1, default=str) + "\n")
        fields = list(CSV_FIELDS)
        if self.checked.campaign.sweep is not None:
            first = self.checked.runs[0]
            fields += ["sample"] + [f"draw.{k}" for k, _ in first.draws]
        buf = io.StringIO()
        w = csv.DictWriter(buf, fields, extrasaction="ignore", lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in fields})
        _atomic_write(self.out / RESULTS_CSV, buf.getvalue())


def read_results(path: Path) -> dict:
    """A campaign's ``results.json``, checked for its shape; ConfigError naming the file when it
    is truncated, corrupt or hand-edited out of shape."""
    from hil.config.validation import read_text_file

    text = read_text_file(path, 512 * 2**20, "results file")
    try:
        data = json.loads(text)
    except (json.JSONDecodeError, RecursionError) as exc:
        raise ConfigError(
            path,
            [
                f"not a readable results file (truncated or corrupt JSON: "
                f"{str(exc)[:120]}); results.csv and mcap/ hold the same runs"
            ],
        ) from None
    problems = []
    if (
        not isinstance(data, dict)
        or not isinstance(data.get("campaign"), dict)
        or not isinstance(data["campaign"].get("name"), str)
    ):
        problems.append("field `campaign`: missing, not a table or without its name")
    elif not isinstance(data.get("runs"), list):
        problems.append("field `runs`: missing or not a list")
    else:
        problems += campaign_problems(data["campaign"])
        for i, row in enumerate(data["runs"]):
            problems += row_problems(f"runs.{i}", row)
            if problems:
                break
    if problems:
        raise ConfigError(path, problems)
    return data


def _atomic_write(path: Path, text: str) -> None:
    """``path`` replaced whole by ``text``, or left as it was (a failed write, a full disk,
    leaves no ``.tmp`` behind)."""
    tmp = path.with_suffix(path.suffix + ".tmp")
    try:
        tmp.write_text(text)
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        if exc.filename is None:  # a write's error names no file: name the one we write
            raise OSError(exc.errno, exc.strerror, str(path)) from None
        raise
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


Progress = Callable[[str, dict], None]
"""on_event(kind, info): kind 'start' (total, skipped), 'run' (run_id, n) when a run starts
(sequential only), 'done' (row, done, total), 'end'."""


def run_campaign(
    checked: CheckedCampaign,
    out_dir: Path | str,
    jobs: int | None = None,
    resume: bool = False,
    confirm: Callable[[CampaignRun], bool] | None = None,
    executor: Executor | None = None,
    on_event: Progress | None = None,
    log_dir: Path | str | None = None,
) -> list[dict]:
    """Run every not-yet-completed run of the campaign; returns all rows in campaign order.

    ``executor``: any ``concurrent.futures.Executor`` (a Dask client's ``get_executor()``);
    default a local process pool of ``jobs`` workers. ``log_dir``: where full logs go (a folder
    the workers can reach; default ``OUT/mcap``)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    store = ResultStore(out, checked)
    store.log_dir = log_dir
    previous = store.load_previous()
    if previous and not resume:
        raise FileExistsError(
            f"{out} already holds {RESULTS_JSON}; pass --resume to complete "
            f"it, or choose another --out"
        )
    todo, rejected = [], []
    for run in checked.runs:
        done = store.completed(previous, run) if resume else None
        if done is not None:
            store.rows[run.run_id] = done
        elif run.sample is not None and run.sample in checked.rejected:
            rejected.append(run)
        else:
            todo.append(run)
    store.open()
    try:
        for run in rejected:
            store.record(run, rejected_row(run, checked.rejected[run.sample or 0]))
        store.write()
        emit = on_event or (lambda kind, info: None)
        emit("start", {"total": len(checked.runs), "skipped": len(checked.runs) - len(todo)})
        bench = rig_kind(checked.rig.spec.kind).hardware  # one run at a time, confirmed
        jobs = jobs or default_jobs()
        job = _Job(str(out), checked.rig.text, str(log_dir) if log_dir else None)
        if bench or (jobs == 1 and executor is None):
            _sequential(todo, job, store, confirm if bench else None, emit)
        else:
            _parallel(todo, job, store, jobs, executor, emit)
        emit("end", {})
    finally:
        store.close()
    return store.sorted_rows()


class _Job:
    """What every job of one campaign shares (picklable): the output folder, the rig text, the
    log folder."""

    def __init__(self, out: str, rig_text: str, log_dir: str | None) -> None:
        self.out, self.rig_text, self.log_dir = out, rig_text, log_dir

    def args(self, run: CampaignRun) -> tuple:
        return (run, self.out, self.rig_text, self.log_dir)


def _sequential(todo, job, store, confirm, emit) -> None:
    total = len(store.order)
    for run in todo:
        if hil_stop.requested():
            raise CampaignInterrupted(
                f"stopped by the operator ({hil_stop.signal_name(hil_stop.requested())})"
            )
        if confirm is not None and not confirm(run):
            raise CampaignInterrupted(f"the operator declined {run.run_id}")
        emit("run", {"run_id": run.run_id, "n": len(store.rows) + 1, "total": total})
        row = execute_run(*job.args(run))
        store.record(run, row)
        emit("done", {"row": row, "done": len(store.rows), "total": total})
        if row["status"] == "aborted":
            raise CampaignInterrupted(f"stopped during {run.run_id}")


def _parallel(todo, job, store, jobs, executor, emit) -> None:
    total = len(store.order)
    own = executor is None
    if own:
        ctx = multiprocessing.get_context("spawn")
        shared = ctx.RawArray("B", 1)  # the stop flag every worker reads
        own_cell = hil_stop.cell()
        shared[0] = own_cell[0]
        hil_stop.install(memoryview(shared).cast("B"))
        executor = ProcessPoolExecutor(
            max_workers=min(jobs, max(1, len(todo))),
            mp_context=ctx,
            initializer=_worker_init,
            initargs=(shared, os.getpid()),
        )
    else:
        clear_workers(executor)
    pending: dict[Future, CampaignRun] = {}
    try:
        for run in todo:
            pending[executor.submit(execute_run, *job.args(run))] = run
        while pending and not hil_stop.requested():
            finished, _ = wait(pending, timeout=0.1, return_when=FIRST_COMPLETED)
            for fut in finished:
                run = pending.pop(fut)
                try:
                    row = fut.result()
                except BrokenProcessPool:
                    raise CampaignInterrupted(
                        "a worker process died (killed from outside?); "
                        "the runs it held are not recorded"
                    ) from None
                except Exception as exc:  # noqa: BLE001 - e.g. Dask's KilledWorker after retries
                    row = _lost_row(run, exc)
                store.record(run, row)
                emit(
                    "done", {"row": store.rows[run.run_id], "done": len(store.rows), "total": total}
                )
        if hil_stop.requested():
            if not own:
                stop_workers(executor)  # a Dask worker's runs in flight stop at their next tick
            _collect_in_flight(pending, store)
            raise CampaignInterrupted(
                f"stopped by the operator ({hil_stop.signal_name(hil_stop.requested())})"
            )
    finally:
        if own:
            executor.shutdown(wait=True, cancel_futures=True)
            own_cell[0] = shared[0]
            hil_stop.install(own_cell)
        else:
            for fut in pending:
                fut.cancel()


def _lost_row(run: CampaignRun, exc: BaseException) -> dict:
    """The row of a job the executor could not run (its workers kept dying, or it was
    cancelled): failed, with the executor's reason; ``--resume`` runs it again."""
    return base_row(run, "failed", f"executor: {type(exc).__name__}: {exc}") | {"wall_s": None}


def _collect_in_flight(pending: dict, store) -> None:
    """After a stop: cancel the runs not started; record the ones in flight, which stop at
    their next tick through the scheduler's safe path (their logs finished)."""
    for fut in pending:
        fut.cancel()
    for fut, run in pending.items():
        if fut.cancelled():
            continue
        try:
            store.record(run, fut.result(timeout=120))
        except Exception:  # noqa: BLE001 - a worker that died: nothing to record
            pass


def rows_summary(rows: list[dict]) -> dict:
    return {
        "runs": len(rows),
        "ok": sum(r["status"] == "ok" for r in rows),
        "failed": sum(r["status"] == "failed" for r in rows),
        "aborted": sum(r["status"] == "aborted" for r in rows),
        "rejected": sum(r["status"] == "rejected" for r in rows),
    }
