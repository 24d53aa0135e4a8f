"""`heli2dof tune SPEC.toml --out DIR` (also `cargo xtask tune`): robust tuning of the
controller's gains and options over the FMUs, on Dask.

SPEC is a path, or the name of a shipped tuning (laboratory_rig). Optuna's NSGA-II (or TPE)
proposes candidates in batches; each candidate's closed-loop runs (every base scenario on the
nominal plant and on the spec's uncertainty samples) run through the FMUs in the native engine,
one task per candidate, on a local Dask cluster (or --scheduler's). Every trial is in
DIR/optuna.log as soon as it is told, so an interrupted tuning continues with --resume. At the
end: DIR/trials.parquet, the Pareto front (pareto.png), the chosen design as a scenario variant
(tuned.toml) and a study fragment, its verification (DIR/verify/: the scenarios with the tuned
settings, and the spec's studies) and DIR/tune.md. A bad spec or argument is one line on stderr
and exit status 2, before any work starts."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .verify import VerificationFailed

SHIPPED = Path(__file__).resolve().parent.parent / "tunings"
MANIFEST = "tune.json"
FORMAT = 2  # 2: one study per law in the journal


def parser(prog: str) -> argparse.ArgumentParser:
    from ..cmdline.args import OneLineParser

    p = OneLineParser(prog=prog, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("spec", help="tuning spec (TOML), or a shipped tuning: " + ", ".join(sorted(x.stem for x in SHIPPED.glob("*.toml"))))
    p.add_argument("--out", type=Path, help="output folder, new or empty (default: results/tune-SPECNAME)")
    from ..study.cli import add_cluster_arguments, add_fmu_arguments

    add_cluster_arguments(p)
    p.add_argument("--resume", action="store_true", help="continue the tuning in --out from its journal")
    p.add_argument("--no-verify", action="store_true", help="skip the verification runs and studies of the chosen design")
    p.add_argument("--trials", metavar="N|LAW=N,...",
                   help="the trial budget instead of the spec's: N for every law, or one per law (srasmc=96,smc=48); "
                        "a quick look before the full budget")
    add_fmu_arguments(p)
    return p


def resolve_spec(text: str) -> Path:
    from ..spec.specfile import shipped_spec

    return shipped_spec(text, SHIPPED, "tuning")


def stage(t0: float, text: str) -> None:
    print(f"tune: {text} ({time.perf_counter() - t0:.1f} s)", file=sys.stderr, flush=True)



def trial_budgets(text: str, laws: tuple[str, ...]) -> dict[str, int]:
    """`--trials`: `N` for every law, or `LAW=N,...` with one entry per law of the spec."""
    from ..spec.validate import UsageError, nearest
    from .spec import MAX_TRIALS

    def count(word: str, what: str) -> int:
        if not word.strip().isdigit() or not 1 <= int(word) <= MAX_TRIALS:
            raise UsageError(f"--trials {text}: {what} {word.strip()!r} is not a whole number of trials; allowed: 1 to {MAX_TRIALS}")
        return int(word)

    if "=" not in text:
        n = count(text, "budget")
        return {law: n for law in laws}
    out: dict[str, int] = {}
    for part in text.split(","):
        law, _, n = part.partition("=")
        law = law.strip()
        if law not in laws:
            raise UsageError(f"--trials {text}: {law!r} is not a law this spec tunes{nearest(law, laws)}; allowed: {', '.join(laws)}")
        out[law] = count(n, f"the budget of {law}")
    missing = [law for law in laws if law not in out]
    if missing:
        raise UsageError(f"--trials {text}: no budget for {', '.join(missing)}; give one per law ({', '.join(laws)}) or one N for all")
    return out


def manifest(specs: tuple[Any, ...], fmu_sha: str, budgets_overridden: bool = False) -> dict[str, Any]:
    import hashlib

    # A budget given on the command line is part of what a resumed tuning must match.
    extra = "".join(f"{s.law}={s.trials}" for s in specs) if budgets_overridden else ""
    sha = hashlib.sha256(("".join(s.sha256 for s in specs) + extra).encode()).hexdigest()
    return {"format": FORMAT, "spec_sha256": sha, "fmu_sha256": fmu_sha, "spec": specs[0].raw}


def prepare_out(out: Path, man: dict[str, Any], resume: bool) -> None:
    """Check --out against --resume before any work, writing nothing."""
    from ..spec.validate import UsageError, check_writable_dir
    from .optimize import JOURNAL

    path = out / MANIFEST
    if resume:
        if not path.exists() or not (out / JOURNAL).exists():
            raise UsageError(f"--resume: {out} holds no tuning ({MANIFEST} or {JOURNAL} missing); run without --resume to start one")
        try:
            old = json.loads(path.read_text())
        except ValueError:
            raise UsageError(f"--resume: {path} is damaged; start the tuning again in a new --out") from None
        for key, what in (("format", "the results' layout"), ("spec_sha256", "the spec"), ("fmu_sha256", "the FMUs")):
            if old.get(key) != man[key]:
                raise UsageError(f"--resume: {what} differ from the tuning in {out} ({key} {old.get(key)!r} there, "
                                 f"{man[key]!r} now); resume with the same, or start a new --out")
        return
    if path.exists():
        raise UsageError(f"--out {out}: holds a tuning already; continue it with --resume, or choose another --out")
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise UsageError(f"--out {out}: exists and is not an empty folder; choose a new or empty folder")
    check_writable_dir("--out", out)


def _reporter(spec: Any, study: Any, t0: float, quiet: bool) -> Any:
    """Without the bar, a line every 15 s, so that a long tuning is never silent."""
    last = [time.perf_counter()]

    def report(done: int) -> None:
        if quiet and (time.perf_counter() - last[0] >= 15.0 or done >= spec.trials):
            last[0] = time.perf_counter()
            from .optimize import best_tracking

            best = best_tracking(study)
            stage(t0, f"{spec.law.upper()}: {done} of {spec.trials} trials told, best feasible worst error "
                      + (f"{best:.4g} %" if best < float("inf") else "none yet"))
    return report


@dataclass
class LawResult:
    study: Any
    reference: Any  # the paper's gains' Score
    rows: list[Any]
    info: dict[str, Any]
    chosen: tuple[Any, str] | None


def _tune_law(s: Any, out: Path, cluster: Any, ship: Any, fmus: dict[str, bytes], resume: bool, quiet: bool,
              t0: float) -> LawResult:
    """One law's search, from its journal study to its chosen design."""
    from .optimize import counts, evaluate, open_study, optimize
    from .results import choose, rows
    from .trials import plant_samples

    study = open_study(s, out, create=not resume)
    n_plants = len(plant_samples(s))
    stage(t0, f"{s.title}: {s.law.upper()}, {len(s.params)} parameters, {s.trials} trials in batches of "
          f"{s.batch} ({s.sampler}, seed {s.seed}), {len(s.base) * n_plants} runs per trial ({len(s.base)} scenarios x "
          f"{n_plants} plants), on a {cluster.describe}")
    if resume:
        told, pending = counts(study)
        stage(t0, f"resuming {s.law.upper()}: {told} trials told, {len(pending)} asked but not told "
                  f"(evaluated first), {max(s.trials - told - len(pending), 0)} to ask")
    key = s.sha256[:16]
    ref = evaluate(cluster, ship, s, key, [(-1, {p.name: p.paper for p in s.params})], plant_samples(s))[0]
    stage(t0, f"{s.law.upper()}, the base runs' own settings: worst error {ref.worst_error:.4g} %, worst "
          f"{s.smoothness.replace('_', ' ')} {ref.worst_smoothness:.4g}"
          + (f", {ref.diverged} runs diverged" if ref.diverged else ""))
    ran, seconds = optimize(s, study, cluster, fmus, key, not quiet, _reporter(s, study, t0, quiet))
    rs = rows(s, study)
    stage(t0, f"{s.law.upper()}: {ran} trials run ({seconds:.1f} s, {seconds / max(ran, 1) * 1e3:.0f} ms per "
          f"trial on {cluster.workers} workers); {len(rs)} told in all")
    pick, why = choose(s, rs)
    return LawResult(study, ref, rs, {"ran": ran, "seconds": seconds, "told": len(rs)},
                     None if pick is None else (pick, why))


def _what_bounds(specs: tuple[Any, ...], rows_by: dict[str, list[Any]], out: Path, cluster: Any, ship: Any,
                 t0: float) -> tuple[dict[str, list[str]], bool]:
    """For each law whose most accurate design misses the bound, the bandwidth sweep on the
    cluster (bounds.json, bandwidth.png); returns tune.md's lines per law and whether it drew."""
    from . import bounds as bounds_mod
    from .report import best_of

    sweeps, lines = {}, {}
    for s in specs:
        best = best_of(rows_by[s.law])
        if best is not None and best.tracking > s.bound:
            stage(t0, f"verification: what bounds {s.law.upper()}: c and K of its most accurate design "
                      f"(trial {best.number}) scaled by {len(bounds_mod.FACTORS)} factors, {len(bounds_mod.CONDITIONS)} ways")
            points = bounds_mod.sweep(s, best.values, cluster, ship, s.sha256[:16])
            sweeps[s.law] = (best.values, points)
            lines[s.law] = bounds_mod.summary(s, best.values, points)
    if sweeps:
        bounds_mod.write_points(sweeps, out / "bounds.json")
        bounds_mod.figure(specs, sweeps, out / "bandwidth.png")
    return lines, bool(sweeps)


def main(argv: list[str] | None = None, prog: str = "heli2dof tune") -> int:
    args = parser(prog).parse_args(list(sys.argv[1:] if argv is None else argv))
    from ..spec.config import DEFAULT_SCENARIOS
    from ..spec.validate import Catalogue, UsageError

    t0 = time.perf_counter()
    cluster = None
    try:
        from ..study.cli import check_cluster_arguments

        check_cluster_arguments(args, "tuning")
        spec_path = resolve_spec(args.spec)
        from ..study.execute import fmu_hash, read_fmus
        from .spec import load_spec

        fmus = read_fmus(args.fmu_dir)
        cat = Catalogue.load(args.fmu_dir / "Heli2DofPlant.fmu", args.fmu_dir / "Heli2DofController.fmu")
        specs = load_spec(spec_path, cat, DEFAULT_SCENARIOS)
        if args.trials is not None:
            from dataclasses import replace

            budgets = trial_budgets(args.trials, tuple(s.law for s in specs))
            specs = tuple(replace(s, trials=budgets[s.law]) for s in specs)
        spec = specs[0]
        import importlib.util

        if importlib.util.find_spec("heli2dof_native") is None:
            raise UsageError("the heli2dof_native extension is not installed in this Python (`cargo xtask setup` builds it)")
        if importlib.util.find_spec("optuna") is None:
            raise UsageError("optuna is not installed in this Python (`cargo xtask setup` installs the pinned requirements)")
        out = args.out or Path("results") / f"tune-{spec_path.stem}"
        man = manifest(specs, fmu_hash(fmus), args.trials is not None)
        prepare_out(out, man, args.resume)
        from ..study.execute import connect

        cluster = connect(args.scheduler, args.workers)
    except UsageError as e:
        if cluster is not None:
            cluster.close()
        print(f"{prog}: {e}", file=sys.stderr)
        return 2

    from ..cmdline.signals import INTERRUPTED, terminate_as_interrupt
    from .report import write_report
    from .results import pareto_figure, write_design, write_trials

    rows_by: dict[str, Any] = {}
    with terminate_as_interrupt():
        try:
            out.mkdir(parents=True, exist_ok=True)
            if not (out / MANIFEST).exists():
                tmp = out / f".{MANIFEST}.tmp"
                tmp.write_text(json.dumps(man, indent=1, sort_keys=True))
                os.replace(tmp, out / MANIFEST)
            from ..study.execute import FmuShipment

            ship = FmuShipment(fmus)
            cluster.client.register_plugin(ship, name=ship.name)
            studies, refs, chosen, info = [], {}, {}, {}
            for s in specs:
                law = _tune_law(s, out, cluster, ship, fmus, args.resume, args.no_progress, t0)
                studies.append(law.study)
                refs[s.law], rows_by[s.law], info[s.law] = law.reference, law.rows, law.info
                if law.chosen is not None:
                    chosen[s.law] = law.chosen
            write_trials(specs, studies, out)
            if chosen:
                write_design(specs, out, chosen)
            pareto_figure(specs, rows_by, refs, chosen, out / "pareto.png")
            verify: dict[str, Any] = {}
            bounds: dict[str, list[str]] = {}
            drew = False
            if chosen and spec.verify_scenarios and not args.no_verify:
                bounds, drew = _what_bounds(specs, rows_by, out, cluster, ship, t0)
                from .verify import run_verification

                # The verification's studies run on this cluster: each would otherwise start (and
                # stop) a local cluster of its own.
                verify = run_verification(specs, list(chosen), out, args.fmu_dir, lambda text: stage(t0, text),
                                          not args.no_progress, cluster.address)
            write_report(specs, out, rows_by, refs, chosen, verify, info, bounds, drew)
        except VerificationFailed as e:
            print(f"{prog}: {e}; the trials and the chosen designs are in {out}/ (trials.parquet, tuned.toml), "
                  f"tune.md is not written. Once the cause is fixed: {prog} {args.spec} --out {out} --resume",
                  file=sys.stderr)
            return 1
        except KeyboardInterrupt:
            from .optimize import told_of

            have = ", ".join(f"{told_of(s, out)} of {s.trials} {s.law.upper()} trials" for s in specs)
            print(f"\n{prog}: interrupted; {have} are in {out}/optuna.log. Continue with: {prog} {args.spec} --out {out} --resume",
                  file=sys.stderr)
            return INTERRUPTED
        finally:
            if cluster is not None:
                cluster.close()
    rs = [r for v in rows_by.values() for r in v]
    print(f"wrote {out}/tune.md, pareto.png, {len(rs)} trials in {out}/trials.parquet"
          + (f" and the chosen designs in {out}/tuned.toml" if chosen else "")
          + f" ({time.perf_counter() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
