"""``hil identify``: the identification procedures on a rig."""

from __future__ import annotations

import json

import click

from hil.config.paths import runs_dir

from hil.thesis import IDENTIFIED
from hil.identify.procedures import identify_friction, identify_noise, identify_sweep
from hil.cli import options as opt
from hil.cli.common import rig_or_exit, working


def _percent(steps):
    """A procedure's progress (fraction of its ticks) as the bar's text."""
    return lambda fraction: steps.say(f"{100 * fraction:.0f} % of the ticks")


@click.group("identify")
def identify_group() -> None:
    """Identification procedures on a rig (thesis 3.1, 3.2.1)."""


@identify_group.command("noise")
@opt.rig()
@opt.number("--duration", 0.5, 3600, 20.0, "Seconds at rest.")
@opt.seed()
@opt.path("--out", "out_dir", "Folder for the PNG plots (default: runs/noise).", folder=True)
@opt.path("--log", "log_path", "Also write the procedure's MCAP log there (for `hil fit`).")
@opt.as_json()
def identify_noise_cmd(rig_path, duration, seed, out_dir, log_path, as_json):
    """Noise covariance, periodogram, whiteness and Gaussianity of the sensors at rest (3.2.1)."""
    rig = rig_or_exit(rig_path)
    out_dir = out_dir or runs_dir() / "noise"
    with working(f"identify noise ({duration:g} s at rest)") as done:
        results = identify_noise(
            rig, duration, seed, out_dir, progress=_percent(done), log=log_path
        )
    if as_json:
        click.echo(json.dumps({"signals": [r.as_dict() for r in results], "plots": str(out_dir)}))
        return
    click.echo(
        f"{'signal':<9} {'variance':>11} {'rig file R':>11} {'ratio':>6} "
        f"{'PSD flat dB':>11} {'Ljung-Box p':>11} {'normal p':>9}"
    )
    for r in results:
        click.echo(
            f"{r.name:<9} {r.variance:>11.4g} {r.expected_variance:>11.4g} {r.ratio:>6.3f} "
            f"{r.psd_flatness_db:>11.2f} {r.ljung_box_p:>11.3f} {r.normality_p:>9.3f}"
        )
    click.echo(f"units: gyro (deg/s)^2, alpha (deg/s^2)^2; plots in {out_dir}/")


@identify_group.command("sweep")
@opt.rig()
@opt.axis()
@opt.seed()
@opt.number("--amplitude", 0.01, 10, 2.0, "Torque command amplitude, V (command units).")
@opt.number("--points", 10, 1000, 120, "Frequencies from 5 to 200 Hz.")
@opt.path("--plot", "plot_path", "Bode plot PNG (default: runs/identify/sweep-<axis>.png).")
@opt.path("--log", "log_path", "Also write the procedure's MCAP log there (for `hil fit`).")
@opt.as_json()
def identify_sweep_cmd(rig_path, axis, seed, amplitude, points, plot_path, log_path, as_json):
    """Torque-command sweep 5-200 Hz -> Bode to array angular acceleration; inertia (3.1.1-3.1.2)."""
    rig = rig_or_exit(rig_path)
    plot_path = plot_path or runs_dir() / "identify" / f"sweep-{axis}.png"
    with working(f"identify sweep {axis} ({points} frequencies)") as done:
        r = identify_sweep(
            rig,
            axis,
            seed=seed,
            amplitude_v=amplitude,
            points=points,
            plot=plot_path,
            progress=_percent(done),
            log=log_path,
        )
    if as_json:
        click.echo(json.dumps(r))
        return
    thesis = IDENTIFIED[axis]
    click.echo(
        f"{axis}: low-frequency gain {r['low_freq_gain_db']:.2f} dB "
        f"(thesis {thesis['low_freq_gain_db']} dB), inertia {r['inertia_kgm2']:.5f} kg m^2 "
        f"(thesis {thesis['inertia_kgm2']})"
    )
    click.echo(
        f"  peaks {', '.join(f'{f:.1f}' for f in r['peaks_hz']) or '-'} Hz; "
        f"notches {', '.join(f'{f:.1f}' for f in r['notches_hz']) or '-'} Hz"
    )
    click.echo(f"  plot {r['plot']}")


@identify_group.command("friction")
@opt.rig()
@opt.axis()
@opt.seed()
@opt.number("--rate", 0.1, 30, 2.0, "deg/s, both ways.", dest="rate_dps")
@opt.number("--span", 1, 360, 10.0, "Degrees covered in each direction.", dest="span_deg")
@opt.path("--log", "log_path", "Also write the procedure's MCAP log there (for `hil fit`).")
@opt.as_json()
def identify_friction_cmd(rig_path, axis, seed, rate_dps, span_deg, log_path, as_json):
    """Coulomb friction from constant-rate motion both ways (3.1.3)."""
    rig = rig_or_exit(rig_path)
    with working(f"identify friction {axis} (+-{rate_dps:g} deg/s)") as done:
        r = identify_friction(
            rig,
            axis,
            seed=seed,
            rate_dps=rate_dps,
            span_deg=span_deg,
            progress=_percent(done),
            log=log_path,
        )
    if as_json:
        click.echo(json.dumps(r))
        return
    thesis = IDENTIFIED[axis]["friction_nm"]
    click.echo(
        f"{axis}: friction {r['friction_nm']:.4f} N m (thesis {thesis}); torque "
        f"{r['torque_forward_nm']:+.4f} / {r['torque_backward_nm']:+.4f} N m at "
        f"+-{rate_dps:g} deg/s over {r['common_span_deg']:.1f} deg"
    )
