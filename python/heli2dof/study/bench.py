"""Study throughput (`cargo xtask bench` runs it): closed-loop runs per second of the paper's 10-s
S1 run at 1 ms (both laws in turn) through the FMUs, on a local Dask cluster of 1 and 2 worker
processes with the native engine, of 2 with the fmpy engine, and in this process without Dask;
then the shipped 10 000-sample Monte Carlo end to end. Prints `key value` lines."""

from __future__ import annotations

import argparse
import os
import shutil
import time
from pathlib import Path
from typing import Any



def s1_runs(n: int) -> list[dict[str, Any]]:
    from ..spec.config import load, runs
    from ..spec.config import DEFAULT_SCENARIOS

    specs = [s for s in runs(load([DEFAULT_SCENARIOS]), ["S1"], None, False)]
    return [{"law": s.law, "step": s.step, "stop_time": s.stop_time, "plant": s.plant,
             "plant_scale": s.plant_scale, "controller": s.controller} for s in (specs * n)[:n]]


def on_cluster(workers: int, engine: str, runs: list[dict[str, Any]], chunk: int, fmus: dict[str, bytes]) -> float:
    """Runs per second on a fresh local cluster, after each worker has loaded its engine."""
    import logging

    from distributed import Client, LocalCluster, wait

    from .execute import FmuShipment, chunk_task

    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None, silence_logs=logging.ERROR,
                         # Its HTTP server (health, metrics) on a free port of 127.0.0.1, not 8787.
                         scheduler_kwargs={"dashboard_address": "127.0.0.1:0"}) as lc, Client(lc) as c:
        ship = FmuShipment(fmus)
        c.register_plugin(ship, name=ship.name)
        addrs = list(c.scheduler_info()["workers"])
        wait([c.submit(chunk_task, ship.name, engine, runs[:1], workers=[a], pure=False) for a in addrs])
        t0 = time.perf_counter()
        fs = [c.submit(chunk_task, ship.name, engine, runs[i:i + chunk], pure=False) for i in range(0, len(runs), chunk)]
        wait(fs)
        for f in fs:
            assert all(r[0] == "ok" for r in f.result())
        return len(runs) / (time.perf_counter() - t0)


def bare(args: tuple[str, int]) -> float:
    """Runs per second of one process running the engine alone (no Dask)."""
    from .engines import open_engine

    eng = open_engine("native", Path(args[0]))
    runs = s1_runs(args[1])
    eng.run_chunk(runs[:2])
    t0 = time.perf_counter()
    eng.run_chunk(runs)
    return args[1] / (time.perf_counter() - t0)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m heli2dof.study.bench", description=__doc__)
    p.add_argument("--runs", type=int, default=600, help="native runs per measurement")
    p.add_argument("--fmpy-runs", type=int, default=16, help="fmpy runs")
    p.add_argument("--fmu-dir", type=Path, default=Path(os.environ.get("HELI2DOF_FMU_DIR", "target/fmu")))
    p.add_argument("--mc-out", type=Path, default=Path("target/bench/study-monte_carlo"))
    p.add_argument("--no-mc", action="store_true", help="skip the 10 000-sample Monte Carlo")
    p.add_argument("--reps", type=int, default=3, help="measurements per figure (medians are reported)")
    a = p.parse_args(argv)
    from .execute import read_fmus

    fmus = read_fmus(a.fmu_dir)
    runs = s1_runs(a.runs)
    print(f"study_native_inprocess_runs_per_s {bare((str(a.fmu_dir), 300)):.1f}", flush=True)
    # This VM's speed drifts by tens of percent from minute to minute: each figure is the median of
    # `reps` measurements taken in turn, and each ratio the median of the ratios of neighbours.
    import multiprocessing
    import statistics

    bare_scaling, ones, twos = [], [], []
    with multiprocessing.get_context("spawn").Pool(2) as pool:
        for _ in range(a.reps):
            # What this machine gives two processes that share nothing: the ceiling of any scaling.
            alone = bare((str(a.fmu_dir), 300))
            bare_scaling.append(sum(pool.map(bare, [(str(a.fmu_dir), 300)] * 2)) / alone)
            ones.append(on_cluster(1, "native", runs, 50, fmus))
            twos.append(on_cluster(2, "native", runs, 50, fmus))
    one, two = statistics.median(ones), statistics.median(twos)
    print(f"study_bare_scaling {statistics.median(bare_scaling):.2f}", flush=True)
    print(f"study_native_1w_runs_per_s {one:.1f}", flush=True)
    print(f"study_native_2w_runs_per_s {two:.1f}", flush=True)
    print(f"study_native_scaling {statistics.median(t / o for o, t in zip(ones, twos)):.2f}", flush=True)
    fm = on_cluster(2, "fmpy", s1_runs(a.fmpy_runs), 2, fmus)
    print(f"study_fmpy_2w_runs_per_s {fm:.2f}", flush=True)
    print(f"study_native_over_fmpy {two / fm:.0f}", flush=True)
    if not a.no_mc:
        from .cli import main as study

        shutil.rmtree(a.mc_out, ignore_errors=True)
        t0 = time.perf_counter()
        rc = study(["monte_carlo", "--out", str(a.mc_out), "--fmu-dir", str(a.fmu_dir), "--no-progress"])
        if rc != 0:
            return rc
        print(f"study_mc10k_seconds {time.perf_counter() - t0:.1f}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
