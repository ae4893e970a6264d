"""``hil campaign`` and ``hil report``: the operator's main job and its comparison report."""

from __future__ import annotations

import json
from typing import Any
import sys
import time
from pathlib import Path

import click

from hil.cli import options as opt
from hil.cli.common import fail, working
from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    SpinnerColumn,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from hil.rig import stop as hil_stop
from hil.campaign.spec import load_campaign
from hil.campaign.runner import (
    CampaignInterrupted,
    ResultStore,
    default_jobs,
    rows_summary,
    run_campaign,
)
from hil.campaign.executors import ExecutorError, campaign_executor
from hil.config.paths import runs_dir
from hil.config.rig_kinds import rig_kind
from hil.config.validation import ConfigError

EXIT_BAD_INPUT = 2
EXIT_RUN_FAILED = 3  # a run stopped safely on a fault; the others are recorded
EXIT_INTERRUPTED = 3  # stopped by the operator: runs in flight stopped safely


def _row_line(row: dict) -> str:
    v = row.get("stabilization_std_urad")
    if row["status"] != "ok" or v is None:
        return f"{row['run_id']}: {row['status'].upper()} - {row.get('reason', '')}"
    ref = ""
    if row.get("thesis_urad"):
        ref = f" (thesis {row['thesis_urad']:g}, ratio {row['ratio']:.2f})"
    return f"{row['run_id']}: {v:.1f} urad{ref}"


class _Display:
    """Rich progress on a terminal (run n of N, current run, elapsed, ETA); one plain line per
    finished run otherwise (CI logs). Everything goes to stderr: stdout is for --json."""

    def __init__(self, console: Console, jobs: int) -> None:
        self.console = console
        self.jobs = jobs
        self.progress: Progress | None = None
        self.task: Any = None  # rich's TaskID once the progress bar exists

    def __call__(self, event: str, info: dict) -> None:
        """The runner's events: start, run, done, end."""
        getattr(self, f"_on_{event}")(info)

    def _on_start(self, info: dict) -> None:
        self.total = info["total"]
        if info["skipped"]:
            self.console.print(f"resume: {info['skipped']} of {self.total} runs already done")
        if self.console.is_terminal:
            self.progress = Progress(
                SpinnerColumn(),
                TextColumn("run"),
                MofNCompleteColumn(),
                BarColumn(),
                TextColumn("{task.description}"),
                TimeElapsedColumn(),
                TextColumn("ETA"),
                TimeRemainingColumn(),
                console=self.console,
                transient=False,
            )
            self.progress.start()
            self.task = self.progress.add_task(
                f"{self.jobs} in parallel" if self.jobs > 1 else "",
                total=self.total,
                completed=info["skipped"],
            )

    def _on_run(self, info: dict) -> None:
        if self.progress:
            self.progress.update(self.task, description=info["run_id"])
        else:
            self.console.print(
                f"[{info['n']}/{info['total']}] running {info['run_id']}", highlight=False
            )

    def _on_done(self, info: dict) -> None:
        line = f"[{info['done']}/{info['total']}] {_row_line(info['row'])}"
        if self.progress:
            self.progress.update(
                self.task, completed=info["done"], description=f"last: {info['row']['run_id']}"
            )
            self.progress.console.print(line, highlight=False)
        else:
            self.console.print(line, highlight=False)

    def _on_end(self, info: dict) -> None:
        self.stop()

    def stop(self) -> None:
        if self.progress:
            self.progress.stop()
            self.progress = None


@click.command("campaign")
@click.argument("file", type=opt.FILE)
@opt.rig("Run on this rig file instead of the campaign's.")
@click.option(
    "--jobs",
    type=click.IntRange(min=1, max=256),
    default=None,
    help="Parallel runs on the software plant (default: all cores). Bench: always 1.",
)
@opt.path(
    "--out",
    "out_dir",
    "Output folder (default: runs/<campaign name>/<start time>; $HIL_RUNS for runs/).",
    folder=True,
)
@click.option("--resume", is_flag=True, help="Complete an interrupted campaign in --out.")
@click.option(
    "--executor",
    type=click.Choice(["local", "dask", "dask-local"]),
    default="local",
    show_default=True,
    help="local: a process pool here; dask: an existing Dask cluster (--scheduler; its workers "
    "need this package installed); dask-local: a Dask LocalCluster of --jobs workers started "
    "and stopped by this command.",
)
@click.option(
    "--scheduler",
    metavar="ADDRESS",
    default=None,
    help="With --executor dask: the scheduler's address, e.g. tcp://127.0.0.1:8786.",
)
@opt.path(
    "--log-dir",
    "log_dir",
    "Where full MCAP logs go (a folder every worker can reach; default: OUT/mcap).",
    folder=True,
)
@click.option("--yes", is_flag=True, help="Bench: arm the rig without asking before each run.")
@click.option(
    "--report/--no-report",
    "make_report",
    default=True,
    show_default=True,
    help="Write the Markdown report into the output folder at the end.",
)
@opt.as_json("Print every run's result as JSON.")
def campaign_cmd(
    file, rig_path, jobs, out_dir, resume, executor, scheduler, log_dir, yes, make_report, as_json
):
    """Run a test campaign: profiles x controllers x axes x seeds, then its report.

    On the software plant the runs go in parallel; on a bench rig one at a time, each armed only
    after a confirmation (--yes skips it). Results land in results.json / results.csv as runs
    finish; Ctrl-C or SIGTERM stops safely and --resume completes the campaign later.
    """
    try:
        checked = load_campaign(file, rig_path)
    except ConfigError as exc:
        fail(str(exc))
    if resume and out_dir is None:
        fail("--resume needs --out: the folder of the campaign to complete")
    out = out_dir or runs_dir() / checked.campaign.name / time.strftime("%Y%m%d-%H%M%S")
    if resume:  # the folder must be this campaign's, and readable, before anything starts
        ResultStore(out, checked).load_previous()
    bench = _check_executor(checked, executor, scheduler)  # hardware: one run at a time
    jobs = 1 if bench else (jobs or default_jobs())
    console = Console(stderr=True)
    _announce(console, checked, jobs, executor, scheduler, out)

    def confirm(run) -> bool:
        if yes:
            return True
        display.stop()
        try:  # nothing is armed at the prompt: Ctrl-C answers it at once (as a no)
            hil_stop.interruptible()
            return click.confirm(
                f"Arm {checked.rig.spec.name!r} and run {run.run_id}?", default=False, err=True
            )
        except (click.Abort, KeyboardInterrupt):
            return False
        finally:
            hil_stop.flag_only()

    from hil.loop.kernels import ensure_compiled

    if executor in ("local", "dask-local"):  # first: the workers then load them from the cache
        ensure_compiled(lambda line: console.print(line, highlight=False))
    display = _Display(console, jobs)
    t0 = time.perf_counter()
    try:
        with campaign_executor(executor, scheduler, jobs) as pool:
            rows = run_campaign(
                checked,
                out,
                jobs=jobs,
                resume=resume,
                confirm=confirm if bench else None,
                executor=pool,
                on_event=display,
                log_dir=log_dir,
            )
    except ExecutorError as exc:
        display.stop()
        fail(f"campaign not started: {exc}")
    except FileExistsError as exc:
        display.stop()
        fail(str(exc))
    except CampaignInterrupted as exc:
        display.stop()
        click.echo(
            f"campaign stopped: {exc}; completed runs are in {out}/results.json "
            f"(rerun with --resume)",
            err=True,
        )
        sys.exit(EXIT_INTERRUPTED)
    finally:
        display.stop()
    _finish(rows, time.perf_counter() - t0, out, executor, make_report, as_json)


def _check_executor(checked, executor: str, scheduler: str | None) -> bool:
    """Whether the campaign's rig is hardware (a run at a time, confirmed); exit 2 for an
    executor its kind cannot use or a scheduler without Dask."""
    kind = rig_kind(checked.rig.spec.kind)
    if kind.hardware and executor != "local":
        fail(
            f"--executor {executor}: a {kind.name} rig's runs go one at a time on this machine "
            "(allowed: --executor local)"
        )
    if not kind.dask and executor.startswith("dask"):
        fail(
            f"--executor {executor}: a {kind.name} rig cannot run on Dask workers "
            "(allowed: --executor local)"
        )
    if executor == "dask" and not scheduler:
        fail("--executor dask needs --scheduler tcp://HOST:PORT")
    if scheduler and executor != "dask":
        fail("--scheduler is for --executor dask")
    return kind.hardware


def _announce(console: Console, checked, jobs: int, executor: str, scheduler, out) -> None:
    """What is about to run, where, and what the checks noted (stderr)."""
    console.print(
        f"campaign {checked.campaign.name!r}: {len(checked.runs)} runs on "
        f"{checked.rig.path} ({checked.rig.spec.kind}), "
        + (f"{jobs} at a time" if executor != "dask" else f"on the Dask cluster {scheduler}")
        + f" -> {out}",
        highlight=False,
    )
    if checked.rejected:
        console.print(
            f"sweep: {len(checked.rejected)} of {checked.campaign.sweep.samples} samples "
            "rejected (a field outside its allowed range; recorded, not run)",
            highlight=False,
        )
    for name, violations in checked.envelope.items():
        console.print(
            f"note: {name} exceeds the platform envelope (allow_envelope): "
            + "; ".join(violations),
            highlight=False,
        )


def _finish(rows, wall: float, out, executor: str, make_report: bool, as_json: bool) -> None:
    """The summary (and the report), then exit 0, or 3 when a run failed or was aborted."""
    code = 0
    summary = rows_summary(rows) | {"wall_s": wall, "out": str(out), "executor": executor}
    if summary["failed"] or summary["aborted"]:
        code = EXIT_RUN_FAILED
    report_path = None
    if make_report:
        from hil.campaign.report import write_report

        with working("report: tables and figures"):
            report_path = write_report(out, "md")
        summary["report"] = str(report_path)
    if as_json:
        click.echo(json.dumps({"summary": summary, "runs": rows}, default=str))
    else:
        rejected = f", {summary['rejected']} rejected" if summary["rejected"] else ""
        click.echo(
            f"{summary['ok']} of {summary['runs']} runs ok, {summary['failed']} failed{rejected}, "
            f"{wall:.1f} s wall; results in {out}/results.json"
            + (f", report {report_path}" if report_path else "")
        )
    sys.exit(code)


@click.command("report")
@click.argument("out_dir", type=click.Path(file_okay=False, exists=True, path_type=Path))
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["md", "html"]),
    default="md",
    show_default=True,
    help="Markdown with PNG files, or one self-contained HTML file.",
)
@opt.as_json(
    'Print {"report": PATH, "format": md|html, "images": [...]} (or {"error": ...}): the PNG '
    "files written for Markdown, the names of the figures embedded for HTML."
)
def report_cmd(out_dir, fmt, as_json):
    """Write a campaign's report: the Table 3.2/4.2-style comparison with the thesis, a
    5-second stabilization-error trace per run and a bar chart per axis."""
    from hil.campaign.report import write_report

    names: list[str] = []
    try:
        with working(f"hil report {out_dir}: tables and figures"):
            path = write_report(out_dir, fmt, names)
    except (FileNotFoundError, ConfigError) as exc:
        message = f"{out_dir}: {exc}" if isinstance(exc, FileNotFoundError) else str(exc)
        fail(message, file=str(out_dir))
    if as_json:
        images = [str(Path(out_dir) / "report" / n) for n in names] if fmt == "md" else names
        click.echo(json.dumps({"report": str(path), "format": fmt, "images": images}))
        return
    click.echo(f"report written: {path}")
