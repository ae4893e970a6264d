"""The robustness report of a sweep campaign: how each controller holds up over the sampled
plants (``hil report DIR`` on a campaign with a ``[sweep]`` table).

Per axis x controller x profile: the distribution of the stabilization error over the samples
(median, p5 / p95, worst), the yield against the campaign's ``spec_urad`` (the share of samples
at or below it), the samples that were rejected or failed; the ten worst samples of each axis
(relative to their group's median) with their parameter draws; and the sensitivity of the error
to each parameter, Spearman's rank correlation (:func:`scipy.stats.spearmanr`) per group, so a
reader sees which plant uncertainty hurts which controller most. Plots: the error's empirical
CDF per axis x profile (one line per controller) and box plots per axis.
"""

from __future__ import annotations

import io
import math
from collections import defaultdict

import numpy as np

from hil.config.controllers import controller_names

AXIS_NAMES = {"az": "Azimuth", "el": "Elevation"}
MIN_SAMPLES = 20
"""Below this many finished samples in a group, its p5 / p95 and rank correlations are left
out (with 4 samples Spearman's rho is +-1 by chance one time in twelve, and a "p95" is the max)."""
UNSTABLE_TIMES_MEDIAN = 10.0
"""A sample this many times its group's median is flagged as likely unstable (a margin lost on
that plant), not just worse."""
UNITS = (  # a rig-file field's unit from its name's suffix (files-and-formats.md)
    ("_kgm2", "kg m^2"),
    ("_nms_per_rad", "N m s/rad"),
    ("_nm_per_rad", "N m/rad"),
    ("_nm_per_v", "N m/V"),
    ("_nm", "N m"),
    ("_kg", "kg"),
    ("_s", "s"),
    ("_hz", "Hz"),
    ("_deg", "deg"),
    ("_dps2", "(deg/s)^2"),
    ("_m", "m"),
    ("_v", "V"),
)


def parameter_units(sweep_parameters) -> dict[str, str]:
    """{parameter name: unit} of a sweep's parameters (the campaign header's ``sweep.parameter``):
    a ``scale`` draw is a factor on the rig's value ("x"), another the field's own unit."""
    out: dict[str, str] = {}
    for p in sweep_parameters or []:
        if not isinstance(p, dict):
            continue
        paths = p.get("path")
        paths = [paths] if isinstance(paths, str) else list(paths or [])
        name = p.get("name") or (paths[0] if paths else "")
        if p.get("distribution") == "scale":
            out[name] = "x"
            continue
        field = paths[0].rsplit(".", 1)[-1] if paths else ""
        out[name] = next((u for suffix, u in UNITS if field.endswith(suffix)), "")
    return out


def _order(ctl: str) -> int:
    names = controller_names()
    return names.index(ctl) if ctl in names else len(names)


def parameters(rows: list[dict]) -> list[str]:
    """The swept parameters' names (the rows' ``draw.<name>`` columns), in file order."""
    seen: dict[str, None] = {}
    for r in rows:
        for k in r:
            if k.startswith("draw."):
                seen.setdefault(k[5:], None)
    return list(seen)


def spec_for(spec_urad, axis: str, profile: str) -> float | None:
    """The campaign's ``spec_urad`` for one axis and profile (a number for all, a table per
    axis, or per axis a table per profile)."""
    if isinstance(spec_urad, dict):
        spec_urad = spec_urad.get(axis)
    if isinstance(spec_urad, dict):
        return spec_urad.get(profile)
    return spec_urad


def _spec_text(spec_urad) -> str:
    if isinstance(spec_urad, dict):
        return ", ".join(f"{k} {_spec_text(v)}" for k, v in spec_urad.items())
    return f"{spec_urad:g}" if spec_urad else ""


def analyse(rows: list[dict], spec_urad, sweep_parameters=None) -> dict:
    """Statistics per (axis, controller, profile), the worst samples and the sensitivities;
    percentiles and sensitivities only with MIN_SAMPLES finished samples or more, and every
    sample above UNSTABLE_TIMES_MEDIAN x its group's median flagged."""
    params = parameters(rows)
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for r in rows:
        groups[(r["axis"], r["controller"], r["profile"])].append(r)
    out = [
        _group(axis, ctl, prof, rs, params, spec_urad)
        for (axis, ctl, prof), rs in sorted(
            groups.items(), key=lambda kv: (kv[0][0], kv[0][2], _order(kv[0][1]))
        )
    ]
    return {
        "parameters": params,
        "units": parameter_units(sweep_parameters),
        "spec_urad": spec_urad,
        "groups": out,
        "worst": _worst(rows, out, params),
        "min_samples": MIN_SAMPLES,
    }


def _group(axis: str, ctl: str, prof: str, rs: list[dict], params, spec_urad) -> dict:
    """One (axis, controller, profile) group's statistics, yield and sensitivities."""
    ok = [r for r in rs if r["status"] == "ok" and r.get("stabilization_std_urad") is not None]
    v = np.array([r["stabilization_std_urad"] for r in ok], float)
    g: dict = {
        "axis": axis,
        "controller": ctl,
        "profile": prof,
        "samples": len(rs),
        "ok": len(ok),
        "rejected": sum(r["status"] == "rejected" for r in rs),
        "failed": sum(r["status"] not in ("ok", "rejected") for r in rs),
    }
    g["few_samples"] = len(v) < MIN_SAMPLES
    if len(v):
        median = float(np.median(v))
        g |= {
            "median_urad": median,
            "p5_urad": None if g["few_samples"] else float(np.percentile(v, 5)),
            "p95_urad": None if g["few_samples"] else float(np.percentile(v, 95)),
            "worst_urad": float(v.max()),
            "worst_sample": ok[int(v.argmax())].get("sample"),
            "likely_unstable": [
                ok[i].get("sample") for i in np.flatnonzero(v > UNSTABLE_TIMES_MEDIAN * median)
            ],
        }
        spec = spec_for(spec_urad, axis, prof)
        if spec is not None:
            # a failed run (a safety stop: the loop went unstable) does not meet the spec
            g["spec_urad"] = spec
            g["yield"] = float((v <= spec).sum() / max(1, len(ok) + g["failed"]))
    sens = _sensitivities(ok, v, params)
    g["sensitivity"] = sens
    if sens:
        g["most_sensitive_to"] = max(sens, key=lambda k: abs(sens[k]["rho"]))
    g["values_urad"] = v.tolist()
    return g


def _sensitivities(ok: list[dict], v: np.ndarray, params) -> dict:
    """Spearman's rho (and its p) of the error against each numeric swept parameter."""
    from scipy import stats

    sens = {}
    for p in params:
        x = [r.get(f"draw.{p}") for r in ok]
        numeric = all(isinstance(a, (int, float)) and not isinstance(a, bool) for a in x)
        if len(v) >= MIN_SAMPLES and numeric and np.ptp(np.array(x, float)) > 0:
            rho, pval = stats.spearmanr(x, v)
            if not math.isnan(rho):
                sens[p] = {"rho": float(rho), "p": float(pval)}
    return sens


def _worst(rows: list[dict], groups: list[dict], params) -> dict:
    """Per axis the ten samples furthest above their group's median."""
    worst = {}
    medians = {(g["axis"], g["controller"], g["profile"]): g.get("median_urad") for g in groups}
    for axis in sorted({g["axis"] for g in groups}):
        cand = []
        for r in rows:
            m = medians.get((r["axis"], r["controller"], r["profile"]))
            if r["axis"] == axis and r["status"] == "ok" and m:
                cand.append((r["stabilization_std_urad"] / m, r))
        cand.sort(key=lambda t: -t[0])
        worst[axis] = [
            {
                "run_id": r["run_id"],
                "controller": r["controller"],
                "profile": r["profile"],
                "sample": r.get("sample"),
                "error_urad": r["stabilization_std_urad"],
                "times_median": ratio,
                "likely_unstable": ratio > UNSTABLE_TIMES_MEDIAN,
                "draws": {p: r.get(f"draw.{p}") for p in params},
            }
            for ratio, r in cand[:10]
        ]
    return worst


def _f(v) -> str:
    return "-" if v is None else f"{v:.3g}" if abs(v) < 100 else f"{v:.0f}"


def markdown(res: dict, text) -> list[str]:
    """The report's robustness section (``text`` escapes file-borne strings)."""
    params = res["parameters"]
    units = res.get("units", {})

    def head(p: str) -> str:
        return text(p) + (f" ({units[p]})" if units.get(p) else "")

    spec = res["spec_urad"]
    spec_text = _spec_text(spec)
    few = [g for g in res["groups"] if g.get("few_samples")]
    warn = (
        [
            f"**Few samples:** {len(few)} of {len(res['groups'])} groups have fewer than "
            f"{MIN_SAMPLES} finished samples (as few as {min(g['ok'] for g in few)}): their p5 / "
            "p95 and rank correlations are left out; a sweep needs more samples to say them.",
            "",
        ]
        if few
        else []
    )
    unstable = sum(len(g.get("likely_unstable", [])) for g in res["groups"])
    if unstable:
        warn += [
            f"**Likely unstable:** {unstable} samples above {UNSTABLE_TIMES_MEDIAN:g} x their "
            "group's median (the design lost its margin on that plant; marked ! below).",
            "",
        ]
    lines = [
        "## Robustness over the sampled plants",
        "",
        *warn,
        "Stabilization error (std, urad) over the sweep's samples; parameters: "
        + ", ".join(head(p) for p in params)
        + (f"; yield: the share of samples at or below {spec_text} urad." if spec else "."),
        "",
        "| axis | profile | controller | ok / samples | median | p5 | p95 | worst (sample) |"
        + (" yield |" if spec else "")
        + " likely unstable | most sensitive to (rho) |",
        "|---|---|---|---|---|---|---|---|" + ("---|" if spec else "") + "---|---|",
    ]
    for g in res["groups"]:
        top = g.get("most_sensitive_to")
        sens = f"{text(top)} ({g['sensitivity'][top]['rho']:+.2f})" if top else "-"
        lines.append(
            f"| {g['axis']} | {text(g['profile'])} | {text(g['controller'])} | "
            f"{g['ok']} / {g['samples']} | {_f(g.get('median_urad'))} | {_f(g.get('p5_urad'))} | "
            f"{_f(g.get('p95_urad'))} | {_f(g.get('worst_urad'))} ({g.get('worst_sample', '-')}) |"
            + (f" {100 * g['yield']:.0f} % |" if spec and "yield" in g else " - |" if spec else "")
            + f" {len(g.get('likely_unstable', [])) or '-'} |"
            + f" {sens} |"
        )
    lines += _sensitivity_md(res, text, head)
    lines += _worst_md(res, text, head)
    return lines


def _sensitivity_md(res: dict, text, head) -> list[str]:
    """The sensitivity table: each group's rank correlation with each parameter."""
    params = res["parameters"]
    lines = [
        "",
        "### Sensitivity (Spearman's rank correlation of the error with each parameter)",
        "",
        "Positive: the error grows with the parameter. |rho| near 1: that uncertainty decides "
        "the result; near 0: it does not matter within the swept range.",
        "",
        "| axis | profile | controller | " + " | ".join(head(p) for p in params) + " |",
        "|---|---|---|" + "---|" * len(params),
    ]
    for g in res["groups"]:
        cells = []
        top = g.get("most_sensitive_to")
        for p in params:
            s = g["sensitivity"].get(p)
            cell = "-" if s is None else f"{s['rho']:+.2f}"
            cells.append(f"**{cell}**" if p == top else cell)
        lines.append(
            f"| {g['axis']} | {text(g['profile'])} | {text(g['controller'])} | "
            + " | ".join(cells)
            + " |"
        )
    lines.append("")
    return lines


def _worst_md(res: dict, text, head) -> list[str]:
    """Per axis the ten worst samples and their draws."""
    params = res["parameters"]
    lines: list[str] = []
    for axis, worst in res["worst"].items():
        if not worst:
            continue
        lines += [
            f"### {AXIS_NAMES.get(axis, axis)}: the ten worst samples (error / its group's median)",
            "",
            "| run | error, urad | x median | " + " | ".join(head(p) for p in params) + " |",
            "|---|---|---|" + "---|" * len(params),
        ]
        for w in worst:
            lines.append(
                f"| {text(w['run_id'])} | {_f(w['error_urad'])} | {w['times_median']:.2f}"
                f"{' !' if w.get('likely_unstable') else ''} | "
                + " | ".join(
                    _f(w["draws"].get(p))
                    if isinstance(w["draws"].get(p), (int, float))
                    else text(w["draws"].get(p))
                    for p in params
                )
                + " |"
            )
        lines.append("")
    return lines


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return buf.getvalue()


def figures(res: dict, spec_urad) -> list[tuple[str, str, bytes]]:
    """(file name, caption, PNG): a CDF per axis x profile, a box plot per axis."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = []
    by_ap: dict[tuple, list[dict]] = defaultdict(list)
    for g in res["groups"]:
        by_ap[(g["axis"], g["profile"])].append(g)
    for (axis, prof), gs in sorted(by_ap.items()):
        fig, ax = plt.subplots(figsize=(6.4, 3.6))
        for g in sorted(gs, key=lambda g: _order(g["controller"])):
            v = np.sort(g["values_urad"])
            if len(v):
                ax.step(v, np.arange(1, len(v) + 1) / len(v), where="post", label=g["controller"])
        spec = spec_for(spec_urad, axis, prof)
        if spec:
            ax.axvline(spec, color="k", ls="--", lw=1, label=f"spec {spec:g}")
        ax.set_xscale("log")
        ax.set_xlabel("stabilization error std, urad")
        ax.set_ylabel("share of samples")
        ax.set_title(f"{AXIS_NAMES.get(axis, axis)}, {prof}: error over the sampled plants")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        name = f"cdf-{axis}-{prof}.png".replace("/", "_")
        out.append((name, f"{AXIS_NAMES.get(axis, axis)}, {prof}: CDF", _png(fig)))
    for axis in sorted({g["axis"] for g in res["groups"]}):
        gs = [g for g in res["groups"] if g["axis"] == axis and g["values_urad"]]
        if not gs:
            continue
        fig, ax = plt.subplots(figsize=(max(6.4, 0.6 * len(gs)), 3.8))
        # the box statistics stated, not left to the plotting defaults: box p25-p75, line the
        # median, whiskers p5 / p95 (min / max below MIN_SAMPLES samples), dots beyond them
        stats = []
        for g in gs:
            v = np.asarray(g["values_urad"], float)
            lo, hi = (v.min(), v.max()) if g["few_samples"] else np.percentile(v, (5, 95))
            stats.append(
                {
                    "med": float(np.median(v)),
                    "q1": float(np.percentile(v, 25)),
                    "q3": float(np.percentile(v, 75)),
                    "whislo": float(lo),
                    "whishi": float(hi),
                    "fliers": v[(v < lo) | (v > hi)],
                }
            )
        ax.bxp(stats, showfliers=True)
        specs = [spec_for(spec_urad, axis, g["profile"]) for g in gs]
        for i, sp in enumerate(specs, start=1):
            if sp:
                ax.hlines(sp, i - 0.4, i + 0.4, colors="k", linestyles="--", lw=1)
        if any(specs):
            ax.plot([], [], "k--", lw=1, label="spec")
            ax.legend(fontsize=8)
        ax.set_xticks(range(1, len(gs) + 1))
        ax.set_xticklabels(
            [f"{g['controller']}\n{g['profile']}" for g in gs], fontsize=7, rotation=45, ha="right"
        )
        ax.set_yscale("log")
        ax.set_ylabel("error std, urad")
        whiskers = (
            "whiskers min / max: few samples"
            if any(g["few_samples"] for g in gs)
            else "whiskers p5 / p95"
        )
        ax.set_title(f"{AXIS_NAMES.get(axis, axis)}: error over the samples ({whiskers})")
        ax.grid(True, axis="y", which="both", alpha=0.3)
        fig.tight_layout()
        out.append((f"box-{axis}.png", f"{AXIS_NAMES.get(axis, axis)}: box plots", _png(fig)))
    return out
