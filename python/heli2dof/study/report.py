"""study.md: the headline answer first, then the evidence (counts, radii, indices, figures)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from . import figures
from .analysis import Headline, Sobol, counts, headline, law_rows, load_rows, sobol, wilson
from .spec import Spec

LABEL = figures.LABEL


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{x * 100:.3g} %"


def _quantity_rows(spec: Spec) -> list[str]:
    out = ["| quantity | FMU parameters | kind | distribution |", "|---|---|---|---|"]
    for q in spec.quantities:
        if q.distribution == "normal":
            dist = f"normal, mean {q.mean:g}, std {q.std:g}"
        elif q.distribution == "triangular":
            dist = f"triangular on [{q.low:g}, {q.high:g}], mode {q.mode:g}"
        else:
            dist = f"{q.distribution} on [{q.low:g}, {q.high:g}]"
        what = "scale factor on the base value" if q.kind == "scale" else "absolute value"
        out.append(f"| {q.name} | {q.fmu}: {', '.join(q.parameters)} | {what} | {dist} |")
    return out


def headline_text(spec: Spec, heads: dict[str, Headline]) -> list[str]:
    out = [f"Largest uniform uncertainty radius r (every factor within 1 +- r) at which each law meets "
           f"{spec.criterion_column} <= {spec.bound:g}:", "",
           "| law | in all samples | in >= 95 % of samples | nearest failing sample | largest radius covered |",
           "|---|---|---|---|---|"]
    for law, h in heads.items():
        share = "below the smallest radius evaluated" if h.share_pass is None else f"+-{_pct(h.share_pass)}"
        near = "none failed" if h.nearest_failure is None else f"at +-{_pct(h.nearest_failure)}"
        out.append(f"| {LABEL.get(law, law)} | +-{_pct(h.all_pass)} | {share} | {near} | +-{_pct(h.largest)} |")
    out += ["", "A sample's radius is its largest |factor - 1|. Radii are evaluated at the design's radii (or at "
            "the grid's, up to the largest box inside every range); a radius counts when every sample within it "
            "passes, or at least 95 % of them (with at least 20 samples inside), and so does every smaller one. "
            "The nearest failing sample bounds the first figure from above.", ""]
    return out


def _num(x: float, q_unit: str = "") -> str:
    return f"{x:.4g}{' ' + q_unit if q_unit else ''}"


def best_and_region(spec: Spec, rows: dict[str, np.ndarray]) -> list[str]:
    """The answer where no uncertainty radius applies (absolute quantities, a gain study): per
    law the best sample, with its quantities and metrics, and the region of the samples that meet
    the bound, or that none does and how close the best comes."""
    col = spec.criterion_column
    # The whole-run figure of each metric, not its per-axis ones.
    metric_cols = [c for c in rows if c.startswith(tuple(spec.metrics)) and c != col
                   and not any(f"_{ax}_" in c for ax in ("theta", "psi", "Vp", "Vy"))]
    out = [f"Per law, the sample with the smallest {col} (worst axis, after the move), and where the samples that "
           f"meet {col} <= {spec.bound:g} lie:", ""]
    for law in spec.laws:
        r = law_rows(rows, law)
        v = np.where(r["status"] == "ok", np.asarray(r[col], dtype=float), np.inf)
        v = np.where(np.isfinite(v), v, np.inf)
        name = LABEL.get(law, law)
        if not len(v) or not np.isfinite(v).any():
            out += [f"- **{name}**: no run ended with a figure (every one diverged or failed).", ""]
            continue
        i = int(np.argmin(v))
        at = ", ".join(f"{q.name} = {_num(float(r[q.name][i]), q.unit)}" for q in spec.quantities)
        others = ", ".join(f"{c} {float(r[c][i]):.4g}" if np.isfinite(float(r[c][i])) else f"{c}: never"
                           for c in metric_cols if np.issubdtype(np.asarray(r[c]).dtype, np.number))
        npass = int(np.sum(r["passed"]))
        if npass:
            sel = np.asarray(r["passed"], dtype=bool)
            region = "; ".join(f"{q.name} from {_num(float(np.min(r[q.name][sel])), q.unit)} to "
                               f"{_num(float(np.max(r[q.name][sel])), q.unit)}" for q in spec.quantities)
            out += [f"- **{name}**: {npass} of {len(v)} samples meet the bound. Best: {col} {v[i]:.4g} at {at}"
                    + (f" ({others})" if others else "") + f". The passing samples span {region} (their bounding box; "
                    "not every point inside it passes: see the figures).", ""]
        else:
            out += [f"- **{name}**: none of the {len(v)} samples meets the bound. The closest: {col} {v[i]:.4g}, "
                    f"{v[i] / spec.bound:.3g}x the bound, at {at}" + (f" ({others})" if others else "") + ".", ""]
    return out


def write_report(spec: Spec, out: Path, info: dict[str, Any]) -> list[Path]:
    """Figures and study.md from the dataset on disk; returns the figure paths."""
    rows = load_rows(out)
    figs: list[Path] = []
    heads: dict[str, Headline] = {}
    sob: dict[str, Sobol] = {}
    for law in spec.laws:
        r = law_rows(rows, law)
        h = headline(spec, r)
        if h is not None:
            heads[law] = h
        s = sobol(spec, r)
        if s is not None:
            sob[law] = s
    if spec.design == "grid" and len(spec.quantities) == 2:
        figs.append(figures.robustness_map(spec, rows, out / "fig_map.png"))
    if spec.design == "grid" and len(spec.quantities) == 1:
        figs.append(figures.sweep(spec, rows, out / "fig_sweep.png"))
    if spec.design in ("random", "lhs", "sobol", "saltelli"):
        figs.append(figures.cdfs(spec, rows, out / "fig_cdf.png"))
    if heads:
        figs.append(figures.radius_share(spec, heads, out / "fig_radius.png"))
    if sob:
        figs.append(figures.sobol_bars(spec, sob, out / "fig_sobol.png"))

    md = [f"# {spec.title}", ""]
    b = spec.base
    md += [f"Base run: scenario {b.scenario}{' variant ' + b.variant if b.variant else ''} ({b.title}); "
           f"{b.stop_time:g} s at a {b.step:g}-s communication step. Laws: {', '.join(LABEL.get(x, x) for x in spec.laws)}. "
           f"Design: {spec.design}, {info['samples']} samples"
           + (f" in nested boxes of radius {', '.join(f'{r:g}' for r in spec.radii)}" if spec.radii else "")
           + f", seed {spec.seed}. Criterion: {spec.criterion_column} <= {spec.bound:g} (worst axis, after the move), "
           "and the run bounded.", ""]
    if heads:
        md += ["## Headline", ""] + headline_text(spec, heads)
    else:
        md += ["## Headline", ""] + best_and_region(spec, rows)
    md += ["## Runs", "", "| law | runs | ok | diverged | failed in an FMU | meet the bound | share (95 % interval) | "
           f"median {spec.criterion_column} | 95th percentile |", "|---|---|---|---|---|---|---|---|---|"]
    for law in spec.laws:
        r = law_rows(rows, law)
        c = counts(r)
        lo, hi = wilson(c.passed, c.runs)
        v = np.asarray(r[spec.criterion_column], dtype=float)
        v = np.where(np.isfinite(v), v, np.inf)
        med, p95 = (np.quantile(v, q, method="inverted_cdf") for q in (0.5, 0.95)) if len(v) else (np.nan, np.nan)
        md.append(f"| {LABEL.get(law, law)} | {c.runs} | {c.ok} | {c.diverged} | {c.error} | {c.passed} | "
                  f"{c.share * 100:.1f} % ({lo * 100:.1f}-{hi * 100:.1f}) | {med:.3g} | {p95:.3g} |")
    md.append("")
    failed = [m for m, s in zip(rows["message"], rows["status"]) if s == "error"]
    if failed:
        md += [f"First FMU failure message ({len(failed)} runs failed): `{failed[0]}`", ""]
    if heads:
        md += ["## Share meeting the bound within each radius", "",
               "| radius | " + " | ".join(f"{LABEL.get(x, x)}: inside, pass, share (95 % interval)" for x in heads) + " |",
               "|---|" + "---|" * len(heads)]
        for k, row in enumerate(next(iter(heads.values())).table):
            cells = []
            for h in heads.values():
                rr = h.table[k]
                lo, hi = wilson(rr.passed, rr.inside)
                cells.append(f"{rr.inside}, {rr.passed}, {rr.share * 100:.1f} % ({lo * 100:.1f}-{hi * 100:.1f})")
            md.append(f"| +-{row.radius * 100:.3g} % | " + " | ".join(cells) + " |")
        md.append("")
    if sob:
        metric = ("log10 " if spec.sensitivity_log else "") + spec.sensitivity_metric
        md += [f"## Sobol indices of {metric} (SALib, Saltelli design, 95 % bootstrap intervals)", ""]
        for law, s in sob.items():
            md += [f"**{LABEL.get(law, law)}**" + (f" ({s.replaced} runs without a figure were given the worst value seen)" if s.replaced else ""),
                   "", "| quantity | S1 | ST |", "|---|---|---|"]
            for i in np.argsort(-s.st):
                md.append(f"| {s.names[i]} | {s.s1[i]:.3f} +- {s.s1_conf[i]:.3f} | {s.st[i]:.3f} +- {s.st_conf[i]:.3f} |")
            md.append("")
    md += ["## Quantities", ""] + _quantity_rows(spec) + [""]
    if spec.marks:
        md += ["Marked points: " + "; ".join(f"{m.label} ({', '.join(f'{k} = {v:g}' for k, v in m.at.items())})"
                                             for m in spec.marks), ""]
    md += ["## Figures", ""] + [f"![{p.stem}]({p.name})" for p in figs] + [""]
    md += ["## How it ran", "",
           f"{info['runs']} runs through the FMUs with the {info['engine']} engine on a {info['cluster']}; "
           f"{info['ran']} runs in this invocation in {info['seconds']:.1f} s"
           + (f" ({info['ran'] / info['seconds']:.0f} runs/s)" if info['seconds'] > 0 and info['ran'] else "")
           + (f"; {info['resumed']} chunks were already on disk" if info.get("resumed") else "") + ". "
           "One row per run is in `runs/` (a Parquet dataset: `pyarrow.parquet.read_table(\"runs\")`).", ""]
    tmp = out / ".study.md.tmp"
    tmp.write_text("\n".join(md))
    tmp.replace(out / "study.md")
    return figs
