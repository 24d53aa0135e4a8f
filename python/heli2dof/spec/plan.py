"""The scenario job's one pass from what the command line asked to the runs: the FMUs and the
output folder checked as files, the scenario files read and layered, the `--set`s applied, every
name and value checked against the model descriptions, the selection made and its cost
estimated. The job gets a `ScenarioPlan` and never comes back to the checks.

Only the standard library is imported here: `heli2dof scenarios --help` answers before set-up."""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .config import DEFAULT_SCENARIOS, RunSpec, apply_overrides, load, runs
from .validate import Catalogue, UsageError, check_data, check_fmu, check_run, check_writable_dir, choose

# The pace of the two engines in communication points per second of one core, measured on the
# 2-core VM this project is developed on (`heli2dof scenarios --scenarios S1 --laws srasmc
# --no-variants --step 1e-5` showed 15 000-19 000, and BENCHMARKS.md's native runner); a job's estimate uses them.
FMPY_POINTS_PER_S = 15_000
NATIVE_POINTS_PER_S = 700_000
# A job estimated to take longer than this is refused unless --allow-long: a step chosen by a
# slip of the exponent should be said before it runs for hours, not after.
LONG_JOB_S = 10 * 60
# What a job runs beyond its own runs, in runs of S1 at the job's step (the rig's S1 threshold
# searches and the preset with one effect left out), and the interface table's 4x-finer
# co-simulations per main SRASMC scenario (each about two runs' worth at 4x the points).
THRESHOLD_RUNS = 110
INTERFACE_FINE_RUNS = 2 * 4

FMI2_FMUS = ("Heli2DofPlant.fmu", "Heli2DofController.fmu")
FMI3_FMUS = ("fmi3/Heli2DofPlant.fmu", "fmi3/Heli2DofController.fmu")


@dataclass(frozen=True)
class JobRequest:
    """What the command line asked for, unchecked."""

    out: Path
    fmu_dir: Path
    scenario_files: tuple[Path, ...] = ()
    scenarios: str | None = None
    laws: str | None = None
    step: float | None = None
    stop_time: float | None = None
    sets: tuple[str, ...] = ()
    no_variants: bool = False
    variants: str | None = None
    interface: str = "cs"
    fmi: int = 2
    thresholds: bool = True
    interfaces: bool = True
    allow_long: bool = False

    @property
    def job_sets(self) -> tuple[str, ...]:
        """The `--set` overrides, --step and --stop-time among them."""
        extra = ([f"step={self.step!r}"] if self.step is not None else []) + (
            [f"stop_time={self.stop_time!r}"] if self.stop_time is not None else [])
        return (*self.sets, *extra)


@dataclass(frozen=True)
class ScenarioPlan:
    """A checked job: the layered scenario data (every name and value in it checked; read, never
    changed, downstream), the runs in order, and what the FMU folder holds."""

    request: JobRequest
    data: dict[str, Any]
    runs: tuple[RunSpec, ...]
    fmi3: bool


def duration(seconds: float) -> str:
    return f"{seconds:.0f} s" if seconds < 90 else f"{seconds / 60:.0f} min" if seconds < 5400 else f"{seconds / 3600:.1f} h"


def estimate_seconds(specs: list[Any], native: bool, thresholds: bool, interfaces: bool = True) -> tuple[float, float]:
    """(communication points, seconds) the job's runs take, roughly: the paper's runs on the
    fmpy master, the rest on the native runner when it is there."""
    fmpy_pts = native_pts = 0.0
    for s in specs:
        pts = s.stop_time / s.step
        if s.variant and native:
            native_pts += pts
        else:
            fmpy_pts += pts
        if interfaces and not s.variant and s.law == "srasmc":
            native_pts += INTERFACE_FINE_RUNS * pts
    s1 = [s for s in specs if not s.variant and s.scenario == "S1"]
    if thresholds and s1 and any(s.variant for s in specs):
        native_pts += THRESHOLD_RUNS * s1[0].stop_time / s1[0].step
    if not native:
        fmpy_pts, native_pts = fmpy_pts + native_pts, 0.0
    return fmpy_pts + native_pts, fmpy_pts / FMPY_POINTS_PER_S + native_pts / NATIVE_POINTS_PER_S


def fmi3_present(fmu_dir: Path) -> bool:
    return all((fmu_dir / f).exists() for f in FMI3_FMUS)


def check_job_fmus(req: JobRequest) -> None:
    """The FMUs this job loads, each checked as an archive before anything runs. The FMI 2.0 pair
    is always needed (the model descriptions checked against, the SSP and the cross-check set are
    FMI 2.0); the FMI 3.0 pair only for --fmi 3, else for the interface table's FMI 3.0 rows,
    which a folder without them leaves out (and the report says so)."""
    if not req.fmu_dir.is_dir():
        raise UsageError(f"--fmu-dir {req.fmu_dir}: not found, no such folder (build the FMUs with `cargo xtask fmus`)")
    need = list(FMI2_FMUS) + (list(FMI3_FMUS) if req.fmi == 3 or fmi3_present(req.fmu_dir) else [])
    for name in need:
        if not (req.fmu_dir / name).exists():
            raise UsageError(f"--fmu-dir {req.fmu_dir}: {name} not found there (build it with `cargo xtask fmus`"
                             + (", or run with --fmi 2" if name in FMI3_FMUS else "") + ")")
        check_fmu("--fmu-dir", req.fmu_dir / name)


def _selection(req: JobRequest, data: dict[str, Any]) -> tuple[list[str] | None, list[str] | None, list[str] | None]:
    """The scenarios, laws and variants asked for (None: all), each name checked."""
    scen = choose("--scenarios: scenario", req.scenarios.split(","), list(data.get("scenario", {}))) if req.scenarios is not None else None
    laws = choose("--laws: law", req.laws.split(","), ["srasmc", "smc"]) if req.laws is not None else None
    if req.interface == "me":
        if laws is not None and "smc" in laws:
            raise UsageError("--laws smc with --interface me: SMC's sign(s) is refused in Model Exchange "
                             "(a variable-step solver would grind on its switching); allowed: --laws srasmc")
        laws = ["srasmc"]
    variants = (choose("--variants: variant", req.variants.split(","), list(data.get("variant", {})))
                if req.variants is not None else None)
    if req.variants is not None and req.no_variants:
        raise UsageError("--variants and --no-variants: choose one")
    if req.interface == "me" and variants is None and not req.no_variants:
        # The rig effects are sampled (noise, sampling, delay) or reset the state (stops), which
        # Model Exchange refuses; they run through Co-Simulation only.
        variants = [n for n, v in data.get("variant", {}).items() if v.get("group") != "rig"]
    return scen, laws, variants


def _check_cost(req: JobRequest, specs: list[RunSpec]) -> None:
    if req.allow_long:
        return
    native = req.interface == "cs" and req.fmi == 2 and importlib.util.find_spec("heli2dof_native") is not None
    points, seconds = estimate_seconds(specs, native, req.thresholds and req.interface == "cs", req.interfaces)
    if seconds > LONG_JOB_S:
        steps = sorted({s.step for s in specs})
        raise UsageError(f"--step {', '.join(f'{h:g}' for h in steps)} s: the job's {len(specs)} runs and the report's "
                         f"own runs are about {points:.2g} communication points, about {duration(seconds)} on a CPU "
                         f"like this project's 2-core VM; allowed: a job estimated under {duration(LONG_JOB_S)} (a longer step, a shorter "
                         "--stop-time, fewer runs), or --allow-long to run it anyway")


def plan_job(req: JobRequest) -> ScenarioPlan:
    """The checked plan of `req`, or a UsageError naming the first thing wrong."""
    check_job_fmus(req)
    check_writable_dir("--out", req.out)
    for f in req.scenario_files:
        if not f.is_file():
            raise UsageError(f"--scenario-file {f}: no such file")
    cat = Catalogue.load(req.fmu_dir / "Heli2DofPlant.fmu", req.fmu_dir / "Heli2DofController.fmu")
    data = load([DEFAULT_SCENARIOS, *req.scenario_files])
    check_data(data, cat)
    data = apply_overrides(data, list(req.job_sets), cat)
    scen, laws, variants = _selection(req, data)
    specs = runs(data, scen, laws, not req.no_variants, variants)
    if not specs:
        raise UsageError("the selection runs nothing: no scenario/variant/law combination is left")
    for s in specs:
        check_run(f"run {s.name}: ", s.step, s.stop_time)
    _check_cost(req, specs)
    return ScenarioPlan(req, data, tuple(specs), fmi3_present(req.fmu_dir))
