"""Everything a scenario job writes, from the finished runs: CSVs, figures, metrics, the report,
the SSP and the cross-check set."""

from __future__ import annotations

import json
import os
from dataclasses import asdict
from pathlib import Path
from typing import Any, Callable

from . import claims as claims_mod
from . import crosscheck, figures, interfaces, report, rig_report, ssp
from ..masters.cosim import AUXILIARY, CONTROLLER_OUT, ESTIMATES, FLAGS, MEASURED, SENSORS, CoSimulation, RunResult
from .metrics import run_metrics, worst
from ..cmdline.output import Staging, write_csv
from ..masters.twoway import split_map


def csv_columns(r: RunResult, sensed: bool = False) -> list[str]:
    """The CSV's columns; `sensed` adds what the plant's sensors reported (for rig runs)."""
    names = ["time", *MEASURED, *CONTROLLER_OUT[6:], *CONTROLLER_OUT[4:6], *CONTROLLER_OUT[:4], "d_theta", "d_psi", "saturated"]
    if r.spec.law == "srasmc":
        names += [*ESTIMATES, *FLAGS[:1], "refused_updates"]
        if r.spec.controller.get("augmented_error"):
            names += AUXILIARY
    if sensed:
        names += SENSORS
    return names


def beyond_summary(metrics: list[dict[str, Any]]) -> list[str]:
    """Plain-language findings of the step-reference variants, from the numbers."""
    by = {(m["scenario"], m["variant"], m["law"]): m for m in metrics}
    scen = sorted({m["scenario"] for m in metrics})
    tracks = lambda m: m is not None and m["bounded"] and worst(m, "max_error_after_move_pct") < 1.0  # noqa: E731
    lines = ["### Findings", ""]
    for variant, label in [("step", "as printed"), ("step_transposed", "transposed g_hat law"),
                           ("step_freeze", "as printed + freeze while saturated"),
                           ("step_transposed_freeze", "transposed + freeze while saturated")]:
        rows = [(s, by.get((s, variant, "srasmc"))) for s in scen]
        rows = [(s, m) for s, m in rows if m is not None]
        if not rows:
            continue
        ok = [s for s, m in rows if tracks(m)]
        bad = [f"{s} ({worst(m, 'max_error_after_move_pct'):.3g} %{'' if m['bounded'] else ', unbounded'})" for s, m in rows if not tracks(m)]
        lines.append(f"- Step reference, SRASMC {label}: tracks (error after 1 s < 1 %) in {', '.join(ok) or 'no scenario'}"
                     + (f"; loses tracking in {', '.join(bad)}." if bad else "."))
    smc = [(s, by.get((s, "step", "smc"))) for s in scen]
    smc = [(s, m) for s, m in smc if m is not None]
    if smc:
        lines.append("- Step reference, SMC: " + "; ".join(
            f"{s} error after 1 s {worst(m, 'max_error_after_move_pct'):.3g} %" for s, m in smc) + ".")
    tr = [(s, by.get((s, "transposed", "srasmc")), by.get((s, "", "srasmc"))) for s in scen]
    tr = [(s, a, b) for s, a, b in tr if a is not None and b is not None]
    if tr:
        lines.append("- Minimum-jerk reference, transposed vs as-printed g_hat law (max error after the move): " + "; ".join(
            f"{s} {worst(a, 'max_error_after_move_pct'):.3g} % vs {worst(b, 'max_error_after_move_pct'):.3g} %" for s, a, b in tr) + ".")
    lines.append("")
    return lines


# Decimated CSVs keep every 10th communication point (10 ms at the paper's 1 ms) with 8 digits:
# plenty for plotting, an eighth of the size; `--csv full` keeps every point bit-exactly.
DECIMATE = 10
CSV_DIGITS = {"decimated": 8, "full": 17}


# The suite's run of the README's `cargo xtask scenarios` (tests/python/conftest.py) names a folder
# here: the job then also writes every CSV into it at full precision, so that the tests that need
# every bit read the README's own run instead of running the default job a second time.
FULL_COPY_ENV = "HELI2DOF_FULL_CSV_COPY"


def write_csvs(path: Callable[[str], Path], results: list[RunResult], mode: str,
               rig_variants: frozenset[str] = frozenset()) -> None:
    if mode == "none":
        return
    every = DECIMATE if mode == "decimated" else 1
    for r in results:
        n = len(r.columns["time"])
        keep = slice(None) if every == 1 else sorted(set(range(0, n, every)) | {n - 1})
        cols = {k: v[keep] for k, v in r.columns.items()}
        write_csv(path(f"{r.spec.name}.csv"), cols, csv_columns(r, r.spec.variant in rig_variants), digits=CSV_DIGITS[mode])


def write_figures(st: Staging, results: list[RunResult], data: dict[str, Any], stage: Callable[[str], None]) -> dict[str, str]:
    main_runs = {(r.spec.scenario, r.spec.law): r for r in results if not r.spec.variant}
    by_key = {(r.spec.scenario, r.spec.variant, r.spec.law): r for r in results}
    scen_titles = {k: v.get("title", k) for k, v in data.get("scenario", {}).items()}
    scenarios = sorted({k[0] for k in main_runs})
    jobs: list[tuple[str, str, Callable[[Path], None]]] = []
    for s in scenarios:
        runs = {law: r for (sc, law), r in main_runs.items() if sc == s}
        title = f"{s}: {scen_titles.get(s, s)}"
        jobs.append((s, f"fig_{s}.png", lambda path, runs=runs, title=title: figures.scenario_figure(runs, title, path)))
        jobs.append((f"errors_{s}", f"fig_errors_{s}.png",
                     lambda path, runs=runs, title=title: figures.errors_figure(runs, title, path)))
    for s in scenarios:
        cmp = [(label, by_key[key]) for label, key in [
            ("SMC", (s, "step", "smc")), ("SRASMC as printed", (s, "step", "srasmc")),
            ("SRASMC transposed", (s, "step_transposed", "srasmc")), ("SRASMC freeze", (s, "step_freeze", "srasmc")),
            ("SRASMC transposed+freeze", (s, "step_transposed_freeze", "srasmc"))] if key in by_key]
        if cmp:
            title = f"{s} with a step reference: {scen_titles.get(s, s)}"
            jobs.append((f"beyond_step_{s}", f"fig_beyond_step_{s}.png",
                         lambda path, cmp=cmp, title=title: figures.comparison_figure(cmp, title, path)))
    for key in [("S4", "", "srasmc"), ("S4", "transposed", "srasmc")]:
        if key in by_key:
            r = by_key[key]
            jobs.append((f"estimates_{key[1] or 'as_printed'}", f"fig_estimates_{r.spec.name}.png",
                         lambda path, r=r: figures.estimates_figure(r, path)))
    comp = rig_report.compensation_variants(data)
    jobs += rig_report.figure_jobs(results, rig_report.rig_variants(data) + comp, frozenset(comp))
    draw_all([(name, st.path(name), draw) for _, name, draw in jobs], stage)
    return {key: name for key, name, _ in jobs}


def draw_all(jobs: list[tuple[str, Path, Callable[[Path], None]]], stage: Callable[[str], None]) -> None:
    """Draw every figure, two at a time (`twoway`): they are independent, and each takes about
    half a second of one core (a default job draws 56)."""
    n = len(jobs)

    def draw(i: int) -> None:
        name, path, fn = jobs[i]
        stage(f"figure {i + 1}/{n}: {name}")
        fn(path)

    split_map(draw, range(n))


def write_outputs(st: Staging, results: list[RunResult], data: dict[str, Any], cosim: CoSimulation, csv_mode: str,
                  stage: Callable[[str], None], interface: str = "cs", thresholds: bool = True, interface_table: bool = True,
                  job: report.Job = report.Job(), fmi3: bool = True) -> None:
    fmu_dir, fmi = cosim.fmu_dir, cosim.fmi
    stage(f"metrics of {len(results)} runs")
    metrics = [run_metrics(r) for r in results]
    stage(f"CSVs ({csv_mode})")
    rig_variants = rig_report.rig_variants(data)
    comp_variants = rig_report.compensation_variants(data)
    # The compensated runs are rig runs: their CSVs carry the rig's columns too.
    write_csvs(st.path, results, csv_mode, frozenset(rig_variants + comp_variants))
    full_copy = os.environ.get(FULL_COPY_ENV)
    if full_copy and csv_mode != "none":
        Path(full_copy).mkdir(parents=True, exist_ok=True)
        write_csvs(lambda name: Path(full_copy) / name, results, "full", frozenset(rig_variants + comp_variants))
    figs = write_figures(st, results, data, stage)
    ran_rig = [v for v in rig_variants if any(r.spec.variant == v for r in results)]
    summary = rig_report.summary_job(metrics, ran_rig) if ran_rig else None
    if summary is not None:
        key, name, draw = summary
        stage(f"figure: {name}")
        draw(st.path(name))
        figs[key] = name
    s1 = {r.spec.law: r.spec for r in results if not r.spec.variant and r.spec.scenario == "S1"}
    studies = thresholds and bool(ran_rig) and interface == "cs"
    found = rig_report.thresholds(s1, cosim.run, stage) if studies else []
    left_out = rig_report.leave_one_out(data, s1, cosim.run, stage) if studies and rig_report.PRESET in ran_rig else []
    main_metrics = {(m["scenario"], m["law"]): m for m in metrics if not m["variant"]}
    specs = [r.spec for r in results]
    main_specs = {(s.scenario, s.law): s for s in specs if not s.variant}
    claims = claims_mod.evaluate(main_metrics, main_specs)
    apart = set(rig_variants) | set(comp_variants)
    variant_titles = {k: v.get("title", k) for k, v in data.get("variant", {}).items() if k not in apart}
    rig_titles = {k: data["variant"][k].get("title", k) for k in ran_rig}
    beyond = [m for m in metrics if m["variant"] and m["variant"] not in apart]
    extra = beyond_summary(beyond) if beyond else []
    main_srasmc = [r for r in results if interface_table and not r.spec.variant and r.spec.law == "srasmc"]
    diffs, curves = interfaces.compare([r.spec for r in main_srasmc], fmu_dir, {r.spec.name: r for r in main_srasmc},
                                       (interface, fmi), stage, cs2=(cosim if cosim.fmi == 2 else CoSimulation.for_job(fmu_dir, 2)).run,
                                       fmi3=fmi3)
    if curves:
        stage("figure: fig_interfaces.png")
        figures.interfaces_figure(curves, main_srasmc[0].spec.step, st.path("fig_interfaces.png"))
        figs["interfaces"] = "fig_interfaces.png"
    stage("claims, report, metrics.json")
    rig_lines = rig_report.section(metrics, specs, ran_rig, rig_titles, found, figs,
                                                   lambda c: report.modified_note(job) + report.claims_table(c), left_out) if ran_rig else []
    ran_comp = [v for v in comp_variants if any(r.spec.variant == v for r in results)]
    if ran_comp:
        rig_lines += rig_report.compensation_section(metrics, ran_comp, {v: data["variant"][v].get("title", v) for v in ran_comp},
                                                     figs)
    st.path("report.md").write_text(report.render(specs, [m for m in metrics if m["variant"] not in apart], claims, figs,
                                                  variant_titles, extra, interfaces.table(diffs, fmi3) if diffs else [], interface, fmi,
                                                  rig_lines, job))
    st.path("claims.txt").write_text("\n".join(report.modified_note(job) + report.claims_table(claims)) + "\n")
    with open(st.path("metrics.json"), "w") as f:
        json.dump({"interface": interface, "fmi": fmi, "runs": metrics, "claims": [asdict(c) for c in claims],
                   "specs": [asdict(s) for s in specs], "interfaces": [asdict(d) for d in diffs],
                   "rig_thresholds": [asdict(t) for t in found],
                   "rig_leave_one_out": [asdict(r) for r in left_out]}, f, indent=1)
    stage("SSP package")
    sets = ssp.scenario_sets(data)
    ssp.build(fmu_dir, st.path("HeliClosedLoop.ssp"), sets)
    ssp.build(fmu_dir, st.path("HeliClosedLoop_ecos.ssp"), sets, ecos=True)
    stage("cross-check set (defaults, 1 s)")
    crosscheck.write(st, fmu_dir)
