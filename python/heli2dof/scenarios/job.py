"""`heli2dof scenarios` (also `python -m heli2dof.scenarios`): the paper's four scenarios through
the real FMUs.

Writes S{n}_{law}.csv, the figures, metrics.json, report.md, HeliClosedLoop.ssp and the
cross-check set into --out (default results/), all or nothing. A bad argument is one line on
stderr and exit status 2, before anything is run or written."""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Any

# Only the standard library at import time: `--help` must answer at once, even before set-up.
from ..cmdline.args import OneLineParser, glue_values, number
from ..spec.config import DEFAULT_SCENARIOS

CSV_MODES = ("decimated", "full", "none")


def parser(prog: str = "heli2dof scenarios") -> OneLineParser:
    p = OneLineParser(prog=prog, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("results"), help="output folder (default: results/)")
    p.add_argument("--fmu-dir", type=Path, default=Path(os.environ.get("HELI2DOF_FMU_DIR", "target/fmu")),
                   help="folder with Heli2DofPlant.fmu and Heli2DofController.fmu (default: target/fmu)")
    p.add_argument("--scenario-file", type=Path, action="append", default=[],
                   help="extra TOML layered over the built-in scenarios.toml (add scenarios or override values); repeatable")
    p.add_argument("--scenarios", help="comma-separated scenario names (default: all)")
    p.add_argument("--laws", help="comma-separated laws: srasmc,smc (default: both)")
    p.add_argument("--step", type=number, help="communication step size [s], > 0 and <= the stop time (default 1e-3)")
    p.add_argument("--stop-time", type=number, help="stop time [s], > 0 (default 10); the paper's claims are judged on runs of at least 10 s")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override for every run: step=, stop_time=, plant.NAME=, plant_scale.NAME=, controller.NAME= "
                        "(NAME a parameter of the FMU, checked against its declared range)")
    p.add_argument("--no-variants", action="store_true", help="skip the 'beyond the paper' variants")
    p.add_argument("--variants", help="comma-separated variant names (default: all in the scenario file)")
    p.add_argument("--csv", choices=CSV_MODES, default="decimated",
                   help="per-run CSVs: decimated (default: every 10 ms, 8 significant digits), "
                        "full (every communication point, 17 digits: bit-exact), none")
    p.add_argument("--interface", choices=("cs", "me"), default="cs",
                   help="cs (default): FMI 2 Co-Simulation at the communication step; me: FMI 2 Model Exchange, "
                        "both FMUs integrated as one ODE by solve_ivp (SRASMC only)")
    p.add_argument("--fmi", type=int, choices=(2, 3), default=2,
                   help="2 (default): the FMI 2.0 FMUs in --fmu-dir; 3: the FMI 3.0 FMUs in --fmu-dir/fmi3")
    p.add_argument("--no-thresholds", action="store_true",
                   help="skip the S1 studies of the rig effects: the largest noise, delay and lag each law tolerates, "
                        "and the preset with one effect left out (about 100 extra runs; done when rig variants run, "
                        "through Co-Simulation)")
    p.add_argument("--allow-long", action="store_true",
                   help=f"run a job estimated to take longer than {LONG_JOB_S // 60} minutes (refused without it, "
                        "with the estimate)")
    p.add_argument("--no-progress", action="store_true", help="no progress output")
    return p


def parse_args(argv: list[str] | None, prog: str = "heli2dof scenarios") -> argparse.Namespace:
    return parser(prog).parse_args(glue_values(list(sys.argv[1:] if argv is None else argv)))


class Progress:
    """One status line on stderr: stage, runs done, elapsed time; within a long run, its
    simulated time, steps per second and the time left."""

    # A run says how far it has come once it has taken this long, then as often.
    RUN_AFTER_S = 3.0

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled
        self.t0 = time.time()

    def ticker(self, i: int, n: int, spec: Any) -> Any:
        """The fmpy master's `tick(k, points)` for run i of n."""
        start = time.time()
        last = [start]

        def tick(k: int, points: int) -> None:
            now = time.time()
            if not self.enabled or k == 0 or now - last[0] < self.RUN_AFTER_S:
                return
            last[0] = now
            rate = k / (now - start)
            left = (points - k) / rate
            self.bar(i, n, f"{spec.name}: t = {k / (points - 1) * spec.stop_time:.4g} of {spec.stop_time:g} s, "
                           f"{rate:,.0f} steps/s, {_duration(left)} left")

        return tick

    def bar(self, i: int, n: int, label: str) -> None:
        if not self.enabled:
            return
        width = 30
        done = int(width * i / n) if n else width
        sys.stderr.write(f"\r[{'#' * done}{'.' * (width - done)}] {i}/{n} runs {time.time() - self.t0:5.1f} s  {label:<40.80}")
        if i == n:
            sys.stderr.write("\n")
        sys.stderr.flush()

    def stage(self, text: str) -> None:
        if self.enabled:
            sys.stderr.write(f"heli2dof: {text} ({time.time() - self.t0:.1f} s)\n")
            sys.stderr.flush()


def _duration(seconds: float) -> str:
    return f"{seconds:.0f} s" if seconds < 90 else f"{seconds / 60:.0f} min" if seconds < 5400 else f"{seconds / 3600:.1f} h"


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


def estimate_seconds(specs: list[Any], native: bool, thresholds: bool) -> tuple[float, float]:
    """(communication points, seconds) the job's runs take, roughly: the paper's runs on the
    fmpy master, the rest on the native runner when it is there."""
    fmpy_pts = native_pts = 0.0
    for s in specs:
        pts = s.stop_time / s.step
        if s.variant and native:
            native_pts += pts
        else:
            fmpy_pts += pts
        if not s.variant and s.law == "srasmc":
            native_pts += INTERFACE_FINE_RUNS * pts
    s1 = [s for s in specs if not s.variant and s.scenario == "S1"]
    if thresholds and s1 and any(s.variant for s in specs):
        native_pts += THRESHOLD_RUNS * s1[0].stop_time / s1[0].step
    if not native:
        fmpy_pts, native_pts = fmpy_pts + native_pts, 0.0
    return fmpy_pts + native_pts, fmpy_pts / FMPY_POINTS_PER_S + native_pts / NATIVE_POINTS_PER_S


def job_sets(args: argparse.Namespace) -> list[str]:
    """The job's `--set` overrides, --step and --stop-time among them."""
    sets = list(args.set)
    if args.step is not None:
        sets.append(f"step={args.step!r}")
    if args.stop_time is not None:
        sets.append(f"stop_time={args.stop_time!r}")
    return sets


FMI2_FMUS = ("Heli2DofPlant.fmu", "Heli2DofController.fmu")
FMI3_FMUS = ("fmi3/Heli2DofPlant.fmu", "fmi3/Heli2DofController.fmu")


def fmi3_present(fmu_dir: Path) -> bool:
    return all((fmu_dir / f).exists() for f in FMI3_FMUS)


def check_job_fmus(args: argparse.Namespace) -> None:
    """The FMUs this job loads, each checked as an archive before anything runs. The FMI 2.0 pair
    is always needed (the model descriptions checked against, the SSP and the cross-check set are
    FMI 2.0); the FMI 3.0 pair only for --fmi 3, else for the interface table's FMI 3.0 rows,
    which a folder without them leaves out (and the report says so)."""
    from ..spec.validate import UsageError, check_fmu

    if not args.fmu_dir.is_dir():
        raise UsageError(f"--fmu-dir {args.fmu_dir}: not found, no such folder (build the FMUs with `cargo xtask fmus`)")
    need = list(FMI2_FMUS) + (list(FMI3_FMUS) if args.fmi == 3 or fmi3_present(args.fmu_dir) else [])
    for name in need:
        if not (args.fmu_dir / name).exists():
            raise UsageError(f"--fmu-dir {args.fmu_dir}: {name} not found there (build it with `cargo xtask fmus`"
                             + (", or run with --fmi 2" if name in FMI3_FMUS else "") + ")")
        check_fmu("--fmu-dir", args.fmu_dir / name)


def prepare(args: argparse.Namespace) -> tuple[dict[str, Any], list[Any]]:
    """The layered scenario data and the runs, every name and value checked (UsageError)."""
    from ..spec.config import apply_overrides, load, runs
    from ..spec.validate import Catalogue, UsageError, check_data, check_run, check_writable_dir, choose

    check_job_fmus(args)
    check_writable_dir("--out", args.out)
    for f in args.scenario_file:
        if not f.is_file():
            raise UsageError(f"--scenario-file {f}: no such file")
    cat = Catalogue.load(args.fmu_dir / "Heli2DofPlant.fmu", args.fmu_dir / "Heli2DofController.fmu")
    data = load([DEFAULT_SCENARIOS, *args.scenario_file])
    check_data(data, cat)
    data = apply_overrides(data, job_sets(args), cat)
    scen = choose("--scenarios: scenario", args.scenarios.split(","), list(data.get("scenario", {}))) if args.scenarios is not None else None
    laws = choose("--laws: law", args.laws.split(","), ["srasmc", "smc"]) if args.laws is not None else None
    if args.interface == "me":
        if laws is not None and "smc" in laws:
            raise UsageError("--laws smc with --interface me: SMC's sign(s) is refused in Model Exchange "
                             "(a variable-step solver would grind on its switching); allowed: --laws srasmc")
        laws = ["srasmc"]
    variants = (choose("--variants: variant", args.variants.split(","), list(data.get("variant", {})))
                if args.variants is not None else None)
    if args.variants is not None and args.no_variants:
        raise UsageError("--variants and --no-variants: choose one")
    if args.interface == "me" and variants is None and not args.no_variants:
        # The rig effects are sampled (noise, sampling, delay) or reset the state (stops), which
        # Model Exchange refuses; they run through Co-Simulation only.
        variants = [n for n, v in data.get("variant", {}).items() if v.get("group") != "rig"]
    specs = runs(data, scen, laws, not args.no_variants, variants)
    if not specs:
        raise UsageError("the selection runs nothing: no scenario/variant/law combination is left")
    for s in specs:
        check_run(f"run {s.name}: ", s.step, s.stop_time)
    if not args.allow_long:
        import importlib.util

        native = args.interface == "cs" and args.fmi == 2 and importlib.util.find_spec("heli2dof_native") is not None
        points, seconds = estimate_seconds(specs, native, not args.no_thresholds and args.interface == "cs")
        if seconds > LONG_JOB_S:
            steps = sorted({s.step for s in specs})
            raise UsageError(f"--step {', '.join(f'{h:g}' for h in steps)} s: the job's {len(specs)} runs and the report's "
                             f"own runs are about {points:.2g} communication points, about {_duration(seconds)} on a CPU "
                             f"like this project's 2-core VM; allowed: a job estimated under {_duration(LONG_JOB_S)} (a longer step, a shorter "
                             "--stop-time, fewer runs), or --allow-long to run it anyway")
    return data, specs


def main(argv: list[str] | None = None, prog: str = "heli2dof scenarios") -> int:
    args = parse_args(argv, prog)
    from ..spec.validate import UsageError

    try:
        data, specs = prepare(args)
    except UsageError as e:
        print(f"{prog}: {e}", file=sys.stderr)
        return 2

    from ..masters.cosim import CoSimulation
    from ..fmi.errors import FmuError
    from ..masters.memaster import simulate_me
    from ..cmdline.output import Staging
    from .report import Job
    from ..cmdline.signals import INTERRUPTED, terminate_as_interrupt
    from .writer import write_outputs

    progress = Progress(not args.no_progress)
    results = []
    fmi3 = fmi3_present(args.fmu_dir)
    if not fmi3:
        progress.stage(f"--fmu-dir {args.fmu_dir} has no FMI 3.0 FMUs (fmi3/): the interface table leaves out "
                       "its FMI 3.0 rows; every other part of the job runs")
    try:
        with terminate_as_interrupt(), Staging(args.out) as st:
            cosim = CoSimulation.for_job(args.fmu_dir, args.fmi, native=args.interface == "cs")
            if any(s.variant for s in specs) and args.interface == "cs":
                progress.stage(f"the paper's runs on the fmpy master, the others through {cosim.runner}")
            for i, spec in enumerate(specs):
                progress.bar(i, len(specs), spec.name)
                cosim.tick = progress.ticker(i, len(specs), spec)
                if args.interface == "me":
                    results.append(simulate_me(spec, args.fmu_dir, fmi=args.fmi))
                else:
                    # The paper's runs stay on the fmpy master, the reference implementation.
                    results.append(cosim.run(spec) if spec.variant else cosim.paper(spec))
            progress.bar(len(specs), len(specs), "done")
            write_outputs(st, results, data, cosim, args.csv, progress.stage, args.interface,
                          thresholds=not args.no_thresholds, job=Job(tuple(job_sets(args)), tuple(map(str, args.scenario_file))),
                          fmi3=fmi3)
            progress.stage(f"moving {len(st.files)} files into {args.out}/")
    except FmuError as e:
        print(f"\n{prog}: {e}\nNo results were written.", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        # The job's outputs hang together (the report reads every run), so nothing of a partial
        # job is kept: the staging folder is gone, and --out is as it was.
        print(f"\n{prog}: interrupted after {time.time() - progress.t0:.1f} s; nothing was written to {args.out}/ "
              f"(what was there is unchanged). Run the same command again to start over.", file=sys.stderr)
        return INTERRUPTED
    print(f"wrote {len(results)} runs to {args.out}/ in {time.time() - progress.t0:.1f} s")
    print((args.out / "claims.txt").read_text())
    return 0
