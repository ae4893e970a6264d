"""``hil design`` and ``hil analyze``: the loop model, margins and tuning; the Kalman filter's analysis."""

from __future__ import annotations

import json
from pathlib import Path

import click

from hil.estimation.filter_analysis import (
    THESIS,
    THESIS_DT,
    analyze,
    plot_bode,
    steady_state,
    thesis_comparison,
)
from hil.loop.run import CONTROLLERS
from hil.cli.common import (
    fail,
    rig_or_exit,
)


@click.command()
@click.option("--rig", "rig_path", type=click.Path(dir_okay=False, path_type=Path), default=None)
@click.option("--axis", type=click.Choice(["az", "el"]), default=None, help="Default: both.")
@click.option(
    "--controller",
    type=click.Choice(list(CONTROLLERS)),
    default=None,
    help="Default: every controller the rig file configures.",
)
@click.option(
    "--plot",
    "plot_dir",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="Write open-loop Bode plots (Figs 3.23-3.30) and stiffness plots here.",
)
@click.option(
    "--tune",
    is_flag=True,
    help="Find the most aggressive gains meeting --pm / --gm (standard: the design "
    "frequency; the others: their acceleration gain) and report with them.",
)
@click.option(
    "--pm",
    type=click.FloatRange(min=1, max=89),
    default=30.0,
    show_default=True,
    help="Target phase margin for --tune, deg.",
)
@click.option(
    "--gm",
    type=click.FloatRange(min=0.5, max=40),
    default=6.0,
    show_default=True,
    help="Target gain margin for --tune, dB.",
)
@click.option(
    "--write",
    "write_path",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="With --tune: write the rig file with the tuned values here.",
)
@click.option("--json", "as_json", is_flag=True)
def design(rig_path, axis, controller, plot_dir, tune, pm, gm, write_path, as_json):
    """Gains, margins, closed-loop stability and dynamic stiffness of each controller (3.4)."""
    import warnings

    from hil.control.loop_model import design_report, plot_design
    from hil.control.design import CONTROLLER_TABLES, missing_table
    from hil.control.tuning import TUNABLE, tune as tune_one, write_rig

    rig = rig_or_exit(rig_path)
    axes = (axis,) if axis else ("az", "el")
    spec = rig.spec
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # python-control's notes on near-cancelling modes
        try:
            names = [controller] if controller else None
            updates = []
            if tune:
                for ax in axes:
                    for name in names or TUNABLE:
                        if missing_table(spec, name):
                            continue
                        values, spec = tune_one(spec, ax, name, pm, gm)
                        updates.append((CONTROLLER_TABLES[name], ax, values))
            rows = design_report(spec, axes, names)
            for r in rows:
                r["tuned"] = next(
                    (
                        v
                        for t, a, v in updates
                        if a == r["axis"] and t == CONTROLLER_TABLES[r["controller"]]
                    ),
                    None,
                )
        except ValueError as exc:
            fail(f"hil design: {rig.path}: {exc}")
        if write_path is not None:
            if not tune:
                fail("hil design: --write needs --tune")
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
@click.option(
    "--q",
    "q",
    type=click.FloatRange(min=0, min_open=True),
    default=None,
    help="Modeling noise covariance, (deg/s^3)^2 per step (default: the thesis's 1e9, "
    "or 125000 with --rate-only).",
)
@click.option(
    "--r-rate",
    type=click.FloatRange(min=0, min_open=True),
    default=0.0054,
    show_default=True,
    help="Gyro noise covariance, (deg/s)^2.",
)
@click.option(
    "--r-accel",
    type=click.FloatRange(min=0, min_open=True),
    default=58.25,
    show_default=True,
    help="Array angular-acceleration noise covariance, (deg/s^2)^2.",
)
@click.option("--rate-only", is_flag=True, help="The rate-only filter of thesis 3.2.4.")
@click.option(
    "--dt",
    type=click.FloatRange(min=1e-6, max=1.0),
    default=THESIS_DT,
    show_default=True,
    help="Filter step, s (0.2 ms = the thesis's 5 kHz).",
)
@click.option(
    "--plot",
    "plot_path",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Write Bode plots (Figs. 3.12-3.15 style) to this PNG.",
)
@click.option("--json", "as_json", is_flag=True)
def analyze_filter(q, r_rate, r_accel, rate_only, dt, plot_path, as_json):
    """Output noise variances and bandwidths of the thesis's Kalman filter (3.2.3, 3.2.4)."""
    if q is None:
        q = THESIS["q_rate_only_accel"] if rate_only else THESIS["q_fused"]
    res = analyze(dt, q, r_rate, r_accel, rate_only)
    res.pop("gain")
    res.update(thesis_comparison(res))
    if plot_path is not None:
        label = f"{res['filter']} Q={q:g}"
        curves = [(label, steady_state(dt, q, r_rate, None if rate_only else r_accel, rate_only))]
        if not rate_only:  # the thesis's comparison: rate-only filters at equal output noise
            for qq in (THESIS["q_rate_only_accel"], THESIS["q_rate_only_rate"]):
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
