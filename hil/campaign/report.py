"""A campaign's report (``hil report DIR``): the thesis-style table, traces and bar charts.

Reads ``results.json`` and the runs' MCAP logs of one campaign folder and writes
``report.md`` with PNG plots under ``report/``, or one self-contained ``report.html`` (plots
embedded). The table is Table 3.2/4.2's layout - axis x controller x frequency, urad - with
the thesis's value and our ratio to it in each cell, the best controller of each column in
bold, and a line per axis saying which controller wins and whether the thesis's ordering
(sdf-lqr <= accel-loop < lte < standard) holds.
"""

from __future__ import annotations

import base64
import html
import io
import json
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from hil.config.controllers import controller_names
from hil.campaign.runner import REPORT_TRACE_S, read_results
from hil.record.mcap_read import read_run
from hil.record.layout import TICK_TOPIC
from hil.thesis import REFERENCE_TITLES

TRACE_S = REPORT_TRACE_S
AXIS_NAMES = {"az": "Azimuth", "el": "Elevation"}
THESIS_ORDER = ("sdf-lqr", "accel-loop", "lte", "standard")


_MD_SPECIAL = str.maketrans({c: "\\" + c for c in "\\`*_[]()#|!<>{}"})


def _text(value) -> str:
    """Text from a results file, safe inside the report's Markdown and HTML: HTML escaped, and
    Markdown's own characters (emphasis, links, table pipes) taken literally."""
    return html.escape(str(value), quote=True).translate(_MD_SPECIAL).replace("\n", " ")


def _mean(values: list[float]) -> float | None:
    v = [x for x in values if x is not None]
    return float(np.mean(v)) if v else None


def collect(rows: list[dict]) -> dict:
    """{axis: {"freqs": [...], "cells": {(controller, f): (mean urad, thesis, n seeds)},
    "other": {(controller, profile): mean urad}}} from the ok rows."""
    out: dict = {}
    acc = defaultdict(list)
    thesis = {}
    other = defaultdict(list)
    for r in rows:
        if r.get("status") != "ok":
            continue
        if r.get("profile_kind") == "sinusoid" and r.get("frequency_hz") is not None:
            key = (r["axis"], r["controller"], float(r["frequency_hz"]))
            acc[key].append(r["stabilization_std_urad"])
            thesis[key] = r.get("thesis_urad")
        else:
            other[(r["axis"], r["controller"], r["profile"])].append(r["stabilization_std_urad"])
    for (axis, ctl, f), vals in acc.items():
        a = out.setdefault(axis, {"freqs": set(), "cells": {}, "other": {}})
        a["freqs"].add(f)
        a["cells"][(ctl, f)] = (_mean(vals), thesis[(axis, ctl, f)], len(vals))
    for (axis, ctl, prof), vals in other.items():
        a = out.setdefault(axis, {"freqs": set(), "cells": {}, "other": {}})
        a["other"][(ctl, prof)] = _mean(vals)
    for a in out.values():
        a["freqs"] = sorted(a["freqs"])
    return out


def _controllers(cells: dict) -> list[str]:
    present = {c for c, _ in cells}
    return [c for c in controller_names() if c in present]


def verdicts(axis: str, data: dict) -> list[str]:
    """Plain-language findings for one axis: the winner per frequency and the thesis ordering."""
    cells, freqs = data["cells"], data["freqs"]
    ctls = _controllers(cells)
    lines = []
    winners = []
    for f in freqs:
        vals = {c: cells[(c, f)][0] for c in ctls if (c, f) in cells}
        if vals:
            winners.append(min(vals, key=lambda c: vals[c]))
    if winners:
        if len(set(winners)) == 1:
            lines.append(f"**{winners[0]}** has the lowest error at every frequency.")
        else:
            lines.append(
                "Lowest error: " + ", ".join(f"{f:g} Hz {w}" for f, w in zip(freqs, winners)) + "."
            )
    if all(c in ctls for c in THESIS_ORDER):
        broken = [f"{f:g} Hz" for f, ok in ordering(data).items() if not ok]
        lines.append(
            "The thesis's ordering sdf-lqr <= accel-loop < lte < standard "
            + (
                "holds at every frequency."
                if not broken
                else f"does not hold at {', '.join(broken)}."
            )
        )
    return lines


def ordering(data: dict) -> dict[float, bool]:
    """Per frequency, whether the thesis's ordering holds (3.5): sdf-lqr <= accel-loop (within
    10 %: the thesis's own 1 Hz elevation cells are a tie, 5 and 5) < lte < standard."""
    out = {}
    for f in data["freqs"]:
        v = [data["cells"].get((c, f), (None,))[0] for c in THESIS_ORDER]
        if None not in v:
            out[f] = bool(v[0] <= v[1] * 1.10 and v[1] < v[2] < v[3])
    return out


def _axis_order(a: str) -> int:
    return list(AXIS_NAMES).index(a) if a in AXIS_NAMES else 9


def _verdict_rows(data: dict, freqs: list, tol: float, fitted: set, counts: dict) -> list[str]:
    """The verdict table's rows: each cell's ratio to the thesis's, pass or fail (fits marked);
    ``counts`` gets [passed, cells] of the predicted and the fitted cells."""
    lines = []
    for axis in sorted(data, key=_axis_order):
        cells = data[axis]["cells"]
        for c in _controllers(cells):
            parts = []
            for f in freqs:
                ours, thesis, _n = cells.get((c, f), (None, None, 0))
                if ours is None or not thesis:
                    parts.append("")
                    continue
                ok = abs(ours / thesis - 1.0) <= tol + 1e-12
                is_fit = f in fitted
                basis = counts["fit" if is_fit else "predicted"]
                basis[0] += ok
                basis[1] += 1
                mark = "pass" if ok else "**fail**"
                parts.append(f"x{ours / thesis:.2f} {mark}" + (" (fit)" if is_fit else ""))
            lines.append(f"| {_text(axis)} | {_text(c)} | " + " | ".join(parts) + " |")
    return lines


def _orderings(data: dict, freqs: list, lines: list[str]) -> list[str]:
    """The thesis's ordering per axis and elevation below azimuth per frequency, as lines
    (appended to ``lines``); returns their totals."""
    totals = []
    for axis in sorted(data, key=_axis_order):
        order = ordering(data[axis])
        if order:
            text = ", ".join(f"{f:g} Hz {'pass' if ok else '**fail**'}" for f, ok in order.items())
            lines.append(
                f"- {AXIS_NAMES.get(axis, axis)}: the thesis's ordering sdf-lqr <= accel-loop < "
                f"lte < standard: {text}."
            )
            totals.append(
                f"the ordering holds at {sum(order.values())} of {len(order)} frequencies on {axis}"
            )
    if "az" in data and "el" in data:
        below = {}
        for f in freqs:
            pairs = [
                (data["el"]["cells"][(c, f)][0], data["az"]["cells"][(c, f)][0])
                for c in _controllers(data["el"]["cells"])
                if (c, f) in data["el"]["cells"] and (c, f) in data["az"]["cells"]
            ]
            if pairs:
                below[f] = all(e < a for e, a in pairs)
        if below:
            text = ", ".join(f"{f:g} Hz {'pass' if ok else '**fail**'}" for f, ok in below.items())
            lines.append(f"- Elevation below azimuth for every controller: {text}.")
            totals.append(f"el < az at {sum(below.values())} of {len(below)}")
    return totals


def verdict(data: dict, validation: dict | None, ref_title: str) -> list[str]:
    """The verdict against the reference table: each cell within the tolerance or not (the
    calibrated columns marked as fits), the ordering per frequency and axis, elevation below
    azimuth per frequency, and the totals.

    Parameters
    ----------
    data : dict
        :func:`collect`'s result.
    validation : dict or None
        The campaign's ``[validation]`` (tolerance, calibrated_hz, band).
    ref_title : str
        The reference's title.

    Returns
    -------
    list of str
        Markdown lines.
    """
    v = validation or {}
    tol = float(v.get("tolerance", 0.30))
    fitted = {float(f) for f in v.get("calibrated_hz", [])}
    freqs = sorted({f for a in data.values() for f in a["freqs"]})
    lines = [
        f"## Verdict against {ref_title}",
        "",
        f"A cell passes within +-{100 * tol:.0f} % of the thesis's (ratio {1 - tol:.2f} to "
        f"{1 + tol:.2f})"
        + (
            f"; the {', '.join(f'{f:g} Hz' for f in sorted(fitted))} column is what the rig's "
            "designs were calibrated on (fit), the other cells are predictions."
            if fitted
            else "."
        ),
        "",
        "| axis | controller | " + " | ".join(f"{f:g} Hz" for f in freqs) + " |",
        "|---|---|" + "---|" * len(freqs),
    ]
    counts = {"predicted": [0, 0], "fit": [0, 0]}
    lines += _verdict_rows(data, freqs, tol, fitted, counts)
    lines.append("")
    totals = _orderings(data, freqs, lines)
    p, fit = counts["predicted"], counts["fit"]
    summary = []
    if fitted:
        summary.append(
            f"calibrated on {', '.join(f'{f:g} Hz' for f in sorted(fitted))} ({fit[0]} of {fit[1]} fits within)"
        )
    summary.append(
        f"{p[0]} of {p[1]} {'predicted ' if fitted else ''}cells within +-{100 * tol:.0f} %"
    )
    if v.get("band"):
        summary.append(str(v["band"]))
    lines += [
        "",
        "**Totals:** " + "; ".join(summary + totals) + ".",
        "",
        "What causes each miss: docs/table-3.2.md in the project's repository.",
        "",
    ]
    return lines


def _table_md(axis: str, data: dict, ref_title: str | None) -> list[str]:
    cells, freqs = data["cells"], data["freqs"]
    ctls = _controllers(cells)
    head = "| controller | " + " | ".join(f"{f:g} Hz" for f in freqs) + " |"
    lines = [head, "|---|" + "---|" * len(freqs)]
    best = {f: min((cells[(c, f)][0], c) for c in ctls if (c, f) in cells)[1] for f in freqs}
    for c in ctls:
        parts = []
        for f in freqs:
            if (c, f) not in cells:
                parts.append("")
                continue
            v, t, _n = cells[(c, f)]
            s = f"{v:.1f}"
            if best[f] == c:
                s = f"**{s}**"
            if t:
                s += f" ({t:g}, x{v / t:.2f})"
            parts.append(s)
        lines.append(f"| {_text(c)} | " + " | ".join(parts) + " |")
    note = (
        f"urad; in brackets {ref_title} and our ratio to it; bold: the best controller."
        if ref_title
        else "urad; bold: the best controller."
    )
    return [f"### {AXIS_NAMES.get(axis, axis)}", "", *lines, "", note, ""]


def _slug(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-." else "_" for ch in str(name))[:80]


def _fig_bytes(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    return buf.getvalue()


def bar_chart(axis: str, data: dict, ref_title: str | None) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cells, freqs = data["cells"], data["freqs"]
    ctls = _controllers(cells)
    fig, ax = plt.subplots(figsize=(8, 4))
    width = 0.8 / max(1, len(ctls))
    x = np.arange(len(freqs))
    for i, c in enumerate(ctls):
        vals = [cells.get((c, f), (np.nan,))[0] for f in freqs]
        ax.bar(x + (i - (len(ctls) - 1) / 2) * width, vals, width, label=c)
        th = [cells.get((c, f), (None, None))[1] for f in freqs]
        if any(t for t in th):
            ax.plot(
                x + (i - (len(ctls) - 1) / 2) * width,
                [t if t else np.nan for t in th],
                "k_",
                markersize=12,
                mew=2,
                label="thesis" if i == 0 else None,
            )
    ax.set_xticks(x, [f"{f:g} Hz" for f in freqs])
    ax.set_ylabel("std of stabilization error, urad")
    ax.set_title(
        f"{AXIS_NAMES.get(axis, axis)}: stabilization error by controller"
        + (f" (black: {ref_title})" if ref_title else "")
    )
    ax.legend(fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    fig.subplots_adjust(left=0.09, right=0.98, bottom=0.09, top=0.91)  # fixed: tight_layout
    # measured every tick label first and cost more than the drawing
    out = _fig_bytes(fig)
    plt.close(fig)
    return out


MAX_TRACES = 12
"""Panels per trace figure: a campaign of thousands of runs draws a readable page, in seconds."""


def _trace_runs(runs: list[dict]) -> list[dict]:
    """The runs a trace figure draws: the first seed of each profile, at most MAX_TRACES."""
    first: dict = {}
    for r in runs:
        first.setdefault(r["profile"], r)
    return list(first.values())[:MAX_TRACES]


def trace_figure(out_dir: Path, axis: str, controller: str, runs: list[dict]) -> bytes:
    """5-second stabilization-error traces (Figs 3.31-3.46), one panel per run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    height = 1.6 * len(runs) + 0.6
    fig, axes = plt.subplots(len(runs), 1, figsize=(8, height), squeeze=False)
    for panel, r in zip(axes[:, 0], runs):
        trace = r.get("error_trace") or {}
        if trace.get("from_first_row"):  # kept by the run (every 2nd tick of the window)
            t, e_urad = np.asarray(trace["t_s"]), np.asarray(trace["error_urad"])
        else:  # an older campaign folder: from the log
            try:
                ticks = read_run(out_dir / r["mcap"])[0][TICK_TOPIC]
            except Exception as exc:  # noqa: BLE001 - a damaged log is named, not drawn
                panel.set_title(
                    f"{r['profile']}: log {r['mcap']} cannot be read ({type(exc).__name__})",
                    fontsize=9,
                )
                continue
            t = ticks["t"] - ticks["t"][0]
            e_urad = ticks[f"{axis}_stabilization_error"] * 1e6
            sel = (t >= r["settle_s"]) & (t < r["settle_s"] + TRACE_S)
            t, e_urad = t[sel], e_urad[sel]
        panel.plot(t, e_urad - (e_urad.mean() if len(e_urad) else 0.0), lw=0.7)
        panel.set_ylabel("urad")
        # a title at a fixed height (matplotlib otherwise measures every tick label to place
        # it) and four y ticks: a quarter of a figure's drawing time each
        panel.set_title(
            f"{r['profile']}: std {r['stabilization_std_urad']:.1f} urad", fontsize=9, y=1.0
        )
        panel.locator_params(axis="y", nbins=4)
        panel.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time, s")
    fig.suptitle(f"{AXIS_NAMES.get(axis, axis)}, {controller}: stabilization error", fontsize=10)
    # fixed margins in inches (tight_layout measured every tick label first: 40 % of the time)
    fig.subplots_adjust(
        left=0.09, right=0.98, bottom=0.5 / height, top=1 - 0.6 / height, hspace=0.55
    )
    out = _fig_bytes(fig)
    plt.close(fig)
    return out


def load_rows(out: Path) -> tuple[dict, list[dict]]:
    """(campaign table, rows) of a campaign folder: ``results.json``, or ``results.jsonl`` for a
    sweep too large for the whole-file results (or one killed before its last write)."""
    from hil.campaign.parquet_rows import RESULTS_JSONL, read_json_lines

    results = out / "results.json"
    head, lines = read_json_lines(out / RESULTS_JSONL)
    if results.exists():
        doc = read_results(results)
        rows = {r["run_id"]: r for r in doc["runs"]}
        if head is not None and head.get("file_digest") == doc["campaign"].get("file_digest"):
            rows |= {r["run_id"]: r for r in lines}
        return doc["campaign"], list(rows.values())
    if head is not None:
        return head, list({r["run_id"]: r for r in lines}.values())
    raise FileNotFoundError(f"no results.json (run `hil campaign ... --out {out}` first)")


def write_report(out_dir: Path | str, fmt: str = "md", images_out: list | None = None) -> Path:
    """Write the report of a campaign folder; returns its path. ``images_out``: a list that
    gets each figure's name (written to ``report/`` for Markdown, embedded for HTML)."""
    out = Path(out_dir)
    camp, rows = load_rows(out)
    ref_title = REFERENCE_TITLES.get(camp.get("reference") or "")
    data = collect(rows)
    images: list[tuple[str, str, Any]] = []  # (file name, caption, png or (function, args))
    lines = [
        f"# Campaign {_text(camp['name'])}",
        "",
        f"Rig {_text(camp.get('rig', '?'))} ({_text(camp.get('rig_kind', '?'))}); "
        f"{len(rows)} of {_text(camp.get('runs_planned', '?'))} runs recorded, "
        f"{sum(r['status'] == 'ok' for r in rows)} ok.",
        "",
    ]
    sweep = camp.get("sweep")
    if sweep:
        lines += _sweep_section(out, rows, sweep, images)
        data = {}  # the per-sample cells are the distribution above, not a thesis table
    if data and ref_title:
        lines += verdict(data, camp.get("validation"), ref_title)
    lines += _tables_section(data, ref_title, images)
    lines += _incomplete_section(rows, bool(sweep))
    if not sweep:  # a sweep's runs are its distribution, not traces
        lines += _traces_section(out, rows, images)
    lines += _identification_section(out, images)
    images = _rendered(images)
    if images_out is not None:
        images_out.extend(name for name, _cap, _png in images)
    if fmt == "md":
        (out / "report").mkdir(exist_ok=True)
        for name, _cap, png in images:
            (out / "report" / name).write_bytes(png)
        path = out / "report.md"
        path.write_text("\n".join(lines) + "\n")
        return path
    path = out / "report.html"
    path.write_text(_html(lines, {n: png for n, _c, png in images}))
    return path


def _sweep_section(out: Path, rows: list[dict], sweep: dict, images: list) -> list[str]:
    """The robustness sweep's distribution, its figures, and robustness.json."""
    from hil.campaign import robustness

    res = robustness.analyse(rows, sweep.get("spec_urad"), sweep.get("parameter"))
    lines = robustness.markdown(res, _text)
    for name, cap, png in robustness.figures(res, sweep.get("spec_urad")):
        images.append((name, cap, png))
        lines += [f"![{name}](report/{name})", ""]
    (out / "robustness.json").write_text(
        json.dumps({k: v for k, v in res.items()}, indent=1) + "\n"
    )
    return lines


def _tables_section(data: dict, ref_title: str | None, images: list) -> list[str]:
    """Per axis: the error table against the reference, its verdicts and bar chart, and the
    profiles outside the table."""
    lines = ["## Stabilization error (std, urad)", ""] if data else []
    for axis in sorted(data, key=lambda a: list(AXIS_NAMES).index(a) if a in AXIS_NAMES else 9):
        a = data[axis]
        if a["cells"]:
            lines += _table_md(axis, a, ref_title)
            lines += [f"- {v}" for v in verdicts(axis, a)] + [""]
            name = f"bars-{axis}.png"
            caption = f"{AXIS_NAMES.get(axis, axis)}: error by controller and frequency"
            images.append((name, caption, (bar_chart, (axis, a, ref_title))))
            lines += [f"![{name}](report/{name})", ""]
        if a["other"]:
            lines += [
                f"### {AXIS_NAMES.get(axis, axis)}: other profiles",
                "",
                "| controller | profile | std, urad |",
                "|---|---|---|",
            ]
            for (c, prof), v in sorted(a["other"].items()):
                lines.append(f"| {_text(c)} | {_text(prof)} | {v:.1f} |")
            lines.append("")
    return lines


def _incomplete_section(rows: list[dict], sweep: bool) -> list[str]:
    """The runs (a sweep's samples: the first 50) that did not run to the end."""
    bad = [r for r in rows if r["status"] != "ok"]
    if not bad:
        return []
    title = "Samples that did not run to the end" if sweep else "Runs that did not complete"
    shown = bad[:50] if sweep else bad
    lines = [f"## {title}", ""]
    lines += [
        f"- {_text(r['run_id'])}: {_text(r['status'])} - {_text(r.get('reason', ''))}"
        for r in shown
    ]
    if len(bad) > len(shown):
        lines.append(f"- ... and {len(bad) - 50} more (results.json / results.parquet)")
    lines.append("")
    return lines


def _traces_section(out: Path, rows: list[dict], images: list) -> list[str]:
    """A figure of error traces per axis and controller, from the runs' own logs."""
    lines = [
        "## Traces",
        "",
        f"{TRACE_S:g} seconds of stabilization error after the settling "
        "time, per run (like the thesis's Figs 3.31-3.46).",
        "",
    ]
    groups = defaultdict(list)
    for r in rows:
        if r["status"] != "ok" or not isinstance(r.get("mcap"), str):
            continue
        log = out / r["mcap"]
        if not log.is_file() or not log.resolve().is_relative_to(out.resolve()):
            continue  # a log outside the campaign folder is not this report's to read
        groups[(r["axis"], r["controller"])].append(r)
    for (axis, ctl), runs in sorted(groups.items()):
        runs.sort(key=lambda r: (r.get("frequency_hz") or 0.0, r["profile"], r["seed"]))
        shown = _trace_runs(runs)
        name = f"traces-{_slug(axis)}-{_slug(ctl)}.png"
        images.append(
            (name, f"{AXIS_NAMES.get(axis, axis)}, {ctl}", (trace_figure, (out, axis, ctl, shown)))
        )
        lines += [f"![{name}](report/{name})", ""]
        if len(shown) < len(runs):
            lines += [
                f"{len(shown)} of {len(runs)} runs drawn (the first seed of each profile, at "
                f"most {MAX_TRACES}); every run's figure is in results.json.",
                "",
            ]
    return lines


def _identification_section(out: Path, images: list) -> list[str]:
    """The identification figures a campaign folder holds (``identify/*.png``)."""
    ident = sorted((out / "identify").glob("*.png")) if (out / "identify").is_dir() else []
    if not ident:
        return []
    lines = ["## Identification", ""]
    for p in ident:
        images.append((p.name, _text(p.stem), p.read_bytes()))
        lines += [f"![{p.name}](report/{p.name})", ""]
    return lines


def _draw(job) -> bytes:
    fn, args = job
    return fn(*args)


def _rendered(images: list) -> list[tuple[str, str, bytes]]:
    """Draw the figures still to draw (``(function, args)`` in place of the PNG), on up to two
    forked processes (matplotlib imported once, before the fork): the figures are independent,
    and drawing them was most of the report's time on one core."""
    import os

    todo = [i for i, (_n, _c, png) in enumerate(images) if not isinstance(png, bytes)]
    jobs = [images[i][2] for i in todo]
    workers = min(2, os.cpu_count() or 1, len(jobs))
    pngs: list[bytes]
    if workers > 1 and "fork" in _start_methods():
        import multiprocessing

        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot  # noqa: F401 - imported once, inherited by the forks

        from hil.rig import stop as hil_stop
        from hil.rig.children import plain_worker

        ctx = multiprocessing.get_context("fork")
        # the workers die with this process (kill -9 too) and at once on a signal; a stop here
        # (the flag, or KeyboardInterrupt on an interruptible command) terminates them (Pool's
        # exit), where a ProcessPoolExecutor would wait for the figures in progress
        with ctx.Pool(workers, initializer=plain_worker, initargs=(os.getpid(),)) as pool:
            pending = pool.map_async(_draw, jobs, chunksize=1)
            while not pending.ready():
                pending.wait(0.1)
                hil_stop.check("while drawing the report's figures")
            pngs = pending.get()
    else:
        pngs = [_draw(j) for j in jobs]
    out = list(images)
    for i, png in zip(todo, pngs):
        out[i] = (images[i][0], images[i][1], png)
    return out


def _start_methods() -> list[str]:
    import multiprocessing

    return multiprocessing.get_all_start_methods()


def _html(md_lines: list[str], images: dict[str, bytes]) -> str:
    """The Markdown report as one self-contained page (Python-Markdown, PNGs inlined)."""
    import markdown

    text = "\n".join(md_lines)
    for name, png in images.items():
        text = text.replace(
            f"(report/{name})", f"(data:image/png;base64,{base64.b64encode(png).decode()})"
        )
    md = markdown.Markdown(extensions=["tables"])
    md.preprocessors.deregister("html_block")  # raw HTML from any file is shown, never run
    md.inlinePatterns.deregister("html")
    body = md.convert(text)
    style = (
        "body{font-family:sans-serif;max-width:60em;margin:2em auto}table{border-collapse:"
        "collapse}td,th{border:1px solid #ccc;padding:.2em .6em;text-align:right}"
        "img{max-width:100%}"
    )
    return (
        f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(md_lines[0][2:])}"
        f"</title><style>{style}</style></head><body>{body}</body></html>\n"
    )
