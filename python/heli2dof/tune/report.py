"""tune.md: the headline first (the best bound met on the base runs, with and without
anti-windup, against the base runs' own settings), the chosen design, then the evidence."""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

from .results import TUNED, Row, pareto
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


def _headline(specs: tuple[TuneSpec, ...], rows_by: dict[str, list[Row]], refs: dict[str, Score],
              chosen: dict[str, tuple[Row, str]]) -> list[str]:
    spec = specs[0]
    sm = spec.smoothness.replace("_", " ")
    lines = [f"Worst {spec.tracking.replace('_', ' ')} after the move over the base runs (and the worst {sm} "
             f"beside it); the bound is {spec.bound:g} %.", "",
             "| law | the paper's gains | best tuned | best without anti-windup | best with anti-windup | chosen | "
             f"{spec.bound:g} % met |", "|---|---|---|---|---|---|---|"]
    for s in specs:
        rs = rows_by.get(s.law, [])
        ref = refs[s.law]
        best = best_of(rs)
        has_aw = any(set(p.parameters) & set(ANTI_WINDUP) for p in s.params)
        no_aw = best_of([r for r in rs if not _aw(s, r)])
        with_aw = best_of([r for r in rs if _aw(s, r)])

        def cell(r: Row | None) -> str:
            return "no feasible trial" if r is None else f"{_fmt(r.tracking, ' %')} / {_fmt(r.smoothness)}"

        paper = (f"**{_fmt(ref.worst_error, ' %')}** / {_fmt(ref.worst_smoothness)}"
                 + (f" ({ref.diverged} runs diverged)" if ref.diverged else ""))
        lines.append(f"| {s.law.upper()} | {paper} | **{cell(best)}** | "
                     + (f"{cell(no_aw)} | {cell(with_aw)}" if has_aw and s.law != "smc" else
                        "n/a: SMC adapts nothing, nothing winds up | n/a" if s.law == "smc" else "not tuned | not tuned")
                     + f" | {cell(chosen[s.law][0]) if s.law in chosen else 'none'} | "
                     + ("**met**" if best is not None and best.tracking <= s.bound else "**not met**") + " |")
    return lines


def _worst(m: dict[str, Any]) -> float:
    if not m["bounded"]:
        return math.inf
    return max(m["theta"]["max_error_after_move_pct"], m["psi"]["max_error_after_move_pct"])


def _per_scenario(specs: tuple[TuneSpec, ...], verify: dict[str, Any]) -> list[str]:
    """The chosen design against the paper's gains, per law and scenario, on the base runs' plant
    (the verification's scenario job), and in words wherever the trade goes the other way: a
    worst-case headline can read as an improvement while single scenarios, or the robustness
    studies, got worse."""
    runs = verify.get("scenarios", {}).get("runs", []) if verify else []
    if not runs:
        return ["Per scenario: not measured (the tuning ran without its verification).", ""]
    lines = ["Per scenario, on the base runs' plant: worst error after the move of the paper's gains and of the "
             "chosen design (the verification's scenario job; `verify/` holds its runs):", "",
             "| law | scenario | the paper's gains | chosen | chosen / paper |", "|---|---|---|---|---|"]
    worse: list[str] = []
    for s in specs:
        by = {(m["scenario"], m["variant"]): m for m in runs if m["law"] == s.law}
        for sc in s.scenarios:
            paper, tuned = by.get((sc, s.variant)), by.get((sc, s.tuned_variant))
            if paper is None or tuned is None:
                continue
            a, b = _worst(paper), _worst(tuned)
            ratio = b / a if math.isfinite(a) and math.isfinite(b) and a > 0 else math.nan
            cell = lambda e: "diverged" if not math.isfinite(e) else f"{e:.3g} %"  # noqa: E731
            lines.append(f"| {s.law.upper()} | {sc} | {cell(a)} | {cell(b)} | {_fmt(ratio)} |")
            if b > a:
                worse.append(f"{s.law.upper()} in {sc} ({cell(b)} against the paper's gains' {cell(a)})")
        shares = verify.get("laws", {}).get(s.law, {}).get("studies", {})
        for name, sh in shares.items():
            (pp, pn), (tp, tn) = sh["paper"], sh["tuned"]
            if tp * max(pn, 1) < pp * max(tn, 1):
                worse.append(f"{s.law.upper()} in the `{name}` study on the paper's plant (the bound met on {tp} of "
                             f"{tn} plants, against the paper's gains' {pp} of {pn})")
    lines.append("")
    if worse:
        lines += ["**Where the trade goes the other way:** the chosen design is worse than the paper's gains for "
                  + "; ".join(worse) + ". It was chosen on the worst case over every base run, and on smoothness.", ""]
    else:
        lines += ["The chosen designs are at least as accurate as the paper's gains in every scenario and study above.", ""]
    return lines


def _verification(spec: TuneSpec, verify: dict[str, Any]) -> list[str]:
    mine = verify.get("laws", {}).get(spec.law, {})
    md = [f"Worst error after the move / total variation of the voltages, per scenario "
          f"(`{Path(verify['scenario_dir']).name}/` holds the full job: figures in the paper's layout, "
          "CSVs, metrics and report):", ""] + _scenario_table(spec, verify) + [""]
    ths = mine.get("thresholds", [])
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
    for f in mine.get("figures", []):
        md += [f"![{f}](verify/{f})", ""]
    for name, shares in mine.get("studies", {}).items():
        (pp, pn), (tp, tn) = shares["paper"], shares["tuned"]
        md.append(f"- Study `{name}` on the paper's plant: the paper's settings meet the bound on {pp} of {pn} "
                  f"plants ({pp / max(pn, 1) * 100:.1f} %), the tuned ones on {tp} of {tn} ({tp / max(tn, 1) * 100:.1f} %).")
    return md + [""]


def write_report(specs: tuple[TuneSpec, ...], out: Path, rows_by: dict[str, list[Row]], refs: dict[str, Score],
                 chosen: dict[str, tuple[Row, str]], verify: dict[str, Any], info: dict[str, dict[str, Any]],
                 bounds: dict[str, list[str]], bounds_figure: bool) -> None:
    from .results import fragment_name

    spec = specs[0]
    names = " and ".join(s.law.upper() for s in specs)
    md = [f"# Tuning: {spec.title}", "",
          f"{names} on {', '.join(spec.scenarios)}"
          + (f" with the `{spec.variant}` variant" if spec.variant else "")
          + f", {1 + spec.uncertainty_n} plants each (the nominal one"
          + (f" and {spec.uncertainty_n} samples of +-{spec.uncertainty_radius * 100:g} % on "
             f"{', '.join(spec.uncertainty_parameters)})" if spec.uncertainty_n else ")")
          + f". Objectives: the worst {spec.tracking.replace('_', ' ')} after the move, and the worst "
            f"{spec.smoothness.replace('_', ' ')}, over those runs. Optimizer: Optuna {spec.sampler} (seed {spec.seed}), "
          + ", ".join(f"{info[s.law]['told']} trials of {s.law.upper()}" for s in specs) + ".", "",
          "## Headline", ""] + _headline(specs, rows_by, refs, chosen) + [""] + _per_scenario(specs, verify)
    md += ["", "![Pareto front](pareto.png)", ""]
    if bounds:
        md += ["## What bounds it", "",
               f"No design meets {spec.bound:g} % on these runs for "
               + " or ".join(law.upper() for law in bounds) + ". The most accurate design's c and K are scaled "
               "together by f and its base runs run again: as they are, then with the rig's effects taken out one "
               "group more at a time down to the paper's plant, and on the paper's plant behind the rig's lag sources "
               "alone (`bandwidth.png`, `bounds.json`):", ""]
        for law, lines in bounds.items():
            md += [f"**{law.upper()}**", ""] + lines + [""]
        lag = _lag_text(spec)
        md += [lag, ""] if lag else []
        if bounds_figure:
            md += ["![What bounds the error](bandwidth.png)", ""]
    for s in specs:
        rs = rows_by.get(s.law, [])
        front = pareto(rs)
        best = best_of(rs)
        i = info[s.law]
        md += [f"## {s.law.upper()}", "",
               f"Tuned: {', '.join(f'`{p.name}`' for p in s.params)}"
               + (" (SRASMC's adaptation settings do not act on SMC)" if s.law == "smc" and len(specs) > 1 else "") + ".",
               ""]
        if best is not None:
            md += [f"Most accurate: trial {best.number}, worst error {_fmt(best.tracking, ' %')}, worst "
                   f"{s.smoothness.replace('_', ' ')} {_fmt(best.smoothness)}: {value_text(s, best.values)}.", ""]
        if s.law in chosen:
            row, why = chosen[s.law]
            md += [f"**Chosen design** ({why}): trial {row.number}, worst error {_fmt(row.tracking, ' %')}, "
                   f"worst {s.smoothness.replace('_', ' ')} {_fmt(row.smoothness)}:", "",
                   value_text(s, row.values) + ".", "",
                   f"It is written as the scenario variant `{s.tuned_variant}` in `{TUNED}` "
                   f"(`heli2dof scenarios --scenario-file {TUNED} --variants {s.tuned_variant}`; the job's SSP carries "
                   f"it as parameter sets), and as a study fragment in `{fragment_name(s)}`.", ""]
        md += [f"{i['told']} trials told ({i['ran']} run in this invocation, {i['seconds']:.1f} s, "
               f"{i['seconds'] / max(i['ran'], 1) * 1e3:.0f} ms per trial); "
               f"{sum(r.feasible for r in rs)} feasible, {len(front)} on the Pareto front. Every trial is a row of "
               f"`trials.parquet` (`law = \"{s.law}\"`).", ""]
        if verify and s.law in verify.get("laws", {}):
            md += ["### Verification", ""] + _verification(s, verify)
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
    return ("The base runs' loop carries " + ", ".join(lag) + ": a phase lag that grows with the bandwidth the "
            "gains ask for.")
