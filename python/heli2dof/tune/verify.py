"""The chosen design checked the way the rest of the project checks a controller: the scenario
job with the tuned variants beside the base ones (the paper's figure layout, the metrics, the
SSP with the tuned parameter sets), and the spec's studies for the tuned settings against the
paper's."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path
from typing import Any, Callable

from ..study.cli import SHIPPED as STUDIES
from .results import TUNED
from .spec import TuneSpec

VERIFY = "verify"


class VerificationFailed(Exception):
    """A command of the verification failed: its last line, for the tuning's one line."""


def _run(cmd: list[str], what: str) -> None:
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        tail = (r.stderr or r.stdout).strip().splitlines()[-1:] or [""]
        raise VerificationFailed(f"{what} failed (exit {r.returncode}): {tail[0]}")


def _study_spec(spec: TuneSpec, name: str, out: Path, tuned: bool) -> Path:
    """The shipped study for this law, on the paper's plant, with the paper's settings or the
    tuned ones (the `tuned_gains` variant, `tuned_gains_smc` for SMC)."""
    with open(STUDIES / f"{name}.toml", "rb") as f:
        d = tomllib.load(f)
    lines = [f"# {name} for {spec.law.upper()}, {'tuned' if tuned else 'paper'} settings (written by heli2dof tune)"]
    with open(STUDIES / f"{name}.toml") as f:
        body = f.read()
    # Keep the shipped spec's text; override what differs at the top, where TOML allows it.
    head = {"laws": [spec.law]}
    if tuned:
        head["scenario_file"] = str((out.parent / TUNED).resolve())
        head["variant"] = spec.paper_plant_tuned
        head["title"] = f"{d.get('title', name)} -- tuned {spec.law.upper()} settings"
    kept = [ln for ln in body.splitlines() if not any(ln.startswith(f"{k} ") or ln.startswith(f"{k}=") for k in head)]
    if name == "monte_carlo" and spec.monte_carlo_samples:
        # The shipped study's nested boxes with fewer samples (the first `n = ` is its design's).
        at = next(i for i, ln in enumerate(kept) if ln.startswith("n = "))
        kept[at] = f"n = {spec.monte_carlo_samples}"
    for k, v in head.items():
        lines.append(f"{k} = {json.dumps(v)}")
    path = out / f"{name}{spec.suffix}_{'tuned' if tuned else 'paper'}.toml"
    path.write_text("\n".join(lines + kept) + "\n")
    tomllib.loads(path.read_text())
    return path


def comparison_figures(spec: TuneSpec, out: Path, fmu_dir: Path, vdir: Path) -> list[str]:
    """Per scenario, in the paper's layout: the paper's gains and the tuned settings on the base
    variant (the rig), through the native runner (held bit for bit to the fmpy master)."""
    import heli2dof_native

    from ..spec.config import load, runs
    from ..masters.cosim import simulate_native
    from ..scenarios.figures import comparison_figure
    from ..spec.config import DEFAULT_SCENARIOS

    data = load([DEFAULT_SCENARIOS, *spec.scenario_files[1:], out / TUNED])
    engine = heli2dof_native.Engine(str(fmu_dir / "Heli2DofPlant.fmu"), str(fmu_dir / "Heli2DofController.fmu"))
    names = []
    for scen in spec.scenarios:
        chosen = [spec.variant, spec.tuned_variant] if spec.variant else [spec.tuned_variant]
        by = {r.variant: r for r in runs(data, [scen], [spec.law], True, chosen)}
        curves = []
        for v, label in ((spec.variant, "paper's gains"), (spec.tuned_variant, "tuned")):
            if v in by:
                curves.append((label, simulate_native(by[v], engine)))
        where = f"on {spec.variant}" if spec.variant else "on the paper's plant"
        name = f"fig_tuned{spec.suffix}_{scen}.png"
        comparison_figure(curves, f"{scen} {where}: {spec.law.upper()} with the paper's gains and with the tuned settings",
                          vdir / name)
        names.append(name)
    return names


def rig_thresholds(spec: TuneSpec, out: Path, fmu_dir: Path, stage: Callable[[str], None]) -> list[dict[str, Any]]:
    """The report's rig thresholds (how much noise, delay and lag S1 on the paper's plant takes
    before the bound is missed), for the paper's gains and for the tuned settings."""
    import heli2dof_native

    from ..scenarios import rig_report
    from ..spec.config import load, runs
    from ..masters.cosim import simulate_native
    from ..spec.config import DEFAULT_SCENARIOS

    data = load([DEFAULT_SCENARIOS, *spec.scenario_files[1:], out / TUNED])
    tuned = spec.paper_plant_tuned
    by = {r.variant: r for r in runs(data, ["S1"], [spec.law], True, [tuned])}
    engine = heli2dof_native.Engine(str(fmu_dir / "Heli2DofPlant.fmu"), str(fmu_dir / "Heli2DofController.fmu"))
    sim = lambda r: simulate_native(r, engine)  # noqa: E731
    quiet = lambda _text: None  # noqa: E731
    rows = []
    for sw in rig_report.SWEEPS:
        for label, v in (("paper", ""), ("tuned", tuned)):
            if v in by:
                stage(f"verification: the S1 threshold of {sw.name}, {spec.law.upper()}, {label} settings")
                t = rig_report.threshold(sw, by[v], sim, quiet)
                rows.append({"sweep": sw.name, "what": sw.what, "unit": sw.unit, "settings": label,
                             "largest_pass": t.largest_pass, "smallest_fail": t.smallest_fail})
    return rows


def pass_share(out: Path) -> tuple[int, int]:
    import pyarrow.parquet as pq

    t = pq.read_table(out / "runs", columns=["passed"]).column("passed").to_pylist()
    return sum(bool(x) for x in t), len(t)


def run_verification(specs: tuple[TuneSpec, ...], laws: list[str], out: Path, fmu_dir: Path,
                     stage: Callable[[str], None], progress: bool, scheduler: str | None = None) -> dict[str, Any]:
    """One scenario job for every law with a chosen design, then per law the figures, the rig
    thresholds and the studies (on the Dask cluster at `scheduler`, else each on its own)."""
    vdir = out / VERIFY
    # Derived from tuned.toml alone: a resumed or repeated tuning writes it again from scratch
    # (a study refuses an --out that holds one).
    shutil.rmtree(vdir, ignore_errors=True)
    vdir.mkdir()
    py = sys.executable
    chosen = [s for s in specs if s.law in laws]
    first = chosen[0]
    variants = ([first.variant] if first.variant else []) + [
        v for s in chosen for v in ([s.tuned_variant, s.paper_plant_variant] if s.variant else [s.tuned_variant])]
    scen_out = vdir / "scenarios"
    stage(f"verification: the scenarios {', '.join(first.scenarios)} with the variants {', '.join(variants)} "
          f"and the paper's runs")
    cmd = [py, "-m", "heli2dof.scenarios", "--out", str(scen_out), "--fmu-dir", str(fmu_dir),
           "--scenario-file", str(out / TUNED), "--scenarios", ",".join(first.scenarios),
           "--laws", ",".join(s.law for s in chosen), "--variants", ",".join(variants),
           # The S1 thresholds follow (rig_thresholds, for the paper's gains and the tuned ones
           # alike); the interface table is about the FMUs, not the gains.
           "--no-thresholds", "--no-interfaces"]
    if not progress:
        cmd.append("--no-progress")
    _run(cmd, "the verification scenario job")
    metrics = json.loads((scen_out / "metrics.json").read_text())
    result: dict[str, Any] = {"scenarios": metrics, "scenario_dir": str(scen_out), "laws": {}}
    for spec in chosen:
        stage(f"verification: figures of the tuned {spec.law.upper()} settings against the paper's gains")
        mine: dict[str, Any] = {"figures": comparison_figures(spec, out, fmu_dir, vdir),
                                "thresholds": rig_thresholds(spec, out, fmu_dir, stage), "studies": {}}
        for name in spec.verify_studies:
            shares = {}
            for tuned in (False, True):
                sp = _study_spec(spec, name, vdir, tuned)
                sout = vdir / f"study-{sp.stem}"
                stage(f"verification: study {sp.stem}")
                cmd = [py, "-m", "heli2dof.study", str(sp), "--out", str(sout), "--fmu-dir", str(fmu_dir)]
                if scheduler:
                    cmd += ["--scheduler", scheduler]
                if not progress:
                    cmd.append("--no-progress")
                _run(cmd, f"the verification study {sp.stem}")
                shares["tuned" if tuned else "paper"] = pass_share(sout)
            mine["studies"][name] = shares
        result["laws"][spec.law] = mine
    return result
