"""The native runner (`heli-cosim run`, Rust, its own FMI 2.0 host) and the fmpy master produce the same
numbers, to the last bit, for every run of the paper's scenarios."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def native(tmp_path_factory: pytest.TempPathFactory, fmu_dir: Path) -> Path:
    exe = ROOT / "target" / "release" / "heli-cosim"
    if not exe.exists():
        subprocess.run(["cargo", "build", "--release", "--quiet", "-p", "heli-cosim"], cwd=ROOT, check=True)
    out = tmp_path_factory.mktemp("native")
    subprocess.run([str(exe), "--fmu-dir", str(fmu_dir), "--scenario-file", str(ROOT / "python/heli2dof/spec/scenarios.toml"),
                    "run", "--out", str(out)], check=True, capture_output=True)
    return out


@pytest.mark.parametrize("run", [f"S{s}_{law}" for s in range(1, 5) for law in ("srasmc", "smc")])
def test_native_runner_equals_fmpy_master_bit_for_bit(results: Path, native: Path, run: str) -> None:
    a_head = (results / f"{run}.csv").read_text().splitlines()[0]
    b_head = (native / f"{run}.csv").read_text().splitlines()[0]
    assert a_head == b_head
    a = np.loadtxt(results / f"{run}.csv", delimiter=",", skiprows=1)
    b = np.loadtxt(native / f"{run}.csv", delimiter=",", skiprows=1)
    assert a.shape == b.shape and a.shape[0] == 10_001
    assert a.tobytes() == b.tobytes(), f"max difference {np.abs(a - b).max()}"


def _bits(a: np.ndarray) -> bytes:
    return bytes(a.dtype.str, "ascii") + np.ascontiguousarray(a).tobytes()


def s1_variants() -> list[str]:
    from heli2dof.spec.config import load, runs
    from heli2dof.spec.config import DEFAULT_SCENARIOS

    return [s.name for s in runs(load([DEFAULT_SCENARIOS]), ["S1"], None, True, None) if s.variant]


@pytest.mark.parametrize("run", s1_variants())
def test_the_scenario_jobs_native_runs_are_the_fmpy_masters_bit_for_bit(fmu_dir: Path, run: str) -> None:
    """The default job runs its variants, rig studies and refinements through the native runner
    (`cosim.CoSimulation.run`): every recorded column, its type and the controller's settings are
    the fmpy master's, for every variant of the scenario file (on S1, both laws)."""
    from heli2dof.spec.config import load, runs
    from heli2dof.masters.cosim import CoSimulation, simulate
    from heli2dof.spec.config import DEFAULT_SCENARIOS

    spec = next(s for s in runs(load([DEFAULT_SCENARIOS]), ["S1"], None, True, None) if s.name == run)
    cosim = CoSimulation.for_job(fmu_dir, 2)
    assert cosim.engine is not None, "heli2dof_native is not installed (cargo xtask setup builds it)"
    native, master = cosim.run(spec), simulate(spec, fmu_dir)
    assert list(native.columns) == list(master.columns)
    for name, col in master.columns.items():
        assert _bits(native.columns[name]) == _bits(col), name
    assert native.controller_params == master.controller_params


def test_a_failing_native_run_is_an_fmu_error_naming_the_run(fmu_dir: Path) -> None:
    from dataclasses import replace

    from heli2dof.spec.config import load, runs
    from heli2dof.masters.cosim import CoSimulation
    from heli2dof.fmi.errors import FmuError
    from heli2dof.spec.config import DEFAULT_SCENARIOS

    spec = next(s for s in runs(load([DEFAULT_SCENARIOS]), ["S1"], ["srasmc"], False, None))
    bad = replace(spec, variant="diverging", plant={**spec.plant, "Jp": -1.0})
    with pytest.raises(FmuError, match="S1_diverging_srasmc .native runner.*Jp"):
        CoSimulation.for_job(fmu_dir, 2).run(bad)


def profile(fmu_dir: Path, *args: str) -> subprocess.CompletedProcess[str]:
    exe = ROOT / "target" / "release" / "heli-cosim"
    return subprocess.run([str(exe), "--fmu-dir", str(fmu_dir), "--scenario-file", str(ROOT / "python/heli2dof/spec/scenarios.toml"),
                           "profile", *args], capture_output=True, text=True, timeout=120)


def test_the_profiled_loop_and_floor_are_the_same_closed_loop(fmu_dir: Path) -> None:
    """`cargo xtask bench` divides the instructions of one by the other: they must run the same
    S1 SRASMC loop, or the ratio compares different work."""
    loop = profile(fmu_dir, "--only", "loop", "--steps", "3000")
    floor = profile(fmu_dir, "--only", "floor", "--steps", "3000")
    assert loop.returncode == 0 and floor.returncode == 0, loop.stderr + floor.stderr
    y = [float(v) for v in loop.stdout.split("[", 1)[1].split("]")[0].split(",")]
    x = [float(v) for v in floor.stdout.split("[[", 1)[1].split("]")[0].split(",")]
    assert abs(y[0] - 0.3) < 1e-6 and abs(y[1] - 0.5) < 1e-6
    assert np.allclose(y[:2], x, rtol=0, atol=1e-12)


def test_the_profiled_study_run_folds_the_metrics(fmu_dir: Path) -> None:
    r = profile(fmu_dir, "--only", "study", "--steps", "3000")
    assert r.returncode == 0, r.stderr
    status, metric = r.stdout.split(" ", 1)
    assert status == "ok"
    value = float(metric.strip().removeprefix("Some(").removesuffix(")"))
    assert 0.0 < value < 0.1


def test_a_bad_profile_workload_is_one_line_naming_what_is_allowed(fmu_dir: Path) -> None:
    r = profile(fmu_dir, "--only", "zzz")
    assert r.returncode == 2 and r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert "'zzz'" in lines[0] and "--only" in lines[0]
    assert "loop, plant, controller, floor, study" in lines[0]



def test_the_native_engine_lets_other_threads_run_while_it_runs(fmu_dir: Path) -> None:
    """A Dask worker's event loop (heartbeats, the next task) shares the process with the task's
    thread: the engine releases the GIL while its runs go, so the other thread keeps running."""
    import threading
    import time

    from heli2dof.study.engines import open_engine

    eng = open_engine("native", fmu_dir)
    run = {"law": "srasmc", "step": 1e-3, "stop_time": 10.0, "plant": {}, "plant_scale": {}, "controller": {}}
    # (`simulate` computes without the GIL too, but its columns become Python lists with it.)
    done = threading.Event()
    spent: list[float] = []

    def worker() -> None:
        t0 = time.perf_counter()
        eng.run_chunk([run] * 120)
        spent.append(time.perf_counter() - t0)
        done.set()

    t = threading.Thread(target=worker)
    last, gap = time.perf_counter(), 0.0
    t.start()
    while not done.is_set():
        now = time.perf_counter()
        gap, last = max(gap, now - last), now
    t.join()
    # Held, the GIL would stop this thread for the whole call (a gap as long as the call).
    assert spent[0] > 0.2, f"the call took {spent[0]:.3f} s: too short to tell"
    assert gap < spent[0] / 4, f"this thread stood still for {gap:.3f} s of the call's {spent[0]:.3f} s"
