"""`python -m heli2dof.bench`: time the 8-run suite (4 scenarios x 2 laws, 10 s each) through
the fmpy master; prints `fmpy_suite_ms <median>` for `cargo xtask bench`."""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

from ..spec.config import load, runs
from ..masters.cosim import simulate
from ..spec.config import DEFAULT_SCENARIOS


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="heli2dof.bench", description=__doc__)
    p.add_argument("--reps", type=int, default=5)
    p.add_argument("--fmu-dir", type=Path, default=Path(os.environ.get("HELI2DOF_FMU_DIR", "target/fmu")))
    args = p.parse_args(argv)
    specs = runs(load([DEFAULT_SCENARIOS]), None, None, variants=False)
    times = []
    for _ in range(args.reps):
        t0 = time.perf_counter()
        for s in specs:
            simulate(s, args.fmu_dir)
        times.append((time.perf_counter() - t0) * 1e3)
    print(f"suite_runs {len(specs)}")
    print(f"fmpy_suite_ms {statistics.median(times):.3f}")
    print(f"fmpy_suite_ms_all {' '.join(f'{t:.1f}' for t in times)}")
    return 0

