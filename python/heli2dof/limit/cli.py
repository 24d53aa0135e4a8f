"""`heli2dof limit --out DIR` (also `cargo xtask limit`): the physical limit of the tracking on
the laboratory rig, per scenario, for any controller with perfect knowledge and preview.

For each scenario of a variant (default laboratory_rig: its plant and its controller's sampling
and delay) and each measure (the worst error after the move, the report's; and over the whole
run), the amplifier voltages are optimised over the rig model with CasADi and IPOPT (direct
multiple shooting, docs/compensation.md) and replayed open loop through the plant FMU, which must
give the same error. Writes DIR/limit.md, DIR/limit.json, a figure and the optimal voltages per
scenario, all or nothing. A bad argument is one line on stderr and exit status 2, before any
work starts."""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

# The replay must reproduce the optimum's worst error to this [% of the move]: the FMU's exact
# dead band against the optimiser's rounded one, and rounding amplified by the open-loop pitch.
REPLAY_TOLERANCE_PCT = 0.01


def parser(prog: str) -> argparse.ArgumentParser:
    from ..cmdline.args import OneLineParser, number

    p = OneLineParser(prog=prog, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("results/limit"), help="output folder (default: results/limit)")
    p.add_argument("--variant", default="laboratory_rig", help="the rig: a variant of the scenario files (default: laboratory_rig)")
    p.add_argument("--scenarios", default="S1,S2,S3,S4", help="comma-separated scenarios (default: S1,S2,S3,S4)")
    p.add_argument("--measures", default="after_move,whole_run",
                   help="comma-separated: after_move (the worst error after the move), whole_run (the move included)")
    p.add_argument("--stop-time", type=number, help="horizon [s], > 0 (default: the scenarios' own, 10 s)")
    p.add_argument("--scenario-file", type=Path, action="append", default=[], help="extra scenario TOML (repeatable)")
    p.add_argument("--fmu-dir", type=Path, default=Path("target/fmu"), help="folder with the FMI 2.0 FMUs (default: target/fmu)")
    return p


@dataclass(frozen=True)
class Problem:
    scenario: str
    measure: str
    task: Any  # solve.Task
    plant_values: dict[str, Any]


def plan(args: argparse.Namespace) -> list[Problem]:
    """Every problem of the command, checked: the runs come from the scenario job's own plan."""
    from ..fmi.fmi2 import Slave
    from ..spec.plan import JobRequest, plan_job
    from ..spec.validate import UsageError
    from .model import PLANT, Rig
    from .solve import MEASURES, Task

    measures = [m for m in args.measures.split(",") if m]
    for m in measures:
        if m not in MEASURES:
            raise UsageError(f"--measures: {m!r} is not a measure; allowed: {', '.join(MEASURES)}")
    if args.stop_time is not None and not args.stop_time > 0:
        raise UsageError(f"--stop-time {args.stop_time:g}: must be > 0")
    req = JobRequest(out=args.out, fmu_dir=args.fmu_dir, scenario_files=tuple(args.scenario_file),
                     scenarios=args.scenarios, laws="srasmc", variants=args.variant, thresholds=False,
                     stop_time=args.stop_time)
    runs = [r for r in plan_job(req).runs if r.variant == args.variant]
    if not runs:
        raise UsageError(f"--variant {args.variant}: it has no SRASMC run of {args.scenarios}")
    plant = Slave(args.fmu_dir / "Heli2DofPlant.fmu", "plant")
    ctrl = Slave(args.fmu_dir / "Heli2DofController.fmu", "controller")
    try:
        start = {n: plant.start_value(n) for n in PLANT if n != "pitch_stop"}
        cstart = {n: ctrl.start_value(n) for n in ("sample_period", "ref_start", "ref_duration", "theta_target", "psi_target")}
        cstart["output_delay"] = ctrl.start_value("output_delay")
        cstart["reference"] = ctrl.variables["reference"].start
    finally:
        plant.close()
        ctrl.close()
    out = []
    for r in runs:
        values = r.plant_values({k: float(v) for k, v in start.items()})
        p = {**start, **values}
        p["pitch_stop"] = bool(values.get("pitch_stop", False))
        c = {**cstart, **r.controller}
        if str(c["reference"]) not in ("minimum_jerk", "1"):
            raise UsageError(f"--variant {args.variant}: {r.scenario} tracks a {c['reference']} reference; the limit is computed for the minimum-jerk move")
        period = float(c["sample_period"])
        if period > 0 and abs(period / r.step - round(period / r.step)) > 1e-9:
            raise UsageError(f"{r.scenario}: sample_period {period:g} s is not a multiple of the step {r.step:g} s")
        rig = Rig({k: (float(v) if k != "pitch_stop" else v) for k, v in p.items()}, r.step, period, int(c["output_delay"]))
        for m in measures:
            task = Task(rig, r.stop_time, float(c["ref_start"]), float(c["ref_duration"]),
                        (float(c["theta_target"]), float(c["psi_target"])), m)
            out.append(Problem(r.scenario, m, task, values))
    return out


def main(argv: list[str] | None = None, prog: str = "heli2dof limit") -> int:
    from ..spec.validate import UsageError

    args = parser(prog).parse_args(argv)
    try:
        problems = plan(args)
    except UsageError as e:
        print(f"{prog}: {e}", file=sys.stderr)
        return 2
    from ..cmdline.output import Staging
    from ..cmdline.signals import INTERRUPTED, terminate_as_interrupt
    from .report import write

    t0 = time.time()
    results = []
    try:
        with terminate_as_interrupt(), Staging(args.out) as st:
            from .replay import replay
            from .solve import solve, worst_error_pct

            for i, pr in enumerate(problems):
                def say(what: str, i: int = i, pr: Problem = pr) -> None:
                    print(f"limit [{i + 1}/{len(problems)}] {pr.scenario} {pr.measure}: {what} ({time.time() - t0:.0f} s)",
                          file=sys.stderr, flush=True)

                say("optimising the voltages (IPOPT)")
                sol = solve(pr.task, say)
                say(f"{sol.status} after {sol.iterations} iterations, {sol.gamma_pct:.4g} %; replaying through the plant FMU")
                angles = replay(args.fmu_dir / "Heli2DofPlant.fmu", pr.plant_values, sol.applied, pr.task.rig.h)
                replayed = worst_error_pct(sol.time, angles, pr.task)
                results.append((pr, sol, angles, replayed))
            write(st, results, REPLAY_TOLERANCE_PCT)
    except KeyboardInterrupt:
        print(f"\n{prog}: interrupted after {time.time() - t0:.1f} s; nothing was written to {args.out}/", file=sys.stderr)
        return INTERRUPTED
    bad = [f"{pr.scenario} {pr.measure}" for pr, sol, _a, rep in results
           if sol.status != "solved" or abs(rep - sol.gamma_pct) > REPLAY_TOLERANCE_PCT]
    print(f"wrote {args.out}/limit.md, limit.json, the figures and the voltages of {len(results)} optima in {time.time() - t0:.0f} s")
    print((args.out / "limit.md").read_text().split("\n## ", 1)[0])
    if bad:
        print(f"{prog}: not solved, or not reproduced by the FMU within {REPLAY_TOLERANCE_PCT} %: {', '.join(bad)}", file=sys.stderr)
        return 1
    return 0
