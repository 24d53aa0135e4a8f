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
from ..spec.plan import LONG_JOB_S, JobRequest, duration as _duration, plan_job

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
    p.add_argument("--no-interfaces", action="store_true",
                   help="skip the interface table: the paper's SRASMC runs again through FMI 2.0 and 3.0, Co-Simulation and "
                        "Model Exchange, and at a finer step (a tuning's verification, which is about gains, skips it)")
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
        self.run_after = self.RUN_AFTER_S
        # The tests shorten it: whether a run takes 3 s depends on the machine's hour, and a
        # test of the status line must not.
        every = os.environ.get("HELI2DOF_PROGRESS_EVERY_S", "")
        try:
            if every and float(every) > 0:
                self.run_after = float(every)
        except ValueError:
            pass

    def ticker(self, i: int, n: int, spec: Any) -> Any:
        """The fmpy master's `tick(k, points)` for run i of n."""
        start = time.time()
        last = [start]

        def tick(k: int, points: int) -> None:
            now = time.time()
            if not self.enabled or k == 0 or now - last[0] < self.run_after:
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


def request_of(args: argparse.Namespace) -> JobRequest:
    """What the command line asked for, as the plan takes it."""
    return JobRequest(out=args.out, fmu_dir=args.fmu_dir, scenario_files=tuple(args.scenario_file),
                      scenarios=args.scenarios, laws=args.laws, step=args.step, stop_time=args.stop_time,
                      sets=tuple(args.set), no_variants=args.no_variants, variants=args.variants,
                      interface=args.interface, fmi=args.fmi, thresholds=not args.no_thresholds,
                      interfaces=not args.no_interfaces,
                      allow_long=args.allow_long)


def prepare(args: argparse.Namespace) -> tuple[dict[str, Any], list[Any]]:
    """The layered scenario data and the runs, every name and value checked (UsageError)."""
    p = plan_job(request_of(args))
    return p.data, list(p.runs)


def main(argv: list[str] | None = None, prog: str = "heli2dof scenarios") -> int:
    args = parse_args(argv, prog)
    from ..spec.validate import UsageError

    try:
        plan = plan_job(request_of(args))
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
    req, data, specs, fmi3 = plan.request, plan.data, plan.runs, plan.fmi3
    if not fmi3:
        progress.stage(f"--fmu-dir {req.fmu_dir} has no FMI 3.0 FMUs (fmi3/): the interface table leaves out "
                       "its FMI 3.0 rows; every other part of the job runs")
    try:
        with terminate_as_interrupt(), Staging(req.out) as st:
            cosim = CoSimulation.for_job(req.fmu_dir, req.fmi, native=req.interface == "cs")
            if any(s.variant for s in specs) and req.interface == "cs":
                progress.stage(f"the paper's runs on the fmpy master, the others through {cosim.runner}")
            for i, spec in enumerate(specs):
                progress.bar(i, len(specs), spec.name)
                cosim.tick = progress.ticker(i, len(specs), spec)
                if req.interface == "me":
                    results.append(simulate_me(spec, req.fmu_dir, fmi=req.fmi))
                else:
                    # The paper's runs stay on the fmpy master, the reference implementation.
                    results.append(cosim.run(spec) if spec.variant else cosim.paper(spec))
            progress.bar(len(specs), len(specs), "done")
            write_outputs(st, results, data, cosim, args.csv, progress.stage, req.interface,
                          thresholds=req.thresholds, interface_table=req.interfaces, job=Job(req.job_sets, tuple(map(str, req.scenario_files))),
                          fmi3=fmi3)
            progress.stage(f"moving {len(st.files)} files into {req.out}/")
    except FmuError as e:
        print(f"\n{prog}: {e}\nNo results were written.", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        # The job's outputs hang together (the report reads every run), so nothing of a partial
        # job is kept: the staging folder is gone, and --out is as it was.
        print(f"\n{prog}: interrupted after {time.time() - progress.t0:.1f} s; nothing was written to {req.out}/ "
              f"(what was there is unchanged). Run the same command again to start over.", file=sys.stderr)
        return INTERRUPTED
    print(f"wrote {len(results)} runs to {req.out}/ in {time.time() - progress.t0:.1f} s")
    print((req.out / "claims.txt").read_text())
    return 0
