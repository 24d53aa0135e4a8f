"""`heli2dof study SPEC.toml --out DIR` (also `cargo xtask study`): a robustness study over the
FMUs on Dask.

SPEC is a path, or the name of a shipped study (robustness_map, monte_carlo, sobol). With no
--scheduler (and no DASK_SCHEDULER_ADDRESS), a local Dask cluster on this machine's cores starts
and stops by itself. Rows are written to DIR/runs/ as chunks complete; an interrupted study
continues with --resume. A bad spec or argument is one line on stderr and exit status 2, before
any work starts."""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

SHIPPED = Path(__file__).resolve().parent.parent / "studies"


def parser(prog: str) -> argparse.ArgumentParser:
    from ..cmdline.args import OneLineParser

    p = OneLineParser(prog=prog, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("spec", help="study spec (TOML), or a shipped study: " + ", ".join(sorted(x.stem for x in SHIPPED.glob("*.toml"))))
    p.add_argument("--out", type=Path, help="output folder, new or empty (default: results/study-SPECNAME)")
    add_cluster_arguments(p)
    p.add_argument("--engine", choices=("native", "fmpy"), default="native",
                   help="native (default): chunks run in Rust through the FMUs (heli2dof_native); "
                        "fmpy: through fmpy, about 100x slower")
    p.add_argument("--chunk-size", type=int, help="runs per task (default: the spec's, else 100 native / 4 fmpy)")
    p.add_argument("--resume", action="store_true", help="continue the study in --out: run only the chunks not on disk")
    add_fmu_arguments(p)
    return p


def add_cluster_arguments(p: argparse.ArgumentParser) -> None:
    """--scheduler and --workers: where the native engine's tasks run (studies and tunings)."""
    p.add_argument("--scheduler", default=os.environ.get("DASK_SCHEDULER_ADDRESS"),
                   help="address of a running dask.distributed scheduler, e.g. tcp://10.0.0.5:8786 "
                        "(default: $DASK_SCHEDULER_ADDRESS, else a local cluster)")
    p.add_argument("--workers", type=int, help="worker processes of the local cluster (default: one per core)")


def add_fmu_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--fmu-dir", type=Path, default=Path(os.environ.get("HELI2DOF_FMU_DIR", "target/fmu")),
                   help="folder with Heli2DofPlant.fmu and Heli2DofController.fmu (default: target/fmu)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (the stage lines remain)")


def check_cluster_arguments(args: argparse.Namespace, what: str) -> None:
    from ..spec.validate import UsageError

    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers {args.workers}: must be >= 1")
    if args.scheduler and args.workers is not None:
        raise UsageError(f"--workers with --scheduler: the cluster's own workers run the {what}; give one of them")
    if args.scheduler and not args.scheduler.startswith(("tcp://", "tls://", "inproc://", "ws://", "wss://")):
        raise UsageError(f"--scheduler {args.scheduler!r}: expected an address like tcp://HOST:PORT")


def resolve_spec(text: str) -> Path:
    from ..spec.specfile import shipped_spec

    return shipped_spec(text, SHIPPED, "study")


def stage(t0: float, text: str) -> None:
    print(f"study: {text} ({time.perf_counter() - t0:.1f} s)", file=sys.stderr, flush=True)



def main(argv: list[str] | None = None, prog: str = "heli2dof study") -> int:
    args = parser(prog).parse_args(list(sys.argv[1:] if argv is None else argv))
    from ..spec.config import DEFAULT_SCENARIOS
    from ..spec.validate import Catalogue, UsageError

    t0 = time.perf_counter()
    show = not args.no_progress
    cluster = None
    try:
        check_cluster_arguments(args, "study")
        if args.chunk_size is not None and args.chunk_size < 1:
            raise UsageError(f"--chunk-size {args.chunk_size}: must be >= 1")
        spec_path = resolve_spec(args.spec)
        from .execute import Plan, default_chunk, fmu_hash, prepare_out, read_fmus, recorded_chunk
        from .spec import load_spec

        fmus = read_fmus(args.fmu_dir)
        cat = Catalogue.load(args.fmu_dir / "Heli2DofPlant.fmu", args.fmu_dir / "Heli2DofController.fmu")
        spec = load_spec(spec_path, cat, DEFAULT_SCENARIOS)
        if args.engine == "native":
            import importlib.util

            if importlib.util.find_spec("heli2dof_native") is None:
                raise UsageError("--engine native: the heli2dof_native extension is not installed in this Python "
                                 "(`cargo xtask setup` builds it); or use --engine fmpy")
        from .design import samples

        smp = samples(spec)
        out = args.out or Path("results") / f"study-{spec_path.stem}"
        n_runs = smp.n * len(spec.laws)
        from .execute import connect

        # A cluster of the user's says how many workers it has; the local one will have one per
        # core (or --workers). Small studies get chunks small enough for every worker.
        cluster = connect(args.scheduler, None) if args.scheduler else None
        workers = cluster.workers if cluster else (args.workers or os.cpu_count() or 1)
        chunk = (args.chunk_size or spec.chunk_size or (recorded_chunk(out) if args.resume else None)
                 or default_chunk(n_runs, args.engine, workers))
        plan = Plan(spec, smp, chunk, args.engine, fmu_hash(fmus))
        done = prepare_out(out, plan, args.resume)
    except UsageError as e:
        if cluster is not None:
            cluster.close()
        print(f"{prog}: {e}", file=sys.stderr)
        return 2

    from ..cmdline.signals import INTERRUPTED, terminate_as_interrupt
    from .execute import ChunkFailed, execute, start_out
    from .report import write_report

    todo = [i for i in range(plan.n_chunks) if i not in done]
    with terminate_as_interrupt():
        try:
            if todo and cluster is None:
                try:
                    cluster = connect(None, args.workers)
                except UsageError as e:
                    print(f"{prog}: {e}", file=sys.stderr)
                    return 2
            start_out(out, plan)
            per_worker = plan.n_chunks / max(1, workers)
            stage(t0, f"{spec.title}: {smp.n} samples x {len(spec.laws)} laws = {plan.n_runs} runs in {plan.n_chunks} "
                  f"chunks of {plan.chunk_size} (about {per_worker:.3g} per worker of {workers}), {args.engine} engine"
                  + (f"; resuming: {len(done)} chunks on disk, {len(todo)} to run" if args.resume else ""))
            ran, seconds = 0, 0.0
            if cluster is not None:
                stage(t0, f"on a {cluster.describe}")
                seconds = execute(plan, out, todo, cluster, fmus, show)
                ran = sum(len(plan.chunk_runs(i)) for i in todo)
            stage(t0, "analysis, figures and study.md")
            info = {"samples": smp.n, "runs": plan.n_runs, "engine": args.engine, "ran": ran, "seconds": seconds,
                    "resumed": len(done), "cluster": cluster.describe if cluster else "(nothing left to run)"}
            figs = write_report(spec, out, info)
        except (KeyboardInterrupt, ChunkFailed) as e:
            from .execute import done_chunks

            have = len(done_chunks(out, plan))
            if isinstance(e, ChunkFailed):
                print(f"{prog}: {e}; {have} of {plan.n_chunks} chunks are in {out}/runs/ (fix the cause, then "
                      f"continue with --resume)", file=sys.stderr)
                return 1

            print(f"\n{prog}: interrupted; {have} of {plan.n_chunks} chunks are in {out}/runs/. "
                  f"Continue with: {prog} {args.spec} --out {out} --resume", file=sys.stderr)
            return INTERRUPTED
        finally:
            if cluster is not None:
                cluster.close()
    print(f"wrote {out}/study.md, {len(figs)} figures and {plan.n_runs} rows in {out}/runs/ "
          f"({time.perf_counter() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
