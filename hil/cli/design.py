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
from hil.cli import options as opt
from hil.cli.common import fail, rig_or_exit, working


@click.command()
@opt.rig()
@opt.axis(required=False, help="Default: both.")
@opt.controller(None, "Default: every controller the rig file configures.")
@opt.path(
    "--plot",
    "plot_dir",
    "Write open-loop Bode plots (Figs 3.23-3.30) and stiffness plots here.",
    folder=True,
)
@click.option(
    "--tune",
    is_flag=True,
    help="Tune each thesis controller to the design nearest the thesis's margins for its axis "
    "(3.4; the standard fitted to the lte's too; the rule of docs/table-3.2.md for what the "
    "margins leave free; never below 3 dB of gain margin); with --pm / --gm, and for the "
    "beyond-thesis controllers (PM >= 30 / GM >= 6), the stiffest design within the minimums.",
)
@opt.number(
    "--calibrate",
    0.01,
    100,
    None,
    "Calibrate each thesis controller's free parameters on this Table 3.1 frequency's column of "
    "Table 3.2 (the loop model's cell), within +-3 deg / +-1 dB of the thesis's margins; the "
    "other columns are then predictions.",
)
@opt.number("--pm", 1, 89, None, "Minimum phase margin for --tune, deg, instead of the thesis's.")
@opt.number("--gm", 0.5, 40, None, "Minimum gain margin for --tune, dB, instead of the thesis's.")
@opt.number(
    "--evaluations", 5, 2000, 120, "Loop-model evaluations per starting point and target (--tune)."
)
@opt.path("--write", "write_path", "With --tune: write the rig file with the tuned values here.")
@click.option(
    "--band",
    is_flag=True,
    help="What the thesis's margins alone prove: for each thesis controller and Table 3.1 "
    "frequency, the lowest and highest error predicted by the designs within +-3 deg / +-1 dB "
    "of the thesis's margins (every free parameter sampled), against Table 3.2.",
)
@opt.number("--samples", 1, 4096, 16, "Sobol' samples per controller and axis (--band).")
@opt.number("--seed", 0, 2**31 - 1, 1, "Seed of the band's sampling (--band).")
@opt.as_json()
def design(
    rig_path,
    axis,
    controller,
    plot_dir,
    tune,
    pm,
    gm,
    evaluations,
    write_path,
    calibrate,
    band,
    samples,
    seed,
    as_json,
):
    """Gains, margins, closed-loop stability and dynamic stiffness of each controller (3.4)."""
    import warnings

    if band:
        if tune or calibrate is not None or write_path is not None or plot_dir is not None:
            fail("hil design: --band goes alone (not with --tune, --calibrate, --write or --plot)")
        _band(rig_path, axis, controller, int(samples), int(seed), as_json)
        return

    from hil.control.calibration import calibrated
    from hil.control.loop_model import design_report, plot_design
    from hil.control.tuning import write_rig

    if tune and calibrate is not None:
        fail("hil design: --tune or --calibrate, not both")
    if write_path is not None and not tune and calibrate is None:
        fail("hil design: --write needs --tune or --calibrate")
    if calibrate is not None and controller is not None and controller not in calibrated():
        fail(f"hil design --calibrate: {controller!r} is not one of {', '.join(calibrated())}")
    rig = rig_or_exit(rig_path)
    axes = (axis,) if axis else ("az", "el")
    names = [controller] if controller else None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # python-control's notes on near-cancelling modes
        try:
            designs = _Designs(rig.spec, controller)
            if tune or calibrate is not None:
                designs.run(axes, names, tune, calibrate, pm, gm, evaluations)
            with working("hil design: margins and predicted errors") as done:
                rows = design_report(
                    designs.spec, axes, names, progress=lambda ax, name: done.say(f"{ax} {name}")
                )
            designs.annotate(rows)
        except ValueError as exc:
            fail(f"hil design: {rig.path}: {exc}")
        for _a, _n, why in designs.kept:
            click.echo(f"hil design: not tuned, gains kept: {why}", err=True)
        if write_path is not None:
            write_rig(rig.text, designs.updates, write_path)
        if plot_dir is not None:
            plot_design(rig.spec, rows, plot_dir)
    if as_json:
        click.echo(json.dumps(rows))
        return
    _print_design(rows)
    if plot_dir is not None:
        click.echo(f"plots in {plot_dir}/")


class _Designs:
    """``--tune`` / ``--calibrate`` over axes x controllers: the rig file as each design leaves
    it, what each reported, the designs not found (gains kept) and what ``--write`` writes."""

    def __init__(self, spec, controller: str | None) -> None:
        self.spec, self.controller = spec, controller
        self.tuned: list = []  # (table, axis, what tune reports)
        self.kept: list = []  # (axis, controller, why): no design within the margins
        self.updates: list = []  # (table, axis, the table fields the tuning changed)

    def run(self, axes, names, tune: bool, calibrate, pm, gm, evaluations) -> None:
        from hil.config.controllers import missing_table
        from hil.control.calibration import calibrated
        from hil.control.design_space import designable

        what = "--tune" if tune else f"--calibrate {calibrate:g}"
        jobs = [
            (a, n)
            for a in axes
            for n in names or (designable() if tune else calibrated())
            if not missing_table(self.spec, n)
        ]
        with working(f"hil design {what}", len(jobs)) as done:
            for ax, name in jobs:
                self._one(ax, name, tune, calibrate, pm, gm, evaluations, done)
                done()

    def _one(self, ax, name, tune: bool, calibrate, pm, gm, evaluations, done) -> None:
        from hil.control.calibration import calibrate as calibrate_one
        from hil.control.design_space import design_table
        from hil.control.tuning import NoDesignError, changed_fields, tune as tune_one

        def evaluated(n: int) -> None:
            done.say(f"{ax} {name}, {n} loop-model evaluations")

        evaluated(0)
        try:
            if tune:
                result, new_spec = tune_one(
                    self.spec, ax, name, pm, gm, evaluations, progress=evaluated
                )
            else:
                result, new_spec = calibrate_one(
                    self.spec, ax, name, calibrate, max_evaluations=evaluations, progress=evaluated
                )
        except NoDesignError as exc:
            if self.controller:  # the one asked for: that is the answer
                raise
            self.kept.append((ax, name, str(exc)))  # the others are still tuned
            return
        table = design_table(name)
        assert table is not None, name  # it has a design space: tune / calibrate ran
        self.tuned.append((table, ax, result))
        self.updates.append((table, ax, changed_fields(self.spec, new_spec, table, ax)))
        self.spec = new_spec

    def annotate(self, rows: list[dict]) -> None:
        """Each report row's ``tuned`` result (None: not tuned) and ``not_tuned`` reason."""
        from hil.control.design_space import design_table

        for r in rows:
            table = design_table(r["controller"])
            r["tuned"] = next((v for t, a, v in self.tuned if a == r["axis"] and t == table), None)
            why = next((w for a, n, w in self.kept if (a, n) == (r["axis"], r["controller"])), None)
            if why:
                r["not_tuned"] = why + " (the rig file's gains kept)"


def _print_design(rows: list[dict]) -> None:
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


def _band(rig_path, axis, controller, samples: int, seed: int, as_json: bool) -> None:
    """``hil design --band``: the band of each thesis cell, and how many thesis cells lie inside."""
    import warnings

    from hil.control.band import band, band_rows
    from hil.thesis import REFERENCES, THESIS_CONTROLLERS

    rig = rig_or_exit(rig_path)
    if controller is not None and controller not in THESIS_CONTROLLERS:
        fail(
            f"hil design --band: {controller!r} has no thesis margins (one of {', '.join(THESIS_CONTROLLERS)})"
        )
    names = [controller] if controller else THESIS_CONTROLLERS
    jobs = [(a, c) for a in ((axis,) if axis else ("az", "el")) for c in names]
    rows: list[dict] = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # python-control's notes on near-cancelling modes
        with working("hil design --band", len(jobs)) as done:
            for a, c in jobs:
                count = [0]

                def sampled(a=a, c=c, count=count) -> None:
                    count[0] += 1
                    done.say(f"{a} {c}, {count[0]} designs sampled")

                b = band(rig.spec, a, c, samples=samples, seed=seed, progress=sampled)
                if not b.found:  # no design within +-3 / +-1 (the azimuth sdf-lqr): the widest
                    b = band(
                        rig.spec,
                        a,
                        c,
                        samples=samples,
                        seed=seed,
                        pm_tol=6,
                        gm_tol=2,
                        progress=sampled,
                    )
                rows += band_rows(b, REFERENCES["table-3.2"])
                done()
    inside = sum(r["inside"] for r in rows)
    if as_json:
        click.echo(json.dumps(rows))
        return
    click.echo(
        f"{'axis':<4} {'controller':<11} {'Hz':>4}  {'band, urad':<16} {'thesis':>6}  inside"
    )
    for r in rows:
        b = r["band_urad"]
        text = f"{b[0]:.1f} - {b[1]:.1f}" if b else "no design"
        click.echo(
            f"{r['axis']:<4} {r['controller']:<11} {r['frequency_hz']:>4g}  {text:<16} "
            f"{r['thesis_urad']:>6g}  {'yes' if r['inside'] else 'no'}"
        )
    click.echo(f"{inside} of {len(rows)} Table 3.2 cells inside their band")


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
