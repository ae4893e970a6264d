"""``hil fit --report DIR``: recorded against predicted signals, the residuals' spectrum, the
Bode plot of the bench (its sweep) and of the fitted plant together, the parameter table."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
from scipy import signal

from hil.config.rigfile import LoadedRig
from hil.fit.logs import FitLog
from hil.fit.problem import Problem
from hil.fit.replay import LogArrays, PlantModel
from hil.fit.solve import FitOutcome
from hil.identify.procedures import stepped_response

GYRO_OF_AXIS = {"az": 2, "el": 1}  # the body gyro that sees the axis at zero elevation


def write_report(
    out: Path, rig: LoadedRig, fitted_path: Path, logs: list[FitLog], outcome: FitOutcome
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    out.mkdir(parents=True, exist_ok=True)
    problem = Problem(
        outcome.data, str(fitted_path), [lg for lg in logs if lg.procedure != "noise"], (1.0, 1.0)
    )
    model = PlantModel(problem.spec(outcome.data))
    _table(out, outcome)
    _overlays(out / "signals.png", problem, model)
    _spectra(out / "residual-spectrum.png", problem, model)
    sweeps = [a for a, _ in problem.items if a.log.procedure == "sweep"]
    if sweeps:
        _bode(out / "bode.png", sweeps, model, problem.gains)


def _table(out: Path, outcome: FitOutcome) -> None:
    rows = [
        [name, unit, *(f"{v:.6g}" for v in (start, value, low, high)), source]
        for name, unit, start, value, low, high, source in outcome.table()
    ]
    head = ["parameter", "unit", "start", "fitted", "95% low", "95% high", "from"]
    with open(out / "parameters.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(head)
        w.writerows(rows)
    md = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    md += ["| " + " | ".join(r) + " |" for r in rows]
    (out / "parameters.md").write_text(
        f"# Fit: residual rms {outcome.rms_start:.3f} -> {outcome.rms_end:.3f} (units of the "
        "noise)\n\n" + "\n".join(md) + "\n"
    )


def _overlays(path: Path, problem: Problem, model: PlantModel) -> None:
    import matplotlib.pyplot as plt

    items = problem.items
    fig, axes = plt.subplots(len(items), 1, figsize=(9, 2.2 * len(items)), squeeze=False)
    for ax, (arrays, wins) in zip(axes[:, 0], items):
        w = wins[len(wins) // 2]
        _, gyro, _ = model.replay(arrays, w.k0, w.k1, problem.gains)
        g = GYRO_OF_AXIS[arrays.log.axis]
        t = arrays.log.t[w.k0 : w.k1]
        ax.plot(t, arrays.log.gyro_dps[w.k0 : w.k1, g], lw=0.6, label="recorded")
        ax.plot(t, gyro[:, g], lw=0.6, label="fitted plant")
        ax.set_title(arrays.log.label, fontsize=8, y=1.0)
        ax.set_ylabel("gyro, deg/s", fontsize=7)
        ax.legend(fontsize=6, loc="upper right")
    axes[-1, 0].set_xlabel("t, s")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _spectra(path: Path, problem: Problem, model: PlantModel) -> None:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4))
    fs = 1.0 / problem.spec(problem.data0).loop.period_s
    for arrays, wins in problem.items:
        g = GYRO_OF_AXIS[arrays.log.axis]
        res = []
        for w in wins:
            _, gyro, _ = model.replay(arrays, w.k0, w.k1, problem.gains)
            res.append(arrays.log.gyro_dps[w.kc : w.k1, g] - gyro[w.kc - w.k0 :, g])
        f, pxx = signal.welch(np.concatenate(res), fs=fs, nperseg=512)
        ax.semilogy(f, pxx, lw=0.7, label=arrays.log.label)
    ax.set_xlabel("frequency, Hz")
    ax.set_ylabel("gyro residual PSD, (deg/s)^2/Hz")
    ax.set_title(
        "residuals (recorded - fitted plant): white at the noise floor when the plant fits"
    )
    ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _bode(path: Path, sweeps: list[LogArrays], model: PlantModel, gains) -> None:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for arrays in sweeps:
        log = arrays.log
        dt = float(log.t[1] - log.t[0])
        segs = log.sweep_segments()
        if not segs:
            continue
        _, gyro, _ = model.replay(arrays, 0, segs[-1][2], gains)
        g, i = GYRO_OF_AXIS[log.axis], 0 if log.axis == "az" else 1
        fs = [sg[3] for sg in segs]
        for label, y in (("bench", log.gyro_dps[:, g]), ("fitted plant", gyro[:, g])):
            H = stepped_response(y, arrays.torque[:, i], segs, dt)
            ax[0].semilogx(fs, 20 * np.log10(np.abs(H)), lw=0.8, label=f"{log.axis} {label}")
            ax[1].semilogx(fs, np.degrees(np.unwrap(np.angle(H))), lw=0.8)
    ax[0].set_ylabel("dB, deg/s per N m")
    ax[0].set_title("torque -> gyro rate: the bench's sweep and the fitted plant")
    ax[0].legend(fontsize=7)
    ax[1].set_ylabel("phase, deg")
    ax[1].set_xlabel("frequency, Hz")
    for a in ax:
        a.grid(True, which="both", lw=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
