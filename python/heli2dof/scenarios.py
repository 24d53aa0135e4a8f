"""`python -m heli2dof.scenarios`: the paper's four scenarios through the real FMUs.

Writes S{n}_{law}.csv, fig_S{n}.png, metrics.json, report.md, HeliClosedLoop.ssp and the
cross-check reference set into --out (default results/), all or nothing."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

from . import claims as claims_mod
from . import crosscheck, figures, report, ssp
from .config import apply_overrides, load, runs
from .cosim import CONTROLLER_OUT, ESTIMATES, FLAGS, MEASURED, RunResult, simulate
from .fmu import FmuError
from .metrics import run_metrics, worst
from .output import Staging, write_csv

HERE = Path(__file__).resolve().parent.parent
DEFAULT_SCENARIOS = HERE / "scenarios.toml"


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="heli2dof.scenarios", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("results"), help="output folder (default: results/)")
    p.add_argument("--fmu-dir", type=Path, default=Path(os.environ.get("HELI2DOF_FMU_DIR", "target/fmu")),
                   help="folder with Heli2DofPlant.fmu and Heli2DofController.fmu")
    p.add_argument("--scenario-file", type=Path, action="append", default=[],
                   help="extra TOML layered over python/heli2dof/scenarios.toml (add scenarios or override values); repeatable")
    p.add_argument("--scenarios", help="comma-separated scenario names (default: all)")
    p.add_argument("--laws", help="comma-separated laws: srasmc,smc (default: both)")
    p.add_argument("--step", type=float, help="communication step size [s] (default 1e-3)")
    p.add_argument("--stop-time", type=float, help="stop time [s] (default 10)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override for every run, e.g. plant.m=2.15, controller.K_theta=30, controller.reference=step")
    p.add_argument("--no-variants", action="store_true", help="skip the 'beyond the paper' variants")
    p.add_argument("--variants", help="comma-separated variant names (default: all in the scenario file)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p.parse_args(argv)


def progress(i: int, n: int, label: str, t0: float, enabled: bool) -> None:
    if not enabled:
        return
    width = 30
    done = int(width * i / n) if n else width
    sys.stderr.write(f"\r[{'#' * done}{'.' * (width - done)}] {i}/{n} runs {time.time() - t0:5.1f} s  {label:<40.40}")
    if i == n:
        sys.stderr.write("\n")
    sys.stderr.flush()


def csv_columns(r: RunResult) -> list[str]:
    names = ["time", *MEASURED, *CONTROLLER_OUT[6:], *CONTROLLER_OUT[4:6], *CONTROLLER_OUT[:4], "d_theta", "d_psi", "saturated"]
    if r.spec.law == "srasmc":
        names += [*ESTIMATES, *FLAGS[:1], "refused_updates"]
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


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        data = load([DEFAULT_SCENARIOS, *args.scenario_file])
        sets = list(args.set)
        if args.step is not None:
            sets.append(f"step={args.step!r}")
        if args.stop_time is not None:
            sets.append(f"stop_time={args.stop_time!r}")
        data = apply_overrides(data, sets)
        specs = runs(data, args.scenarios.split(",") if args.scenarios else None,
                     args.laws.split(",") if args.laws else None, not args.no_variants,
                     args.variants.split(",") if args.variants else None)
    except (ValueError, OSError) as e:
        print(f"heli2dof.scenarios: {e}", file=sys.stderr)
        return 2
    for fmu in ("Heli2DofPlant.fmu", "Heli2DofController.fmu"):
        if not (args.fmu_dir / fmu).is_file():
            print(f"heli2dof.scenarios: {args.fmu_dir / fmu} not found (run `cargo xtask fmus`)", file=sys.stderr)
            return 2

    t0 = time.time()
    results: list[RunResult] = []
    try:
        with Staging(args.out) as st:
            for i, spec in enumerate(specs):
                progress(i, len(specs), spec.name, t0, not args.no_progress)
                results.append(simulate(spec, args.fmu_dir))
            progress(len(specs), len(specs), "done", t0, not args.no_progress)
            write_outputs(st, results, data, args)
    except FmuError as e:
        print(f"\nheli2dof.scenarios: {e}\nNo results were written.", file=sys.stderr)
        return 1
    print(f"wrote {len(results)} runs to {args.out}/ in {time.time() - t0:.1f} s")
    print((args.out / "claims.txt").read_text())
    return 0


def write_outputs(st: Staging, results: list[RunResult], data: dict[str, Any], args: argparse.Namespace) -> None:
    metrics = [run_metrics(r) for r in results]
    for r in results:
        write_csv(st.path(f"{r.spec.name}.csv"), r.columns, csv_columns(r))
    main_runs = {(r.spec.scenario, r.spec.law): r for r in results if not r.spec.variant}
    main_metrics = {(m["scenario"], m["law"]): m for m in metrics if not m["variant"]}
    figs: dict[str, str] = {}
    scen_titles = {k: v.get("title", k) for k, v in data.get("scenario", {}).items()}
    for s in sorted({k[0] for k in main_runs}):
        name = f"fig_{s}.png"
        figures.scenario_figure({law: r for (sc, law), r in main_runs.items() if sc == s}, f"{s}: {scen_titles.get(s, s)}", st.path(name))
        figs[s] = name
    variant_titles = {k: v.get("title", k) for k, v in data.get("variant", {}).items()}
    by_key = {(r.spec.scenario, r.spec.variant, r.spec.law): r for r in results}
    for s in sorted({k[0] for k in main_runs}):
        cmp = [(label, by_key[key]) for label, key in [
            ("SMC", (s, "step", "smc")), ("SRASMC as printed", (s, "step", "srasmc")),
            ("SRASMC transposed", (s, "step_transposed", "srasmc")), ("SRASMC freeze", (s, "step_freeze", "srasmc")),
            ("SRASMC transposed+freeze", (s, "step_transposed_freeze", "srasmc"))] if key in by_key]
        if cmp:
            name = f"fig_beyond_step_{s}.png"
            figures.comparison_figure(cmp, f"{s} with a step reference: {scen_titles.get(s, s)}", st.path(name))
            figs[f"beyond_step_{s}"] = name
    for key in [("S4", "", "srasmc"), ("S4", "transposed", "srasmc")]:
        if key in by_key:
            name = f"fig_estimates_{by_key[key].spec.name}.png"
            figures.estimates_figure(by_key[key], st.path(name))
            figs[f"estimates_{key[1] or 'as_printed'}"] = name
    claims = claims_mod.evaluate(main_metrics)
    specs = [r.spec for r in results]
    extra = beyond_summary(metrics) if any(m["variant"] for m in metrics) else []
    st.path("report.md").write_text(report.render(specs, metrics, claims, figs, variant_titles, extra))
    st.path("claims.txt").write_text("\n".join(report.claims_table(claims)) + "\n")
    with open(st.path("metrics.json"), "w") as f:
        json.dump({"runs": metrics, "claims": [asdict(c) for c in claims],
                   "specs": [asdict(s) for s in specs]}, f, indent=1)
    scen_params = {s: (data["scenario"][s].get("plant", {}), data["scenario"][s].get("plant_scale", {}))
                   for s in data.get("scenario", {})}
    step = specs[0].step if specs else 1e-3
    stop = specs[0].stop_time if specs else 10.0
    ssp.build(args.fmu_dir, st.path("HeliClosedLoop.ssp"), scen_params, step, stop)
    if ("S4", "srasmc") in main_runs:
        r = main_runs[("S4", "srasmc")]
        plant_params = {k: v for k, v in ssp.scenario_parameters_plain(args.fmu_dir, r.spec).items()}
        ref_dir = st.dir / "crosscheck"
        crosscheck.write(ref_dir, r, plant_params)
        for p in sorted(ref_dir.rglob("*")):
            if p.is_file():
                st.files.append(str(p.relative_to(st.dir)))


if __name__ == "__main__":
    raise SystemExit(main())
