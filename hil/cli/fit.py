"""``hil fit``: the software plant's parameters from a bench's logs, and the check that the
fitted plant predicts runs it was not fitted on."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import click

from hil.cli import options as opt
from hil.cli.common import fail, rig_or_exit, working


def _load_logs(paths, spec) -> list:
    from hil.fit.logs import load_fit_log

    if not paths:
        fail("hil fit: no LOG given (allowed: one or more MCAP logs of the rig)")
    return [load_fit_log(Path(p), spec.kind, spec.loop.rate_hz) for p in paths]


@click.command("fit")
@click.argument("logs", nargs=-1, type=click.Path(path_type=Path))
@opt.rig("The rig file the fit starts from (its [plant], [axes], [accelerometers]).")
@opt.path("--out", "out_path", "The fitted rig file to write.")
@opt.path("--report", "report_dir", "Also write a fit report (figures, table) here.", folder=True)
@opt.path(
    "--check",
    "check_path",
    "Check this fitted rig file on held-out stabilization runs (LOG...) instead of fitting; "
    "--rig is the baseline (default: the shipped rig of its kind).",
)
@opt.as_json()
def fit_cmd(logs, rig_path, out_path, report_dir, check_path, as_json):
    """Fit the software plant to a bench's logs (output error), or check a fitted one."""
    if check_path is not None:
        _check(check_path, rig_path, logs, as_json)
        return
    if out_path is None:
        fail("hil fit: --out FITTED.toml is required (where the fitted rig file goes)")
    if rig_path is None:
        fail("hil fit: --rig RIG is required (the rig file the fit starts from)")
    rig = rig_or_exit(rig_path)
    if rig.spec.plant is None:
        fail(
            f"{rig.path}: a {rig.spec.kind!r} rig file has no [plant] to fit (allowed: a rig "
            "file with a software plant: start from your bench's bench-sim twin, "
            "`hil rig new --from bench-sim`, with your [axes] and [accelerometers])"
        )
    from hil.fit.rig_out import fitted_text, write_fitted
    from hil.fit.solve import fit

    fitted = _load_logs(logs, rig.spec)
    with working(f"fit ({len(fitted)} logs)") as steps:
        outcome = fit(tomllib.loads(rig.text), str(rig.path), rig.spec, fitted, steps.say)
        text = fitted_text(rig.text, outcome, [lg.path for lg in fitted], rig.path)
        write_fitted(out_path, text)
        if report_dir is not None:
            from hil.fit.report import write_report

            steps.say("report")
            write_report(report_dir, rig, out_path, fitted, outcome)
    for why in outcome.skipped:
        click.echo(f"note: not used: {why}", err=True)
    _print_fit(outcome, out_path, report_dir, as_json)


def _print_fit(outcome, out_path, report_dir, as_json) -> None:
    if as_json:
        click.echo(
            json.dumps(
                {
                    "out": str(out_path),
                    "report": str(report_dir) if report_dir else None,
                    "rms_start": outcome.rms_start,
                    "rms_end": outcome.rms_end,
                    "evaluations": outcome.evaluations,
                    "skipped": outcome.skipped,
                    "parameters": {n: e.__dict__ for n, e in outcome.estimates.items()},
                }
            )
        )
        return
    click.echo(f"{'parameter':<16} {'unit':<12} {'start':>10} {'fitted':>10}  95 % interval")
    for name, unit, start, value, low, high, _ in outcome.table():
        click.echo(f"{name:<16} {unit:<12} {start:>10.5g} {value:>10.5g}  [{low:.5g}, {high:.5g}]")
    click.echo(
        f"residual rms {outcome.rms_start:.3f} -> {outcome.rms_end:.3f} (units of the noise); "
        f"{outcome.evaluations} replays; rig file {out_path}"
        + (f"; report {report_dir}/" if report_dir else "")
    )


def _check(check_path, rig_path, logs, as_json) -> None:
    from hil.config.paths import profiles_dir
    from hil.fit.check import check, held_out

    fitted = rig_or_exit(check_path)
    baseline = rig_or_exit(rig_path or profiles_dir() / "rigs" / f"{fitted.spec.kind}.toml")
    runs = held_out(_load_logs(logs, fitted.spec))
    if not runs:
        fail("hil fit --check: no stabilization run among the logs (allowed: `hil run` logs)")
    if fitted.spec.plant is None or baseline.spec.plant is None:
        fail("hil fit --check: the fitted and the baseline rig files need a [plant]")
    with working(f"fit --check ({len(runs)} runs)") as steps:
        rows = check(fitted, baseline, runs, steps.say)
    if as_json:
        click.echo(
            json.dumps(
                [r.__dict__ | {"error": r.error, "baseline_error": r.baseline_error} for r in rows]
            )
        )
        return
    click.echo(
        f"{'log':<28} {'controller':<10} {'axis':<4} {'recorded':>9} {'fitted':>9} {'error':>7} "
        f"{'baseline':>9} {'error':>7}   (stabilization error std, urad)"
    )
    for r in rows:
        click.echo(
            f"{r.log[:28]:<28} {r.controller:<10} {r.axis:<4} {r.recorded_urad:>9.2f} "
            f"{r.predicted_urad:>9.2f} {100 * r.error:>+6.1f}% {r.baseline_urad:>9.2f} "
            f"{100 * r.baseline_error:>+6.1f}%"
        )
    worst = max(abs(r.error) for r in rows)
    worst_base = max(abs(r.baseline_error) for r in rows)
    click.echo(
        f"fitted plant: worst {100 * worst:.1f} % from the recorded error; baseline "
        f"({baseline.path}): worst {100 * worst_base:.1f} %"
    )
