"""tune.md: the headline first (the best bound met on the base runs, with and without
anti-windup, against the base runs' own settings), the chosen design, then the evidence."""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

from .results import FRAGMENT, TUNED, Row, pareto
from .spec import TuneSpec
from .trials import Score

ANTI_WINDUP = ("freeze_when_saturated", "augmented_error")


def _fmt(v: float, unit: str = "") -> str:
    if not math.isfinite(v):
        return "n/a"
    return f"{v:.3g}{unit}"


def _aw(spec: TuneSpec, r: Row) -> bool:
    return any(bool(r.values.get(p.name)) for p in spec.params if set(p.parameters) & set(ANTI_WINDUP))


def best_of(rs: list[Row]) -> Row | None:
    feas = [r for r in rs if r.feasible]
    return min(feas, key=lambda r: (r.tracking, r.number)) if feas else None


def value_text(spec: TuneSpec, values: dict[str, Any]) -> str:
    out = []
    for p in spec.params:
        v = values.get(p.name, p.paper)
        out.append(f"`{p.name}` = {('true' if v else 'false') if p.kind == 'bool' else f'{float(v):.4g}'}")
    return ", ".join(out)


def _scenario_table(spec: TuneSpec, verify: dict[str, Any]) -> list[str]:
    runs = verify.get("scenarios", {}).get("runs", [])
    by = {(m["scenario"], m["variant"]): m for m in runs if m["law"] == spec.law}
    cols = ([("", "paper's gains, paper's plant")] + ([(spec.variant, f"paper's gains, {spec.variant}")] if spec.variant else [])
            + [(spec.tuned_variant, f"tuned, {spec.variant or 'paper plant'}")]
            + ([(spec.paper_plant_variant, "tuned, paper's plant")] if spec.variant else []))
    lines = ["| scenario | " + " | ".join(c[1] for c in cols) + " |", "|---|" + "---|" * len(cols)]
    for s in spec.scenarios:
        cells = []
        for v, _ in cols:
            m = by.get((s, v))
            if m is None:
                cells.append("not run")
            elif not m["bounded"]:
                cells.append("**diverged**")
            else:
                e = max(m["theta"]["max_error_after_move_pct"], m["psi"]["max_error_after_move_pct"])
                tv = m["theta"]["total_variation_V"] + m["psi"]["total_variation_V"]
                cells.append(f"{e:.3g} % / {tv:.3g} V")
        lines.append(f"| {s} | " + " | ".join(cells) + " |")
    return lines


def write_report(spec: TuneSpec, out: Path, rs: list[Row], reference: Score, chosen: Row | None, why: str,
                 verify: dict[str, Any], info: dict[str, Any]) -> None:
    front = pareto(rs)
    best = best_of(rs)
    no_aw = best_of([r for r in rs if not _aw(spec, r)])
    with_aw = best_of([r for r in rs if _aw(spec, r)])
    has_aw = any(set(p.parameters) & set(ANTI_WINDUP) for p in spec.params)
    md = [f"# Tuning: {spec.title}", "",
          f"{spec.law.upper()} on {', '.join(spec.scenarios)}"
          + (f" with the `{spec.variant}` variant" if spec.variant else "")
          + f", {1 + spec.uncertainty_n} plants each (the nominal one"
          + (f" and {spec.uncertainty_n} samples of +-{spec.uncertainty_radius * 100:g} % on "
             f"{', '.join(spec.uncertainty_parameters)})" if spec.uncertainty_n else ")")
          + f". Objectives: the worst {spec.tracking.replace('_', ' ')} after the move, and the worst "
            f"{spec.smoothness.replace('_', ' ')}, over those runs. Optimizer: Optuna {spec.sampler}, "
            f"{info['told']} trials (seed {spec.seed}).", "", "## Headline", ""]
    met = best is not None and best.tracking <= spec.bound
    md.append(f"- The base runs' own settings (the paper's gains): worst error **{_fmt(reference.worst_error, ' %')}**"
              + (f", {reference.diverged} runs diverged" if reference.diverged else "")
              + f", worst {spec.smoothness.replace('_', ' ')} {_fmt(reference.worst_smoothness)}.")
    if best is None:
        md.append("- No trial was feasible.")
    else:
        md.append(f"- Best tuned: worst error **{_fmt(best.tracking, ' %')}** (trial {best.number}; worst "
                  f"{spec.smoothness.replace('_', ' ')} {_fmt(best.smoothness)}); the {spec.bound:g} % bound is "
                  f"**{'met' if met else 'not met'}** on these runs. Its settings: {value_text(spec, best.values)}.")
    if has_aw:
        md.append(f"- Without anti-windup (`freeze_when_saturated` and `augmented_error` off): best "
                  f"{_fmt(no_aw.tracking, ' %') if no_aw else 'n/a (no feasible trial)'}; with one of them on: best "
                  f"{_fmt(with_aw.tracking, ' %') if with_aw else 'n/a (no feasible trial)'}.")
    if chosen is not None:
        md += ["", f"**Chosen design** ({why}): trial {chosen.number}, worst error {_fmt(chosen.tracking, ' %')}, "
                   f"worst {spec.smoothness.replace('_', ' ')} {_fmt(chosen.smoothness)}:", "",
               value_text(spec, chosen.values) + ".", "",
               f"It is written as the scenario variant `{spec.tuned_variant}` in `{TUNED}` "
               f"(`heli2dof scenarios --scenario-file {TUNED} --variants {spec.tuned_variant}`; the job's SSP carries "
               f"it as parameter sets), and as a study fragment in `{FRAGMENT}`."]
    if not met and best is not None:
        lag = _lag_text(spec)
        md += ["", "### What bounds it", "",
               f"No design meets {spec.bound:g} % on these runs; the best achievable figure is "
               f"{_fmt(best.tracking, ' %')}. {lag}"]
    md += ["", "## Trials", "",
           f"{info['told']} trials told ({info['ran']} run in this invocation, {info['seconds']:.1f} s, "
           f"{info['seconds'] / max(info['ran'], 1) * 1e3:.0f} ms per trial); "
           f"{sum(r.feasible for r in rs)} feasible, {len(front)} on the Pareto front. Every trial is a row of "
           "`trials.parquet`.", "", "![Pareto front](pareto.png)", ""]
    if verify:
        md += ["## Verification", "",
               f"Worst error after the move / total variation of the voltages, per scenario "
               f"(`{Path(verify['scenario_dir']).name}/` holds the full job: figures in the paper's layout, "
               "CSVs, metrics and report):", ""] + _scenario_table(spec, verify) + [""]
        ths = verify.get("thresholds", [])
        if ths:
            md += ["S1 on the paper's plant, one rig effect swept at a time (as the scenario report's rig thresholds): "
                   "the largest level that still meets the bound, for the paper's gains and for the tuned settings:", "",
                   "| effect | unit | paper's gains | tuned |", "|---|---|---|---|"]
            for sweep in dict.fromkeys(t["sweep"] for t in ths):
                cells = []
                for who in ("paper", "tuned"):
                    t = next((x for x in ths if x["sweep"] == sweep and x["settings"] == who), None)
                    lp = None if t is None else t["largest_pass"]
                    cells.append("fails at the smallest level" if t is not None and lp is None else
                                 "n/a" if t is None else f"{lp:.3g}" + ("" if t["smallest_fail"] is not None else " (the largest tried)"))
                unit = next(x["unit"] for x in ths if x["sweep"] == sweep)
                md.append(f"| {sweep} | {unit} | {cells[0]} | {cells[1]} |")
            md.append("")
        for f in verify.get("figures", []):
            md += [f"![{f}](verify/{f})", ""]
        for name, shares in verify.get("studies", {}).items():
            (pp, pn), (tp, tn) = shares["paper"], shares["tuned"]
            md.append(f"- Study `{name}` on the paper's plant: the paper's settings meet the bound on {pp} of {pn} "
                      f"plants ({pp / max(pn, 1) * 100:.1f} %), the tuned ones on {tp} of {tn} ({tp / max(tn, 1) * 100:.1f} %).")
        md.append("")
    tmp = out / ".tune.md.tmp"
    tmp.write_text("\n".join(md) + "\n")
    os.replace(tmp, out / "tune.md")


def _lag_text(spec: TuneSpec) -> str:
    b = spec.base[0]
    lag = [f"motor lag {float(b.plant['tau_p']) * 1e3:g} ms" if float(b.plant.get("tau_p", 0) or 0) > 0 else "",
           f"output delay {int(b.controller['output_delay'])} step(s)" if int(b.controller.get("output_delay", 0) or 0) else "",
           f"sampling at {float(b.controller['sample_period']) * 1e3:g} ms" if float(b.controller.get("sample_period", 0) or 0) else "",
           "a filtered rate estimate" if b.controller.get("velocity_source") == "filtered" else ""]
    lag = [x for x in lag if x]
    if not lag:
        return ""
    return ("The loop carries " + ", ".join(lag) + ": a phase lag that grows with the bandwidth the gains ask "
            "for, so a gain high enough to hold the error under the bound destabilises the loop, and one low enough "
            "to keep it stable leaves the error above it (the Pareto front above).")
