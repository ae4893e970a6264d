"""``hil design`` and ``hil analyze``: the loop model, margins and tuning; the Kalman filter's analysis."""

from __future__ import annotations

import json

import click

from hil.thesis import THESIS_FILTER, THESIS_FILTER_DT
from hil.estimation.filter_analysis import (
    analyze,
    plot_bode,
    steady_state,
    thesis_comparison,
)
from hil.loop.run import CONTROLLERS
from hil.cli import options as opt
from hil.cli.common import fail, rig_or_exit, working


@click.command()
@opt.rig()
@opt.axis(required=False, help="Default: both.")
@opt.controller(CONTROLLERS, None, "Default: every controller the rig file configures.")
@opt.path(
    "--plot",
    "plot_dir",
    "Write open-loop Bode plots (Figs 3.23-3.30) and stiffness plots here.",
    folder=True,
)
@click.option(
    "--tune",
    is_flag=True,
    help="Tune each controller to the stiffest design (the loop model's predicted Table 3.1 "
    "cells) within the thesis's margins for its axis (+-3 deg / +-1 dB, never outside +-6 / "
    "+-2; the standard held to the lte's too), or within --pm / --gm as minimums; the "
    "beyond-thesis controllers at PM >= 30 / GM >= 6.",
)
@opt.number("--pm", 1, 89, None, "Minimum phase margin for --tune, deg, instead of the thesis's.")
@opt.number("--gm", 0.5, 40, None, "Minimum gain margin for --tune, dB, instead of the thesis's.")
@opt.number(
    "--evaluations", 5, 2000, 120, "Loop-model evaluations per starting point and target (--tune)."
)
@opt.path("--write", "write_path", "With --tune: write the rig file with the tuned values here.")
@opt.as_json()
def design(rig_path, axis, controller, plot_dir, tune, pm, gm, evaluations, write_path, as_json):
    """Gains, margins, closed-loop stability and dynamic stiffness of each controller (3.4)."""
    import warnings

    from hil.control.loop_model import design_report, plot_design
    from hil.control.design import CONTROLLER_TABLES, missing_table
    from hil.control.tuning import (
        TUNABLE,
        NoDesignError,
        changed_fields,
        tune as tune_one,
        write_rig,
    )

    if write_path is not None and not tune:
        fail("hil design: --write needs --tune")
    rig = rig_or_exit(rig_path)
    axes = (axis,) if axis else ("az", "el")
    spec = rig.spec
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # python-control's notes on near-cancelling modes
        try:
            names = [controller] if controller else None
            tuned = []  # (table, axis, what tune reports)
            kept = []  # (axis, controller, why): no design within the margins, gains kept
            updates = []  # (table, axis, the table fields the tuning changed): what --write writes
            if tune:
                jobs = [
                    (a, n) for a in axes for n in names or TUNABLE if not missing_table(spec, n)
                ]
                with working(f"hil design --tune: {len(jobs)} designs", len(jobs)) as done:
                    for ax, name in jobs:
                        table = CONTROLLER_TABLES[name]
                        try:
                            result, new_spec = tune_one(spec, ax, name, pm, gm, evaluations)
                        except NoDesignError as exc:
                            if controller:  # the one asked for: that is the answer
                                raise
                            kept.append((ax, name, str(exc)))  # the others are still tuned
                            done()
                            continue
                        tuned.append((table, ax, result))
                        updates.append((table, ax, changed_fields(spec, new_spec, table, ax)))
                        spec = new_spec
                        done()
            rows = design_report(spec, axes, names)
            for r in rows:
                r["tuned"] = next(
                    (
                        v
                        for t, a, v in tuned
                        if a == r["axis"] and t == CONTROLLER_TABLES[r["controller"]]
                    ),
                    None,
                )
                why = next((w for a, n, w in kept if (a, n) == (r["axis"], r["controller"])), None)
                if why:
                    r["not_tuned"] = why + " (the rig file's gains kept)"
        except ValueError as exc:
            fail(f"hil design: {rig.path}: {exc}")
        for _a, _n, why in kept:
            click.echo(f"hil design: not tuned, gains kept: {why}", err=True)
        if write_path is not None:
            write_rig(rig.text, updates, write_path)
        if plot_dir is not None:
            plot_design(rig.spec, rows, plot_dir)
    if as_json:
        click.echo(json.dumps(rows))
        return
    click.echo(
        f"{'axis':<4} {'controller':<11} {'stable':<6} {'PM deg':>7} {'GM dB':>6} "
        f"{'fc Hz':>6}   {'thesis PM / GM':<15} friction error, urad (0.5/1/2/5/10 Hz)"
    )
    for r in rows:
        pred = r["predicted_std_urad"]
        pred_text = "/".join(f"{v:.1f}" for v in pred.values()) if pred else "-"
        thesis = f"{r['thesis_phase_margin_deg']} / {r['thesis_gain_margin_db']}"
        click.echo(
            f"{r['axis']:<4} {r['controller']:<11} {str(r['stable']):<6} "
            f"{r['phase_margin_deg']:>7.1f} {r['gain_margin_db']:>6.2f} "
            f"{r['crossover_hz']:>6.1f}   {thesis:<15} {pred_text}"
        )
    if plot_dir is not None:
        click.echo(f"plots in {plot_dir}/")


@click.group("analyze")
def analyze_group() -> None:
    """Offline analyses (no rig needed)."""


@analyze_group.command("filter")
@opt.number(
    "--q",
    0,
    None,
    None,
    "Modeling noise covariance, (deg/s^3)^2 per step (default: the thesis's 1e9, "
    "or 125000 with --rate-only).",
    low_open=True,
)
@opt.number("--r-rate", 0, None, 0.0054, "Gyro noise covariance, (deg/s)^2.", low_open=True)
@opt.number(
    "--r-accel",
    0,
    None,
    58.25,
    "Array angular-acceleration noise covariance, (deg/s^2)^2.",
    low_open=True,
)
@click.option("--rate-only", is_flag=True, help="The rate-only filter of thesis 3.2.4.")
@opt.number("--dt", 1e-6, 1.0, THESIS_FILTER_DT, "Filter step, s (0.2 ms = the thesis's 5 kHz).")
@opt.path("--plot", "plot_path", "Write Bode plots (Figs. 3.12-3.15 style) to this PNG.")
@opt.as_json()
def analyze_filter(q, r_rate, r_accel, rate_only, dt, plot_path, as_json):
    """Output noise variances and bandwidths of the thesis's Kalman filter (3.2.3, 3.2.4)."""
    if q is None:
        q = THESIS_FILTER["q_rate_only_accel"] if rate_only else THESIS_FILTER["q_fused"]
    res = analyze(dt, q, r_rate, r_accel, rate_only)
    res.pop("gain")
    res.update(thesis_comparison(res))
    if plot_path is not None:
        label = f"{res['filter']} Q={q:g}"
        curves = [(label, steady_state(dt, q, r_rate, None if rate_only else r_accel, rate_only))]
        if not rate_only:  # the thesis's comparison: rate-only filters at equal output noise
            for qq in (THESIS_FILTER["q_rate_only_accel"], THESIS_FILTER["q_rate_only_rate"]):
                curves.append((f"rate-only Q={qq:g}", steady_state(dt, qq, r_rate, None, True)))
        plot_bode(plot_path, curves)
        res["plot"] = str(plot_path)
    if as_json:
        click.echo(json.dumps(res))
        return
    fmax = res["max_frequency_hz"]

    def bw(v):
        return f"{v:8.1f} Hz" if v is not None else f"> {fmax:.0f} Hz"

    click.echo(
        f"{res['filter']} Kalman filter, dt = {dt:g} s, Q = {q:g}, R = "
        f"{r_rate:g}" + ("" if rate_only else f", {r_accel:g}")
    )
    click.echo(
        f"  output rate variance   {res['rate_var']:.4g} (deg/s)^2"
        + (f"   thesis {res['thesis_rate_var']:g}" if res.get("thesis_rate_var") else "")
    )
    click.echo(
        f"  output accel variance  {res['accel_var']:.4g} (deg/s^2)^2"
        + (f"   thesis {res['thesis_accel_var']:g}" if res.get("thesis_accel_var") else "")
    )
    click.echo(
        f"  rate -> rate           -3 dB {bw(res['rate_bw_3db_hz'])}, "
        f"-90 deg {bw(res['rate_bw_90deg_hz'])}"
    )
    click.echo(
        f"  accel -> accel         -3 dB {bw(res['accel_bw_3db_hz'])}, "
        f"-90 deg {bw(res['accel_bw_90deg_hz'])}"
    )
    if res.get("note"):
        click.echo(f"  note: {res['note']}")
    if plot_path is not None:
        click.echo(f"  plot {plot_path}")
