"""Shared fixtures: the packaged FMUs (built by `cargo xtask fmus`) and one scenario run."""

from __future__ import annotations

import fcntl
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
# The heli2dof package is installed into .venv (editable) by `cargo xtask setup`.


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "long(seconds): a test file that takes about this long on 2 cores; the suite "
                                       "starts the longest files first")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Longest files first. `cargo xtask test` hands files to its workers in this order
    (`--dist loadfile --no-loadscope-reorder`), so the files that take minutes start at once on
    different workers; by xdist's own order (most tests first) they would start last, one worker
    running them alone at the end."""
    def seconds(item: pytest.Item) -> float:
        m = item.get_closest_marker("long")
        return float(m.args[0]) if m is not None and m.args else 0.0

    items.sort(key=lambda item: -seconds(item))  # stable: a file's tests keep their order


@pytest.fixture(scope="session")
def fmu_dir() -> Path:
    d = Path(os.environ.get("HELI2DOF_FMU_DIR", ROOT / "target" / "fmu"))
    for name in ("Heli2DofPlant.fmu", "Heli2DofController.fmu"):
        if not (d / name).is_file():
            pytest.fail(f"{d / name} missing: run `cargo xtask fmus` first")
    return d


@pytest.fixture(scope="session")
def plant_fmu(fmu_dir: Path) -> Path:
    return fmu_dir / "Heli2DofPlant.fmu"


@pytest.fixture(scope="session")
def controller_fmu(fmu_dir: Path) -> Path:
    return fmu_dir / "Heli2DofController.fmu"


def run_scenarios(out: Path, fmu_dir: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "heli2dof.scenarios", "--out", str(out), "--fmu-dir", str(fmu_dir), "--no-progress", *args],
        capture_output=True, text=True, cwd=ROOT,
    )


@pytest.fixture(scope="session")
def results(tmp_path_factory: pytest.TempPathFactory, fmu_dir: Path) -> Path:
    """The default job with full CSVs, run once per test run: under pytest-xdist the workers
    share it (the first to ask runs it, under a lock; the others wait and read it)."""
    base = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        base = base.parent
    out, done = base / "results", base / "results.done"
    with open(base / "results.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not done.exists():
            shutil.rmtree(out, ignore_errors=True)
            r = run_scenarios(out, fmu_dir, "--csv", "full")
            assert r.returncode == 0, r.stderr
            done.touch()
    return out
